<?xml version="1.0"?>
<!-- A uBot-5-like mobile manipulator for the Red Room domain (units: metres, kilograms).
     Base frame: robot centre at wheel-axle height (0.08 m above the floor), x forwards,
     y to the left, z up. Differential drive (two wheels, velocity controlled; drawn as
     cylinders, colliding as spheres, which is cheaper and rolls the same) with two
     low-friction skid casters set 4 mm above the floor (the base rocks onto one of them);
     a torso; a three-joint arm (shoulder yaw, shoulder pitch, prismatic extension) whose
     only collision geometry is the spherical hand. -->
<robot name="ubot">
  <material name="grey"><color rgba="0.45 0.45 0.5 1"/></material>
  <material name="dark"><color rgba="0.12 0.12 0.12 1"/></material>
  <material name="white"><color rgba="0.92 0.92 0.92 1"/></material>
  <material name="blue"><color rgba="0.2 0.35 0.85 1"/></material>

  <link name="chassis">
    <inertial>
      <origin xyz="0 0 0"/>
      <mass value="14.0"/>
      <inertia ixx="0.12" ixy="0" ixz="0" iyy="0.15" iyz="0" izz="0.24"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.02"/>
      <geometry><box size="0.34 0.30 0.12"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.02"/>
      <geometry><box size="0.34 0.30 0.12"/></geometry>
    </collision>
  </link>

  <link name="left_wheel">
    <contact><lateral_friction value="1.0"/><rolling_friction value="0.0"/></contact>
    <inertial><mass value="0.6"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.001"/></inertial>
    <visual><origin rpy="1.5708 0 0"/><geometry><cylinder radius="0.08" length="0.04"/></geometry>
      <material name="dark"/></visual>
    <collision><geometry><sphere radius="0.08"/></geometry></collision>
  </link>
  <joint name="left_wheel_joint" type="continuous">
    <parent link="chassis"/><child link="left_wheel"/>
    <origin xyz="0 0.17 0"/><axis xyz="0 1 0"/>
  </joint>

  <link name="right_wheel">
    <contact><lateral_friction value="1.0"/><rolling_friction value="0.0"/></contact>
    <inertial><mass value="0.6"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.001"/></inertial>
    <visual><origin rpy="1.5708 0 0"/><geometry><cylinder radius="0.08" length="0.04"/></geometry>
      <material name="dark"/></visual>
    <collision><geometry><sphere radius="0.08"/></geometry></collision>
  </link>
  <joint name="right_wheel_joint" type="continuous">
    <parent link="chassis"/><child link="right_wheel"/>
    <origin xyz="0 -0.17 0"/><axis xyz="0 1 0"/>
  </joint>

  <link name="front_caster">
    <contact><lateral_friction value="0.05"/><rolling_friction value="0.0"/></contact>
    <inertial><mass value="0.1"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0001" iyz="0" izz="0.0001"/></inertial>
    <visual><geometry><sphere radius="0.03"/></geometry><material name="dark"/></visual>
    <collision><geometry><sphere radius="0.03"/></geometry></collision>
  </link>
  <joint name="front_caster_joint" type="fixed">
    <parent link="chassis"/><child link="front_caster"/><origin xyz="0.15 0 -0.046"/>
  </joint>

  <link name="rear_caster">
    <contact><lateral_friction value="0.05"/><rolling_friction value="0.0"/></contact>
    <inertial><mass value="0.1"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0001" iyz="0" izz="0.0001"/></inertial>
    <visual><geometry><sphere radius="0.03"/></geometry><material name="dark"/></visual>
    <collision><geometry><sphere radius="0.03"/></geometry></collision>
  </link>
  <joint name="rear_caster_joint" type="fixed">
    <parent link="chassis"/><child link="rear_caster"/><origin xyz="-0.15 0 -0.046"/>
  </joint>

  <link name="torso">
    <inertial><origin xyz="0 0 0.25"/><mass value="4.0"/>
      <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.04"/></inertial>
    <visual><origin xyz="0 0 0.25"/><geometry><box size="0.20 0.24 0.50"/></geometry>
      <material name="white"/></visual>
    <visual><origin xyz="0 0 0.58"/><geometry><sphere radius="0.07"/></geometry>
      <material name="blue"/></visual>
    <collision><origin xyz="0 0 0.25"/><geometry><box size="0.20 0.24 0.50"/></geometry></collision>
  </link>
  <joint name="torso_joint" type="fixed">
    <parent link="chassis"/><child link="torso"/><origin xyz="0 0 0.08"/>
  </joint>

  <link name="shoulder">
    <inertial><mass value="0.2"/>
      <inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.0002"/></inertial>
    <visual><geometry><sphere radius="0.035"/></geometry><material name="blue"/></visual>
  </link>
  <joint name="shoulder_yaw" type="revolute">
    <parent link="torso"/><child link="shoulder"/>
    <origin xyz="0.12 0 0.44"/><axis xyz="0 0 1"/>
    <limit lower="-1.2" upper="1.2" effort="40" velocity="2.0"/>
  </joint>

  <link name="upper_arm">
    <inertial><origin xyz="0.07 0 0"/><mass value="0.4"/>
      <inertia ixx="0.0003" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.002"/></inertial>
    <visual><origin xyz="0.04 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.022" length="0.08"/></geometry><material name="grey"/></visual>
  </link>
  <joint name="shoulder_pitch" type="revolute">
    <parent link="shoulder"/><child link="upper_arm"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5" upper="1.5" effort="60" velocity="2.0"/>
  </joint>

  <link name="hand">
    <contact><lateral_friction value="1.5"/></contact>
    <inertial><mass value="0.3"/>
      <inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.0002"/></inertial>
    <visual><origin xyz="-0.08 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.016" length="0.16"/></geometry><material name="white"/></visual>
    <visual><geometry><sphere radius="0.03"/></geometry><material name="blue"/></visual>
    <collision><geometry><sphere radius="0.03"/></geometry></collision>
  </link>
  <joint name="arm_extension" type="prismatic">
    <parent link="upper_arm"/><child link="hand"/>
    <origin xyz="0.08 0 0"/><axis xyz="1 0 0"/>
    <limit lower="0.0" upper="0.40" effort="80" velocity="0.5"/>
  </joint>
</robot>
