<?xml version="1.0"?>
<robot name="dualarm_modular">
  <link name="world"><inertial><mass value="0.001"/><inertia ixx="1e-7" iyy="1e-7" izz="1e-7" ixy="0" ixz="0" iyz="0"/></inertial><visual><origin xyz="0 0 0.29"/><geometry><box size="0.5 0.06 0.58"/></geometry><material name="grey"><color rgba="0.6 0.6 0.6 1"/></material></visual></link>
  <link name="arm1_base"><inertial><mass value="0.001"/><inertia ixx="1e-7" iyy="1e-7" izz="1e-7" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="arm1_mount" type="fixed"><parent link="world"/><child link="arm1_base"/><origin xyz="0.17 0 0.585" rpy="0 0 0"/></joint>
  <link name="arm1_link1"><inertial><origin xyz="0.1125 0 0"/><mass value="1.0"/><inertia ixx="0.0002" iyy="0.00431875" izz="0.00431875" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.1125 0 0" rpy="0 1.5707963267948966 0"/><geometry><capsule radius="0.02" length="0.225"/></geometry><material name="arm1_link1_mat"><color rgba="0.85 0.35 0.2 1"/></material></visual>
    <collision><origin xyz="0.1125 0 0" rpy="0 1.5707963267948966 0"/><geometry><capsule radius="0.02" length="0.225"/></geometry></collision>
  </link>
  <joint name="arm1_joint1" type="revolute"><parent link="arm1_base"/><child link="arm1_link1"/><origin xyz="0.0 0 0" rpy="0 0 0"/><axis xyz="0 -1 0"/><limit lower="-2.0" upper="2.0" velocity="2.0" effort="50.0"/></joint>
  <link name="arm1_link2"><inertial><origin xyz="0.075 0 0"/><mass value="0.8"/><inertia ixx="0.00016" iyy="0.00158" izz="0.00158" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.075 0 0" rpy="0 1.5707963267948966 0"/><geometry><capsule radius="0.02" length="0.15"/></geometry><material name="arm1_link2_mat"><color rgba="0.85 0.35 0.2 1"/></material></visual>
    <collision><origin xyz="0.075 0 0" rpy="0 1.5707963267948966 0"/><geometry><capsule radius="0.02" length="0.15"/></geometry></collision>
  </link>
  <joint name="arm1_joint2" type="revolute"><parent link="arm1_link1"/><child link="arm1_link2"/><origin xyz="0.225 0 0" rpy="0 0 0"/><axis xyz="0 -1 0"/><limit lower="-2.0" upper="2.0" velocity="2.0" effort="50.0"/></joint>
  <link name="arm1_link3"><inertial><origin xyz="0.0625 0 0"/><mass value="0.6"/><inertia ixx="0.00012" iyy="0.00084125" izz="0.00084125" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.0625 0 0" rpy="0 1.5707963267948966 0"/><geometry><capsule radius="0.02" length="0.125"/></geometry><material name="arm1_link3_mat"><color rgba="0.85 0.35 0.2 1"/></material></visual>
    <collision><origin xyz="0.0625 0 0" rpy="0 1.5707963267948966 0"/><geometry><capsule radius="0.02" length="0.125"/></geometry></collision>
  </link>
  <joint name="arm1_joint3" type="revolute"><parent link="arm1_link2"/><child link="arm1_link3"/><origin xyz="0.15 0 0" rpy="0 0 0"/><axis xyz="0 -1 0"/><limit lower="-2.0" upper="2.0" velocity="2.0" effort="50.0"/></joint>
  <link name="arm1_link4"><inertial><origin xyz="0.05 0 0"/><mass value="0.4"/><inertia ixx="8e-05" iyy="0.000373333" izz="0.000373333" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/><geometry><capsule radius="0.02" length="0.1"/></geometry><material name="arm1_link4_mat"><color rgba="0.85 0.35 0.2 1"/></material></visual>
    <collision><origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/><geometry><capsule radius="0.02" length="0.1"/></geometry></collision>
  </link>
  <joint name="arm1_joint4" type="revolute"><parent link="arm1_link3"/><child link="arm1_link4"/><origin xyz="0.125 0 0" rpy="0 0 0"/><axis xyz="0 -1 0"/><limit lower="-2.0" upper="2.0" velocity="2.0" effort="50.0"/></joint>
  <link name="arm1_ee"><inertial><mass value="0.001"/><inertia ixx="1e-7" iyy="1e-7" izz="1e-7" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="arm1_ee_fixed" type="fixed"><parent link="arm1_link4"/><child link="arm1_ee"/><origin xyz="0.1 0 0" rpy="0 0 0"/></joint>
  <link name="arm2_base"><inertial><mass value="0.001"/><inertia ixx="1e-7" iyy="1e-7" izz="1e-7" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="arm2_mount" type="fixed"><parent link="world"/><child link="arm2_base"/><origin xyz="-0.17 0 0.585" rpy="0 0 0"/></joint>
  <link name="arm2_link1"><inertial><origin xyz="0.1125 0 0"/><mass value="1.0"/><inertia ixx="0.0002" iyy="0.00431875" izz="0.00431875" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.1125 0 0" rpy="0 1.5707963267948966 0"/><geometry><capsule radius="0.02" length="0.225"/></geometry><material name="arm2_link1_mat"><color rgba="0.2 0.45 0.85 1"/></material></visual>
    <collision><origin xyz="0.1125 0 0" rpy="0 1.5707963267948966 0"/><geometry><capsule radius="0.02" length="0.225"/></geometry></collision>
  </link>
  <joint name="arm2_joint1" type="revolute"><parent link="arm2_base"/><child link="arm2_link1"/><origin xyz="0.0 0 0" rpy="0 0 0"/><axis xyz="0 -1 0"/><limit lower="-2.0" upper="2.0" velocity="2.0" effort="50.0"/></joint>
  <link name="arm2_link2"><inertial><origin xyz="0.075 0 0"/><mass value="0.8"/><inertia ixx="0.00016" iyy="0.00158" izz="0.00158" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.075 0 0" rpy="0 1.5707963267948966 0"/><geometry><capsule radius="0.02" length="0.15"/></geometry><material name="arm2_link2_mat"><color rgba="0.2 0.45 0.85 1"/></material></visual>
    <collision><origin xyz="0.075 0 0" rpy="0 1.5707963267948966 0"/><geometry><capsule radius="0.02" length="0.15"/></geometry></collision>
  </link>
  <joint name="arm2_joint2" type="revolute"><parent link="arm2_link1"/><child link="arm2_link2"/><origin xyz="0.225 0 0" rpy="0 0 0"/><axis xyz="0 -1 0"/><limit lower="-2.0" upper="2.0" velocity="2.0" effort="50.0"/></joint>
  <link name="arm2_link3"><inertial><origin xyz="0.0625 0 0"/><mass value="0.6"/><inertia ixx="0.00012" iyy="0.00084125" izz="0.00084125" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.0625 0 0" rpy="0 1.5707963267948966 0"/><geometry><capsule radius="0.02" length="0.125"/></geometry><material name="arm2_link3_mat"><color rgba="0.2 0.45 0.85 1"/></material></visual>
    <collision><origin xyz="0.0625 0 0" rpy="0 1.5707963267948966 0"/><geometry><capsule radius="0.02" length="0.125"/></geometry></collision>
  </link>
  <joint name="arm2_joint3" type="revolute"><parent link="arm2_link2"/><child link="arm2_link3"/><origin xyz="0.15 0 0" rpy="0 0 0"/><axis xyz="0 -1 0"/><limit lower="-2.0" upper="2.0" velocity="2.0" effort="50.0"/></joint>
  <link name="arm2_link4"><inertial><origin xyz="0.05 0 0"/><mass value="0.4"/><inertia ixx="8e-05" iyy="0.000373333" izz="0.000373333" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/><geometry><capsule radius="0.02" length="0.1"/></geometry><material name="arm2_link4_mat"><color rgba="0.2 0.45 0.85 1"/></material></visual>
    <collision><origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/><geometry><capsule radius="0.02" length="0.1"/></geometry></collision>
  </link>
  <joint name="arm2_joint4" type="revolute"><parent link="arm2_link3"/><child link="arm2_link4"/><origin xyz="0.125 0 0" rpy="0 0 0"/><axis xyz="0 -1 0"/><limit lower="-2.0" upper="2.0" velocity="2.0" effort="50.0"/></joint>
  <link name="arm2_ee"><inertial><mass value="0.001"/><inertia ixx="1e-7" iyy="1e-7" izz="1e-7" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="arm2_ee_fixed" type="fixed"><parent link="arm2_link4"/><child link="arm2_ee"/><origin xyz="0.1 0 0" rpy="0 0 0"/></joint>
</robot>
