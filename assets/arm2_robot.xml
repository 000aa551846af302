<!--
  arm2: a planar two-link master and a two-link slave in the vertical x-z plane (the robot only;
  assets/arm2.xml adds floor, lights and cameras). Names follow docs/robots.md, so teleop_mj reads
  this pair, and any pair named the same way, with no code (teleop_mj.physics.arm.load_pair).

  Both arms: hinges about -y, so a positive angle turns a link from +x towards +z (up), and each
  link is a real rigid body under MuJoCo's gravity (no gravity compensation: the nominal model's
  bias forces c(q, dq) carry g(q), unlike the lever's paper-given g).
  Rest pose (keyframe "rest"): q = (pi/4, -pi/2) on both sides, elbow at a right angle (J far from
  singular), the end-effector level with the shoulder. Task coordinates x are the end-effector
  site's displacement from this pose along the axes of the custom text teleop_axes (here x, z).

  The hand grips the master's end-effector on two slides (hand_x, hand_z); the slave's
  end-effector lifts the 40 kg body from underneath along gravity (body_slide). Both couplings are
  eqs. (2)-(3) per axis between named sites, computed by teleop_mj (not MuJoCo contacts); the only
  MuJoCo contact is the body's feet on the floor. The end-effectors are joint-less, near-massless
  bodies so their force sensors read the coupling force (plus a negligible weight).
