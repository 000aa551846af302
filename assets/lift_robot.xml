<!--
  Bilateral teleoperation lift robot (the robot only; assets/scene.xml adds floor, lights, cameras).

  Master lever (left) is pushed up at its tip by the operator's hand; slave lever (right) lifts an
  80 kg body from underneath. Both levers: one hinge, horizontal at q = 0, axis -y so positive q
  lifts the tip, contact point l_m = l_s = 0.5 m from the pivot (paper Sect. 4.1).

  The four contact geoms (master_tip, hand_pad, slave_tip, body_underside) collide with nothing in
  MuJoCo (contype = conaffinity = 0): eqs. (2)-(3) act between them, computed by teleop_mj.plant from
  the geom distance/fromto sensors below. The only MuJoCo contact is the body's feet on the floor.

  The contact geoms are deep (a grip block in the hand, a block under the body reaching up inside
  the crate): the tip spheres may sink into them by their radius plus the block's half depth and
  half width (teleop_mj/physics/geometry.py) before MuJoCo's nearest face, and so the normal, flips.

  Lever links are near massless and gravity-compensated; teleop_mj.plant sets each hinge's armature
  every step so the joint inertia is exactly the paper's a(t).
-->
<mujoco model="lift_robot">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="lift_robot">
      <joint damping="0" armature="0"/>
      <geom contype="0" conaffinity="0" density="0"/>
      <site group="3" size="0.005"/>
      <default class="visual">
        <geom group="2"/>
      </default>
      <default class="contact_geom">
        <geom group="1"/>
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
    <material name="sleeve" rgba="0.3 0.3 0.38 1"/>
    <material name="crate" rgba="0.55 0.36 0.2 1"/>
    <material name="plate" rgba="0.35 0.35 0.38 1"/>
    <material name="grip" rgba="0.25 0.27 0.33 1"/>
  </asset>

  <worldbody>
    <body name="lift_robot" childclass="lift_robot">
      <!-- ============ master side: pivot at (-1.2, 0, 0.5) ============ -->
      <geom name="master_pedestal" class="visual" type="box" size="0.06 0.06 0.25" pos="-1.2 0 0.25" material="dark"/>
      <geom name="master_pedestal_base" class="visual" type="box" size="0.14 0.14 0.02" pos="-1.2 0 0.02" material="dark"/>
      <body name="master_lever" pos="-1.2 0 0.5" gravcomp="1">
        <!-- near-massless link: the hinge armature carries the paper's a_m(t) -->
        <inertial pos="0.25 0 0" mass="0.01" diaginertia="1e-6 2e-4 2e-4"/>
        <joint name="master_hinge" type="hinge" axis="0 -1 0"/>
        <geom name="master_axle" class="visual" type="cylinder" size="0.035 0.05" zaxis="0 1 0" material="steel"/>
        <geom name="master_beam" class="visual" type="capsule" fromto="0 0 0 0.5 0 0" size="0.02" material="master_blue"/>
        <geom name="master_handle" class="visual" type="box" size="0.05 0.06 0.008" pos="0.5 0 0.03" material="master_blue"/>
        <!-- l_m = 0.5: the tip sphere's lowest point is the contact point -->
        <geom name="master_tip" class="contact_geom" type="sphere" size="0.03" pos="0.5 0 0" material="master_blue"/>
        <site name="master_tip_site" pos="0.5 0 0"/>
      </body>

      <!-- operator's hand: vertical slide under the master tip, M_h = 0.2525 kg (Sect. 4.1) -->
      <body name="hand" pos="-0.7 0 0.46" gravcomp="1">
        <inertial pos="0 0 0" mass="0.2525" diaginertia="1e-4 1e-4 1e-4"/>
        <joint name="hand_slide" type="slide" axis="0 0 1"/>
        <!-- a 0.2 m grip block held from the left; its top face at z = 0.47 touches the master tip
             (0.5 - 0.03) at s_h = 0. Deep and wide so the tip can sink 0.13 m into it (see above) -->
        <geom name="hand_pad" class="contact_geom" type="box" size="0.13 0.1 0.1" pos="0 0 -0.09" material="grip"/>
        <geom name="hand_palm" class="visual" type="ellipsoid" size="0.03 0.06 0.075" pos="-0.15 0 -0.09" material="skin"/>
        <geom name="hand_fingers" class="visual" type="capsule" fromto="-0.14 -0.05 -0.02 -0.14 0.05 -0.02" size="0.022" material="skin"/>
        <geom name="hand_thumb" class="visual" type="capsule" fromto="-0.15 -0.065 -0.12 -0.11 -0.105 -0.07" size="0.015" material="skin"/>
        <geom name="hand_forearm" class="visual" type="capsule" fromto="-0.17 0 -0.15 -0.3 0 -0.36" size="0.04" material="sleeve"/>
        <site name="hand_site" pos="0 0 0.01"/>
      </body>

      <!-- ============ slave side: pivot at (0.3, 0, 0.3) ============ -->
      <geom name="slave_pedestal" class="visual" type="box" size="0.06 0.06 0.15" pos="0.3 0 0.15" material="dark"/>
      <geom name="slave_pedestal_base" class="visual" type="box" size="0.14 0.14 0.02" pos="0.3 0 0.02" material="dark"/>
      <body name="slave_lever" pos="0.3 0 0.3" gravcomp="1">
        <inertial pos="0.25 0 0" mass="0.01" diaginertia="1e-6 2e-4 2e-4"/>
        <joint name="slave_hinge" type="hinge" axis="0 -1 0"/>
        <geom name="slave_axle" class="visual" type="cylinder" size="0.035 0.05" zaxis="0 1 0" material="steel"/>
        <geom name="slave_beam" class="visual" type="capsule" fromto="0 0 0 0.5 0 0" size="0.02" material="slave_orange"/>
        <!-- l_s = 0.5: the tip sphere's highest point is the contact point -->
        <geom name="slave_tip" class="contact_geom" type="sphere" size="0.03" pos="0.5 0 0" material="slave_orange"/>
        <site name="slave_tip_site" pos="0.5 0 0"/>
      </body>

      <!-- lifted body: M_e = 80 kg on a vertical guide rail, standing on two feet astride the lever -->
      <body name="body" pos="0.8 0 0">
        <inertial pos="0 0 0.48" mass="80" diaginertia="2.0 2.5 2.5"/>
        <joint name="body_slide" type="slide" axis="0 0 1"/>
        <!-- underside block: its bottom face at z = 0.33 = slave tip top (0.3 + 0.03) at s_e = 0; all
             but its lowest 10 mm (the plate) inside the crate, so the tip can sink 0.17 m into it -->
        <geom name="body_underside" class="contact_geom" type="box" size="0.295 0.14 0.15" pos="0 0 0.48" material="plate"/>
        <geom name="body_block" class="visual" type="box" size="0.3 0.22 0.15" pos="0 0 0.49" material="crate"/>
        <geom name="body_foot_left" class="foot" type="box" size="0.3 0.04 0.1675" pos="0 0.18 0.1675" material="crate"/>
        <geom name="body_foot_right" class="foot" type="box" size="0.3 0.04 0.1675" pos="0 -0.18 0.1675" material="crate"/>
        <site name="body_site" pos="0 0 0.33"/>
      </body>
      <geom name="guide_rail_left" class="visual" type="box" size="0.015 0.015 0.6" pos="1.125 0.18 0.6" material="steel"/>
      <geom name="guide_rail_right" class="visual" type="box" size="0.015 0.015 0.6" pos="1.125 -0.18 0.6" material="steel"/>
    </body>
  </worldbody>

  <actuator>
    <!-- electrical torques tau_m, tau_s; |tau| <= 500 (Sect. 4.1) -->
    <motor name="tau_m" joint="master_hinge" ctrlrange="-500 500"/>
    <motor name="tau_s" joint="slave_hinge" ctrlrange="-500 500"/>
  </actuator>

  <sensor>
    <!-- encoders -->
    <jointpos name="q_m" joint="master_hinge"/>
    <jointvel name="dq_m" joint="master_hinge"/>
    <jointpos name="q_s" joint="slave_hinge"/>
    <jointvel name="dq_s" joint="slave_hinge"/>
    <jointpos name="s_h" joint="hand_slide"/>
    <jointvel name="ds_h" joint="hand_slide"/>
    <jointpos name="s_e" joint="body_slide"/>
    <jointvel name="ds_e" joint="body_slide"/>
    <!-- contact geometry for eqs. (2)-(3): signed distance and nearest points, geom1 -> geom2 -->
    <distance name="gap_h" geom1="hand_pad" geom2="master_tip" cutoff="1"/>
    <fromto name="fromto_h" geom1="hand_pad" geom2="master_tip" cutoff="1"/>
    <distance name="gap_e" geom1="slave_tip" geom2="body_underside" cutoff="1"/>
    <fromto name="fromto_e" geom1="slave_tip" geom2="body_underside" cutoff="1"/>
  </sensor>
</mujoco>
