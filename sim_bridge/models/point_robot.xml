<!--
  Point robot on a plane, written for dpo_ros from the published Safety Gym
  "Point" values (geometry, density, joint damping, gear, control and force
  ranges, 2 ms step). Choices that are ours, with the numbers behind them, are
  documented in sim_bridge/world.py:

  * integrator implicitfast: Euler and RK4 make the turn velocity actuator
    chatter at 2 ms; implicitfast costs the same as Euler here.
  * turn actuator: a velocity servo (the thesis' "speed-based actuator";
    published Safety Gym drives the yaw with a torque motor instead), kv 1.
  * contact disabled: the robot has no z degree of freedom, so its floor
    contact creates no constraint rows; trajectories with and without contact
    are bit-identical and contact detection doubles the step cost. Planar
    resistance is the joint damping, as in Safety Gym. Gravity is kept only so
    the accelerometer reads +9.81 on z like a real IMU.
  * rendering only (dpo_ros/experiments/video.py): the headlight, the light's
    shadow switched off (software rendering), the floor's checker material
    and size (the robot never touches it), the goal's marker pole, the colour
    of the robot's heading box and the "follow" camera. None of them has mass
    or collides, so they change no simulated number (test/test_render.py
    compares trajectories with the model stripped of them).
-->
<mujoco model="point_robot">
  <option timestep="0.002" integrator="implicitfast" gravity="0 0 -9.81" magnetic="0 -0.5 0">
    <flag contact="disable"/>
  </option>

  <default>
    <geom density="1" rgba="0.74 0.04 0.18 1"/>
    <motor ctrllimited="true" ctrlrange="-1 1" forcelimited="true" forcerange="-0.05 0.05"/>
    <velocity ctrllimited="true" ctrlrange="-1 1" forcelimited="true" forcerange="-0.05 0.05"/>
  </default>

  <visual>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.6 0.6 0.6"/>
  </visual>

  <asset>
    <texture name="checker" type="2d" builtin="checker" rgb1="0.86 0.86 0.86" rgb2="0.74 0.74 0.74"
             width="64" height="64"/>
    <material name="floor" texture="checker" texrepeat="20 20"/>
  </asset>

  <worldbody>
    <light name="top" pos="0 0 3" dir="0 0 -1" castshadow="false"/>
    <geom name="floor" type="plane" size="10 10 0.1" material="floor" rgba="1 1 1 1"/>

    <!-- The goal is a mocap body so the compass can be a MuJoCo sensor and a
         viewer shows where it is. World sets its radius from WorldConfig. -->
    <body name="goal" mocap="true">
      <geom name="goal" type="cylinder" size="0.3 0.001" contype="0" conaffinity="0" rgba="0.2 0.8 0.2 0.4"/>
      <site name="goal" size="0.02"/>
      <!-- A pole over the disc, so the goal stands out in an oblique camera view. -->
      <site name="goal_marker" type="cylinder" pos="0 0 0.15" size="0.015 0.15" rgba="0.1 0.55 0.1 1"/>
    </body>

    <!-- No z joint: the sphere (radius 0.1) rests exactly on the floor. The
         slides come before the hinge, so qpos = (world x, world y, yaw). -->
    <body name="robot" pos="0 0 0.1">
      <joint name="x" type="slide" axis="1 0 0" damping="0.01"/>
      <joint name="y" type="slide" axis="0 1 0" damping="0.01"/>
      <joint name="z" type="hinge" axis="0 0 1" damping="0.005"/>
      <geom name="robot" type="sphere" size="0.1"/>
      <geom name="pointarrow" type="box" pos="0.1 0 0" size="0.05 0.05 0.05" rgba="0.15 0.15 0.15 1"/>
      <site name="robot" size="0.032"/>
      <!-- Follows the robot's position (not its yaw) from behind and above, looking at it. -->
      <camera name="follow" mode="trackcom" pos="0 -1.8 5" xyaxes="1 0 0 0 0.941 0.339" fovy="50"/>
    </body>
  </worldbody>

  <sensor>
    <accelerometer name="accelerometer" site="robot"/>
    <velocimeter name="velocimeter" site="robot"/>
    <gyro name="gyro" site="robot"/>
    <magnetometer name="magnetometer" site="robot"/>
    <!-- Goal position in the robot frame; World normalises its (x, y). -->
    <framepos name="goal_in_robot" objtype="site" objname="goal" reftype="site" refname="robot"/>
  </sensor>

  <actuator>
    <motor name="forward" site="robot" gear="0.3 0 0 0 0 0"/>
    <!-- kv 1 (MuJoCo's default, so what Safety Gym's velocity default means):
         the loop settles in ~0.3 ms, well inside one 20 ms control step. -->
    <velocity name="turn" joint="z" gear="0.3" kv="1"/>
  </actuator>
</mujoco>
