"""PD control (paper eq. 19), model free:  tau = Kp e + Kv e'.

Kp, Kv: (6,) diagonal gains [N/m, N/m, N/m, N m/rad, ...] and [N s/m, ..., N m s/rad].
Only the geometry (actuator spacing l) is used, to map tau to actuator forces.
"""
from __future__ import annotations

import numpy as np

from contibot_model.dynamics import ContinuumParams

from .law_base import ControlOutput, ReferenceSample, errors, non_negative, positive, to_actuators

# Per coordinate s1 s2 s3 theta1 theta2 theta3, calibrated (scripts/calibrate.sh,
# config/calibrated.yaml; a test keeps them equal) so that every coordinate's start-up
# overshoot is the paper's 7.8 % on the default loop (500 Hz, one period of actuation
# delay: a ros2_control loop); the angle gains follow the inertias, which span three
# orders of magnitude (theta3 is driven on I3 = m3 l^2 / 12 alone).
DEFAULT_KP = [3000.0, 3000.0, 7324.22, 30.0, 10.0, 14.3051]
DEFAULT_KV = [49.846, 13.9353, 19.016, 1.3005, 0.227684, 0.0366156]


class PDLaw:
    name = "pd"
    adaptation_enabled = True   # the standby switch of adaptive states; this law has none

    def __init__(self, kp=DEFAULT_KP, kv=DEFAULT_KV, geometry: ContinuumParams | None = None) -> None:
        self.kp = positive("kp", kp)
        self.kv = non_negative("kv", kv)
        self.geometry = geometry or ContinuumParams()

    def reset(self) -> None:
        pass

    def update(self, t: float, dt: float, q: np.ndarray, q_dot: np.ndarray,
               ref: ReferenceSample) -> ControlOutput:
        e, e_dot = errors(q, q_dot, ref)
        tau = self.kp * e + self.kv * e_dot
        return ControlOutput(u=to_actuators(q, tau, self.geometry), tau=tau, error=e,
                             error_rate=e_dot, tau_pd=tau)
