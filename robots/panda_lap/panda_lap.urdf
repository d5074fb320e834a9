<?xml version="1.0"?>
<robot name="panda_lap">
  <!-- MuJoCo keeps the fixed-joint tool frames as bodies. -->
  <mujoco><compiler fusestatic="false" discardvisual="false"/></mujoco>
  <link name="panda_link0">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="2.8"/><inertia ixx="0.011853333333333336" ixy="0" ixz="0" iyy="0.011853333333333336" iyz="0" izz="0.005039999999999999"/></inertial>
  </link>
  <link name="panda_link1">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="4.970684"/><inertia ixx="0.021042562266666672" ixy="0" ixz="0" iyy="0.021042562266666672" iyz="0" izz="0.008947231200000001"/></inertial>
  </link>
  <joint name="panda_joint1" type="revolute"><parent link="panda_link0"/><child link="panda_link1"/><origin xyz="0.0 0.0 0.333" rpy="0.0 0 0"/><axis xyz="0 0 1"/><limit lower="-2.8973" upper="2.8973" velocity="2.175" effort="87.0"/></joint>
  <link name="panda_link2">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.646926"/><inertia ixx="0.0027386534000000008" ixy="0" ixz="0" iyy="0.0027386534000000008" iyz="0" izz="0.0011644668"/></inertial>
  </link>
  <joint name="panda_joint2" type="revolute"><parent link="panda_link1"/><child link="panda_link2"/><origin xyz="0.0 0.0 0.0" rpy="-1.5707963267948966 0 0"/><axis xyz="0 0 1"/><limit lower="-1.7628" upper="1.7628" velocity="2.175" effort="87.0"/></joint>
  <link name="panda_link3">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="3.228604"/><inertia ixx="0.013667756933333336" ixy="0" ixz="0" iyy="0.013667756933333336" iyz="0" izz="0.0058114872"/></inertial>
  </link>
  <joint name="panda_joint3" type="revolute"><parent link="panda_link2"/><child link="panda_link3"/><origin xyz="0.0 -0.316 0.0" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/><limit lower="-2.8973" upper="2.8973" velocity="2.175" effort="87.0"/></joint>
  <link name="panda_link4">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="3.587895"/><inertia ixx="0.015188755500000005" ixy="0" ixz="0" iyy="0.015188755500000005" iyz="0" izz="0.006458211"/></inertial>
  </link>
  <joint name="panda_joint4" type="revolute"><parent link="panda_link3"/><child link="panda_link4"/><origin xyz="0.0825 0.0 0.0" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/><limit lower="-3.0718" upper="-0.0698" velocity="2.175" effort="87.0"/></joint>
  <link name="panda_link5">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="1.225946"/><inertia ixx="0.005189838066666668" ixy="0" ixz="0" iyy="0.005189838066666668" iyz="0" izz="0.0022067028"/></inertial>
  </link>
  <joint name="panda_joint5" type="revolute"><parent link="panda_link4"/><child link="panda_link5"/><origin xyz="-0.0825 0.384 0.0" rpy="-1.5707963267948966 0 0"/><axis xyz="0 0 1"/><limit lower="-2.8973" upper="2.8973" velocity="2.61" effort="12.0"/></joint>
  <link name="panda_link6">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="1.666555"/><inertia ixx="0.0070550828333333345" ixy="0" ixz="0" iyy="0.0070550828333333345" iyz="0" izz="0.002999799"/></inertial>
  </link>
  <joint name="panda_joint6" type="revolute"><parent link="panda_link5"/><child link="panda_link6"/><origin xyz="0.0 0.0 0.0" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/><limit lower="-0.0175" upper="3.7525" velocity="2.61" effort="12.0"/></joint>
  <link name="panda_link7">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.735522"/><inertia ixx="0.003113709800000001" ixy="0" ixz="0" iyy="0.003113709800000001" iyz="0" izz="0.0013239395999999999"/></inertial>
  </link>
  <joint name="panda_joint7" type="revolute"><parent link="panda_link6"/><child link="panda_link7"/><origin xyz="0.088 0.0 0.0" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/><limit lower="-2.8973" upper="2.8973" velocity="2.61" effort="12.0"/></joint>
  <link name="panda_link8">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.001"/><inertia ixx="4.233333333333335e-06" ixy="0" ixz="0" iyy="4.233333333333335e-06" iyz="0" izz="1.8e-06"/></inertial>
  </link>
  <joint name="panda_link8_joint" type="fixed"><parent link="panda_link7"/><child link="panda_link8"/><origin xyz="0.0 0.0 0.107" rpy="0 0 0"/></joint>
  <link name="shaft_base">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.3"/><inertia ixx="0.004001200000000001" ixy="0" ixz="0" iyy="0.004001200000000001" iyz="0" izz="2.4e-06"/></inertial>
  </link>
  <joint name="shaft_base_joint" type="fixed"><parent link="panda_link8"/><child link="shaft_base"/><origin xyz="0.0 0.0 0.05" rpy="0 0 0"/></joint>
  <link name="tool_tip">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.001"/><inertia ixx="4.233333333333335e-06" ixy="0" ixz="0" iyy="4.233333333333335e-06" iyz="0" izz="1.8e-06"/></inertial>
  </link>
  <joint name="tool_tip_joint" type="fixed"><parent link="shaft_base"/><child link="tool_tip"/><origin xyz="0.0 0.0 0.4" rpy="0 0 0"/></joint>
</robot>
