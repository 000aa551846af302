<!-- Scene for touch_ur5e: physics options, floor, lights and cameras around assets/touch_ur5e_robot.xml. -->
<mujoco model="touch_ur5e_scene">
  <include file="touch_ur5e_robot.xml"/>

  <!-- dt = 1e-4 s and Euler, as the lever's scene (assets/scene.xml) -->
  <option timestep="1e-4" integrator="Euler" gravity="0 0 -9.81"/>

  <!-- offscreen buffer sized for the largest video teleop_mj renders (1920x1080) -->
  <visual>
    <global offwidth="1920" offheight="1088" azimuth="120" elevation="-20"/>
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
    <geom name="floor" type="plane" size="4 4 0.05" material="floor" contype="1" conaffinity="1" condim="1"/>
    <!-- frames the Touch on its desk and the UR5e-class arm over its table, from the front left -->
    <camera name="rig" pos="-0.3 -2.4 1.4" xyaxes="1 0 0 0 0.25 1" fovy="45"/>
    <!-- close-up of the probe over the table -->
    <camera name="closeup" pos="0.3 -0.9 1.1" xyaxes="0.92 0.39 0 -0.1 0.25 1" fovy="40"/>
    <!-- close-up of the hand on the Touch's stylus -->
    <camera name="master_closeup" pos="-0.7 -0.6 0.85" xyaxes="1 0 0 0 0.3 1" fovy="40"/>
  </worldbody>
</mujoco>
