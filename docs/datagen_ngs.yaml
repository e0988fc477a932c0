# Training scenes of the ngs detector (RNGNet): pickstation datagen --config docs/datagen_ngs.yaml --out out/ngs_data
# Only the training categories (station.evaluation.held_out.TRAINING_CATEGORIES: mug and toy_car
# are held out, as are the held-out clutter seeds 1000-1019 and the user meshes torus, blob and
# l_bracket); 640x480 views like the station's camera, with its depth noise; labels made with
# the station's gripper (spec boxes swept over the trial's approach).
scenario_name: clutter
num_scenes: 240
objects_per_scene: 6
categories: [bowl, bottle, cylinder, cuboid, tissue_box, soda_can]
settle_time: 3.0
views: {count: 3, distance: [0.5, 0.9], elevation_deg: [35, 85]}
depth_noise: {enabled: true}
labels: {per_object: 64, friction: 0.5, num_contact_samples: 200, num_rotations: 8,
         depths: [0.01, 0.02, 0.03], box_model: spec}
seed: 0
