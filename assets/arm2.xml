<!-- Scene for arm2: physics options, floor, lights and cameras around assets/arm2_robot.xml. -->
<mujoco model="arm2_scene">
  <include file="arm2_robot.xml"/>

  <!-- dt = 1e-4 s and Euler, as the lever's scene (assets/scene.xml): the observers are
       Euler-discretised at the same step -->
  <option timestep="1e-4" integrator="Euler" gravity="0 0 -9.81"/>

  <!-- offscreen buffer sized for the largest video teleop_mj renders (1920x1080) -->
  <visual>
    <global offwidth="1920" offheight="1088" azimuth="90" elevation="-15"/>
    <quality shadowsize="2048"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5" specular="0.1 0.1 0.1"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.62 0.63 0.66" rgb2="0.52 0.53 0.56" width="512" height="512"/>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.55 0.65 0.78" rgb2="0.12 0.14 0.18" width="512" height="3072"/>
    <material name="floor" texture="grid" texrepeat="8 8" reflectance="0.05"/>
  </asset>

  <worldbody>
    <light name="key" pos="0 -2 3" dir="0 0.6 -1" directional="true" castshadow="true"/>
    <light name="fill" pos="-2 -1 2" dir="1 0.5 -1" directional="true" castshadow="false" diffuse="0.3 0.3 0.3"/>
    <!-- the floor supports the body's feet (MuJoCo contact, solref on the feet) -->
    <geom name="floor" type="plane" size="4 4 0.05" material="floor" contype="1" conaffinity="1" condim="1"/>
    <!-- frames both arms, the hand and the body from the front (-y): x from -1.1 to 1.25 m -->
    <camera name="rig" pos="0.05 -2.9 0.8" xyaxes="1 0 0 0 0.1 1" fovy="45"/>
    <!-- close-up of the slave's tool under the body -->
    <camera name="closeup" pos="0.9 -1.0 0.45" xyaxes="1 0 0 0 0.15 1" fovy="35"/>
    <!-- close-up of the hand on the master's stylus -->
    <camera name="master_closeup" pos="-0.7 -1.0 0.65" xyaxes="1 0 0 0 0.1 1" fovy="40"/>
  </worldbody>
</mujoco>
