<?xml version="1.0"?>
<!-- UR5e written for pickstation from Universal Robots' published parameters:
     joint origins as in the official description, DH d1 0.1625, a2 -0.425, a3 -0.3922,
     d4 0.1333, d5 0.0997, d6 0.0996; link masses 3.761, 8.058, 2.846, 1.37, 1.3, 0.365 kg;
     limits +-2pi (elbow +-pi), pi rad/s, 150/150/150/28/28/28 Nm. Geometry is primitive
     cylinders sized like the real links; inertias are those of the dominant cylinder.
     base_link is the DH base frame rotated by pi about z; tool0 coincides with DH frame 6.
     Each joint's motor reflects its rotor's inertia through a 101:1 strain-wave gear
     (drake:rotor_inertia x drake:gear_ratio^2 joins the mass matrix): 1.0e-4 kg m^2 rotors
     on the shoulder and elbow, 2.0e-5 on the wrists, i.e. 1.02 and 0.20 kg m^2 at the
     joint. These are order-of-magnitude estimates for motors of this size, not published
     values. Without them the inverse-dynamics controller's stiffness (its kp times the
     joint's inertia) is about 0.4 N m/rad at wrist 3, and a gripper closing on a slightly
     misaligned object turned the wrist by 0.12 rad; with them 0.013 rad. -->
