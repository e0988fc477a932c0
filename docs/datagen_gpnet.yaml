# Training objects of the gpnet detector (GPNet), as the paper's supplement: one object per
# scene dropped on the table, seen from random views, labels from our antipodal sampler with
# each label's simulated trial outcome (the confidence header learns from those).
#   pickstation datagen --config docs/datagen_gpnet.yaml --out out/gpnet_data --workers 2
# Only the training categories (mug and toy_car are held out, as are the user meshes torus,
# blob and l_bracket); 640x480 views like the station's camera, with its depth noise.
scenario_name: clutter
num_scenes: 300
objects_per_scene: 1
categories: [bowl, bottle, cylinder, cuboid, tissue_box, soda_can]
settle_time: 2.0
views: {count: 4, distance: [0.45, 0.85], elevation_deg: [30, 85]}
depth_noise: {enabled: true}
labels: {per_object: 256, friction: 0.5, num_contact_samples: 400, num_rotations: 8,
         depths: [0.01, 0.02, 0.03], box_model: spec}
simulate_outcomes: true
seed: 100
