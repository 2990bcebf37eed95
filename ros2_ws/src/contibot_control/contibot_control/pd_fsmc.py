"""PD + fuzzy sliding-mode compensator, the paper's proposal (eqs. 58-92, Fig. 5).

Three parts in parallel, with S = e' + lambda e:

    tau_PD      = Kp e + Kv e'
    tau_fuzzy   = f(S),  f_j(S_j) = theta_j^T zeta(S_j),  theta_j' = gamma_j S_j zeta(S_j)
    tau_sliding = D^(q) [ K sat(S / phi) + u_st ]
    u_st        = k1 |S|^(1/2) sgn(S) + v,   v' = k2 sgn(S)      only while |S_j| < dead_zone_j
    tau         = tau_PD + tau_fuzzy + tau_sliding

One coherent reading of the paper, which writes S as e' + e, e' + 2e and lambda(e + e'):
S = e' + lambda e with lambda a parameter, the same surface as the SMC. The fuzzy part
carries the nonlinear terms that PD cannot reject (gravity, springs, coupling) and adapts
online; it is in force units per coordinate. The sliding part is scaled by the nominal
inertia D^ for the reason given in ``smc``. Super-twisting signs: with e = q_ref - q, a
positive tau makes S' negative, so the textbook law ``-k1 |S|^(1/2) sgn(S) + v,
v' = -k2 sgn(S)`` (written for S' = +u) appears here with both signs flipped; v is frozen
outside the dead zone (no windup) and converges in finite time inside it.
"""
from __future__ import annotations

import numpy as np

from contibot_model.dynamics import ContinuumParams, ModelTerms

from .fuzzy import FuzzyBank, Shape
from .law_base import ControlOutput, ReferenceSample, errors, non_negative, positive, to_actuators
from .pd import DEFAULT_KP, DEFAULT_KV

# Calibrated (scripts/calibrate.sh, config/calibrated.yaml; a test keeps them equal).
DEFAULT_LAMBDA = [7.071] * 6
DEFAULT_GAMMA = [3818.7, 3818.7, 3818.7, 38.187, 12.729, 3.8187]
DEFAULT_SPAN = [0.6864, 1.284, 2.654, 1.412, 2.287, 33.23]
DEFAULT_THETA_MAX = [100.0, 100.0, 100.0, 10.0, 5.0, 2.0]


class PDFSMCLaw:
    name = "pd_fsmc"

    def __init__(self, kp=DEFAULT_KP, kv=DEFAULT_KV, lam=DEFAULT_LAMBDA, gamma=DEFAULT_GAMMA,
                 span=DEFAULT_SPAN, n_rules: int = 5, shape: str = "gaussian",
                 theta_max=DEFAULT_THETA_MAX, k=5.0, phi=0.5, k1=2.0, k2=20.0,
                 dead_zone=0.05, model: ContinuumParams | None = None,
                 batch: int | None = None) -> None:
        # batch: N states at once; lambda, gamma and span may then be (N, 6), one row per
        # plant (a batched calibration or sensitivity study), the other gains are shared.
        self.kp = positive("kp", kp)
        self.kv = non_negative("kv", kv)
        self.lam = positive("lambda", lam, rows=batch)
        self.k = non_negative("k", k)
        self.phi = positive("phi", phi)
        self.k1 = non_negative("k1", k1)
        self.k2 = non_negative("k2", k2)
        self.dead_zone = non_negative("dead_zone", dead_zone)
        self.fuzzy = FuzzyBank(positive("span", span, rows=batch), n_rules, Shape(shape),
                               non_negative("gamma", gamma, rows=batch),
                               positive("theta_max", theta_max), batch=batch)
        self.model = model or ContinuumParams()
        self.v = np.zeros(6 if batch is None else (batch, 6))   # super-twisting integrals
        # Anti-windup for a standby controller: while another law drives the robot the
        # error is not this law's doing, so its adaptive states must not integrate it.
        self.adaptation_enabled = True

    def reset(self) -> None:
        self.fuzzy.reset()
        self.v[:] = 0.0

    def update(self, t: float, dt: float, q: np.ndarray, q_dot: np.ndarray,
               ref: ReferenceSample) -> ControlOutput:
        e, e_dot = errors(q, q_dot, ref)
        S = e_dot + self.lam * e
        tau_pd = self.kp * e + self.kv * e_dot
        tau_fuzzy, zeta = self.fuzzy.output(S)
        inside = np.abs(S) < self.dead_zone
        sgn = np.sign(S)
        u_st = np.where(inside, self.k1 * np.sqrt(np.abs(S)) * sgn + self.v, 0.0)
        tau_sliding = ModelTerms(q, q_dot, self.model).times(self.k * np.clip(S / self.phi, -1.0, 1.0) + u_st)
        tau = tau_pd + tau_fuzzy + tau_sliding
        # Update the adaptive states after using them: the output depends on the past only.
        if self.adaptation_enabled:
            self.fuzzy.adapt(S, zeta, dt)
            self.v = np.where(inside, self.v + self.k2 * sgn * dt, self.v)
        return ControlOutput(u=to_actuators(q, tau, self.model), tau=tau, error=e, error_rate=e_dot,
                             tau_pd=tau_pd, tau_fuzzy=tau_fuzzy, tau_sliding=tau_sliding, surface=S)