<robot name="ur5e" xmlns:drake="http://drake.mit.edu">
  <material name="ur_cap"><color rgba="0.62 0.70 0.80 1"/></material>
  <material name="ur_tube"><color rgba="0.80 0.81 0.83 1"/></material>
  <material name="ur_flange"><color rgba="0.25 0.25 0.27 1"/></material>
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.008476" ixy="0" ixz="0" iyy="0.008476" iyz="0" izz="0.011552"/>
    </inertial>
    <visual name="base_link_visual_0">
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <geometry><cylinder radius="0.076" length="0.09"/></geometry>
      <material name="ur_cap"/>
    </visual>
    <collision name="base_link_collision_0">
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <geometry><cylinder radius="0.076" length="0.09"/></geometry>
    </collision>
  </link>
  <link name="base_link_inertia"/>
  <joint name="base_link-base_link_inertia" type="fixed">
    <parent link="base_link"/>
    <child link="base_link_inertia"/>
    <origin xyz="0 0 0" rpy="0 0 3.1415926535897931"/>
  </joint>
  <link name="shoulder_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="3.761"/>
      <inertia ixx="0.00868164" ixy="0" ixz="0" iyy="0.00868164" iyz="0" izz="0.0067698"/>
    </inertial>
    <visual name="shoulder_link_visual_0">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.13"/></geometry>
      <material name="ur_cap"/>
    </visual>
    <collision name="shoulder_link_collision_0">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.13"/></geometry>
    </collision>
  </link>
  <link name="upper_arm_link">
    <inertial>
      <origin xyz="-0.2125 0 0.138" rpy="0 0 0"/>
      <mass value="8.058"/>
      <inertia ixx="0.0117486" ixy="0" ixz="0" iyy="0.127164" iyz="0" izz="0.127164"/>
    </inertial>
    <visual name="upper_arm_link_visual_0">
      <origin xyz="-0.2125 0 0.138" rpy="0 1.570796327 0"/>
      <geometry><cylinder radius="0.054" length="0.425"/></geometry>
      <material name="ur_tube"/>
    </visual>
    <visual name="upper_arm_link_visual_1">
      <origin xyz="0 0 0.095" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.19"/></geometry>
      <material name="ur_cap"/>
    </visual>
    <visual name="upper_arm_link_visual_2">
      <origin xyz="-0.425 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.14"/></geometry>
      <material name="ur_cap"/>
    </visual>
    <collision name="upper_arm_link_collision_0">
      <origin xyz="-0.2125 0 0.138" rpy="0 1.570796327 0"/>
      <geometry><cylinder radius="0.054" length="0.425"/></geometry>
    </collision>
    <collision name="upper_arm_link_collision_1">
      <origin xyz="0 0 0.095" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.19"/></geometry>
    </collision>
    <collision name="upper_arm_link_collision_2">
      <origin xyz="-0.425 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.14"/></geometry>
    </collision>
  </link>
  <link name="forearm_link">
    <inertial>
      <origin xyz="-0.196 0 0.007" rpy="0 0 0"/>
      <mass value="2.846"/>
      <inertia ixx="0.0022768" ixy="0" ixz="0" iyy="0.0376196" iyz="0" izz="0.0376196"/>
    </inertial>
    <visual name="forearm_link_visual_0">
      <origin xyz="-0.196 0 0.007" rpy="0 1.570796327 0"/>
      <geometry><cylinder radius="0.04" length="0.3922"/></geometry>
      <material name="ur_tube"/>
    </visual>
    <visual name="forearm_link_visual_1">
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.1"/></geometry>
      <material name="ur_cap"/>
    </visual>
    <collision name="forearm_link_collision_0">
      <origin xyz="-0.196 0 0.007" rpy="0 1.570796327 0"/>
      <geometry><cylinder radius="0.04" length="0.3922"/></geometry>
    </collision>
    <collision name="forearm_link_collision_1">
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.1"/></geometry>
    </collision>
  </link>
  <link name="wrist_1_link">
    <inertial>
      <origin xyz="0 0 -0.05" rpy="0 0 0"/>
      <mass value="1.37"/>
      <inertia ixx="0.00361623" ixy="0" ixz="0" iyy="0.00361623" iyz="0" izz="0.00138713"/>
    </inertial>
    <visual name="wrist_1_link_visual_0">
      <origin xyz="0 0 -0.055" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.16"/></geometry>
      <material name="ur_cap"/>
    </visual>
    <collision name="wrist_1_link_collision_0">
      <origin xyz="0 0 -0.055" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.16"/></geometry>
    </collision>
  </link>
  <link name="wrist_2_link">
    <inertial>
      <origin xyz="0 0 -0.05" rpy="0 0 0"/>
      <mass value="1.3"/>
      <inertia ixx="0.00309562" ixy="0" ixz="0" iyy="0.00309562" iyz="0" izz="0.00131625"/>
    </inertial>
    <visual name="wrist_2_link_visual_0">
      <origin xyz="0 0 -0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.15"/></geometry>
      <material name="ur_cap"/>
    </visual>
    <collision name="wrist_2_link_collision_0">
      <origin xyz="0 0 -0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.15"/></geometry>
    </collision>
  </link>
  <link name="wrist_3_link">
    <inertial>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <mass value="0.365"/>
      <inertia ixx="0.000194667" ixy="0" ixz="0" iyy="0.000194667" iyz="0" izz="0.000292"/>
    </inertial>
    <visual name="wrist_3_link_visual_0">
      <origin xyz="0 0 -0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.07"/></geometry>
      <material name="ur_cap"/>
    </visual>
    <visual name="wrist_3_link_visual_1">
      <origin xyz="0 0 -0.0075" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0315" length="0.015"/></geometry>
      <material name="ur_flange"/>
    </visual>
    <collision name="wrist_3_link_collision_0">
      <origin xyz="0 0 -0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.07"/></geometry>
    </collision>
    <collision name="wrist_3_link_collision_1">
      <origin xyz="0 0 -0.0075" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0315" length="0.015"/></geometry>
    </collision>
  </link>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link_inertia"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0.1625" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2831853071795862" upper="6.2831853071795862" effort="150" velocity="3.1415926535897931"/>
    <dynamics damping="0.1" friction="0"/>
  </joint>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2831853071795862" upper="6.2831853071795862" effort="150" velocity="3.1415926535897931"/>
    <dynamics damping="0.1" friction="0"/>
  </joint>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="-0.425 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1415926535897931" upper="3.1415926535897931" effort="150" velocity="3.1415926535897931"/>
    <dynamics damping="0.1" friction="0"/>
  </joint>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="-0.3922 0 0.1333" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2831853071795862" upper="6.2831853071795862" effort="28" velocity="3.1415926535897931"/>
    <dynamics damping="0.1" friction="0"/>
  </joint>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 -0.0997 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2831853071795862" upper="6.2831853071795862" effort="28" velocity="3.1415926535897931"/>
    <dynamics damping="0.1" friction="0"/>
  </joint>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0.0996 0" rpy="1.5707963267948966 3.1415926535897931 3.1415926535897931"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2831853071795862" upper="6.2831853071795862" effort="28" velocity="3.1415926535897931"/>
    <dynamics damping="0.1" friction="0"/>
  </joint>
  <link name="flange"/>
  <joint name="wrist_3-flange" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="flange"/>
    <origin xyz="0 0 0" rpy="0 -1.5707963267948966 -1.5707963267948966"/>
  </joint>
  <link name="tool0"/>
  <joint name="flange-tool0" type="fixed">
    <parent link="flange"/>
    <child link="tool0"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 1.5707963267948966"/>
  </joint>
  <link name="base"/>
  <joint name="base_link-base_fixed_joint" type="fixed">
    <parent link="base_link"/>
    <child link="base"/>
    <origin xyz="0 0 0" rpy="0 0 3.1415926535897931"/>
  </joint>
  <transmission name="shoulder_pan_joint_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="shoulder_pan_joint"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="shoulder_pan_joint_motor"><mechanicalReduction>1</mechanicalReduction><drake:rotor_inertia value="1.0e-4"/><drake:gear_ratio value="101"/></actuator>
  </transmission>
  <transmission name="shoulder_lift_joint_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="shoulder_lift_joint"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="shoulder_lift_joint_motor"><mechanicalReduction>1</mechanicalReduction><drake:rotor_inertia value="1.0e-4"/><drake:gear_ratio value="101"/></actuator>
  </transmission>
  <transmission name="elbow_joint_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="elbow_joint"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="elbow_joint_motor"><mechanicalReduction>1</mechanicalReduction><drake:rotor_inertia value="1.0e-4"/><drake:gear_ratio value="101"/></actuator>
  </transmission>
  <transmission name="wrist_1_joint_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="wrist_1_joint"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="wrist_1_joint_motor"><mechanicalReduction>1</mechanicalReduction><drake:rotor_inertia value="2.0e-5"/><drake:gear_ratio value="101"/></actuator>
  </transmission>
  <transmission name="wrist_2_joint_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="wrist_2_joint"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="wrist_2_joint_motor"><mechanicalReduction>1</mechanicalReduction><drake:rotor_inertia value="2.0e-5"/><drake:gear_ratio value="101"/></actuator>
  </transmission>
  <transmission name="wrist_3_joint_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="wrist_3_joint"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="wrist_3_joint_motor"><mechanicalReduction>1</mechanicalReduction><drake:rotor_inertia value="2.0e-5"/><drake:gear_ratio value="101"/></actuator>
  </transmission>
  <!-- base_link and shoulder_link meet through the welded base_link_inertia: never a collision. -->
  <drake:collision_filter_group name="base_and_shoulder">
    <drake:member link="base_link"/>
    <drake:member link="shoulder_link"/>
    <drake:ignored_collision_filter_group name="base_and_shoulder"/>
  </drake:collision_filter_group>
</robot>
