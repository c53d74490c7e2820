<?xml version="1.0"?>
<!--
  Mitsubishi Electric RV-7FL, a 6-axis vertical articulated arm, written for evoplan from the
  manufacturer's published kinematics and ranges (figures as collected in evoplan issue 2).
  See plants/rv7fl/README.md.

  Kinematics (published, m; the split of a length between two links is this model's choice):
    base plane -> J2 axis 0.400  (J1 bearing at 0.180 + turret 0.220)
    J2 -> J3 (upper arm) 0.435
    elbow offset 0.050           (forearm axis J4 shifted from J3, perpendicular to the forearm)
    J3 -> wrist centre 0.470     (along the forearm axis)
    wrist centre -> flange 0.085 (J6 bearing at 0.072 + flange plate 0.013)
    reach 0.435 + sqrt(0.470^2 + 0.050^2) = 0.9077 m (J2 axis to wrist centre, stretched; the
    published 908 mm), at J3 = atan(0.050/0.470) = 6.07 deg, inside the J3 range.
  Zero configuration (Mitsubishi convention): upper arm and forearm straight up, flange z up;
  J = (0, 0, 90, 0, 90, 0) deg has the forearm horizontal along base +x and the flange pointing
  down. J2, J3, J5 turn about +y (positive tilts the arm towards +x).

  Joint ranges, deg:      J1 +-240, J2 -110..+130, J3 0..+162, J4 +-200, J5 +-120, J6 +-360 (published)
  Maximum speeds, deg/s:  288, 321, 360, 337, 450, 720 (published), written below in rad/s.

  Inertial parameters are NOT published; they are an estimate:
    * total mass 67 kg (published), split heavier near the base (motors and gears of J1..J3 sit in
      the base, turret and upper arm; J4..J6 drives in the elbow and forearm):
        base_link 17.0, link1 (turret) 17.0, link2 (upper arm) 13.0, link3 (elbow) 10.0,
        link4 (forearm) 7.0, link5 (wrist) 2.5, link6 (flange) 0.5 kg.
    * each link's rotational inertia is that of ONE uniform solid of the link's outline, about its
      centre of mass (axes of the link frame):
        base_link box 0.24 x 0.24 x 0.18       I = m/12 (b^2 + c^2, ...)
        link1     cylinder r 0.100, h 0.300 (z)  Ixx = Iyy = m (3 r^2 + h^2)/12, Izz = m r^2/2
        link2     box 0.10 x 0.14 x 0.50
        link3     box 0.15 x 0.16 x 0.26
        link4     cylinder r 0.055, h 0.280 (z)
        link5     cylinder r 0.045, h 0.100 (y)
        link6     cylinder r 0.0315, h 0.013 (z)
      with the centre of mass at the solid's centre (link2: 0.200 from J2, slightly towards the
      shoulder; link3: behind J3, where the J4 drive sits). Products of inertia are zero.
  Effort limits are an estimate too: 1.2 x the largest |tau| of inverse dynamics (RNEA) over
  100 000 states drawn uniformly inside the limits (pose in the joint ranges, velocity within the
  published speeds, acceleration within the limits of plants/rv7fl.yaml) with the rated 7 kg
  payload 0.075 m beyond the flange and 0.05 m off its axis, rounded up (to 10 N m; J6 to 1 N m).
  Largest |tau| found: 690, 911, 389, 95, 129, 38 N m. They are what this model needs to follow any
  motion inside its limits at full payload, not the real drives' ratings (not published).
  Collision geometry: simple primitives per link around the real outline; at the home configuration
  of plants/rv7fl.yaml no two non-adjacent links touch.
