<?xml version="1.0"?>
<!-- Atlas-like humanoid for zmp_lqr_ros, written from the published Atlas v5 (DRC)
     figures collected in ATLAS_FACTS.md: joint origins, axes, limits, efforts,
     velocities, link masses and inertias.  Arms are rigid links on fixed joints
     (19.711 kg each); collision shapes are simple boxes, cylinders and spheres;
     the foot soles are boxes with the Atlas sole size and corners, with
     friction set on them.  l_sole / r_sole are massless frames at the sole
     centre on the sole surface.  Units: m, kg, kg m^2, rad, N m, rad/s. -->
<robot name="atlas_like">
  <material name="grey"><color rgba="0.6 0.6 0.65 1"/></material>
  <material name="dark"><color rgba="0.25 0.25 0.3 1"/></material>
  <material name="orange"><color rgba="0.9 0.5 0.1 1"/></material>
  <link name="pelvis">
    <inertial>
      <origin xyz="0.0111 0 0.0271" rpy="0 0 0"/>
      <mass value="9.509"/>
      <inertia ixx="0.1244" ixy="0" ixz="0" iyy="0.0958" iyz="0" izz="0.1167"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <geometry><box size="0.2 0.26 0.14"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <geometry><box size="0.2 0.26 0.14"/></geometry>
    </collision>
  </link>
  <link name="ltorso">
    <inertial>
      <origin xyz="-0.0113 0 0.0747" rpy="0 0 0"/>
      <mass value="2.27"/>
      <inertia ixx="0.0039" ixy="0" ixz="0" iyy="0.0034" iyz="0" izz="0.0017"/>
    </inertial>
  </link>
  <link name="mtorso">
    <inertial>
      <origin xyz="-0.0082 -0.0131 0.0306" rpy="0 0 0"/>
      <mass value="0.799"/>
      <inertia ixx="0.00045" ixy="0" ixz="0" iyy="0.00045" iyz="0" izz="0.00045"/>
    </inertial>
  </link>
  <link name="utorso">
    <inertial>
      <origin xyz="-0.0622 0.0023 0.3157" rpy="0 0 0"/>
      <mass value="84.409"/>
      <inertia ixx="1.577" ixy="0" ixz="0" iyy="1.602" iyz="0" izz="0.565"/>
    </inertial>
    <visual>
      <origin xyz="-0.05 0 0.3" rpy="0 0 0"/>
      <geometry><box size="0.36 0.42 0.5"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="-0.05 0 0.3" rpy="0 0 0"/>
      <geometry><box size="0.36 0.42 0.5"/></geometry>
    </collision>
  </link>
  <link name="head">
    <inertial>
      <origin xyz="-0.0755 0 0.0277" rpy="0 0 0"/>
      <mass value="1.42"/>
      <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.004"/>
    </inertial>
    <visual>
      <origin xyz="-0.06 0 0.05" rpy="0 0 0"/>
      <geometry><sphere radius="0.11"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="-0.06 0 0.05" rpy="0 0 0"/>
      <geometry><sphere radius="0.11"/></geometry>
    </collision>
  </link>
  <joint name="back_bkz" type="revolute">
    <parent link="pelvis"/>
    <child link="ltorso"/>
    <origin xyz="-0.0125 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.663225" upper="0.663225" effort="106" velocity="12"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <joint name="back_bky" type="revolute">
    <parent link="ltorso"/>
    <child link="mtorso"/>
    <origin xyz="0 0 0.162" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.219388" upper="0.538783" effort="445" velocity="9"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <joint name="back_bkx" type="revolute">
    <parent link="mtorso"/>
    <child link="utorso"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.523599" upper="0.523599" effort="300" velocity="12"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <joint name="neck_ay" type="revolute">
    <parent link="utorso"/>
    <child link="head"/>
    <origin xyz="0.2546 0 0.6215" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.602139" upper="1.14319" effort="25" velocity="6.28"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <link name="l_uarm">
    <inertial>
      <origin xyz="0 0.06 -0.12" rpy="0 0 0"/>
      <mass value="11"/>
      <inertia ixx="0.075" ixy="0" ixz="0" iyy="0.075" iyz="0" izz="0.02"/>
    </inertial>
    <visual>
      <origin xyz="0 0.06 -0.15" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.3"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0.06 -0.15" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.3"/></geometry>
    </collision>
  </link>
  <link name="l_farm">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="8.711"/>
      <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.28 0.1 0.1"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.28 0.1 0.1"/></geometry>
    </collision>
  </link>
  <joint name="l_arm_shz" type="fixed">
    <parent link="utorso"/>
    <child link="l_uarm"/>
    <origin xyz="0.1406 0.2256 0.4776" rpy="0 0 0"/>
  </joint>
  <joint name="l_arm_elbow" type="fixed">
    <parent link="l_uarm"/>
    <child link="l_farm"/>
    <origin xyz="-0.01 0.06 -0.31" rpy="0 0 0"/>
  </joint>
  <link name="r_uarm">
    <inertial>
      <origin xyz="0 -0.06 -0.12" rpy="0 0 0"/>
      <mass value="11"/>
      <inertia ixx="0.075" ixy="0" ixz="0" iyy="0.075" iyz="0" izz="0.02"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.06 -0.15" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.3"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 -0.06 -0.15" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.3"/></geometry>
    </collision>
  </link>
  <link name="r_farm">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="8.711"/>
      <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.28 0.1 0.1"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.28 0.1 0.1"/></geometry>
    </collision>
  </link>
  <joint name="r_arm_shz" type="fixed">
    <parent link="utorso"/>
    <child link="r_uarm"/>
    <origin xyz="0.1406 -0.2256 0.4776" rpy="0 0 0"/>
  </joint>
  <joint name="r_arm_elbow" type="fixed">
    <parent link="r_uarm"/>
    <child link="r_farm"/>
    <origin xyz="-0.01 -0.06 -0.31" rpy="0 0 0"/>
  </joint>
  <link name="l_uglut">
    <inertial>
      <origin xyz="0.0053 -0.0034 0.0031" rpy="0 0 0"/>
      <mass value="1.959"/>
      <inertia ixx="0.00074" ixy="0" ixz="0" iyy="0.00069" iyz="0" izz="0.00041"/>
    </inertial>
  </link>
  <link name="l_lglut">
    <inertial>
      <origin xyz="0.0133 0.017 -0.0312" rpy="0 0 0"/>
      <mass value="0.898"/>
      <inertia ixx="0.00069" ixy="0" ixz="0" iyy="0.00127" iyz="0" izz="0.00106"/>
    </inertial>
  </link>
  <link name="l_uleg">
    <inertial>
      <origin xyz="0 0 -0.21" rpy="0 0 0"/>
      <mass value="8.204"/>
      <inertia ixx="0.09" ixy="0" ixz="0" iyy="0.09" iyz="0" izz="0.02"/>
    </inertial>
    <visual>
      <origin xyz="-0.02 0 -0.19" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.26"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="-0.02 0 -0.19" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.26"/></geometry>
    </collision>
  </link>
  <link name="l_lleg">
    <inertial>
      <origin xyz="0.001 0 -0.187" rpy="0 0 0"/>
      <mass value="4.515"/>
      <inertia ixx="0.077" ixy="0" ixz="0" iyy="0.076" iyz="0" izz="0.01"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.2" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.3"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.2" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.3"/></geometry>
    </collision>
  </link>
  <link name="l_talus">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.125"/>
      <inertia ixx="1e-05" ixy="0" ixz="0" iyy="1e-05" iyz="0" izz="1e-05"/>
    </inertial>
  </link>
  <link name="l_foot">
    <inertial>
      <origin xyz="0.027 0 -0.067" rpy="0 0 0"/>
      <mass value="2.41"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.007" iyz="0" izz="0.008"/>
    </inertial>
    <visual>
      <origin xyz="0.0426 0.0017 -0.05145" rpy="0 0 0"/>
      <geometry><box size="0.2604 0.1286 0.05"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0.0426 0.0017 -0.05145" rpy="0 0 0"/>
      <geometry><box size="0.2604 0.1286 0.05"/></geometry>
    </collision>
    <contact>
      <lateral_friction value="1"/>
    </contact>
  </link>
  <link name="l_sole">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1e-07" ixy="0" ixz="0" iyy="1e-07" iyz="0" izz="1e-07"/>
    </inertial>
  </link>
  <joint name="l_leg_hpz" type="revolute">
    <parent link="pelvis"/>
    <child link="l_uglut"/>
    <origin xyz="0 0.089 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.174358" upper="0.786794" effort="275" velocity="12"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <joint name="l_leg_hpx" type="revolute">
    <parent link="l_uglut"/>
    <child link="l_lglut"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.523599" upper="0.523599" effort="530" velocity="12"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <joint name="l_leg_hpy" type="revolute">
    <parent link="l_lglut"/>
    <child link="l_uleg"/>
    <origin xyz="0.05 0.0225 -0.066" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.61234" upper="0.65764" effort="840" velocity="12"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <joint name="l_leg_kny" type="revolute">
    <parent link="l_uleg"/>
    <child link="l_lleg"/>
    <origin xyz="-0.05 0 -0.374" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="2.35637" effort="890" velocity="12"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <joint name="l_leg_aky" type="revolute">
    <parent link="l_lleg"/>
    <child link="l_talus"/>
    <origin xyz="0 0 -0.422" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1" upper="0.7" effort="740" velocity="12"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <joint name="l_leg_akx" type="revolute">
    <parent link="l_talus"/>
    <child link="l_foot"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.8" upper="0.8" effort="360" velocity="12"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <joint name="l_sole_joint" type="fixed">
    <parent link="l_foot"/>
    <child link="l_sole"/>
    <origin xyz="0.0426 0.0017 -0.07645" rpy="0 0 0"/>
  </joint>
  <link name="r_uglut">
    <inertial>
      <origin xyz="0.0053 0.0034 0.0031" rpy="0 0 0"/>
      <mass value="1.959"/>
      <inertia ixx="0.00074" ixy="0" ixz="0" iyy="0.00069" iyz="0" izz="0.00041"/>
    </inertial>
  </link>
  <link name="r_lglut">
    <inertial>
      <origin xyz="0.0133 -0.017 -0.0312" rpy="0 0 0"/>
      <mass value="0.898"/>
      <inertia ixx="0.00069" ixy="0" ixz="0" iyy="0.00127" iyz="0" izz="0.00106"/>
    </inertial>
  </link>
  <link name="r_uleg">
    <inertial>
      <origin xyz="0 0 -0.21" rpy="0 0 0"/>
      <mass value="8.204"/>
      <inertia ixx="0.09" ixy="0" ixz="0" iyy="0.09" iyz="0" izz="0.02"/>
    </inertial>
    <visual>
      <origin xyz="-0.02 0 -0.19" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.26"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="-0.02 0 -0.19" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.26"/></geometry>
    </collision>
  </link>
  <link name="r_lleg">
    <inertial>
      <origin xyz="0.001 0 -0.187" rpy="0 0 0"/>
      <mass value="4.515"/>
      <inertia ixx="0.077" ixy="0" ixz="0" iyy="0.076" iyz="0" izz="0.01"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.2" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.3"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.2" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.3"/></geometry>
    </collision>
  </link>
  <link name="r_talus">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.125"/>
      <inertia ixx="1e-05" ixy="0" ixz="0" iyy="1e-05" iyz="0" izz="1e-05"/>
    </inertial>
  </link>
  <link name="r_foot">
    <inertial>
      <origin xyz="0.027 0 -0.067" rpy="0 0 0"/>
      <mass value="2.41"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.007" iyz="0" izz="0.008"/>
    </inertial>
    <visual>
      <origin xyz="0.0426 -0.0017 -0.05145" rpy="0 0 0"/>
      <geometry><box size="0.2604 0.1286 0.05"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0.0426 -0.0017 -0.05145" rpy="0 0 0"/>
      <geometry><box size="0.2604 0.1286 0.05"/></geometry>
    </collision>
    <contact>
      <lateral_friction value="1"/>
    </contact>
  </link>
  <link name="r_sole">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1e-07" ixy="0" ixz="0" iyy="1e-07" iyz="0" izz="1e-07"/>
    </inertial>
  </link>
  <joint name="r_leg_hpz" type="revolute">
    <parent link="pelvis"/>
    <child link="r_uglut"/>
    <origin xyz="0 -0.089 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.786794" upper="0.174358" effort="275" velocity="12"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <joint name="r_leg_hpx" type="revolute">
    <parent link="r_uglut"/>
    <child link="r_lglut"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.523599" upper="0.523599" effort="530" velocity="12"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <joint name="r_leg_hpy" type="revolute">
    <parent link="r_lglut"/>
    <child link="r_uleg"/>
    <origin xyz="0.05 -0.0225 -0.066" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.61234" upper="0.65764" effort="840" velocity="12"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <joint name="r_leg_kny" type="revolute">
    <parent link="r_uleg"/>
    <child link="r_lleg"/>
    <origin xyz="-0.05 0 -0.374" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="2.35637" effort="890" velocity="12"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <joint name="r_leg_aky" type="revolute">
    <parent link="r_lleg"/>
    <child link="r_talus"/>
    <origin xyz="0 0 -0.422" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1" upper="0.7" effort="740" velocity="12"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <joint name="r_leg_akx" type="revolute">
    <parent link="r_talus"/>
    <child link="r_foot"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.8" upper="0.8" effort="360" velocity="12"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <joint name="r_sole_joint" type="fixed">
    <parent link="r_foot"/>
    <child link="r_sole"/>
    <origin xyz="0.0426 -0.0017 -0.07645" rpy="0 0 0"/>
  </joint>
</robot>
