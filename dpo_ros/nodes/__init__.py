"""ROS 2 nodes: thin shells that move data between topics/services and dpo_ros.core."""
