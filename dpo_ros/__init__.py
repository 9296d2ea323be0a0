"""Deterministic Policy Optimization for ROS 2."""
