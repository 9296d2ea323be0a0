"""MuJoCo point-robot world and its ROS 2 bridge node."""
import os

# MuJoCo picks its OpenGL backend once, at `import mujoco`, and its default (GLFW)
# needs a display. EGL renders offscreen on a machine without one (the robot
# videos, dpo_ros/experiments/video.py), so it is the default here; an explicit
# MUJOCO_GL still wins. Simulation never touches OpenGL either way.
os.environ.setdefault("MUJOCO_GL", "egl")