-->
<robot name="rv7fl">
  <!-- Base: cast housing with the J1 motor; its plane is the world's z = 0. -->
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.090" rpy="0 0 0"/>
      <mass value="17.0"/>
      <inertia ixx="0.1275" ixy="0" ixz="0" iyy="0.1275" iyz="0" izz="0.1632"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.090" rpy="0 0 0"/>
      <geometry><box size="0.24 0.24 0.18"/></geometry>
    </collision>
  </link>

  <joint name="J1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0.180" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-4.1887902" upper="4.1887902" velocity="5.0265482" effort="830"/>
  </joint>

  <!-- Turret: column up to the shoulder housing around the J2 axis (0.220 above the J1 bearing). -->
  <link name="link1">
    <inertial>
      <origin xyz="0 0 0.130" rpy="0 0 0"/>
      <mass value="17.0"/>
      <inertia ixx="0.17" ixy="0" ixz="0" iyy="0.17" iyz="0" izz="0.085"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.100" rpy="0 0 0"/>
      <geometry><cylinder radius="0.100" length="0.200"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0.220" rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.090" length="0.240"/></geometry>
    </collision>
  </link>

  <!-- The shoulder: a point on the J2 axis in the arm's plane, the reach is measured from here. -->
  <joint name="shoulder_joint" type="fixed">
    <parent link="link1"/>
    <child link="shoulder"/>
    <origin xyz="0 0 0.220" rpy="0 0 0"/>
  </joint>
  <link name="shoulder"/>

  <joint name="J2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0.220" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.9198622" upper="2.2689280" velocity="5.6025069" effort="1100"/>
  </joint>

  <!-- Upper arm: 0.435 from J2 to J3 along its z axis. -->
  <link name="link2">
    <inertial>
      <origin xyz="0 0 0.200" rpy="0 0 0"/>
      <mass value="13.0"/>
      <inertia ixx="0.2921" ixy="0" ixz="0" iyy="0.2817" iyz="0" izz="0.03207"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.200" rpy="0 0 0"/>
      <geometry><box size="0.09 0.14 0.50"/></geometry>
    </collision>
  </link>

  <joint name="J3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 0 0.435" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="2.8274334" velocity="6.2831853" effort="470"/>
  </joint>

  <!-- Elbow housing (J4 drive) and the rear of the forearm; the forearm axis is 0.050 behind J3
       (-x at J3 = 0, i.e. above J3 when the forearm is horizontal). -->
  <link name="link3">
    <inertial>
      <origin xyz="-0.030 0 0.030" rpy="0 0 0"/>
      <mass value="10.0"/>
      <inertia ixx="0.07767" ixy="0" ixz="0" iyy="0.07508" iyz="0" izz="0.04008"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.080" length="0.160"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.050 0 0.030" rpy="0 0 0"/>
      <geometry><cylinder radius="0.070" length="0.260"/></geometry>
    </collision>
  </link>

  <joint name="J4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="-0.050 0 0.160" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.4906585" upper="3.4906585" velocity="5.8817596" effort="120"/>
  </joint>

  <!-- Forearm: rolls about its own axis; the wrist centre is 0.470 from J3 along it. -->
  <link name="link4">
    <inertial>
      <origin xyz="0 0 0.130" rpy="0 0 0"/>
      <mass value="7.0"/>
      <inertia ixx="0.05103" ixy="0" ixz="0" iyy="0.05103" iyz="0" izz="0.01059"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.115" rpy="0 0 0"/>
      <geometry><cylinder radius="0.050" length="0.230"/></geometry>
    </collision>
  </link>

  <!-- The wrist centre: where the J4, J5 and J6 axes meet. -->
  <joint name="wrist_center_joint" type="fixed">
    <parent link="link4"/>
    <child link="wrist_center"/>
    <origin xyz="0 0 0.310" rpy="0 0 0"/>
  </joint>
  <link name="wrist_center"/>

  <joint name="J5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0 0 0.310" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0943951" upper="2.0943951" velocity="7.8539816" effort="160"/>
  </joint>

  <!-- Wrist: the J5 housing and the J6 bearing along the flange axis. -->
  <link name="link5">
    <inertial>
      <origin xyz="0 0 0.010" rpy="0 0 0"/>
      <mass value="2.5"/>
      <inertia ixx="0.003349" ixy="0" ixz="0" iyy="0.002531" iyz="0" izz="0.003349"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.045" length="0.100"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0.036" rpy="0 0 0"/>
      <geometry><cylinder radius="0.040" length="0.072"/></geometry>
    </collision>
  </link>

  <joint name="J6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 0 0.072" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2831853" upper="6.2831853" velocity="12.5663706" effort="46"/>
  </joint>

  <!-- Flange plate (ISO 9409-1 style, 63 mm). -->
  <link name="link6">
    <inertial>
      <origin xyz="0 0 0.0065" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.0001311" ixy="0" ixz="0" iyy="0.0001311" iyz="0" izz="0.0002481"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.0065" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0315" length="0.013"/></geometry>
    </collision>
  </link>

  <!-- The flange face: z out of the flange (DESIGN.md), 0.085 from the wrist centre. -->
  <joint name="flange_joint" type="fixed">
    <parent link="link6"/>
    <child link="flange"/>
    <origin xyz="0 0 0.013" rpy="0 0 0"/>
  </joint>
  <link name="flange"/>
</robot>
