"""The simulator's outgoing messages of one control step, built from the world's sensor readings."""
from __future__ import annotations

from geometry_msgs.msg import Vector3Stamped
from sensor_msgs.msg import Imu, MagneticField

from dpo_ros.nodes.wire import BASE_FRAME


def sensor_messages(readings: dict, t) -> tuple:
    """(imu, magnetic_field, velocity, goal_compass) stamped ``t`` in the base frame."""
    imu = Imu()
    imu.header.stamp, imu.header.frame_id = t, BASE_FRAME
    imu.orientation_covariance[0] = -1.0  # no orientation estimate
    imu.linear_acceleration.x, imu.linear_acceleration.y, imu.linear_acceleration.z = readings["accelerometer"]
    imu.angular_velocity.x, imu.angular_velocity.y, imu.angular_velocity.z = readings["gyro"]
    mag = MagneticField()
    mag.header.stamp, mag.header.frame_id = t, BASE_FRAME
    mag.magnetic_field.x, mag.magnetic_field.y, mag.magnetic_field.z = readings["magnetometer"]
    vel = Vector3Stamped()
    vel.header.stamp, vel.header.frame_id = t, BASE_FRAME
    vel.vector.x, vel.vector.y, vel.vector.z = readings["velocimeter"]
    compass = Vector3Stamped()
    compass.header.stamp, compass.header.frame_id = t, BASE_FRAME
    compass.vector.x, compass.vector.y = readings["compass"]
    return imu, mag, vel, compass


def reward_message(t, reward: float, episode: int, steps_in_episode: int) -> Vector3Stamped:
    msg = Vector3Stamped()
    msg.header.stamp = t
    msg.vector.x, msg.vector.y, msg.vector.z = float(reward), float(episode), float(steps_in_episode)
    return msg
