"""Computed-torque control, the model-based baseline.

    tau = D^(q) (q_ref'' + Kv e' + Kp e) + b^(q, q')

with D^ and b^ (Coriolis + damping + gravity/springs) from the nominal model. With an
exact model the error obeys e'' + Kv e' + Kp e = 0: it decays exponentially.
Kp [1/s^2], Kv [1/s]: (6,).
"""
from __future__ import annotations

import numpy as np

from contibot_sim.dynamics import ContinuumParams, ModelTerms

from .law_base import ControlOutput, ReferenceSample, errors, positive, to_actuators


class CTCLaw:
    name = "ctc"
    adapting = True   # no adaptive state: nothing to freeze in standby

    def __init__(self, kp=400.0, kv=40.0, model: ContinuumParams | None = None) -> None:
        self.kp = positive("kp", kp)
        self.kv = positive("kv", kv)
        self.model = model or ContinuumParams()

    def reset(self) -> None:
        pass

    def update(self, t: float, dt: float, q: np.ndarray, q_dot: np.ndarray,
               ref: ReferenceSample) -> ControlOutput:
        e, e_dot = errors(q, q_dot, ref)
        model = ModelTerms(q, q_dot, self.model)
        tau_pd = model.times(self.kp * e + self.kv * e_dot)
        tau_model = model.times(ref.q_ref_ddot) + model.bias
        tau = tau_pd + tau_model
        return ControlOutput(u=to_actuators(q, tau, self.model), tau=tau, error=e, error_rate=e_dot,
                             tau_pd=tau_pd, tau_model=tau_model)
