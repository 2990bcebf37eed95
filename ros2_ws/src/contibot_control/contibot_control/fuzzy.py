"""Adaptive SISO fuzzy systems, one per coordinate (paper eqs. 58-84).

For input x (the sliding surface S_j of coordinate j) and M membership functions mu_m:

    zeta_m(x) = mu_m(x) / sum_k mu_k(x)        normalised firing strengths (eq. 62/80)
    f(x)      = theta^T zeta(x)                 centre-average defuzzification
    theta'    = gamma x zeta(x)                 adaptation law (eq. 84)

``theta`` is kept within +/- theta_max by projection, so that a long disturbance cannot
wind the weights up without bound. Membership functions span [-span, span] evenly;
Gaussian (width = spacing) or triangular (feet at the neighbouring centres, shoulders
beyond the outer ones so that every input fires).
All arrays are (n, M) for n parallel systems (n = 6 coordinates), or (B, n, M) for B
such banks side by side (``batch=B``, one per plant of a batched sweep).
"""
from __future__ import annotations

from enum import Enum

import numpy as np


class Shape(str, Enum):
    GAUSSIAN = "gaussian"
    TRIANGULAR = "triangular"


class FuzzyBank:
    """n independent adaptive SISO fuzzy systems with M rules each.

    Parameters
    ----------
    span : (n,) half-width of each input's universe (> 0); with ``batch``, (B, n) gives
        each bank its own
    n_rules : M >= 2
    shape : membership function shape
    gamma : (n,) adaptation gains (>= 0); with ``batch``, also (B, n)
    theta_max : (n,) bound of each consequent (> 0)
    batch : None, or B for B independent banks (inputs (B, n))
    """

    def __init__(self, span: np.ndarray, n_rules: int = 7, shape: Shape | str = Shape.GAUSSIAN,
                 gamma: np.ndarray | float = 0.0, theta_max: np.ndarray | float = np.inf,
                 batch: int | None = None) -> None:
        span = np.asarray(span, dtype=float)
        if span.ndim != 2 or batch is None:
            span = span.reshape(-1)
        if n_rules < 2:
            raise ValueError(f"n_rules must be >= 2, got {n_rules}")
        if np.any(~np.isfinite(span)) or np.any(span <= 0):
            raise ValueError(f"span must be finite and > 0, got {span.tolist()}")
        self.shape = Shape(shape)
        self.n = span.shape[-1]
        unit = np.linspace(-1.0, 1.0, n_rules)
        self.centers = span[..., None] * unit                  # (n, M), or (B, n, M)
        self.spacing = span * 2.0 / (n_rules - 1)              # (n,), or (B, n)
        gamma = np.asarray(gamma, dtype=float)
        self.gamma = (gamma.copy() if gamma.ndim == 2 and batch is not None
                      else np.broadcast_to(gamma, (self.n,)).copy())
        self.theta_max = np.broadcast_to(np.asarray(theta_max, dtype=float), (self.n,)).copy()
        self.theta = np.zeros((self.n, n_rules) if batch is None else (batch, self.n, n_rules))

    def reset(self) -> None:
        self.theta[:] = 0.0

    def memberships(self, x: np.ndarray) -> np.ndarray:
        """mu_m(x_j): (..., n, M), each in [0, 1]."""
        d = (np.asarray(x, dtype=float)[..., None] - self.centers) / self.spacing[..., None]
        if self.shape is Shape.GAUSSIAN:
            return np.exp(-0.5 * d * d)
        mu = np.clip(1.0 - np.abs(d), 0.0, 1.0)
        # Shoulders: the outer sets stay fully on beyond their centres.
        mu[..., 0] = np.where(d[..., 0] < 0, 1.0, mu[..., 0])
        mu[..., -1] = np.where(d[..., -1] > 0, 1.0, mu[..., -1])
        return mu

    def firing(self, x: np.ndarray) -> np.ndarray:
        """Normalised firing strengths zeta(x): (n, M), rows summing to 1.

        Gaussian sets are normalised relative to the strongest one (exp(-d^2/2 + max d^2/2)):
        the same values, but an input far beyond the universe, where every exp(-d^2/2)
        underflows to 0, fires the nearest (outer) rule instead of giving 0/0.
        """
        if self.shape is Shape.GAUSSIAN:
            d = (np.asarray(x, dtype=float)[..., None] - self.centers) / self.spacing[..., None]
            log_mu = -0.5 * d * d
            mu = np.exp(log_mu - log_mu.max(axis=-1, keepdims=True))
        else:
            mu = self.memberships(x)
        return mu / mu.sum(axis=-1, keepdims=True)

    def output(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(f(x), zeta(x)): f (n,) = row-wise theta . zeta."""
        zeta = self.firing(x)
        return np.einsum("...nm,...nm->...n", self.theta, zeta), zeta

    def adapt(self, x: np.ndarray, zeta: np.ndarray, dt: float) -> None:
        """One Euler step of theta' = gamma x zeta, projected onto |theta| <= theta_max."""
        self.theta += (self.gamma * np.asarray(x, dtype=float) * dt)[..., None] * zeta
        np.clip(self.theta, -self.theta_max[:, None], self.theta_max[:, None], out=self.theta)
