# The MuJoCo cart-pole of sim_bridge (cartpole_world.py) as the nodes see it, in ros2_control's conventions: the
# joint states as joint_state_broadcaster publishes them, the cart force to a forward_command_controller. The
# schema is in docs/robots.md. Observation bounds are the joints' ranges: the factory policy's observations over
# 10 episodes of CartPoleWorld(seed=5) at motor efficiency 1 and 0.6 lay inside them (cart -0.80..1.04 m,
# -1.20..1.46 m/s; pole -0.22..0.17 rad, -0.89..0.83 rad/s); the rail ends at ±2.4 m, a pole past 0.8 rad is caught.
robot: cartpole
observations:             # θ's columns, in this order (sim_bridge.cartpole_world.OBSERVATION_NAMES)
  - {name: cart_position, topic: joint_states, type: sensor_msgs/JointState, field: "position[cart]",
     low: -2.4, high: 2.4}
  - {name: cart_velocity, topic: joint_states, type: sensor_msgs/JointState, field: "velocity[cart]",
     low: -5.0, high: 5.0}
  - {name: pole_angle, topic: joint_states, type: sensor_msgs/JointState, field: "position[pole]",
     low: -0.8, high: 0.8}
  - {name: pole_angular_velocity, topic: joint_states, type: sensor_msgs/JointState, field: "velocity[pole]",
     low: -8.0, high: 8.0}
actions:                  # θ's row: the policy's output in [-1, 1] × 10 N (the motor's gear) is the cart force
  topic: /cart_effort_controller/commands
  type: std_msgs/Float64MultiArray
  executed: sim_bridge/executed_effort  # the simulator's record of every command it executed (audit --bag)
  fields:
    - {name: cart_force, field: "data[0]", low: -1.0, high: 1.0, scale: 10.0}
reward:                   # the simulator's reward topic (x reward, y episode, z steps done) and the function it
  topic: reward           # computes, which the learner uses as its reward model (dpo.rewards: model)
  type: geometry_msgs/Vector3Stamped
  field: vector.x
  episode_field: vector.y
  step_field: vector.z
  function: saturated_quadratic  # −min(1, (x / 3 m)² + (φ / 0.2 rad)²): the task config's env scales
  scales: {cart_position: 3.0, pole_angle: 0.2}
  cap: 1.0
timing:
  control_period: 0.02    # frame_skip 10 × the model's 2 ms step
  alignment: exact        # lockstep: every joint_states message of step k carries stamp k · 0.02 s
  qos: {observations: stream, actions: stream, reward: history}
episodes:
  reset: sim_bridge/reset
  proceed: sim_bridge/proceed
  holding: sim_bridge/holding
publishers:
  joint_states: [sim_bridge]
  reward: [sim_bridge]
  sim_bridge/holding: [sim_bridge]
fault: {node: sim_bridge, parameter: motor_efficiency}  # ctl fault VALUE (the share of the force delivered)
policy:
  factory: ../cartpole_factory_policy.yaml
