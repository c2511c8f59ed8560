<?xml version="1.0" encoding="utf-8"?>
<!--
  Borinot with its 2-joint arm "flying_arm_2": a real aerial manipulator (a hexacopter; the
  vehicle link borinot__base_link, 2.647 kg, carries links flying_arm_2__link1, __link2 and
  the end-effector frame flying_arm_2__ee).
  Source: example-robot-data 6.0.0 (pip/cmeel package), file
    robots/borinot_description/urdf/borinot_flying_arm_2.urdf
  whose upstream is https://github.com/PepMS/hidro_robots, robots/borinot_flying_arm_2
  (commit d53f049); license BSD-2-Clause (as example-robot-data's
  robots/borinot_description/README.md states).
  Changed here: every <visual> and <collision> element removed (they reference .dae meshes
  we do not ship); nothing else (the materials, now unused, and the author's rounded
  rpy 1.5708 / 3.1416 / -1.5708 are kept as-is; the conversion snaps those, see
  models/borinot.toml and docs/reproduction.md).
  models/borinot.toml is generated from this file by qrm derive from-urdf (end-effector link
  flying_arm_2__ee, actuators models/urdf/borinot_actuators.toml, snap-angles 1e-4, out
  models/borinot.toml); the exact command is in the header of models/borinot.toml and in
  tests/test_borinot.py.
  The URDF carries no rotor data: models/urdf/borinot_actuators.toml says where its numbers come from.
-->
<robot name="borinot_flynig_arm_2">
  <material name="light_blue">
      <color rgba="0.5569 0.6313 0.7479 1"/>
  </material>
  <material name="dark_blue">
      <color rgba="0.3 0.3 0.3 1"/>
  </material>
  <link name="borinot__base_link">
    <inertial>
      <origin
        xyz="0.0 0.00244 0.0202"
        rpy="0 0 0" />
      <mass value="2.647" />
      <inertia ixx="0.027246422051605018" ixy="-0.0" ixz="0.0" iyy="0.026854677520396303" iyz="0.0"
        izz="0.039807168462897885" />
    </inertial>
  </link>

  <!-- link imported from solo12, with axes properly swaped -->
  <link name="flying_arm_2__link1">
    <inertial>
      <origin xyz="0.00001377 -0.07870700 -0.01935853" rpy="0 0 0" />
      <mass value="0.14853845" />
      <inertia ixx="0.00041107" ixy="0.0" ixz="0.0" iyy="0.00003024" iyz="-0.00004671"
        izz="0.00041193" />
    </inertial>
  </link>

  <joint name="flying_arm_2__j_bl_link1" type="revolute">
    <origin xyz="0.064701 -0.022177 -0.05075" rpy="1.5708 0 -3.1416" />
    <parent link="borinot__base_link" />
    <child link="flying_arm_2__link1" />
    <axis xyz="0 0 -1" />
    <limit effort="2.5" lower="-1.6707963267948966" upper="1.6707963267948966" velocity="10000" />
  </joint>

  <!-- link with the steel m24 nut at the end -->
  <link name="flying_arm_2__link2">
    <inertial>
      <origin xyz="0.0 -0.1149 -0.021" rpy="0 0 0" />
      <mass value="0.115" />
      <inertia ixx="1.7554e-4" ixy="0.0" ixz="0.0"
        iyy="1.972e-5" iyz="0.0" izz="1.7938e-4" />
    </inertial>
  </link>

  <joint name="flying_arm_2__j_link1_link2" type="revolute">
    <origin xyz="0 -0.160 -0.03715" rpy="0 0 0" />
    <parent link="flying_arm_2__link1" />
    <child link="flying_arm_2__link2" />
    <axis xyz="0 0 -1" />
    <limit effort="2.5" lower="-1.6707963267948966" upper="1.6707963267948966" velocity="10000" />
  </joint>

  <link name="flying_arm_2__ee">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0" />
      <mass value="0.0" />
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0" />
    </inertial>
  </link>

  <joint name="flying_arm_2__j_link2_ee" type="fixed">
    <!-- x pointing forward -->
    <origin xyz="0 -0.130 0" rpy="0 0 -1.5708" />
    <parent link="flying_arm_2__link2" />
    <child link="flying_arm_2__ee" />
    <axis xyz="0 0 -1" />
    <limit lower="0" upper="0" effort="0" velocity="0" />
  </joint>
</robot>
