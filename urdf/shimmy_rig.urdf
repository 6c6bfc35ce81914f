<?xml version="1.0"?>
<!-- The shimmy rig (shimmy_ros.views.urdf), e=1 m, f=0.6 m, m=200 kg, Izz=150 kg m^2. Generated: do not edit. -->
<robot name="shimmy_rig">
  <link name="base">
    <visual><origin xyz="0 0 0.7"/><geometry><box size="0.1 2 0.05"/></geometry><material name="c0.5_0.5_0.5_1"><color rgba="0.5 0.5 0.5 1"/></material></visual>
  </link>
  <joint name="king_pin_lateral" type="prismatic">
    <parent link="base"/><child link="carriage"/>
    <origin xyz="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="1e6" velocity="100"/>
  </joint>
  <link name="carriage">
    <visual><origin xyz="0 0 0.65"/><geometry><box size="0.15 0.15 0.1"/></geometry><material name="c0.2_0.4_0.8_1"><color rgba="0.2 0.4 0.8 1"/></material></visual>
    <visual><origin xyz="0 0 0.45"/><geometry><box size="0.04 0.04 0.6"/></geometry><material name="c0.2_0.4_0.8_1"><color rgba="0.2 0.4 0.8 1"/></material></visual>
  </link>
  <joint name="fork_steer" type="revolute">
    <parent link="carriage"/><child link="fork"/>
    <origin xyz="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="3.14159" effort="1e6" velocity="100"/>
  </joint>
  <link name="fork">
    <inertial><origin xyz="-0.6 0 0"/><mass value="200"/><inertia ixx="150" ixy="0" ixz="0" iyy="150" iyz="0" izz="150"/></inertial>
    <visual><origin xyz="-0.5 0 0.3"/><geometry><box size="1 0.05 0.05"/></geometry><material name="c0.9_0.6_0.1_1"><color rgba="0.9 0.6 0.1 1"/></material></visual>
  </link>
  <joint name="wheel_mount" type="fixed">
    <parent link="fork"/><child link="wheel"/>
    <origin xyz="-1 0 0"/>
  </joint>
  <link name="wheel">
    <visual><origin xyz="0 0 0.3" rpy="1.5708 0 0"/><geometry><cylinder radius="0.3" length="0.12"/></geometry><material name="tyre"><color rgba="0.1 0.1 0.1 1"/></material></visual>
  </link>
</robot>
