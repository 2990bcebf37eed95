"""Sliding mode control (paper eqs. 22-42) with a boundary layer.

    S       = e' + lambda e
    tau_eq  = D^(q) (q_ref'' + lambda e') + b^(q, q')          (nominal model)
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

from contibot_model.dynamics import ContinuumParams, ModelTerms

from .law_base import ControlOutput, ReferenceSample, errors, non_negative, positive, to_actuators

# Calibrated (scripts/calibrate.sh, config/calibrated.yaml; a test keeps them equal): K from
# the disturbance and model-error bounds, phi = 2 K T (K T / phi = 0.5 at T = 2 ms).
DEFAULT_LAMBDA = [7.071] * 6
DEFAULT_K = [22.53, 18.53, 94.88, 39.19, 71.77, 4943.0]
DEFAULT_PHI = [0.09012, 0.07412, 0.3795, 0.1568, 0.2871, 19.77]


def sat(x: np.ndarray) -> np.ndarray:
    return np.clip(x, -1.0, 1.0)


def boundary_layer_ratio(k, phi, period: float) -> np.ndarray:
    """K T / phi per coordinate. Inside the layer the switching term is a gain K / phi on S;
    sampled every T it overshoots the surface (the discrete layer chatters by itself) once
    K T / phi > 1, so a gain set should keep every ratio <= 1 (phi >= K T)."""
    return np.asarray(k, dtype=float) * period / np.asarray(phi, dtype=float)


class SMCLaw:
    name = "smc"
    adaptation_enabled = True   # the standby switch of adaptive states; this law has none

    def __init__(self, lam=DEFAULT_LAMBDA, k=DEFAULT_K, phi=DEFAULT_PHI,
                 model: ContinuumParams | None = None) -> None:
        self.lam = positive("lambda", lam)
        self.k = non_negative("k", k)
        self.phi = positive("phi", phi)
        self.model = model or ContinuumParams()

    def reset(self) -> None:
        pass

    def update(self, t: float, dt: float, q: np.ndarray, q_dot: np.ndarray,
               ref: ReferenceSample) -> ControlOutput:
        e, e_dot = errors(q, q_dot, ref)
        S = e_dot + self.lam * e
        model = ModelTerms(q, q_dot, self.model)
        tau_model = model.times(ref.q_ref_ddot + self.lam * e_dot) + model.bias
        tau_sw = model.times(self.k * sat(S / self.phi))
        tau = tau_model + tau_sw
        return ControlOutput(u=to_actuators(q, tau, self.model), tau=tau, error=e, error_rate=e_dot,
                             tau_model=tau_model, tau_sliding=tau_sw, surface=S)
