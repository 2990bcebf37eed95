"""Seeing the arm: ROS-free arm geometry, arm_markers node, Foxglove bridge with a browser
control panel, and animations from bags."""
