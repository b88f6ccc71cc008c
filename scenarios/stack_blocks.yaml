# The default scenario: a person stacks the red block on the blue block; the robot does the same.
# Positions are metres in the world frame (origin at the robot's base on the table, +x across it).
random_seed: 0
simulation_duration: 5.0
directives:
- add_directives:
    file: package://v2c_drake_models/station.dmd.yaml
objects:
- {category: red_block, xy: [0.45, 0.16], yaw_deg: 20}
- {category: blue_block, xy: [0.58, -0.14], yaw_deg: -10}
- {category: green_block, xy: [0.62, 0.10], yaw_deg: 40}
- {category: yellow_block, xy: [0.40, -0.05], yaw_deg: 5}
cameras:
  robot_camera:
    width: 480
    height: 360
    focal: !FovDegrees {y: 45}
    z_near: 0.1
    z_far: 2.0
    fps: 10
    rgb: true
    depth: true
    label: true
    background: {rgba: [0.55, 0.6, 0.65, 1.0]}
    X_PB:
      base_frame: world
      translation: [0.52, 0.0, 0.85]
      rotation: !Rpy {deg: [180, 0, -90]}
demo_camera:
  width: 240
  height: 240
  focal: !FovDegrees {y: 50}
  z_near: 0.1
  z_far: 2.5
  fps: 15
  X_PB:
    base_frame: world
    translation: [0.52, 0.0, 0.95]
    rotation: !Rpy {deg: [180, 0, -90]}
# The ArUco board the demo camera's pose is calibrated by (`v2c calibrate`), where it lies then.
calibration_board:
  dictionary: DICT_4X4_50
  markers: [5, 4]
  marker_length: 0.06
  separation: 0.012
  xy: [0.52, 0.0]
demonstrations:
- command: righthand stack red_block on blue_block
# The learned perception blocks (models/weights/): GNet-RGBD and CNet; !OracleGrasps {} and
# !OracleCaption {} swap in the ground truth.
grasp_detector: !GNetGrasps {}
captioner: !CNetCaption {}
visualization:
  publish_proximity: false
  publish_contacts: false
  publish_inertia: false
