<?xml version="1.0"?>
<!--
  Fetch (torso + 7-joint arm) for BLIND. Kinematics, joint limits, velocities, masses and inertias are the
  published fetch_ros numbers (as shipped in the mani-skill 3.0.1 wheel, mani_skill/assets/robots/fetch/fetch.urdf);
  the base is fixed (no wheels, no base joints), the fingers are fixed fully open (0.05 m each), and rotations of
  -6.1e-17 rad in the published origins are written as 0.
  Collision geometry is primitives only (boxes, cylinders, spheres; a capsule is written as a cylinder with a sphere
  at each end), fitted once to the published collision meshes (*_collision.STL; gripper and fingers: their STL):
  method: sample each mesh surface densely (3 mm), then per link choose from axis-aligned boxes, cylinders and
  capsules along x, y or z the primitive that encloses all samples with the smallest worst excess; split the
  samples at the best axis quantile (up to two levels, at most four primitives) while that lowers the worst excess
  by 3 mm or more. Every mesh sample is inside the union (conservative). Excess = distance from a point on the
  union's surface to the mesh surface (3000 samples per primitive, excluding points inside another primitive of the link):
       base_link                worst  5.1 cm   95th pct  3.2 cm
       torso_lift_link          worst  5.6 cm   95th pct  3.7 cm
       torso_fixed_link         worst  1.5 cm   95th pct  1.0 cm
       head_pan_link            worst  4.2 cm   95th pct  2.8 cm
       head_tilt_link           worst  2.0 cm   95th pct  2.0 cm
       shoulder_pan_link        worst  4.6 cm   95th pct  3.7 cm
       shoulder_lift_link       worst  4.1 cm   95th pct  2.4 cm
       upperarm_roll_link       worst  3.4 cm   95th pct  2.2 cm
       elbow_flex_link          worst  3.4 cm   95th pct  2.1 cm
       forearm_roll_link        worst  4.3 cm   95th pct  3.7 cm
       wrist_flex_link          worst  2.7 cm   95th pct  2.6 cm
       wrist_roll_link          worst  1.1 cm   95th pct  0.9 cm
       gripper_link             worst  1.3 cm   95th pct  0.8 cm
       r_gripper_finger_link    worst  0.4 cm   95th pct  0.3 cm
       l_gripper_finger_link    worst  0.4 cm   95th pct  0.3 cm
  The torso is hand-fitted from slices of its mesh (a column, three slabs for its rounded top, the shoulder
  ledge and the head mount). The worst excess (2-5 cm on the base, torso, head and arm housings) sits where
  boxes and cylinders cover rounded housings: above the issue's 1 cm target; a finer fit is open work.
  No <visual> elements: SAPIEN's URDF loader asks for a render device for any visual.
