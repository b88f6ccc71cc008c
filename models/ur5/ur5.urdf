<?xml version="1.0"?>
<!-- UR5 (CB3) for v2c-drake. Kinematics of Universal Robots (DH: d1 0.089159, a2 -0.425,
     a3 -0.39225, d4 0.10915, d5 0.09465, d6 0.0823) with joint origins, axes and frame names
     as ROS-Industrial's ur_description (ur5.urdf.xacro). Primitive visual and collision
     geometry; masses from ur_description, inertias computed from the geometry (uniform
     density). base_link sits on the mounting surface (its geometry lies at z >= 0).
     Fixed transforms (checked in tests/test_ur5_model.py): the DH base frame is base_link
     rotated by pi about z; DH frame 6 is tool0 (identity). -->
<robot name="ur5" xmlns:drake="http://drake.mit.edu">
  <material name="ur_blue"><color rgba="0.30 0.55 0.80 1"/></material>
  <material name="ur_grey"><color rgba="0.72 0.74 0.76 1"/></material>
  <material name="ur_dark"><color rgba="0.35 0.36 0.38 1"/></material>
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.0315384615" rpy="0 0 0"/>
      <mass value="4"/>
      <inertia ixx="0.00610271203" ixy="0" ixz="0" iyy="0.00610271203" iyz="0" izz="0.00875769231"/>
    </inertial>
    <visual name="base_link_visual_0"><origin xyz="0 0 0.01" rpy="0 0 0"/><geometry><cylinder radius="0.075" length="0.02"/></geometry><material name="ur_dark"/></visual>
    <collision name="base_link_collision_0"><origin xyz="0 0 0.01" rpy="0 0 0"/><geometry><cylinder radius="0.075" length="0.02"/></geometry></collision>
    <visual name="base_link_visual_1"><origin xyz="0 0 0.045" rpy="0 0 0"/><geometry><cylinder radius="0.06" length="0.05"/></geometry><material name="ur_dark"/></visual>
    <collision name="base_link_collision_1"><origin xyz="0 0 0.045" rpy="0 0 0"/><geometry><cylinder radius="0.06" length="0.05"/></geometry></collision>
  </link>
  <link name="shoulder_link">
    <inertial>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <mass value="3.7"/>
      <inertia ixx="0.0058275" ixy="0" ixz="0" iyy="0.0058275" iyz="0" izz="0.00666"/>
    </inertial>
    <visual name="shoulder_link_visual_0"><origin xyz="0 0 0.03" rpy="0 0 0"/><geometry><cylinder radius="0.06" length="0.09"/></geometry><material name="ur_blue"/></visual>
    <collision name="shoulder_link_collision_0"><origin xyz="0 0 0.03" rpy="0 0 0"/><geometry><cylinder radius="0.06" length="0.09"/></geometry></collision>
  </link>
  <link name="upper_arm_link">
    <inertial>
      <origin xyz="0 -0.0247698745 0.121443515" rpy="0 0 0"/>
      <mass value="8.393"/>
      <inertia ixx="0.144273554" ixy="0" ixz="0" iyy="0.139889914" iyz="0.0155236926" izz="0.0157576471"/>
    </inertial>
    <visual name="upper_arm_link_visual_0"><origin xyz="0 -0.005 0" rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.06" length="0.13"/></geometry><material name="ur_blue"/></visual>
    <collision name="upper_arm_link_collision_0"><origin xyz="0 -0.005 0" rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.06" length="0.13"/></geometry></collision>
    <visual name="upper_arm_link_visual_1"><origin xyz="0 -0.04 0.215" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.3"/></geometry><material name="ur_grey"/></visual>
    <collision name="upper_arm_link_collision_1"><origin xyz="0 -0.04 0.215" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.3"/></geometry></collision>
  </link>
  <link name="forearm_link">
    <inertial>
      <origin xyz="0 0.014463193 0.102283979" rpy="0 0 0"/>
      <mass value="2.275"/>
      <inertia ixx="0.0332335763" ixy="0" ixz="0" iyy="0.031863203" iyz="0.00336552793" izz="0.00346301576"/>
    </inertial>
    <visual name="forearm_link_visual_0"><origin xyz="0 0.03 0" rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.05" length="0.13"/></geometry><material name="ur_blue"/></visual>
    <collision name="forearm_link_collision_0"><origin xyz="0 0.03 0" rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.05" length="0.13"/></geometry></collision>
    <visual name="forearm_link_visual_1"><origin xyz="0 0 0.1975" rpy="0 0 0"/><geometry><cylinder radius="0.035" length="0.285"/></geometry><material name="ur_grey"/></visual>
    <collision name="forearm_link_collision_1"><origin xyz="0 0 0.1975" rpy="0 0 0"/><geometry><cylinder radius="0.035" length="0.285"/></geometry></collision>
  </link>
  <link name="wrist_1_link">
    <inertial>
      <origin xyz="0 -0.0025 0" rpy="0 0 0"/>
      <mass value="1.219"/>
      <inertia ixx="0.00153390833" ixy="0" ixz="0" iyy="0.0012342375" iyz="0" izz="0.00153390833"/>
    </inertial>
    <visual name="wrist_1_link_visual_0"><origin xyz="0 -0.0025 0" rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.045" length="0.095"/></geometry><material name="ur_blue"/></visual>
    <collision name="wrist_1_link_collision_0"><origin xyz="0 -0.0025 0" rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.045" length="0.095"/></geometry></collision>
  </link>
  <link name="wrist_2_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.219"/>
      <inertia ixx="0.00143994375" ixy="0" ixz="0" iyy="0.00143994375" iyz="0" izz="0.0012342375"/>
    </inertial>
    <visual name="wrist_2_link_visual_0"><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.09"/></geometry><material name="ur_blue"/></visual>
    <collision name="wrist_2_link_collision_0"><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.09"/></geometry></collision>
  </link>
  <link name="wrist_3_link">
    <inertial>
      <origin xyz="0 0.0107440274 0" rpy="0 0 0"/>
      <mass value="0.1879"/>
      <inertia ixx="0.000302842784" ixy="0" ixz="0" iyy="0.000173870757" iyz="0" izz="0.000302842784"/>
    </inertial>
    <visual name="wrist_3_link_visual_0"><origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.045" length="0.09"/></geometry><material name="ur_blue"/></visual>
    <collision name="wrist_3_link_collision_0"><origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.045" length="0.09"/></geometry></collision>
    <visual name="wrist_3_link_visual_1"><origin xyz="0 0.06365 0" rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.0315" length="0.0373"/></geometry><material name="ur_grey"/></visual>
    <collision name="wrist_3_link_collision_1"><origin xyz="0 0.06365 0" rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.0315" length="0.0373"/></geometry></collision>
  </link>
  <link name="tool0"/>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0.089159" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.141592653589793"/>
    <dynamics damping="0.5" friction="0"/>
  </joint>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0.13585 0" rpy="0 1.5707963267948966 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.141592653589793"/>
    <dynamics damping="0.5" friction="0"/>
  </joint>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="0 -0.1197 0.425" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="150" velocity="3.141592653589793"/>
    <dynamics damping="0.5" friction="0"/>
  </joint>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="0 0 0.39225" rpy="0 1.5707963267948966 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.141592653589793"/>
    <dynamics damping="0.1" friction="0"/>
  </joint>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 0.093 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.141592653589793"/>
    <dynamics damping="0.1" friction="0"/>
  </joint>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0 0.09465" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.141592653589793"/>
    <dynamics damping="0.1" friction="0"/>
  </joint>
  <joint name="wrist_3_link-tool0_fixed_joint" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="tool0"/>
    <origin xyz="0 0.0823 0" rpy="-1.5707963267948966 0 0"/>
  </joint>
  <transmission name="shoulder_pan_joint_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="shoulder_pan_joint"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="shoulder_pan_joint"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="shoulder_lift_joint_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="shoulder_lift_joint"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="shoulder_lift_joint"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="elbow_joint_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="elbow_joint"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="elbow_joint"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="wrist_1_joint_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="wrist_1_joint"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="wrist_1_joint"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="wrist_2_joint_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="wrist_2_joint"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="wrist_2_joint"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="wrist_3_joint_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="wrist_3_joint"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="wrist_3_joint"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
</robot>
