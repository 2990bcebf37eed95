"""Sliding mode control (paper eqs. 22-42) with a boundary layer.

    S       = e' + lambda e
    tau_eq  = D^(q) (q_d'' + lambda e') + b^(q, q')          (nominal model)
    tau_sw  = D^(q) K sat(S / phi)
    tau     = tau_eq + tau_sw

Departure from the paper: the switching term is premultiplied by D^, i.e. K is an
acceleration [m/s^2, rad/s^2]. The inertias of the six coordinates span three orders of
magnitude (theta3 moves I3 = m3 l^2/12 only), so one K in force units either chatters
theta3 into instability or does nothing for s1; scaled by D^ one K serves all six and
the reaching condition S S' <= -eta |S| holds with eta = K - |model error|.
``phi -> 0`` recovers sgn(S) and its chattering; phi is a parameter for that comparison.
"""
from __future__ import annotations

import numpy as np

from contibot_sim.dynamics import ContinuumParams, ModelTerms

from .law import ControlOutput, ReferenceSample, errors, positive, to_actuators


def sat(x: np.ndarray) -> np.ndarray:
    return np.clip(x, -1.0, 1.0)


class SMCLaw:
    name = "smc"
    adapting = True   # no adaptive state: nothing to freeze in standby

    def __init__(self, lam=20.0, k=20.0, phi=0.05, model: ContinuumParams | None = None) -> None:
        self.lam = positive("lambda", lam)
        self.k = positive("k", k, allow_zero=True)
        self.phi = positive("phi", phi)
        self.model = model or ContinuumParams()

    def reset(self) -> None:
        pass

    def update(self, t: float, dt: float, q: np.ndarray, qd: np.ndarray,
               ref: ReferenceSample) -> ControlOutput:
        e, ed = errors(q, qd, ref)
        S = ed + self.lam * e
        model = ModelTerms(q, qd, self.model)
        tau_model = model.times(ref.qdd + self.lam * ed) + model.bias
        tau_sw = model.times(self.k * sat(S / self.phi))
        tau = tau_model + tau_sw
        return ControlOutput(u=to_actuators(q, tau, self.model), tau=tau, error=e, error_rate=ed,
                             tau_model=tau_model, tau_sliding=tau_sw, surface=S)
