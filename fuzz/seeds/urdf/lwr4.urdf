<?xml version="1.0"?>
<!-- A KUKA LWR4-like 7-DOF arm.
     Joint frames reproduce the standard DH table exactly: all a_i = 0,
     alpha = [pi/2, -pi/2, -pi/2, pi/2, pi/2, -pi/2, 0], d = [0.3105, 0, 0.4, 0, 0.39, 0, 0.078].
     Convention: joint_i turns link_i about the link's own z axis; the frame of link_i is
     DH frame i-1 turned by q_i about its z axis, so the origin of joint_i in link_(i-1) is
     trans_z(d_(i-1)) rot_x(alpha_(i-1)) (identity for joint_1), and the flange carries DH frame 7.
     Shoulder = origin of link_1..2 (DH 1, 2 at z = 0.3105), elbow = origin of link_4, link_5
     (DH 3, 4), wrist = origin of link_6, link_7 (DH 5, 6).
     Geometry: cylinders of radius 0.045-0.07 m; non-adjacent links keep apart within the limits
     at usual poses. Masses sum to 16 kg; inertias are those of solid cylinders of the link's size.
     Limits: position +-170/120 deg, velocity 110, 110, 128, 128, 204, 184, 184 deg/s,
     effort 176, 176, 100, 100, 100, 38, 38 N m. -->
<robot name="lwr4">

  <!-- base: a cylinder from the floor to z = 0.10 (it never reaches link_2) -->
  <link name="link_0">
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.00411667" ixy="0" ixz="0" iyy="0.00411667" iyz="0" izz="0.0049"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.1"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.1"/></geometry>
    </collision>
  </link>

  <joint name="joint_1" type="revolute">
    <parent link="link_0"/>
    <child link="link_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" effort="176.0" velocity="1.9198621771937625"/>
  </joint>

  <!-- column from the base to below the shoulder, turned by joint_1 about the vertical -->
  <link name="link_1">
    <inertial>
      <origin xyz="0 0 0.155" rpy="0 0 0"/>
      <mass value="2.6"/>
      <inertia ixx="0.0114129" ixy="0" ixz="0" iyy="0.0114129" iyz="0" izz="0.0054925"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.155" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.1"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.155" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.1"/></geometry>
    </collision>
  </link>

  <joint name="joint_2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0 0 0.3105" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" effort="176.0" velocity="1.9198621771937625"/>
  </joint>

  <!-- shoulder housing (along the joint_2 axis) and the start of the upper arm (+y of link_2) -->
  <link name="link_2">
    <inertial>
      <origin xyz="0 0.04 0" rpy="-1.5707963267948966 0 0"/>
      <mass value="2.6"/>
      <inertia ixx="0.0114129" ixy="0" ixz="0" iyy="0.0114129" iyz="0" izz="0.0054925"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.14"/></geometry>
    </visual>
    <visual>
      <origin xyz="0 0.06 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.065" length="0.12"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.14"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0.06 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.065" length="0.12"/></geometry>
    </collision>
  </link>

  <joint name="joint_3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" effort="100.0" velocity="2.234021442552742"/>
  </joint>

  <!-- upper arm along z, from 0.13 m to 0.33 m from the shoulder; (0, 0, 0.2) is the upper-arm point -->
  <link name="link_3">
    <inertial>
      <origin xyz="0 0 0.23" rpy="0 0 0"/>
      <mass value="2.6"/>
      <inertia ixx="0.0114129" ixy="0" ixz="0" iyy="0.0114129" iyz="0" izz="0.0054925"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.23" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.2"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.23" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.2"/></geometry>
    </collision>
  </link>

  <joint name="joint_4" type="revolute">
    <parent link="link_3"/>
    <child link="link_4"/>
    <origin xyz="0 0 0.4" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" effort="100.0" velocity="2.234021442552742"/>
  </joint>

  <!-- elbow housing (along the joint_4 axis, covering the elbow) and the start of the forearm (-y) -->
  <link name="link_4">
    <inertial>
      <origin xyz="0 -0.04 0" rpy="1.5707963267948966 0 0"/>
      <mass value="2.6"/>
      <inertia ixx="0.0114129" ixy="0" ixz="0" iyy="0.0114129" iyz="0" izz="0.0054925"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.14"/></geometry>
    </visual>
    <visual>
      <origin xyz="0 -0.065 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.065" length="0.13"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.14"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 -0.065 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.065" length="0.13"/></geometry>
    </collision>
  </link>

  <joint name="joint_5" type="revolute">
    <parent link="link_4"/>
    <child link="link_5"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" effort="100.0" velocity="3.560471674068432"/>
  </joint>

  <!-- forearm along z, from 0.14 m to 0.32 m from the elbow (the wrist is at z = 0.39) -->
  <link name="link_5">
    <inertial>
      <origin xyz="0 0 0.23" rpy="0 0 0"/>
      <mass value="1.7"/>
      <inertia ixx="0.00664417" ixy="0" ixz="0" iyy="0.00664417" iyz="0" izz="0.00306"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.23" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.18"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.23" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.18"/></geometry>
    </collision>
  </link>

  <joint name="joint_6" type="revolute">
    <parent link="link_5"/>
    <child link="link_6"/>
    <origin xyz="0 0 0.39" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" effort="38.0" velocity="3.211405823669566"/>
  </joint>

  <!-- wrist housing along the joint_6 axis, covering the wrist; the hand points along +y -->
  <link name="link_6">
    <inertial>
      <origin xyz="0 0.01 0" rpy="0 0 0"/>
      <mass value="1.6"/>
      <inertia ixx="0.00394333" ixy="0" ixz="0" iyy="0.00394333" iyz="0" izz="0.00338"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.13"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.13"/></geometry>
    </collision>
  </link>

  <joint name="joint_7" type="revolute">
    <parent link="link_6"/>
    <child link="link_7"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" effort="38.0" velocity="3.211405823669566"/>
  </joint>

  <!-- flange disk, 0.045 m to 0.078 m from the wrist along z -->
  <link name="link_7">
    <inertial>
      <origin xyz="0 0 0.06" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.0001825" ixy="0" ixz="0" iyy="0.0001825" iyz="0" izz="0.00030375"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0615" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.033"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.0615" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.033"/></geometry>
    </collision>
  </link>

  <!-- DH frame 7: the tool flange, 0.078 m along z of link_7 -->
  <link name="flange"/>

  <joint name="flange_joint" type="fixed">
    <parent link="link_7"/>
    <child link="flange"/>
    <origin xyz="0 0 0.078" rpy="0 0 0"/>
  </joint>
</robot>
