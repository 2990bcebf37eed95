"""The order of the generalized coordinates and of the actuator forces, written down once.

Coordinates ``q = [s1, s2, s3, theta1, theta2, theta3]`` in [m, m, m, rad, rad, rad]
(module lengths, then bending angles; docs/model.md section 1); actuator forces
``u = [F11, F21, F12, F22, F13, F23]`` in N (actuator 1 and 2 of module 1, then 2, then 3).
ROS-free: imported by the physics core and by the message conversions alike.
"""
from __future__ import annotations

JOINT_NAMES: tuple[str, ...] = ("s1", "s2", "s3", "theta1", "theta2", "theta3")
FORCE_NAMES: tuple[str, ...] = ("F11", "F21", "F12", "F22", "F13", "F23")
NDOF = 6
