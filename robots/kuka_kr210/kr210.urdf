<?xml version="1.0"?>
<!--
  KUKA KR 210 R2700 class 6-axis arm (primitive geometry).
  Written for drillnormal from the published nominal dimensions of the KUKA KR 210 R2700 class
  (A2 axis 675 mm above the floor and 350 mm ahead of A1, upper arm A2-A3 1150 mm, A3-A4 offset
  41 mm, A3 to wrist point 1200 mm, wrist point to flange 215 mm, reach 2700 mm) and its axis
  ranges (A1 +-185, A2 -140..-5, A3 -120..+168, A4 +-350, A5 +-125, A6 +-350 deg).  Joint signs
  follow KUKA: A1 about -z, A4 and A6 about -x.  At all joints 0 the arm is stretched forward along
  +x (KUKA's home is A2 = -90 deg, A3 = +90 deg).  Geometry is primitive (boxes and cylinders), for
  viewing only.  The frame `flange` has z pointing out of the mounting face.

-->
<robot name="kr210_r2700">

  <material name="kuka_orange"><color rgba="1.0 0.42 0.0 1.0"/></material>
  <material name="kuka_black"><color rgba="0.12 0.12 0.12 1.0"/></material>
  <material name="steel"><color rgba="0.62 0.64 0.66 1.0"/></material>
  <material name="rail_grey"><color rgba="0.35 0.37 0.40 1.0"/></material>
  <link name="base_link">
    <visual>
      <origin xyz="0.0000 0 0.1100" rpy="0 0 0"/>
      <geometry><cylinder radius="0.42" length="0.22"/></geometry>
      <material name="kuka_black"/>
    </visual>
    <visual>
      <origin xyz="0.0000 0.0000 0.0200" rpy="0 0 0"/>
      <geometry><box size="0.9 0.9 0.04"/></geometry>
      <material name="kuka_black"/>
    </visual>
    <collision>
      <origin xyz="0.0000 0 0.1100" rpy="0 0 0"/>
      <geometry><cylinder radius="0.42" length="0.22"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.0000 0.0000 0.0200" rpy="0 0 0"/>
      <geometry><box size="0.9 0.9 0.04"/></geometry>
    </collision>
  </link>
  <link name="link_1">
    <visual>
      <origin xyz="0.0000 0 0.3700" rpy="0 0 0"/>
      <geometry><cylinder radius="0.36" length="0.3"/></geometry>
      <material name="kuka_orange"/>
    </visual>
    <visual>
      <origin xyz="0.2000 0.0000 0.6200" rpy="0 0 0"/>
      <geometry><box size="0.62 0.58 0.42"/></geometry>
      <material name="kuka_orange"/>
    </visual>
    <collision>
      <origin xyz="0.0000 0 0.3700" rpy="0 0 0"/>
      <geometry><cylinder radius="0.36" length="0.3"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.2000 0.0000 0.6200" rpy="0 0 0"/>
      <geometry><box size="0.62 0.58 0.42"/></geometry>
    </collision>
  </link>
  <link name="link_2">
    <visual>
      <origin xyz="0.5750 0.0000 0.0000" rpy="0 0 0"/>
      <geometry><box size="1.15 0.22 0.32"/></geometry>
      <material name="kuka_orange"/>
    </visual>
    <visual>
      <origin xyz="0.0000 0 0" rpy="1.5707963267949 0 0"/>
      <geometry><cylinder radius="0.22" length="0.4"/></geometry>
      <material name="kuka_black"/>
    </visual>
    <collision>
      <origin xyz="0.5750 0.0000 0.0000" rpy="0 0 0"/>
      <geometry><box size="1.15 0.22 0.32"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.0000 0 0" rpy="1.5707963267949 0 0"/>
      <geometry><cylinder radius="0.22" length="0.4"/></geometry>
    </collision>
  </link>
  <link name="link_3">
    <visual>
      <origin xyz="0.0500 0.0000 -0.0200" rpy="0 0 0"/>
      <geometry><box size="0.42 0.36 0.36"/></geometry>
      <material name="kuka_orange"/>
    </visual>
    <visual>
      <origin xyz="0.0000 0 0" rpy="1.5707963267949 0 0"/>
      <geometry><cylinder radius="0.19" length="0.38"/></geometry>
      <material name="kuka_black"/>
    </visual>
    <collision>
      <origin xyz="0.0500 0.0000 -0.0200" rpy="0 0 0"/>
      <geometry><box size="0.42 0.36 0.36"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.0000 0 0" rpy="1.5707963267949 0 0"/>
      <geometry><cylinder radius="0.19" length="0.38"/></geometry>
    </collision>
  </link>
  <link name="link_4">
    <visual>
      <origin xyz="0.3100 0 0.0000" rpy="0 1.5707963267949 0"/>
      <geometry><cylinder radius="0.13" length="0.62"/></geometry>
      <material name="kuka_orange"/>
    </visual>
    <visual>
      <origin xyz="0.6200 0.0000 0.0000" rpy="0 0 0"/>
      <geometry><box size="0.16 0.3 0.22"/></geometry>
      <material name="kuka_orange"/>
    </visual>
    <collision>
      <origin xyz="0.3100 0 0.0000" rpy="0 1.5707963267949 0"/>
      <geometry><cylinder radius="0.13" length="0.62"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.6200 0.0000 0.0000" rpy="0 0 0"/>
      <geometry><box size="0.16 0.3 0.22"/></geometry>
    </collision>
  </link>
  <link name="link_5">
    <visual>
      <origin xyz="0.0000 0 0" rpy="1.5707963267949 0 0"/>
      <geometry><cylinder radius="0.1" length="0.24"/></geometry>
      <material name="kuka_orange"/>
    </visual>
    <visual>
      <origin xyz="0.0800 0 0.0000" rpy="0 1.5707963267949 0"/>
      <geometry><cylinder radius="0.085" length="0.16"/></geometry>
      <material name="kuka_orange"/>
    </visual>
    <collision>
      <origin xyz="0.0000 0 0" rpy="1.5707963267949 0 0"/>
      <geometry><cylinder radius="0.1" length="0.24"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.0800 0 0.0000" rpy="0 1.5707963267949 0"/>
      <geometry><cylinder radius="0.085" length="0.16"/></geometry>
    </collision>
  </link>
  <link name="link_6">
    <visual>
      <origin xyz="0.0275 0 0.0000" rpy="0 1.5707963267949 0"/>
      <geometry><cylinder radius="0.08" length="0.055"/></geometry>
      <material name="steel"/>
    </visual>
    <collision>
      <origin xyz="0.0275 0 0.0000" rpy="0 1.5707963267949 0"/>
      <geometry><cylinder radius="0.08" length="0.055"/></geometry>
    </collision>
  </link>
  <link name="flange"/>
  <joint name="joint_a1" type="revolute">
    <parent link="base_link"/>
    <child link="link_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-3.2288591162" upper="3.2288591162" effort="10000" velocity="2.14"/>
  </joint>
  <joint name="joint_a2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0.350 0 0.675" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.4434609528" upper="-0.0872664626" effort="10000" velocity="2.14"/>
  </joint>
  <joint name="joint_a3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="1.150 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0943951024" upper="2.9321531434" effort="10000" velocity="2.14"/>
  </joint>
  <joint name="joint_a4" type="revolute">
    <parent link="link_3"/>
    <child link="link_4"/>
    <origin xyz="0.580 0 -0.041" rpy="0 0 0"/>
    <axis xyz="-1 0 0"/>
    <limit lower="-6.1086523820" upper="6.1086523820" effort="10000" velocity="3.17"/>
  </joint>
  <joint name="joint_a5" type="revolute">
    <parent link="link_4"/>
    <child link="link_5"/>
    <origin xyz="0.620 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.1816615650" upper="2.1816615650" effort="10000" velocity="3.07"/>
  </joint>
  <joint name="joint_a6" type="revolute">
    <parent link="link_5"/>
    <child link="link_6"/>
    <origin xyz="0.215 0 0" rpy="0 0 0"/>
    <axis xyz="-1 0 0"/>
    <limit lower="-6.1086523820" upper="6.1086523820" effort="10000" velocity="5.15"/>
  </joint>
  <joint name="flange_fixed" type="fixed">
    <parent link="link_6"/>
    <child link="flange"/>
    <origin xyz="0 0 0" rpy="0 1.5707963267949 0"/>
  </joint>
</robot>
