"""N plants stepped at once: the same kernel and integrator for every plant.

Compiled (``compiled``) where available: each plant runs its steps in registers, the
plants spread over every core, and plant i gives the floats of the single-plant run
of its parameters. The numpy path (the reference) holds each of the six state
components as an (N,) array, one entry per plant, so that one RK4 step of N plants
costs a few hundred numpy operations whatever N is. The plants may differ in every
physical parameter (``batch_coeffs``); used by benchmarks and robustness sweeps.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from . import compiled
from .dynamics import ContinuumParams, accelerations, batch_coeffs
from .integrators import INTEGRATORS, rk4_step


class BatchPlant:
    """N continuum sections.

    params : one ContinuumParams per plant
    q0, q_dot0 : (N, 6) or (6,) initial states
    dt : physics step [s]
    integrator : name in ``INTEGRATORS``
    """

    def __init__(self, params: Sequence[ContinuumParams], q0, q_dot0, dt: float = 1e-3,
                 integrator: str = "rk4") -> None:
        if not params:
            raise ValueError("BatchPlant needs at least one parameter set")
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0 s, got {dt}")
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {sorted(INTEGRATORS)}, got {integrator!r}")
        self.n = len(params)
        self.coeffs = batch_coeffs(params)
        self.coeff_array = np.ascontiguousarray([p.coeff_array for p in params])     # (N, N_COEFFS)
        self.dt = float(dt)
        self.integrator = integrator
        self._step = INTEGRATORS[integrator]
        self.q0 = np.broadcast_to(np.asarray(q0, dtype=float), (self.n, 6)).copy()
        self.q_dot0 = np.broadcast_to(np.asarray(q_dot0, dtype=float), (self.n, 6)).copy()
        self.reset()

    def reset(self) -> None:
        self._q = self.q0.copy()        # (N, 6), C order: one plant's state is one row
        self._q_dot = self.q_dot0.copy()
        self.steps = 0
        self.t = 0.0

    def advance(self, u: np.ndarray, duration: float) -> None:
        """Integrate ``duration`` seconds with actuator forces u (N, 6) held.

        No fault checks: a plant that diverges carries inf/nan on (see ``state``).
        """
        u = np.ascontiguousarray(u, dtype=float)
        if u.shape != (self.n, 6):
            raise ValueError(f"u must be ({self.n}, 6) actuator forces, got shape {u.shape}")
        n = max(1, round(duration / self.dt))
        fast = compiled.kernels()
        if fast is not None:
            fast.batch_advance(self.integrator, self._q, self._q_dot, u, self.coeff_array, self.dt, n)
        else:
            self._advance_numpy(u, n)
        self.steps += n
        self.t = self.steps * self.dt

    def _advance_numpy(self, u: np.ndarray, n: int) -> None:
        cols = [np.ascontiguousarray(u[:, j]) for j in range(6)]
        c = self.coeffs
        q, q_dot = list(self._q.T.copy()), list(self._q_dot.T.copy())
        # Stacked (6, N) temporaries only while they stay small (about 100 kB): larger
        # ones go through mmap at every operation and cost more than they save.
        if self._step is rk4_step and self.n <= 2048:
            q, q_dot = self._advance_rk4(q, q_dot, cols, n)
        else:
            for _ in range(n):
                q, q_dot = self._step(accelerations, q, q_dot, self.dt, cols, c, None)
        self._q[:] = np.array(q).T
        self._q_dot[:] = np.array(q_dot).T

    def _advance_rk4(self, q, q_dot, cols: list[np.ndarray], n: int):
        """rk4_step on the state stacked as (6, N) arrays: the same arithmetic as the
        list version, in a few whole-array operations instead of six per update."""
        c, dt = self.coeffs, self.dt
        h, s = 0.5 * dt, dt / 6.0
        q, v = np.array(q), np.array(q_dot)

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
        return list(q), list(v)

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """(q, q_dot) as (N, 6) arrays (copies)."""
        return self._q.copy(), self._q_dot.copy()
