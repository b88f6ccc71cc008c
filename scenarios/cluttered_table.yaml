# A cluttered table: eight objects at random places (drawn with random_seed); a person stacks
# the purple block on the orange block.
# Positions are metres in the world frame (origin at the robot's base on the table, +x across it).
random_seed: 7
simulation_duration: 5.0
directives:
- add_directives:
    file: package://v2c_drake_models/station.dmd.yaml
objects:
- {category: purple_block, region: {x: [0.30, 0.70], y: [-0.30, 0.30]}}
- {category: orange_block, region: {x: [0.30, 0.70], y: [-0.30, 0.30]}}
- {category: orange, region: {x: [0.30, 0.70], y: [-0.30, 0.30]}}
- {category: yellow_block, region: {x: [0.30, 0.70], y: [-0.30, 0.30]}}
- {category: lemon, region: {x: [0.30, 0.70], y: [-0.30, 0.30]}}
- {category: pear, region: {x: [0.30, 0.70], y: [-0.30, 0.30]}}
- {category: blue_plate, region: {x: [0.30, 0.70], y: [-0.30, 0.30]}}
- {category: kiwi, region: {x: [0.30, 0.70], y: [-0.30, 0.30]}}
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
demonstrations:
- command: righthand stack purple_block on orange_block
grasp_detector: !OracleGrasps {}
captioner: !OracleCaption {}
visualization:
  publish_proximity: false
  publish_contacts: false
  publish_inertia: false
