"""N plants stepped at once: the same kernel and integrator on (N,) arrays.

Each of the six state components is an (N,) array, one entry per plant, so one RK4 step
of N plants costs a few hundred numpy operations whatever N is. The plants may differ in
every physical parameter (``batch_coeffs``); used by benchmarks and robustness sweeps.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from .dynamics import ContinuumParams, accelerations, batch_coeffs
from .integrators import INTEGRATORS, rk4_step


class BatchPlant:
    """N continuum sections, state ``q``/``qd`` as lists of six (N,) arrays.

    params : one ContinuumParams per plant
    q0, qd0 : (N, 6) or (6,) initial states
    dt : physics step [s]
    """

    def __init__(self, params: Sequence[ContinuumParams], q0, qd0, dt: float = 1e-3,
                 integrator: str = "rk4") -> None:
        if not params:
            raise ValueError("BatchPlant needs at least one parameter set")
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0 s, got {dt}")
        self.n = len(params)
        self.coeffs = batch_coeffs(params)
        self.dt = float(dt)
        self._step = INTEGRATORS[integrator]
        self.q0 = np.broadcast_to(np.asarray(q0, dtype=float), (self.n, 6)).copy()
        self.qd0 = np.broadcast_to(np.asarray(qd0, dtype=float), (self.n, 6)).copy()
        self.reset()

    def reset(self) -> None:
        self.q = [self.q0[:, j].copy() for j in range(6)]
        self.qd = [self.qd0[:, j].copy() for j in range(6)]
        self.steps = 0
        self.t = 0.0

    def advance(self, u: np.ndarray, duration: float) -> None:
        """Integrate ``duration`` seconds with actuator forces u (N, 6) held."""
        cols = [np.ascontiguousarray(u[:, j]) for j in range(6)]
        c = self.coeffs
        n = max(1, round(duration / self.dt))
        # Stacked (6, N) temporaries only while they stay small (about 100 kB): larger
        # ones go through mmap at every operation and cost more than they save.
        if self._step is rk4_step and self.n <= 2048:
            self._advance_rk4(cols, n)
            return
        for _ in range(n):
            self.q, self.qd = self._step(lambda a, b: accelerations(a, b, cols, c), self.q, self.qd, self.dt)
            self.steps += 1
            self.t = self.steps * self.dt

    def _advance_rk4(self, cols: list[np.ndarray], n: int) -> None:
        """rk4_step on the state stacked as (6, N) arrays: the same arithmetic as the
        list version, in a few whole-array operations instead of six per update."""
        c, dt = self.coeffs, self.dt
        h, s = 0.5 * dt, dt / 6.0
        q, v = np.array(self.q), np.array(self.qd)

        def accel(x, y):
            return np.array(accelerations(list(x), list(y), cols, c))

        for _ in range(n):
            a1 = accel(q, v)
            v2 = v + h * a1
            a2 = accel(q + h * v, v2)
            v3 = v + h * a2
            a3 = accel(q + h * v2, v3)
            v4 = v + dt * a3
            a4 = accel(q + dt * v3, v4)
            q = q + s * (v + 2.0 * v2 + 2.0 * v3 + v4)
            v = v + s * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            self.steps += 1
            self.t = self.steps * dt
        self.q, self.qd = list(q), list(v)

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """(q, qd) as (N, 6) arrays."""
        return np.stack(self.q, axis=1), np.stack(self.qd, axis=1)