-->
<robot name="fetch">
  <link name="base_link">
    <inertial><origin xyz="-0.0036 0.0 0.0014" rpy="0 0 0"/><mass value="70.1294"/><inertia ixx="1.225" ixy="0.0099" ixz="0.0062" iyy="1.2853" iyz="-0.0034" izz="0.987"/></inertial>
    <collision><origin xyz="-0.000234753 -6.55651e-07 0.179457" rpy="0 0 0"/><geometry><cylinder radius="0.287487" length="0.358912"/></geometry></collision>
  </link>
  <link name="torso_lift_link">
    <inertial><origin xyz="-0.0013 -0.0009 0.2935" rpy="0 0 0"/><mass value="10.7796"/><inertia ixx="0.3354" ixy="0.0" ixz="-0.0162" iyy="0.3354" iyz="-0.0006" izz="0.0954"/></inertial>
    <collision><origin xyz="-0.069 0 0.2765" rpy="0 0 0"/><geometry><box size="0.233 0.343 0.497"/></geometry></collision>
    <collision><origin xyz="-0.065 0 0.5375" rpy="0 0 0"/><geometry><box size="0.225 0.335 0.025"/></geometry></collision>
    <collision><origin xyz="-0.061 0 0.5625" rpy="0 0 0"/><geometry><box size="0.217 0.321 0.025"/></geometry></collision>
    <collision><origin xyz="-0.054 0 0.58925" rpy="0 0 0"/><geometry><box size="0.203 0.301 0.0285"/></geometry></collision>
    <collision><origin xyz="0.105 0 0.242" rpy="0 0 0"/><geometry><box size="0.135 0.105 0.121"/></geometry></collision>
    <collision><origin xyz="0.0565 0 0.539" rpy="0 0 0"/><geometry><box size="0.038 0.161 0.129"/></geometry></collision>
    <collision><origin xyz="0.1045 0 0.5765" rpy="0 0 0"/><geometry><box size="0.058 0.161 0.054"/></geometry></collision>
  </link>
  <link name="torso_fixed_link">
    <inertial><origin xyz="-0.0722 0.0057 0.2656" rpy="0 0 0"/><mass value="13.2775"/><inertia ixx="0.3861" ixy="0.0015" ixz="-0.0102" iyy="0.3388" iyz="0.0117" izz="0.1018"/></inertial>
    <collision><origin xyz="-0.164446 2.91383e-06 0.212368" rpy="0 0 0"/><geometry><box size="0.00768377 0.191705 0.461875"/></geometry></collision>
    <collision><origin xyz="-0.153713 -1.76572e-05 0.212368" rpy="0 0 0"/><geometry><box size="0.013776 0.251637 0.461875"/></geometry></collision>
    <collision><origin xyz="-0.0894425 0 0.212368" rpy="0 0 0"/><geometry><box size="0.114755 0.3107 0.461875"/></geometry></collision>
  </link>
  <link name="bellows_link">
    <inertial><origin xyz="0.0191320000286228 -1.67219873481315E-16 -0.134861625443387" rpy="0 0 0"/><mass value="0.169374038216602"/><inertia ixx="0.00331159128762117" ixy="-8.9230964321455E-18" ixz="-5.38622201018293E-08" iyy="0.00174447292786627" iyz="-8.06964979976371E-17" izz="0.00169417568121457"/></inertial>
    <collision><origin xyz="0.00496941 0 -0.134904" rpy="0 0 0"/><geometry><box size="0.0763555 0.2988 0.326808"/></geometry></collision>
  </link>
  <link name="head_pan_link">
    <inertial><origin xyz="0.0321 0.0161 0.0390" rpy="0 0 0"/><mass value="2.2556"/><inertia ixx="0.0129" ixy="0.0002" ixz="0.0007" iyy="0.0095" iyz="-0.0" izz="0.0184"/></inertial>
    <collision><origin xyz="-0.119283 -0.000328853 0.0332678" rpy="0 0 0"/><geometry><box size="0.0112263 0.102862 0.0576951"/></geometry></collision>
    <collision><origin xyz="-0.0834327 -1.87944e-05 0.0405654" rpy="0 0 0"/><geometry><box size="0.0604682 0.231969 0.0871336"/></geometry></collision>
    <collision><origin xyz="0.0721543 0 0.0549986" rpy="0 0 0"/><geometry><box size="0.250691 0.286005 0.116"/></geometry></collision>
  </link>
  <link name="head_tilt_link">
    <inertial><origin xyz="0.0081 0.0025 0.0113" rpy="0 0 0"/><mass value="0.9087"/><inertia ixx="0.0061" ixy="-0.0" ixz="0.0002" iyy="0.0014" iyz="-0.0001" izz="0.0061"/></inertial>
    <collision><origin xyz="4.50015e-06 0 2.98023e-08" rpy="1.5707963267949 0 0"/><geometry><cylinder radius="0.0741977" length="0.21"/></geometry></collision>
  </link>
  <link name="head_camera_link">
  </link>
  <link name="shoulder_pan_link">
    <inertial><origin xyz="0.0927 -0.0056 0.0564" rpy="0 0 0"/><mass value="2.5587"/><inertia ixx="0.0043" ixy="-0.0001" ixz="0.001" iyy="0.0087" iyz="-0.0001" izz="0.0087"/></inertial>
    <collision><origin xyz="0.00886213 -0.00720235 0.0175533" rpy="0 1.5707963267949 0"/><geometry><cylinder radius="0.0905209" length="0.00265019"/></geometry></collision>
    <collision><origin xyz="0.00753704 -0.00720235 0.0175533" rpy="0 0 0"/><geometry><sphere radius="0.0905209"/></geometry></collision>
    <collision><origin xyz="0.0101872 -0.00720235 0.0175533" rpy="0 0 0"/><geometry><sphere radius="0.0905209"/></geometry></collision>
    <collision><origin xyz="0.014856 -0.0232821 0.0989862" rpy="0 0 0"/><geometry><box size="0.0469289 0.0792549 0.0316823"/></geometry></collision>
    <collision><origin xyz="0.0704405 -0.0160175 0.0362047" rpy="1.5707963267949 0 0"/><geometry><cylinder radius="0.0899963" length="0.116965"/></geometry></collision>
    <collision><origin xyz="0.140005 -0.0260449 0.0510305" rpy="0 0 0"/><geometry><box size="0.0749714 0.0969101 0.138925"/></geometry></collision>
  </link>
  <link name="shoulder_lift_link">
    <inertial><origin xyz="0.1432 0.0072 -0.0001" rpy="0 0 0"/><mass value="2.6615"/><inertia ixx="0.0028" ixy="-0.0021" ixz="-0.0" iyy="0.0111" iyz="-0.0" izz="0.0112"/></inertial>
    <collision><origin xyz="0.0707703 -0.0384981 0.000685484" rpy="0 0 0"/><geometry><box size="0.0249462 0.00725228 0.06064"/></geometry></collision>
    <collision><origin xyz="0.127667 -0.0434452 -1.33716e-05" rpy="0 0 0"/><geometry><box size="0.0886665 0.0171097 0.0766274"/></geometry></collision>
    <collision><origin xyz="0.056 0.0178296 0" rpy="0 0 0"/><geometry><box size="0.232 0.105341 0.119343"/></geometry></collision>
  </link>
  <link name="upperarm_roll_link">
    <inertial><origin xyz="0.1165 0.0014 0.0000" rpy="0 0 0"/><mass value="2.3311"/><inertia ixx="0.0019" ixy="-0.0001" ixz="0.0" iyy="0.0045" iyz="0.0" izz="0.0047"/></inertial>
    <collision><origin xyz="0.0685 -0.0256645 0" rpy="0 0 0"/><geometry><box size="0.233 0.089671 0.104"/></geometry></collision>
    <collision><origin xyz="-0.00618751 0.0356096 1.1633e-07" rpy="0 0 0"/><geometry><box size="0.083625 0.0327808 0.0964684"/></geometry></collision>
    <collision><origin xyz="0.0792368 0.0311256 2.91282e-05" rpy="0 0 0"/><geometry><box size="0.0867977 0.0238911 0.0931148"/></geometry></collision>
  </link>
  <link name="elbow_flex_link">
    <inertial><origin xyz="0.1279 0.0073 0.0000" rpy="0 0 0"/><mass value="2.1299"/><inertia ixx="0.0024" ixy="-0.0016" ixz="0.0" iyy="0.0082" iyz="-0.0" izz="0.0084"/></inertial>
    <collision><origin xyz="0.0285815 -0.0251412 -0.000264632" rpy="0 0 0"/><geometry><box size="0.0374183 0.0125436 0.0802372"/></geometry></collision>
    <collision><origin xyz="0.106686 -0.0354547 -4.80523e-06" rpy="0 0 0"/><geometry><box size="0.118628 0.0330906 0.0967633"/></geometry></collision>
    <collision><origin xyz="0.057 0.0258185 0" rpy="0 0 0"/><geometry><box size="0.218 0.089363 0.104"/></geometry></collision>
  </link>
  <link name="forearm_roll_link">
    <inertial><origin xyz="0.1097 -0.0266 0.0000" rpy="0 0 0"/><mass value="1.6563"/><inertia ixx="0.0016" ixy="-0.0003" ixz="0.0" iyy="0.003" iyz="-0.0" izz="0.0035"/></inertial>
    <collision><origin xyz="0.0198212 -0.0162606 0.000637267" rpy="0 0 0"/><geometry><cylinder radius="0.0878453" length="0.00400299"/></geometry></collision>
    <collision><origin xyz="0.0198212 -0.0162606 -0.00136423" rpy="0 0 0"/><geometry><sphere radius="0.0878453"/></geometry></collision>
    <collision><origin xyz="0.0198212 -0.0162606 0.00263876" rpy="0 0 0"/><geometry><sphere radius="0.0878453"/></geometry></collision>
    <collision><origin xyz="0.0897958 -0.0382091 -6.38173e-07" rpy="0 0 0"/><geometry><box size="0.0363044 0.0975818 0.103999"/></geometry></collision>
    <collision><origin xyz="0.142228 -0.0572345 0" rpy="0 0 0"/><geometry><sphere radius="0.0636072"/></geometry></collision>
    <collision><origin xyz="0.142228 -0.0572345 0" rpy="0 0 0"/><geometry><sphere radius="0.0636072"/></geometry></collision>
  </link>
  <link name="wrist_flex_link">
    <inertial><origin xyz="0.0882 0.0009 -0.0001" rpy="0 0 0"/><mass value="1.725"/><inertia ixx="0.0018" ixy="-0.0001" ixz="-0.0" iyy="0.0042" iyz="0.0" izz="0.0042"/></inertial>
    <collision><origin xyz="0.0308329 0.0065 0" rpy="0 1.5707963267949 0"/><geometry><cylinder radius="0.0784873" length="0.0616658"/></geometry></collision>
    <collision><origin xyz="-4.03442e-10 0.0065 0" rpy="0 0 0"/><geometry><sphere radius="0.0784873"/></geometry></collision>
    <collision><origin xyz="0.0616658 0.0065 0" rpy="0 0 0"/><geometry><sphere radius="0.0784873"/></geometry></collision>
  </link>
  <link name="wrist_roll_link">
    <inertial><origin xyz="0.0095 0.0004 -0.0002" rpy="0 0 0"/><mass value="0.1354"/><inertia ixx="0.0001" ixy="0.0" ixz="0.0" iyy="0.0001" iyz="0.0" izz="0.0001"/></inertial>
    <collision><origin xyz="-0.00175 0 0" rpy="0 1.5707963267949 0"/><geometry><cylinder radius="0.052" length="0.0425"/></geometry></collision>
  </link>
  <link name="gripper_link">
    <inertial><origin xyz="-0.0900 -0.0001 -0.0017" rpy="0 0 0"/><mass value="1.5175"/><inertia ixx="0.0013" ixy="-0.0" ixz="0.0" iyy="0.0019" iyz="-0.0" izz="0.0024"/></inertial>
    <collision><origin xyz="-0.093 0 -0.000129173" rpy="0 0 0"/><geometry><box size="0.12195 0.126075 0.0794583"/></geometry></collision>
  </link>
  <link name="r_gripper_finger_link">
    <inertial><origin xyz="-0.01 0 0" rpy="0 0 0"/><mass value="0.0798"/><inertia ixx="0.002" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.0002"/></inertial>
    <collision><origin xyz="0.001 -0.008575 0" rpy="0 0 0"/><geometry><box size="0.06 0.0143 0.0263"/></geometry></collision>
  </link>
  <link name="l_gripper_finger_link">
    <inertial><origin xyz="-0.01 0 0" rpy="0 0 0"/><mass value="0.0798"/><inertia ixx="0.002" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.0002"/></inertial>
    <collision><origin xyz="0.001 0.008575 0" rpy="0 0 0"/><geometry><box size="0.06 0.0143 0.0263"/></geometry></collision>
  </link>
  <joint name="torso_lift_joint" type="prismatic">
    <origin xyz="-0.086875 0 0.37743" rpy="0 0 0"/>
    <parent link="base_link"/>
    <child link="torso_lift_link"/>
    <axis xyz="0 0 1"/>
    <limit effort="450.0" lower="0" upper="0.38615" velocity="0.1"/>
  </joint>
  <joint name="torso_fixed_joint" type="fixed">
    <origin xyz="-0.086875 0 0.377425" rpy="0 0 0"/>
    <parent link="base_link"/>
    <child link="torso_fixed_link"/>
  </joint>
  <joint name="bellows_joint2" type="fixed">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="torso_lift_link"/>
    <child link="bellows_link"/>
  </joint>
  <joint name="head_pan_joint" type="revolute">
    <origin xyz="0.053125 0 0.603001417713939" rpy="0 0 0"/>
    <parent link="torso_lift_link"/>
    <child link="head_pan_link"/>
    <axis xyz="0 0 1"/>
    <limit effort="0.32" lower="-1.57" upper="1.57" velocity="1.57"/>
  </joint>
  <joint name="head_tilt_joint" type="revolute">
    <origin xyz="0.14253 0 0.057999" rpy="0 0 0"/>
    <parent link="head_pan_link"/>
    <child link="head_tilt_link"/>
    <axis xyz="0 1 0"/>
    <limit effort="0.68" lower="-0.76" upper="1.45" velocity="1.57"/>
  </joint>
  <joint name="head_camera_joint" type="fixed">
    <origin xyz="0.055 0 0.0225" rpy="0 0 0"/>
    <parent link="head_tilt_link"/>
    <child link="head_camera_link"/>
  </joint>
  <joint name="shoulder_pan_joint" type="revolute">
    <origin xyz="0.119525 0 0.34858" rpy="0 0 0"/>
    <parent link="torso_lift_link"/>
    <child link="shoulder_pan_link"/>
    <axis xyz="0 0 1"/>
    <limit effort="33.82" lower="-1.6056" upper="1.6056" velocity="1.256"/>
  </joint>
  <joint name="shoulder_lift_joint" type="revolute">
    <origin xyz="0.117 0 0.0599999999999999" rpy="0 0 0"/>
    <parent link="shoulder_pan_link"/>
    <child link="shoulder_lift_link"/>
    <axis xyz="0 1 0"/>
    <limit effort="131.76" lower="-1.221" upper="1.518" velocity="1.454"/>
  </joint>
  <joint name="upperarm_roll_joint" type="continuous">
    <origin xyz="0.219 0 0" rpy="0 0 0"/>
    <parent link="shoulder_lift_link"/>
    <child link="upperarm_roll_link"/>
    <axis xyz="1 0 0"/>
    <limit effort="76.94" velocity="1.571"/>
  </joint>
  <joint name="elbow_flex_joint" type="revolute">
    <origin xyz="0.133 0 0" rpy="0 0 0"/>
    <parent link="upperarm_roll_link"/>
    <child link="elbow_flex_link"/>
    <axis xyz="0 1 0"/>
    <limit effort="66.18" lower="-2.251" upper="2.251" velocity="1.521"/>
  </joint>
  <joint name="forearm_roll_joint" type="continuous">
    <origin xyz="0.197 0 0" rpy="0 0 0"/>
    <parent link="elbow_flex_link"/>
    <child link="forearm_roll_link"/>
    <axis xyz="1 0 0"/>
    <limit effort="29.35" velocity="1.571"/>
  </joint>
  <joint name="wrist_flex_joint" type="revolute">
    <origin xyz="0.1245 0 0" rpy="0 0 0"/>
    <parent link="forearm_roll_link"/>
    <child link="wrist_flex_link"/>
    <axis xyz="0 1 0"/>
    <limit effort="25.7" lower="-2.16" upper="2.16" velocity="2.268"/>
  </joint>
  <joint name="wrist_roll_joint" type="continuous">
    <origin xyz="0.1385 0 0" rpy="0 0 0"/>
    <parent link="wrist_flex_link"/>
    <child link="wrist_roll_link"/>
    <axis xyz="1 0 0"/>
    <limit effort="7.36" velocity="2.268"/>
  </joint>
  <joint name="gripper_axis" type="fixed">
    <origin xyz="0.16645 0 0" rpy="0 0 0"/>
    <parent link="wrist_roll_link"/>
    <child link="gripper_link"/>
  </joint>
  <joint name="r_gripper_finger_joint" type="fixed">
    <origin xyz="0 0.065425 0" rpy="0 0 0"/>
    <parent link="gripper_link"/>
    <child link="r_gripper_finger_link"/>
  </joint>
  <joint name="l_gripper_finger_joint" type="fixed">
    <origin xyz="0 -0.065425 0" rpy="0 0 0"/>
    <parent link="gripper_link"/>
    <child link="l_gripper_finger_link"/>
  </joint>
</robot>
