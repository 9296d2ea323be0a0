"""MuJoCo point-robot world and its ROS 2 bridge node."""
