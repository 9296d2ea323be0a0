# The MuJoCo point robot of sim_bridge (thesis §6.3) as the nodes see it: the schema is in docs/robots.md.
# Observation bounds are the sensors' ranges: the factory policy's observations over 10 episodes of World(seed=5)
# at offsets 0, 20 and -35 degrees lay inside them (accel x -5.4..4.3, y -18.1..17.0; gyro z ±3.02; velocimeter x
# -0.72..1.47, y -1.01..1.08; top speed 1.5 m/s, top yaw rate 3.0 rad/s with the actuators saturated).
robot: point-robot
observations:             # θ's columns, in this order (sim_bridge.world.OBSERVATION_NAMES)
  - {name: accel_x, topic: imu, type: sensor_msgs/Imu, field: linear_acceleration.x, low: -25.0, high: 25.0}
  - {name: accel_y, topic: imu, type: sensor_msgs/Imu, field: linear_acceleration.y, low: -25.0, high: 25.0}
  - {name: compass_cos, topic: goal_compass, type: geometry_msgs/Vector3Stamped, field: vector.x, low: -1.0, high: 1.0}
  - {name: compass_sin, topic: goal_compass, type: geometry_msgs/Vector3Stamped, field: vector.y, low: -1.0, high: 1.0}
  - {name: gyro_z, topic: imu, type: sensor_msgs/Imu, field: angular_velocity.z, low: -3.2, high: 3.2}
  - {name: magnetometer_x, topic: magnetic_field, type: sensor_msgs/MagneticField, field: magnetic_field.x,
     low: -0.5, high: 0.5}
  - {name: magnetometer_y, topic: magnetic_field, type: sensor_msgs/MagneticField, field: magnetic_field.y,
     low: -0.5, high: 0.5}
  - {name: velocimeter_x, topic: velocity, type: geometry_msgs/Vector3Stamped, field: vector.x, low: -1.6, high: 1.6}
  - {name: velocimeter_y, topic: velocity, type: geometry_msgs/Vector3Stamped, field: vector.y, low: -1.6, high: 1.6}
actions:                  # θ's rows: actuator controls in [-1, 1], sent as they are (scale 1)
  topic: cmd_vel
  type: geometry_msgs/TwistStamped
  frame_id: base_link
  executed: sim_bridge/executed_cmd_vel  # the simulator's record of every command it executed (audit --bag)
  fields:
    - {name: forward, field: twist.linear.x, low: -1.0, high: 1.0}
    - {name: turn, field: twist.angular.z, low: -1.0, high: 1.0}
reward:                   # the simulator's: x reward of the step ending at the stamp, y episode, z steps done
  topic: reward
  type: geometry_msgs/Vector3Stamped
  field: vector.x
  episode_field: vector.y
  step_field: vector.z
timing:
  control_period: 0.02    # frame_skip 10 × the model's 2 ms step
  alignment: exact        # lockstep: every topic of step k carries stamp k · 0.02 s
  qos: {observations: stream, actions: stream, reward: history}
episodes:
  reset: sim_bridge/reset
  proceed: sim_bridge/proceed
  holding: sim_bridge/holding
publishers:
  imu: [sim_bridge]
  goal_compass: [sim_bridge]
  magnetic_field: [sim_bridge]
  velocity: [sim_bridge]
  reward: [sim_bridge]
  sim_bridge/holding: [sim_bridge]
fault: {node: sim_bridge, parameter: compass_offset_deg, unit: deg}  # ctl fault VALUE
policy:
  factory: ../robot_factory_policy.yaml
