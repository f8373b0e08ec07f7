<?xml version="1.0"?>
<!-- Two-link arm in URDF (no meshes): a fixed base and two revolute links about y, each a 0.5 m
     capsule-like box of 1 kg and 0.6 kg, the second with a joint range and damping. Loaded
     through MuJoCo's URDF compiler, the same path as MJCF (warpphys run scenes/two_link.urdf). -->
<robot name="two_link">
  <link name="base">
    <inertial><origin xyz="0 0 0"/><mass value="2.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <collision><geometry><box size="0.2 0.2 0.1"/></geometry></collision>
  </link>
  <link name="upper">
    <inertial><origin xyz="0 0 -0.25"/><mass value="1.0"/>
      <inertia ixx="0.0212" ixy="0" ixz="0" iyy="0.0212" iyz="0" izz="0.0008"/></inertial>
    <collision><origin xyz="0 0 -0.25"/><geometry><cylinder radius="0.04" length="0.5"/></geometry></collision>
  </link>
  <link name="lower">
    <inertial><origin xyz="0 0 -0.25"/><mass value="0.6"/>
      <inertia ixx="0.0127" ixy="0" ixz="0" iyy="0.0127" iyz="0" izz="0.0005"/></inertial>
    <collision><origin xyz="0 0 -0.25"/><geometry><box size="0.06 0.06 0.5"/></geometry></collision>
  </link>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="upper"/>
    <origin xyz="0 0 -0.1" rpy="0 0.3 0"/><axis xyz="0 1 0"/>
    <limit lower="-3.0" upper="3.0" effort="10" velocity="10"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="upper"/><child link="lower"/>
    <origin xyz="0 0 -0.5" rpy="0 0.4 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.0" upper="1.0" effort="10" velocity="10"/>
    <dynamics damping="0.05"/>
  </joint>
</robot>
