# The robot's side of every scenario: the table welded to the world (its top surface at z = 0),
# the UR5 standing on it at the world origin, and the gripper on the UR5's flange (tool0).
# default_joint_positions is the arm's home pose (rad): above the base, clear of the camera.
directives:
- add_model:
    name: table
    file: package://v2c_drake_models/table/table.sdf
- add_weld:
    parent: world
    child: table::__model__
- add_model:
    name: ur5
    file: package://v2c_drake_models/ur5/ur5.urdf
    default_joint_positions:
      shoulder_pan_joint: [3.1416]
      shoulder_lift_joint: [-1.9]
      elbow_joint: [1.9]
      wrist_1_joint: [-1.5708]
      wrist_2_joint: [-1.5708]
      wrist_3_joint: [0.0]
- add_weld:
    parent: world
    child: ur5::base_link
- add_model:
    name: gripper
    file: package://v2c_drake_models/gripper/gripper.sdf
- add_weld:
    parent: ur5::tool0
    child: gripper::gripper_base
