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

# Closed-loop grasping: one object riding a conveyor belt across the workspace (+y) at
# 0.05 m/s; the belt's top is the surface (z = 0), its static bed below. `pickstation track`.
conveyor:
  random_seed: 0
  directives:
  - add_model: { name: conveyor_bed, file: package://pickstation/scene/conveyor_bed.sdf }
  - add_weld:
      parent: world
      child: conveyor_bed::bed
      X_PC: { translation: [0.5, 0.0, 0.0], rotation: !Rpy { deg: [0, 0, 90] } }
  - add_model: { name: camera_post, file: package://pickstation/scene/camera_post.sdf }
  - add_weld:
      parent: world
      child: camera_post::post
      X_PC: { translation: [1.02, 0.0, 0.0] }
  objects:
  - { category: cuboid }
  clutter: { region: [0.35, 0.65, -0.3, 0.3] }
  mover: { kind: conveyor, speed: 0.05, start: [0.5, -0.3], direction: [0.0, 1.0] }
  cameras:
  - name: scene_camera
    X_PC: { translation: [1.0, 0.0, 0.78] }
    look_at: [0.53, 0.0, 0.0]

# Closed-loop grasping: a hand holds one object in the air over the table and wanders
# (random walk up to 0.1 m/s within 8 cm); it lets go when the gripper holds the object.
handover:
  random_seed: 0
  directives:
  - add_model: { name: table, file: package://pickstation/scene/table.sdf }
  - add_weld: { parent: world, child: table::table_top }
  - add_model: { name: camera_post, file: package://pickstation/scene/camera_post.sdf }
  - add_weld:
      parent: world
      child: camera_post::post
      X_PC: { translation: [1.02, 0.0, 0.0] }
  objects:
  - { category: cuboid }
  clutter: { region: [0.38, 0.62, -0.12, 0.12] }
  mover: { kind: handover, speed: 0.1, start: [0.5, 0.0, 0.25], walk_radius: 0.08 }
  cameras:
  - name: scene_camera
    X_PC: { translation: [1.0, 0.0, 0.78] }
    look_at: [0.53, 0.0, 0.1]
