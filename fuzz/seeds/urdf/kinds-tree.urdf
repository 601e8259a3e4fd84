<?xml version="1.0"?>
<robot name="kinds">
  <link name="world"/>
  <link name="slider">
    <inertial>
      <mass value="2"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
    <collision><geometry><sphere radius="0.05"/></geometry></collision>
  </link>
  <link name="spinner">
    <inertial>
      <origin xyz="0 0 0.1" rpy="0.1 0.2 0.3"/>
      <mass value="1"/>
      <inertia ixx="0.01" ixy="0.001" ixz="0" iyy="0.01" iyz="0" izz="0.005"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.1"/>
      <geometry><capsule radius="0.03" length="0.2"/></geometry>
    </collision>
  </link>
  <link name="tool"/>
  <link name="finger">
    <inertial>
      <mass value="0.1"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0001" iyz="0" izz="0.0001"/>
    </inertial>
    <collision>
      <geometry><mesh filename="package://kinds/meshes/finger.stl" scale="0.001 0.001 0.001"/></geometry>
    </collision>
  </link>
  <joint name="rail" type="prismatic">
    <parent link="world"/>
    <child link="slider"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.5" upper="0.5" effort="200" velocity="0.5"/>
  </joint>
  <joint name="spin" type="continuous">
    <parent link="slider"/>
    <child link="spinner"/>
    <origin xyz="0 0 0.05" rpy="0 1.5708 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="10" velocity="3"/>
  </joint>
  <joint name="tcp" type="fixed">
    <parent link="spinner"/>
    <child link="tool"/>
    <origin xyz="0 0 0.2"/>
  </joint>
  <joint name="grip" type="prismatic">
    <parent link="spinner"/>
    <child link="finger"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="0.04" effort="20" velocity="0.2"/>
  </joint>
</robot>
