<!--
  Cart-pole for dpo_ros, written in MJCF with the constants of the classic
  cart-pole benchmark (Barto, Sutton & Anderson 1983; gym's CartPole-v1):
  cart 1.0 kg, pole 0.1 kg of length 1.0 m (half-length 0.5 m), force 10 N per
  unit of command, 20 ms control period. Choices that are ours, with the
  numbers behind them, are documented in sim_bridge/cartpole_world.py:

  * the pole is a thin uniform rod (capsule of radius 0.02 m, its mass set
    explicitly): inertia m·L²/3 about the hinge, as the benchmark's equations.
  * the track is a joint limit at ±2.4 m (the benchmark's failure bound) so a
    runaway cart stops at the end of the rail instead of leaving the scene.
  * contact disabled: cart and pole touch nothing; the joint limit is a
    constraint of its own (flag "limit"), unaffected.
  * no joint damping: the benchmark has none, and the disturbances the task
    balances against are the world's seeded pushes.
  * rendering only: the rail, the headlight and the camera; no mass, no contact.
-->
<mujoco model="cartpole">
  <option timestep="0.002" integrator="implicitfast" gravity="0 0 -9.81">
    <flag contact="disable"/>
  </option>

  <visual>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.6 0.6 0.6"/>
  </visual>

  <worldbody>
    <light name="top" pos="0 0 3" dir="0 0 -1" castshadow="false"/>
    <geom name="rail" type="capsule" fromto="-2.5 0 0 2.5 0 0" size="0.01" contype="0" conaffinity="0"
          rgba="0.5 0.5 0.5 1" mass="0"/>
    <camera name="side" pos="0 -5 0.6" xyaxes="1 0 0 0 0 1" fovy="45"/>
    <body name="cart" pos="0 0 0">
      <joint name="cart" type="slide" axis="1 0 0" limited="true" range="-2.4 2.4"/>
      <geom name="cart" type="box" size="0.2 0.1 0.05" mass="1.0" rgba="0.2 0.3 0.7 1"/>
      <!-- Angle 0 is upright; positive rotates the tip towards +x (hinge axis +y). -->
      <body name="pole" pos="0 0 0">
        <joint name="pole" type="hinge" axis="0 1 0"/>
        <geom name="pole" type="capsule" fromto="0 0 0 0 0 1.0" size="0.02" mass="0.1" rgba="0.74 0.04 0.18 1"/>
        <site name="tip" pos="0 0 1.0" size="0.03"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- Force on the cart along the rail in N (the world sends command × 10 N × the motor's efficiency; the
         command is clipped to ±1). The force, not the command, is the control so that a force sent over ROS
         (a forward_command_controller's N) drives it bit for bit as the offline world does. -->
    <motor name="cart" joint="cart" gear="1" ctrllimited="true" ctrlrange="-10 10"/>
  </actuator>
</mujoco>
