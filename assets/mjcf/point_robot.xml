<!-- causalnav point robot: a sphere on two actuated slide joints (x, y) above a floor.
     The arena's walls, goal and wind markers and the top-down camera's framing are added
     per map by causalnav.sim.physics.build_spec (mujoco.MjSpec), never written to disk.
     Units: metres, kilograms, seconds, newtons. -->
<mujoco model="causalnav_point_robot">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.02" integrator="implicitfast" gravity="0 0 -9.81"/>
  <visual>
    <global offwidth="640" offheight="640"/>
    <headlight ambient="0.15 0.15 0.15" diffuse="0.2 0.2 0.2" specular="0 0 0"/>
    <quality shadowsize="1024"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.82 0.82 0.80" rgb2="0.74 0.74 0.72" width="64" height="64"/>
    <material name="floor" texture="grid" texrepeat="1 1" texuniform="true" reflectance="0"/>
    <material name="wall" rgba="0.30 0.32 0.36 1"/>
    <material name="robot" rgba="0.10 0.45 0.85 1"/>
  </asset>
  <worldbody>
    <!-- The room light whose colour and intensity the lighting context sets. -->
    <light name="room" pos="0 0 6" dir="0 0 -1" directional="false" castshadow="false" diffuse="0.8 0.8 0.8" specular="0.1 0.1 0.1"/>
    <!-- Visual only: the robot is held at its height by the joints, so the floor takes no contacts. -->
    <geom name="floor" type="plane" size="0 0 0.05" material="floor" contype="0" conaffinity="0"/>
    <camera name="top" pos="0 0 10" xyaxes="1 0 0 0 1 0" fovy="45"/>
    <body name="robot" pos="0 0 0.2">
      <joint name="x" type="slide" axis="1 0 0" damping="5"/>
      <joint name="y" type="slide" axis="0 1 0" damping="5"/>
      <!-- Frictionless: priority 1 makes the robot's own contact parameters apply (normal force only); without it
           MuJoCo mixes two geoms' friction by the larger, the walls' default 1, and a robot pressed into a wall stuck. -->
      <geom name="robot" type="sphere" size="0.2" mass="1" material="robot" contype="1" conaffinity="1" condim="1" priority="1" friction="0 0 0"/>
    </body>
  </worldbody>
  <actuator>
    <!-- Position servos: ctrl is the target position, so a macro-action is one constant
         control vector (what lets mujoco.rollout batch it); the force limit is what a
         strong gust overcomes. -->
    <position name="servo_x" joint="x" kp="60" kv="10" ctrlrange="-1000 1000" forcerange="-10 10"/>
    <position name="servo_y" joint="y" kp="60" kv="10" ctrlrange="-1000 1000" forcerange="-10 10"/>
  </actuator>
</mujoco>