-->
<mujoco model="arm2">
  <compiler angle="radian" autolimits="true"/>

  <!-- the task axes, world frame: docs/robots.md -->
  <custom>
    <text name="teleop_axes" data="xz"/>
  </custom>

  <default>
    <default class="arm2">
      <!-- no joint friction or damping: the paper's plant has none besides b(q, dq) -->
      <joint type="hinge" axis="0 -1 0" damping="0" armature="0"/>
      <geom contype="0" conaffinity="0" density="0"/>
      <site group="3" size="0.005"/>
      <default class="visual">
        <geom group="2"/>
      </default>
      <!-- feet: the only geoms MuJoCo collides; frictionless (the body moves on a vertical slide) -->
      <default class="foot">
        <geom group="1" contype="1" conaffinity="1" condim="1" solref="0.001 1"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="steel" rgba="0.62 0.64 0.68 1"/>
    <material name="dark" rgba="0.18 0.19 0.22 1"/>
    <material name="master_blue" rgba="0.15 0.42 0.85 1"/>
    <material name="slave_orange" rgba="0.95 0.5 0.1 1"/>
    <material name="skin" rgba="0.93 0.72 0.58 1"/>
    <material name="crate" rgba="0.55 0.36 0.2 1"/>
    <material name="plate" rgba="0.35 0.35 0.38 1"/>
  </asset>

  <worldbody>
    <body name="arm2" childclass="arm2">
      <!-- ============ master: shoulder at (-1.0, 0, 0.6), links 0.3 m + 0.3 m ============ -->
      <geom name="master_pedestal" class="visual" type="box" size="0.05 0.05 0.3" pos="-1.0 0 0.3" material="dark"/>
      <body name="master_base" pos="-1.0 0 0.6">
        <body name="master_link1">
          <!-- 1 kg uniform 0.3 m rod: I_yy = m l^2 / 12 about its centre -->
          <inertial pos="0.15 0 0" mass="1" diaginertia="1e-4 0.0075 0.0075"/>
          <joint name="master_joint1"/>
          <geom name="master_shoulder" class="visual" type="cylinder" size="0.03 0.04" zaxis="0 1 0" material="steel"/>
          <geom name="master_link1_geom" class="visual" type="capsule" fromto="0 0 0 0.3 0 0" size="0.018" material="master_blue"/>
          <body name="master_link2" pos="0.3 0 0">
            <!-- 0.5 kg uniform 0.3 m rod -->
            <inertial pos="0.15 0 0" mass="0.5" diaginertia="5e-5 0.00375 0.00375"/>
            <joint name="master_joint2"/>
            <geom name="master_elbow" class="visual" type="cylinder" size="0.025 0.035" zaxis="0 1 0" material="steel"/>
            <geom name="master_link2_geom" class="visual" type="capsule" fromto="0 0 0 0.3 0 0" size="0.015" material="master_blue"/>
            <!-- the stylus tip: joint-less so its force sensor reads what the hand exerts; 1 g -->
            <body name="master_ee" pos="0.3 0 0">
              <inertial pos="0 0 0" mass="0.001" diaginertia="1e-8 1e-8 1e-8"/>
              <geom name="master_tip" class="visual" type="sphere" size="0.025" material="master_blue"/>
              <site name="master_ee"/>
            </body>
          </body>
        </body>
      </body>

      <!-- operator's hand: two slides (x, z) gripping the master tip, M_h = 0.2525 kg (Sect. 4.1),
           gravity-compensated as the lever's (the operator holds its own hand up) -->
      <body name="hand" pos="-0.5757359312880715 0 0.6" gravcomp="1">
        <inertial pos="0 0 0" mass="0.2525" diaginertia="1e-4 1e-4 1e-4"/>
        <joint name="hand_x" type="slide" axis="1 0 0"/>
        <joint name="hand_z" type="slide" axis="0 0 1"/>
        <geom name="hand_palm" class="visual" type="ellipsoid" size="0.06 0.045 0.035" pos="0 0 -0.05" material="skin"/>
        <geom name="hand_forearm" class="visual" type="capsule" fromto="0.02 0 -0.07 0.1 0 -0.3" size="0.035" material="skin"/>
        <site name="hand_site"/>
      </body>

      <!-- ============ slave: shoulder at (0.2, 0, 0.3), links 0.5 m + 0.5 m ============ -->
      <geom name="slave_pedestal" class="visual" type="box" size="0.06 0.06 0.15" pos="0.2 0 0.15" material="dark"/>
      <body name="slave_base" pos="0.2 0 0.3">
        <body name="slave_link1">
          <!-- 4 kg uniform 0.5 m rod -->
          <inertial pos="0.25 0 0" mass="4" diaginertia="1e-3 0.0833 0.0833"/>
          <joint name="slave_joint1"/>
          <geom name="slave_shoulder" class="visual" type="cylinder" size="0.045 0.05" zaxis="0 1 0" material="steel"/>
          <geom name="slave_link1_geom" class="visual" type="capsule" fromto="0 0 0 0.5 0 0" size="0.03" material="slave_orange"/>
          <body name="slave_link2" pos="0.5 0 0">
            <!-- 2 kg uniform 0.5 m rod -->
            <inertial pos="0.25 0 0" mass="2" diaginertia="5e-4 0.0417 0.0417"/>
            <joint name="slave_joint2"/>
            <geom name="slave_elbow" class="visual" type="cylinder" size="0.035 0.045" zaxis="0 1 0" material="steel"/>
            <geom name="slave_link2_geom" class="visual" type="capsule" fromto="0 0 0 0.5 0 0" size="0.025" material="slave_orange"/>
            <!-- the tool: joint-less, 1 g, its top touches the body's underside at rest -->
            <body name="slave_ee" pos="0.5 0 0">
              <inertial pos="0 0 0" mass="0.001" diaginertia="1e-8 1e-8 1e-8"/>
              <geom name="slave_tip" class="visual" type="sphere" size="0.03" material="slave_orange"/>
              <site name="slave_ee"/>
            </body>
          </body>
        </body>
      </body>

      <!-- lifted body: 40 kg on a vertical guide rail, standing on two feet astride the slave's tool.
           40 kg, not the lever's 80: held at 0.71 m from the slave's shoulder its weight needs
           0.71 * 392 = 278 N m there, inside the 500 N m limit -->
      <body name="body" pos="0.9071067811865476 0 0">
        <inertial pos="0 0 0.48" mass="40" diaginertia="1.0 1.25 1.25"/>
        <joint name="body_slide" type="slide" axis="0 0 1"/>
        <!-- underside plate: its bottom face at z = 0.3 is the contact point (the tool's centre at rest);
             0.6 m wide so the tool stays under it when x moves -->
        <geom name="body_underside" class="visual" type="box" size="0.3 0.14 0.005" pos="0 0 0.305" material="plate"/>
        <geom name="body_block" class="visual" type="box" size="0.3 0.22 0.15" pos="0 0 0.46" material="crate"/>
        <geom name="body_foot_left" class="foot" type="box" size="0.3 0.04 0.155" pos="0 0.18 0.155" material="crate"/>
        <geom name="body_foot_right" class="foot" type="box" size="0.3 0.04 0.155" pos="0 -0.18 0.155" material="crate"/>
        <site name="body_site" pos="0 0 0.3"/>
      </body>
      <!-- the body's guide rails (visual), beside the crate, tall enough for 0.7 m of lift -->
      <geom name="guide_rail_left" class="visual" type="box" size="0.015 0.015 0.75" pos="1.2321 0.18 0.75" material="steel"/>
      <geom name="guide_rail_right" class="visual" type="box" size="0.015 0.015 0.75" pos="1.2321 -0.18 0.75" material="steel"/>
    </body>
  </worldbody>

  <actuator>
    <!-- joint torques; the master's 100 N m covers the hand's ~40 N at 0.6 m with room, the slave's
         500 N m is the paper's |tau| <= 500 (Sect. 4.1) -->
    <motor name="master_motor1" joint="master_joint1" ctrlrange="-100 100"/>
    <motor name="master_motor2" joint="master_joint2" ctrlrange="-100 100"/>
    <motor name="slave_motor1" joint="slave_joint1" ctrlrange="-500 500"/>
    <motor name="slave_motor2" joint="slave_joint2" ctrlrange="-500 500"/>
  </actuator>

  <sensor>
    <!-- encoders -->
    <jointpos name="master_q1" joint="master_joint1"/>
    <jointpos name="master_q2" joint="master_joint2"/>
    <jointvel name="master_dq1" joint="master_joint1"/>
    <jointvel name="master_dq2" joint="master_joint2"/>
    <jointpos name="slave_q1" joint="slave_joint1"/>
    <jointpos name="slave_q2" joint="slave_joint2"/>
    <jointvel name="slave_dq1" joint="slave_joint1"/>
    <jointvel name="slave_dq2" joint="slave_joint2"/>
    <!-- end-effector force sensors (site frame; the force the end-effector body exerts on its link) -->
    <force name="master_ee_force" site="master_ee"/>
    <force name="slave_ee_force" site="slave_ee"/>
  </sensor>

  <keyframe>
    <!-- qpos order: master_joint1, master_joint2, hand_x, hand_z, slave_joint1, slave_joint2, body_slide -->
    <key name="rest" qpos="0.7853981633974483 -1.5707963267948966 0 0 0.7853981633974483 -1.5707963267948966 0"/>
  </keyframe>
</mujoco>
