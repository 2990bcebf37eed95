"""Computed-torque control, the model-based baseline.

    tau = D^(q) (q_ref'' + Kv e' + Kp e) + b^(q, q')

with D^ and b^ (Coriolis + damping + gravity/springs) from the nominal model. With an
exact model the error obeys e'' + Kv e' + Kp e = 0: it decays exponentially.
Kp [1/s^2], Kv [1/s]: (6,).

Sampled, the force is held over a period T and acts ``delay_periods`` periods late, so it
must cancel the model terms over [t + d T, t + (d + 1) T], not at t. D^ and b^ are
therefore evaluated at the state predicted (with the commanded acceleration a) for the
middle of that hold, h = (d + 1/2) T ahead: q + h q' + h^2 a / 2, q' + h a. Evaluated at
t, the spring and damper forces (stiffness / inertia ~ 1.5e4 1/s^2 on theta3) are a
first-order-in-T error of (T/2) d b/dt that the soft error dynamics (Kp = 400) leave as
an 8.5 % RMS tracking error on theta3 at 500 Hz; at mid-hold it is second order (0.55 %).
T is the update's dt, so the first update (dt = 0) predicts nothing.
"""
from __future__ import annotations

import numpy as np

from contibot_model.dynamics import ContinuumParams, ModelTerms

from .law_base import ControlOutput, ReferenceSample, errors, positive, to_actuators


class CTCLaw:
    name = "ctc"
    adaptation_enabled = True   # the standby switch of adaptive states; this law has none

    def __init__(self, kp=400.0, kv=40.0, model: ContinuumParams | None = None,
                 delay_periods: float = 0.0) -> None:
        self.kp = positive("kp", kp)
        self.kv = positive("kv", kv)
        self.model = model or ContinuumParams()
        if not (np.isfinite(delay_periods) and delay_periods >= 0):
            raise ValueError(f"delay_periods must be >= 0, got {delay_periods}")
        self.delay_periods = float(delay_periods)

    def reset(self) -> None:
        pass

    def update(self, t: float, dt: float, q: np.ndarray, q_dot: np.ndarray,
               ref: ReferenceSample) -> ControlOutput:
        e, e_dot = errors(q, q_dot, ref)
        a_fb = self.kp * e + self.kv * e_dot
        h = (self.delay_periods + 0.5) * dt
        a = ref.q_ref_ddot + a_fb
        model = ModelTerms(q + h * q_dot + 0.5 * h * h * a, q_dot + h * a, self.model)
        tau_pd = model.times(a_fb)
        tau_model = model.times(ref.q_ref_ddot) + model.bias
        tau = tau_pd + tau_model
        return ControlOutput(u=to_actuators(q, tau, self.model), tau=tau, error=e, error_rate=e_dot,
                             tau_pd=tau_pd, tau_model=tau_model)
