# A worked interface for a real differential-drive base (docs/robots.md, "A differential-drive base"):
# its IMU driver and diff_drive_controller's odometry in, TwistStamped on cmd_vel out. The task it describes:
# drive straight ahead at 0.3 m/s without turning. Run it in shadow mode first (learner --shadow).
robot: diff-drive-example
observations:             # θ's columns: 6 features
  - {name: speed, topic: odom, type: nav_msgs/Odometry, field: twist.twist.linear.x, low: -1.0, high: 1.0}
  - {name: odom_turn_rate, topic: odom, type: nav_msgs/Odometry, field: twist.twist.angular.z, low: -2.0, high: 2.0}
  - {name: heading_cos, topic: odom, type: nav_msgs/Odometry, field: pose.pose.orientation, transform: cos_yaw,
     low: -1.0, high: 1.0}
  - {name: heading_sin, topic: odom, type: nav_msgs/Odometry, field: pose.pose.orientation, transform: sin_yaw,
     low: -1.0, high: 1.0}
  - {name: gyro_z, topic: imu/data, type: sensor_msgs/Imu, field: angular_velocity.z, low: -2.0, high: 2.0}
  - {name: accel_x, topic: imu/data, type: sensor_msgs/Imu, field: linear_acceleration.x, low: -4.0, high: 4.0,
     scale: 0.1020408163265306}  # m/s² to g
actions:                  # θ's rows: policy outputs in [-1, 1], scaled to the base's limits
  topic: cmd_vel
  type: geometry_msgs/TwistStamped
  frame_id: base_link
  fields:
    - {name: forward, field: twist.linear.x, low: -1.0, high: 1.0, scale: 0.5}  # 0.5 m/s at full command
    - {name: turn, field: twist.angular.z, low: -1.0, high: 1.0, scale: 1.5}    # 1.5 rad/s at full command
reward:                   # no reward topic on hardware: the learner computes it from the features
  function: negative_quadratic
  weights: {speed: 1.0, gyro_z: 0.1}
  targets: {speed: 0.3}
timing:
  control_period: 0.05    # 20 Hz: the first IMU message of each 50 ms starts a step
  alignment: as_of
  trigger: imu/data       # the fastest stream (100 Hz or more)
  staleness: {odom: 0.1}  # odometry at 50 Hz: two missed messages make the step incomplete
  qos: {observations: sensor_data, actions: stream, reward: history}
episodes: {}              # continuous: no reset service on a real robot
publishers:
  imu/data: [imu_driver]
  odom: [diff_drive_controller]
