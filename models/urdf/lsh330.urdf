<?xml version="1.0"?>
<!--
  The quadrotor and 2-joint arm of the public simulator lsh330/Aerial_Manipulator_Simulation
  (https://github.com/lsh330/Aerial_Manipulator_Simulation, commit 6f2a09d232a8cc1e5ad2394e81d77e0a6eceacd7),
  written as a URDF for derive/urdf.py; models/lsh330.toml is generated from it by
    python -m derive from-urdf models/urdf/lsh330.urdf (end-effector link end_effector,
    actuators models/urdf/lsh330_actuators.toml, out models/lsh330.toml);
  the exact command is in tests/test_urdf.py and in the header of models/lsh330.toml.
  Every number is from upstream config/default_params.yaml (cited "yaml:LINE" below);
  docs/THEORY.md section "System overview" and core/include/aerial_manipulator/manipulator.hpp
  give the same values and the joint convention.

  Upstream arm (manipulator.hpp, THEORY.md 3.1-3.3): joint 1 "azimuth" about the body z axis,
  joint 2 "elevation" about the rotated y axis, R_link = Rz(q1) Ry(q2); at q = 0 the arm points
  straight down (-z).  Link 2 continues link 1 in the same direction ("no elbow": THEORY.md,
  README "modelling assumptions" item 2), so both links move with the one joint-2 frame and
  form ONE rigid body: here link2 hangs off link1 by a fixed joint at the joint-2 origin, and
  the converter merges them (parallel-axis rule).
  Upstream's CoM formulas (manipulator.cpp link1_com_position: attachment + lc1 [c1 s2, s1 s2, -c2])
  are its R_link [0 0 -lc1] with q2 -> -q2, while its angular velocity (axis2 = Rz(q1) e_y) and
  link inertias (R_link I R_link^T) use +q2; no rigid body has both.  This URDF is the rigid body of
  R_link = Rz(q1) Ry(q2) with the CoMs on the link axis -z (upstream's positions with q2 mirrored).
  Link inertias: upstream's "link frame (principal axes)" tensors (types.hpp), taken about each
  link's CoM in the joint-2 frame, as upstream's I_body = R_link I R_link^T does.
-->
<robot name="lsh330">
  <!-- The quadrotor: mass yaml:6 (1.5 kg); inertia yaml:9-11 (diagonal, about its CoM) is
       Ixx = 0.0347, Iyy = 0.0458, Izz = 0.0977, which violates the triangle inequality
       (Ixx + Iyy = 0.0805 < Izz: no rigid body has it, and the model file rejects it).
       Here Izz = Ixx + Iyy = 0.0805, the largest physical value (a flat body in the
       rotor plane); Ixx and Iyy are upstream's. -->
  <link name="base">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.0347" ixy="0" ixz="0" iyy="0.0458" iyz="0" izz="0.0805"/>
    </inertial>
  </link>

  <!-- Joint 1, azimuth about body z, at attachment_offset yaml:19 [0, 0, -0.1] m;
       limits yaml:40-41 (+-3.14159; a full turn), effort = max_joint_torque yaml:45 (5 N m).
       velocity: no upstream value (required by the URDF schema; not used by the converter). -->
  <joint name="azimuth" type="revolute">
    <parent link="base"/>
    <child link="azimuth_frame"/>
    <origin xyz="0 0 -0.1" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="3.14159" effort="5.0" velocity="10.0"/>
  </joint>

  <!-- Between the two joints: no mass (both links move with joint 2). -->
  <link name="azimuth_frame"/>

  <!-- Joint 2, elevation about the rotated y axis, at the same point (upstream's two rotations
       share the attachment point); limits yaml:42-43, effort yaml:45. -->
  <joint name="elevation" type="revolute">
    <parent link="azimuth_frame"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5708" upper="2.3562" effort="5.0" velocity="10.0"/>
  </joint>

  <!-- Link 1: mass yaml:22 (0.3 kg), CoM at com_distance yaml:24 (0.15 m) down the link,
       inertia yaml:26-28. -->
  <link name="link1">
    <inertial>
      <origin xyz="0 0 -0.15" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.0027" iyz="0" izz="0.0027"/>
    </inertial>
  </link>

  <!-- Link 2 shares the joint-2 frame (fixed joint at its origin). -->
  <joint name="link2_on_link1" type="fixed">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <!-- Link 2: mass yaml:31 (0.2 kg); CoM at l1 + lc2 = 0.3 + 0.125 = 0.425 m down the arm
       (link1 length yaml:23, com_distance yaml:33; THEORY.md "D = l1 + lc2 = 0.425 m");
       inertia yaml:35-37. -->
  <link name="link2">
    <inertial>
      <origin xyz="0 0 -0.425" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.0012" iyz="0" izz="0.0012"/>
    </inertial>
  </link>

  <!-- End effector at l1 + l2 = 0.3 + 0.25 = 0.55 m down the arm (yaml:23, yaml:32;
       manipulator.cpp forward_kinematics: total = l1 + l2). -->
  <joint name="tool" type="fixed">
    <parent link="link2"/>
    <child link="end_effector"/>
    <origin xyz="0 0 -0.55" rpy="0 0 0"/>
  </joint>
  <link name="end_effector"/>
</robot>
