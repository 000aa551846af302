<!--
  touch_ur5e: a 3-DOF Touch/Omni-class haptic master and a 6-DOF UR5e-class slave (the robot only;
  assets/touch_ur5e.xml adds floor, lights and cameras). Names follow docs/robots.md. Task axes
  x, y, z (position only, k = 3): the slave is redundant (n = 6 > k), so the torque map's null-space
  term is in play.

  Written from published dimensions only, with primitive geoms (no meshes, nothing copied):
  * slave: Universal Robots' published DH parameters of the UR5e (d1 = 0.1625, a2 = -0.425,
    a3 = -0.3922, d4 = 0.1333, d5 = 0.0997, d6 = 0.0996 m; alpha = pi/2, 0, 0, pi/2, -pi/2, 0),
    its published link masses and centres of mass (DH frames), and its published joint torque
    limits (150 N m base to elbow, 28 N m wrists). UR publishes no inertia tensors: each link's is
    a solid cylinder of its length and housing radius (approximate, commented per link).
    Each body below is one DH frame: body i+1 sits at (a_i, 0, d_i) rotated by Rx(alpha_i) in body
    i, and joint i+1 turns about body i+1's z axis (standard DH: T_i = Rz(theta_i) Tz(d_i) Tx(a_i)
    Rx(alpha_i)); the CoM of link i (DH frame i) is written in body i's coordinates.
  * master: the Touch/Phantom Omni's serial part: a base yaw, then two pitch joints with links of
    0.135 m and 0.135 m (the arm lengths used in the published kinematics of the Phantom Omni). The
    real device's second link is driven through a parallelogram; this model is its serial
    equivalent. Its published tip force peak is 3.3 N: at 0.19 m that is 0.6 N m per joint.
    Masses are not published; the links here are 50 g and 30 g (the Touch's apparent mass at the
    tip is published as 45 g).
  The environment: a fixed table under the slave's tool (the tool presses down on it: body_site's
  z axis, the direction the slave pushes, is -z). The hand grips the stylus tip on three slides.
