# A small datagen config: pickstation datagen --config docs/datagen_small.yaml --out out/ds
# Every field is documented in station/datagen/scenes.py (DatagenConfig), station/datagen/views.py
# (ViewSampling) and station/datagen/labels.py (LabelConfig).
scenario_name: clutter
num_scenes: 8
objects_per_scene: 4
settle_time: 2.0
image_size: [320, 240]
views: {count: 2, distance: [0.55, 0.85], elevation_deg: [40, 80]}
depth_noise: {enabled: false}
labels: {per_object: 32, friction: 0.5, num_contact_samples: 150, num_rotations: 6,
         depths: [0.01, 0.02], box_model: spec}
seed: 0
