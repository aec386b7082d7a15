<?xml version="1.0"?>
<!--
  The Spong acrobot, upright at q = 0.

  Frame conventions (Drake's world: z up, gravity -z):
  - Both joints rotate about +y. A positive angle tilts the link from +z toward +x,
    so link 1's centre of mass sits at (Lc1 sin q1, 0, Lc1 cos q1): the paper's
    X1 = [Lc1 sin q1, Lc1 cos q1] with its x horizontal and its y up.
  - q1 (shoulder): link 1's angle from the upright vertical.
    q2 (elbow): link 2's angle relative to link 1.
  - At q = 0 both links point straight up (the unstable equilibrium the
    controllers balance).

  Parameters (SI): m1 = m2 = 1 kg, L1 = 1 m, L2 = 2 m, Lc1 = 0.5 m, Lc2 = 1 m,
  J1 = 0.083 kg m^2, J2 = 0.33 kg m^2 (about each link's centre of mass, about the
  joint axis y). Frictionless: no <dynamics> damping. Only the elbow is actuated.
  models/README.md says where each number comes from.
-->
<robot name="acrobot">
  <material name="link1_colour">
    <color rgba="0.15 0.35 0.75 1"/>
  </material>
  <material name="link2_colour">
    <color rgba="0.85 0.45 0.10 1"/>
  </material>
  <material name="base_colour">
    <color rgba="0.3 0.3 0.3 1"/>
  </material>

  <link name="base">
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry>
        <cylinder length="0.2" radius="0.04"/>
      </geometry>
      <material name="base_colour"/>
    </visual>
  </link>

  <link name="link1">
    <inertial>
      <origin xyz="0 0 0.5" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.083" ixy="0" ixz="0" iyy="0.083" iyz="0" izz="0.001"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.5" rpy="0 0 0"/>
      <geometry>
        <cylinder length="1.0" radius="0.03"/>
      </geometry>
      <material name="link1_colour"/>
    </visual>
  </link>

  <link name="link2">
    <inertial>
      <origin xyz="0 0 1" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.33" ixy="0" ixz="0" iyy="0.33" iyz="0" izz="0.001"/>
    </inertial>
    <visual>
      <origin xyz="0 0 1" rpy="0 0 0"/>
      <geometry>
        <cylinder length="2.0" radius="0.03"/>
      </geometry>
      <material name="link2_colour"/>
    </visual>
  </link>

  <joint name="base_weld" type="fixed">
    <parent link="world"/>
    <child link="base"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <joint name="shoulder" type="continuous">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>

  <joint name="elbow" type="continuous">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 1" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>

  <transmission type="SimpleTransmission" name="elbow_transmission">
    <actuator name="elbow_motor"/>
    <joint name="elbow"/>
    <mechanicalReduction>1</mechanicalReduction>
  </transmission>
</robot>