-->
<mujoco model="touch_ur5e">
  <compiler angle="radian" autolimits="true"/>

  <custom>
    <text name="teleop_axes" data="xyz"/>
  </custom>

  <default>
    <default class="touch_ur5e">
      <joint type="hinge" axis="0 0 1" damping="0" armature="0"/>
      <geom contype="0" conaffinity="0" density="0"/>
      <site group="3" size="0.005"/>
      <default class="visual">
        <geom group="2"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="dark" rgba="0.18 0.19 0.22 1"/>
    <material name="steel" rgba="0.62 0.64 0.68 1"/>
    <material name="touch_grey" rgba="0.8 0.8 0.82 1"/>
    <material name="master_blue" rgba="0.15 0.42 0.85 1"/>
    <material name="ur_blue" rgba="0.49 0.678 0.8 1"/>
    <material name="ur_grey" rgba="0.82 0.82 0.82 1"/>
    <material name="skin" rgba="0.93 0.72 0.58 1"/>
    <material name="table" rgba="0.55 0.36 0.2 1"/>
  </asset>

  <worldbody>
    <body name="touch_ur5e" childclass="touch_ur5e">
      <!-- ============ master: the Touch on a desk, yaw axis at (-0.8, 0, 0.8) ============ -->
      <geom name="desk" class="visual" type="box" size="0.2 0.2 0.35" pos="-0.8 0 0.35" material="dark"/>
      <geom name="master_housing" class="visual" type="box" size="0.08 0.08 0.05" pos="-0.83 0 0.75" material="touch_grey"/>
      <body name="master_base" pos="-0.8 0 0.8">
        <body name="master_link1">
          <!-- the yaw turret: 100 g, a 4 cm radius disc -->
          <inertial pos="0 0 0" mass="0.1" diaginertia="4e-5 4e-5 8e-5"/>
          <joint name="master_joint1" axis="0 0 1"/>
          <geom name="master_turret" class="visual" type="cylinder" size="0.04 0.015" material="touch_grey"/>
          <body name="master_link2">
            <!-- arm 1: 50 g rod of 0.135 m; pitch about -y so positive lifts -->
            <inertial pos="0.0675 0 0" mass="0.05" diaginertia="1e-6 7.6e-5 7.6e-5"/>
            <joint name="master_joint2" axis="0 -1 0"/>
            <geom name="master_arm1" class="visual" type="capsule" fromto="0 0 0 0.135 0 0" size="0.008" material="touch_grey"/>
            <body name="master_link3" pos="0.135 0 0">
              <!-- arm 2 (the stylus gimbal's arm): 30 g rod of 0.135 m -->
              <inertial pos="0.0675 0 0" mass="0.03" diaginertia="6e-7 4.6e-5 4.6e-5"/>
              <joint name="master_joint3" axis="0 -1 0"/>
              <geom name="master_arm2" class="visual" type="capsule" fromto="0 0 0 0.135 0 0" size="0.006" material="touch_grey"/>
              <!-- the stylus tip (gimbal centre): joint-less, 1 g, for its force sensor -->
              <body name="master_ee" pos="0.135 0 0">
                <inertial pos="0 0 0" mass="0.001" diaginertia="1e-9 1e-9 1e-9"/>
                <geom name="master_stylus" class="visual" type="capsule" fromto="0 0 0 0.03 0 0.1" size="0.007" material="master_blue"/>
                <site name="master_ee"/>
              </body>
            </body>
          </body>
        </body>
      </body>

      <!-- operator's hand: three slides gripping the stylus at the master's rest tip
           (-0.665, 0, 0.665), M_h = 0.2525 kg (Sect. 4.1), gravity-compensated -->
      <body name="hand" pos="-0.665 0 0.665" gravcomp="1">
        <inertial pos="0 0 0" mass="0.2525" diaginertia="1e-4 1e-4 1e-4"/>
        <joint name="hand_x" type="slide" axis="1 0 0"/>
        <joint name="hand_y" type="slide" axis="0 1 0"/>
        <joint name="hand_z" type="slide" axis="0 0 1"/>
        <geom name="hand_palm" class="visual" type="ellipsoid" size="0.05 0.035 0.03" pos="0.03 0 0.06" material="skin"/>
        <site name="hand_site"/>
      </body>

      <!-- ============ slave: UR5e-class, base on a pedestal at (0.4, 0, 0.5) ============ -->
      <geom name="pedestal" class="visual" type="cylinder" size="0.1 0.25" pos="0.4 0 0.25" material="dark"/>
      <body name="slave_base" pos="0.4 0 0.5">
        <geom name="slave_base_geom" class="visual" type="cylinder" size="0.075 0.04" pos="0 0 0.04" material="ur_grey"/>
        <body name="slave_link1">
          <!-- shoulder: 3.761 kg, CoM (0, -0.02561, 0.00193) in DH frame 1; cylinder r 0.06, h 0.15 -->
          <inertial pos="0 -0.00193 0.13689" mass="3.761" diaginertia="0.0104 0.0104 0.00677"/>
          <joint name="slave_joint1" range="-6.2832 6.2832"/>
          <geom name="slave_shoulder" class="visual" type="cylinder" size="0.06 0.075" pos="0 0 0.1" material="ur_blue"/>
          <body name="slave_link2" pos="0 0 0.1625" quat="0.7071067811865476 0.7071067811865476 0 0">
            <!-- upper arm: 8.058 kg, CoM (0.2125, 0, 0.11336) in DH frame 2; rod of 0.425 m, r 0.06 -->
            <inertial pos="-0.2125 0 0.11336" mass="8.058" diaginertia="0.0145 0.1213 0.1213"/>
            <joint name="slave_joint2" range="-6.2832 6.2832"/>
            <geom name="slave_upper_arm" class="visual" type="capsule" fromto="0 0 0.12 -0.425 0 0.12" size="0.055" material="ur_grey"/>
            <body name="slave_link3" pos="-0.425 0 0">
              <!-- forearm: 2.846 kg, CoM (0.15, 0, 0.0265) in DH frame 3; rod of 0.3922 m, r 0.04 -->
              <inertial pos="-0.2422 0 0.0265" mass="2.846" diaginertia="0.0023 0.0365 0.0365"/>
              <joint name="slave_joint3" range="-3.1416 3.1416"/>
              <geom name="slave_forearm" class="visual" type="capsule" fromto="0 0 0.02 -0.3922 0 0.02" size="0.04" material="ur_grey"/>
              <body name="slave_link4" pos="-0.3922 0 0">
                <!-- wrist 1: 1.37 kg, CoM (0, -0.0018, 0.01634) in DH frame 4; cylinder r 0.045, h 0.1 -->
                <inertial pos="0 -0.01634 0.1315" mass="1.37" diaginertia="0.00183 0.00183 0.00139"/>
                <joint name="slave_joint4" range="-6.2832 6.2832"/>
                <geom name="slave_wrist1" class="visual" type="cylinder" size="0.045 0.06" pos="0 0 0.08" material="ur_blue"/>
                <body name="slave_link5" pos="0 0 0.1333" quat="0.7071067811865476 0.7071067811865476 0 0">
                  <!-- wrist 2: 1.3 kg, CoM (0, 0.0018, 0.01634) in DH frame 5; cylinder r 0.045, h 0.1 -->
                  <inertial pos="0 0.01634 0.0979" mass="1.3" diaginertia="0.00174 0.00174 0.00132"/>
                  <joint name="slave_joint5" range="-6.2832 6.2832"/>
                  <geom name="slave_wrist2" class="visual" type="cylinder" size="0.045 0.05" pos="0 0 0.06" material="ur_blue"/>
                  <body name="slave_link6" pos="0 0 0.0997" quat="0.7071067811865476 -0.7071067811865476 0 0">
                    <!-- wrist 3: 0.365 kg, CoM (0, 0, -0.001159) in DH frame 6; disc r 0.04, h 0.03 -->
                    <inertial pos="0 0 0.098441" mass="0.365" diaginertia="0.00017 0.00017 0.00029"/>
                    <joint name="slave_joint6" range="-6.2832 6.2832"/>
                    <geom name="slave_wrist3" class="visual" type="cylinder" size="0.04 0.015" pos="0 0 0.085" material="ur_grey"/>
                    <!-- a 5 cm probe on the flange (DH frame 6 at d6 = 0.0996): joint-less, 10 g -->
                    <body name="slave_ee" pos="0 0 0.1496">
                      <inertial pos="0 0 0" mass="0.01" diaginertia="1e-7 1e-7 1e-7"/>
                      <geom name="slave_probe" class="visual" type="capsule" fromto="0 0 -0.05 0 0 0" size="0.01" material="steel"/>
                      <site name="slave_ee"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>

      <!-- the environment: a fixed table whose top is 5 cm under the slave's probe at rest (free
           motion first, then contact); body_site on the top, its z axis (-z world) the direction the
           probe pushes the table -->
      <body name="body" pos="-0.0919 -0.1333 0.8879">
        <geom name="table_top" class="visual" type="box" size="0.25 0.25 0.02" pos="0 0 -0.02" material="table"/>
        <geom name="table_leg" class="visual" type="box" size="0.05 0.05 0.43395" pos="0 0 -0.47395" material="dark"/>
        <site name="body_site" zaxis="0 0 -1"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- the Touch: 3.3 N peak at the tip, about 0.6 N m per joint -->
    <motor name="master_motor1" joint="master_joint1" ctrlrange="-0.6 0.6"/>
    <motor name="master_motor2" joint="master_joint2" ctrlrange="-0.6 0.6"/>
    <motor name="master_motor3" joint="master_joint3" ctrlrange="-0.6 0.6"/>
    <!-- the UR5e's published limits: 150 N m (base, shoulder, elbow), 28 N m (wrists) -->
    <motor name="slave_motor1" joint="slave_joint1" ctrlrange="-150 150"/>
    <motor name="slave_motor2" joint="slave_joint2" ctrlrange="-150 150"/>
    <motor name="slave_motor3" joint="slave_joint3" ctrlrange="-150 150"/>
    <motor name="slave_motor4" joint="slave_joint4" ctrlrange="-28 28"/>
    <motor name="slave_motor5" joint="slave_joint5" ctrlrange="-28 28"/>
    <motor name="slave_motor6" joint="slave_joint6" ctrlrange="-28 28"/>
  </actuator>

  <sensor>
    <jointpos name="master_q1" joint="master_joint1"/>
    <jointpos name="master_q2" joint="master_joint2"/>
    <jointpos name="master_q3" joint="master_joint3"/>
    <jointvel name="master_dq1" joint="master_joint1"/>
    <jointvel name="master_dq2" joint="master_joint2"/>
    <jointvel name="master_dq3" joint="master_joint3"/>
    <jointpos name="slave_q1" joint="slave_joint1"/>
    <jointpos name="slave_q2" joint="slave_joint2"/>
    <jointpos name="slave_q3" joint="slave_joint3"/>
    <jointpos name="slave_q4" joint="slave_joint4"/>
    <jointpos name="slave_q5" joint="slave_joint5"/>
    <jointpos name="slave_q6" joint="slave_joint6"/>
    <jointvel name="slave_dq1" joint="slave_joint1"/>
    <jointvel name="slave_dq2" joint="slave_joint2"/>
    <jointvel name="slave_dq3" joint="slave_joint3"/>
    <jointvel name="slave_dq4" joint="slave_joint4"/>
    <jointvel name="slave_dq5" joint="slave_joint5"/>
    <jointvel name="slave_dq6" joint="slave_joint6"/>
    <force name="master_ee_force" site="master_ee"/>
    <force name="slave_ee_force" site="slave_ee"/>
  </sensor>

  <keyframe>
    <!-- master: arm 1 level, arm 2 straight down (elbow at a right angle); slave: UR's usual
         elbow-up pose with the tool pointing down. qpos order: master 1-3, hand x y z, slave 1-6 -->
    <key name="rest" qpos="0 0 -1.5707963267948966  0 0 0  0 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 -1.5707963267948966 0"/>
  </keyframe>
</mujoco>
