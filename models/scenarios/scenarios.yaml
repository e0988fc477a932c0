# Named pickstation scenarios. Load one with
#   pickstation scene --scenario-name clutter --scenario-text "{random_seed: 3}"
# Every field is documented in station/scenario.py.

# The default: the UR5e cell with six random objects dropped on the table.
clutter:
  random_seed: 0
  simulation_duration: 2.0
  directives:
  - add_model: { name: table, file: package://pickstation/scene/table.sdf }
  - add_weld: { parent: world, child: table::table_top }
  - add_model: { name: bin, file: package://pickstation/scene/bin.sdf }
  - add_weld:
      parent: world
      child: bin::bin_body
      X_PC: { translation: [0.05, -0.52, 0.0] }
  - add_model: { name: camera_post, file: package://pickstation/scene/camera_post.sdf }
  - add_weld:
      parent: world
      child: camera_post::post
      X_PC: { translation: [1.02, 0.0, 0.0] }
  objects:
  - { category: mug }
  - { category: bottle }
  - { category: cuboid }
  - { category: soda_can }
  - { category: bowl }
  - { category: toy_car }
  cameras:
  - name: scene_camera
    X_PC: { translation: [1.0, 0.0, 0.78] }
    look_at: [0.53, 0.0, 0.0]

# The same cell with nothing on the table.
empty:
  random_seed: 0
  directives:
  - add_model: { name: table, file: package://pickstation/scene/table.sdf }
  - add_weld: { parent: world, child: table::table_top }
  - add_model: { name: bin, file: package://pickstation/scene/bin.sdf }
  - add_weld:
      parent: world
      child: bin::bin_body
      X_PC: { translation: [0.05, -0.52, 0.0] }
  - add_model: { name: camera_post, file: package://pickstation/scene/camera_post.sdf }
  - add_weld:
      parent: world
      child: camera_post::post
      X_PC: { translation: [1.02, 0.0, 0.0] }
  cameras:
  - name: scene_camera
    X_PC: { translation: [1.0, 0.0, 0.78] }
    look_at: [0.53, 0.0, 0.0]

# A single box at a known pose in front of the robot: for planning and grasp tests.
single_box:
  random_seed: 0
  directives:
  - add_model: { name: table, file: package://pickstation/scene/table.sdf }
  - add_weld: { parent: world, child: table::table_top }
  - add_model: { name: bin, file: package://pickstation/scene/bin.sdf }
  - add_weld:
      parent: world
      child: bin::bin_body
      X_PC: { translation: [0.05, -0.52, 0.0] }
  objects:
  - category: cuboid
    X_WO: { translation: [0.5, 0.0, 0.0] }
  cameras:
  - name: scene_camera
    X_PC: { translation: [1.0, 0.0, 0.78] }
    look_at: [0.53, 0.0, 0.0]
