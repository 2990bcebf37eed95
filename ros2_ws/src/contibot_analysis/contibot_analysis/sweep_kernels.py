"""The sweep's control laws compiled (numba): PD, SMC and PD+FSMC on N plants at once.

The laws of ``contibot_control`` are written on (N, 6) arrays with numpy; here each
plant's update is one compiled function, run for the N plants on every core. What the
laws share with the model is the model's own code, compiled as it is
(``equations.kernel`` for D^ and b^, ``equations.times`` for D^ a,
``equations.actuator_forces`` for Fcoeff^-1 tau). The laws' own few lines (errors,
surface, fuzzy system, super-twisting) are written again per plant, in the numpy laws'
order of operations, and the tests hold them to the numpy laws (1e-12) period after
period, adaptation included. The parameters are read from the numpy law that
``registry.build`` makes, so that both run the same gains.

``BatchLaw.make`` gives a compiled law where numba is available
(``contibot_model.compiled``), else None: the sweep then runs the numpy law.
"""
from __future__ import annotations

import math
import threading
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from contibot_control import registry
from contibot_control.fuzzy import Shape
from contibot_control.law_base import ReferenceSample
from contibot_model import compiled, equations
from contibot_model.equations import N_COEFFS

LAW_IDS = {"pd": 0, "smc": 1, "pd_fsmc": 2}
# rows of a plant's gains G[i] (10, 6)
KP, KV, LAM, GAMMA, THETA_MAX, K, PHI, K1, K2, DEAD_ZONE = range(10)
# rows of a plant's scratch W[i] (6, 6)
_E, _E_DOT, _S, _A, _B, _TAU = range(6)

to_fixed_tuple: Any = None      # numba's, set when the kernel is built
prange = range
_kernel_lock = threading.Lock()
_step: Any = None               # the compiled entry point, built on first use


def _sign(x):
    """np.sign (nan stays nan)."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return x


def _clip(x, lo, hi):
    """np.clip for one value."""
    if x < lo:
        return lo
    if x > hi:
        return hi
    return x


def _fuzzy(i, j, S, TH, centers, spacing, gaussian, Z):
    """The fuzzy system of coordinate j of plant i at input S: f = theta . zeta, with the
    normalised firing strengths zeta left in Z[i] (``FuzzyBank.output``: Gaussian sets
    relative to the strongest, exp(-d^2/2 + max d^2/2))."""
    M = centers.shape[2]
    if gaussian:
        top = -math.inf
        for m in range(M):
            d = (S - centers[i, j, m]) / spacing[i, j]
            Z[i, m] = -0.5 * d * d
            top = max(top, Z[i, m])
        for m in range(M):
            Z[i, m] = math.exp(Z[i, m] - top)
    else:
        for m in range(M):
            d = (S - centers[i, j, m]) / spacing[i, j]
            Z[i, m] = _clip(1.0 - abs(d), 0.0, 1.0)
        # shoulders: the outer sets stay on beyond their centres
        if (S - centers[i, j, 0]) / spacing[i, j] < 0.0:
            Z[i, 0] = 1.0
        if (S - centers[i, j, M - 1]) / spacing[i, j] > 0.0:
            Z[i, M - 1] = 1.0
    total = 0.0
    for m in range(M):
        total += Z[i, m]
    f = 0.0
    for m in range(M):
        Z[i, m] = Z[i, m] / total
        f += TH[i, j, m] * Z[i, m]
    return f


def _law_plant(law, i, Q, Q_DOT, R, GG, cm, l, dt, adaptation_enabled, TH, V, centers, spacing, gaussian, W, Z, U):
    """One law's update for plant i: forces U[i]; adaptive states TH[i], V[i] updated."""
    q = to_fixed_tuple(Q[i], 6)
    q_dot = to_fixed_tuple(Q_DOT[i], 6)
    w = W[i]
    G = GG[i]
    for j in range(6):
        e = R[0, j] - q[j]
        e_dot = R[1, j] - q_dot[j]
        w[_E, j] = e
        w[_E_DOT, j] = e_dot
        w[_S, j] = e_dot + G[LAM, j] * e
    if law == 0:                                        # PD: tau = Kp e + Kv e'
        for j in range(6):
            w[_TAU, j] = G[KP, j] * w[_E, j] + G[KV, j] * w[_E_DOT, j]
    else:
        D, rhs = equations.kernel(q, q_dot, None, to_fixed_tuple(cm, N_COEFFS), math.sin, math.cos)
        if law == 1:                                    # SMC
            for j in range(6):
                w[_A, j] = R[2, j] + G[LAM, j] * w[_E_DOT, j]
                w[_B, j] = G[K, j] * _clip(w[_S, j] / G[PHI, j], -1.0, 1.0)
            model = equations.times(D, to_fixed_tuple(w[_A], 6))
            switching = equations.times(D, to_fixed_tuple(w[_B], 6))
            for j in range(6):
                w[_TAU, j] = (model[j] + -rhs[j]) + switching[j]
        else:                                           # PD + FSMC
            for j in range(6):
                S = w[_S, j]
                f = _fuzzy(i, j, S, TH, centers, spacing, gaussian, Z)
                inside = abs(S) < G[DEAD_ZONE, j]
                sgn = _sign(S)
                u_st = 0.0
                if inside:
                    u_st = G[K1, j] * math.sqrt(abs(S)) * sgn + V[i, j]
                w[_B, j] = G[K, j] * _clip(S / G[PHI, j], -1.0, 1.0) + u_st
                w[_A, j] = G[KP, j] * w[_E, j] + G[KV, j] * w[_E_DOT, j] + f
                if adaptation_enabled:                            # after their use: the output depends on the past
                    step = G[GAMMA, j] * S * dt
                    for m in range(centers.shape[2]):
                        TH[i, j, m] = _clip(TH[i, j, m] + step * Z[i, m], -G[THETA_MAX, j], G[THETA_MAX, j])
                    if inside:
                        V[i, j] = V[i, j] + G[K2, j] * sgn * dt
            sliding = equations.times(D, to_fixed_tuple(w[_B], 6))
            for j in range(6):
                w[_TAU, j] = w[_A, j] + sliding[j]
    u = equations.actuator_forces(q, to_fixed_tuple(w[_TAU], 6), l, math.sin, math.cos)
    for j in range(6):
        U[i, j] = u[j]


def _laws_step(law, Q, Q_DOT, R, GG, cm, l, dt, adaptation_enabled, TH, V, centers, spacing, gaussian, W, Z, U):
    for i in prange(Q.shape[0]):
        _law_plant(law, i, Q, Q_DOT, R, GG, cm, l, dt, adaptation_enabled, TH, V, centers, spacing, gaussian, W, Z, U)


def _compiled_step():
    """The compiled entry point (numba loaded by ``contibot_model.compiled``), or None."""
    global _step, to_fixed_tuple, prange
    if _step is not None or compiled.kernels() is None:
        return _step
    with _kernel_lock:
        if _step is None:
            import numba
            from numba.extending import register_jitable
            from numba.np.unsafe.ndarray import to_fixed_tuple as fixed
            to_fixed_tuple, prange = fixed, numba.prange
            for func in (_sign, _clip, _fuzzy):
                register_jitable(inline="always")(func)
            # a function of its own: a large body inside the parallel loop takes numba
            # minutes to compile
            register_jitable(_law_plant)
            _step = compiled.cached(numba.njit(parallel=True, cache=True, error_model="numpy", nogil=True)(
                _laws_step), sources=[Path(__file__)])
    return _step


class BatchOutput(NamedTuple):
    """What the batched loop reads of a law's output: the actuator forces (N, 6)."""

    u: np.ndarray


class BatchLaw:
    """A law of ``registry.build`` on N plants, compiled, in its place: ``reset`` and
    ``update(t, dt, q, q_dot, ref)`` as every ``ControlLaw`` (the output carries u only).

    The numpy law built with the same values gives the parameters (``numpy_law``), the
    per-plant ones (lambda, gamma, span of PD+FSMC) included.
    """

    def __init__(self, name: str, values: dict, n: int, step) -> None:
        if name not in LAW_IDS:
            raise ValueError(f"no compiled law {name!r}; compiled: {sorted(LAW_IDS)}")
        self.name, self.n, self._run = name, n, step
        self.numpy_law = law = registry.build(name, values, batch=n)
        G = np.zeros((n, 10, 6))
        for row, attr in ((KP, "kp"), (KV, "kv"), (LAM, "lam"), (K, "k"), (PHI, "phi"), (K1, "k1"),
                          (K2, "k2"), (DEAD_ZONE, "dead_zone")):
            if hasattr(law, attr):
                G[:, row] = getattr(law, attr)          # (6,) shared, or (N, 6) per plant
        fuzzy = getattr(law, "fuzzy", None)
        if fuzzy is not None:
            G[:, GAMMA], G[:, THETA_MAX] = fuzzy.gamma, fuzzy.theta_max
            m = fuzzy.centers.shape[-1]
            self.centers = np.ascontiguousarray(np.broadcast_to(fuzzy.centers, (n, 6, m)))
            self.spacing = np.ascontiguousarray(np.broadcast_to(fuzzy.spacing, (n, 6)))
            self.gaussian = fuzzy.shape is Shape.GAUSSIAN
        else:
            self.centers, self.spacing, self.gaussian = np.zeros((n, 6, 2)), np.ones((n, 6)), True
        self.G = G
        model = getattr(law, "model", None) or law.geometry
        self.cm, self.l = model.coeff_array, float(model.l)
        self.theta = np.zeros((n, 6, self.centers.shape[2]))
        self.v = np.zeros((n, 6))
        self._w = np.zeros((n, 6, 6))
        self._z = np.zeros((n, self.centers.shape[2]))
        self.adaptation_enabled = True

    @classmethod
    def make(cls, name: str, values: dict, n: int) -> BatchLaw | None:
        """The compiled law, or None where numba is unavailable (use ``registry.build``)."""
        step = _compiled_step() if name in LAW_IDS else None
        return None if step is None else cls(name, values, n, step)

    def reset(self) -> None:
        self.theta[:] = 0.0
        self.v[:] = 0.0

    def update(self, t: float, dt: float, q: np.ndarray, q_dot: np.ndarray, ref: ReferenceSample) -> BatchOutput:
        """Forces u (N, 6) for states q, q_dot (N, 6) and the reference sample shared by all."""
        u = np.empty((self.n, 6))
        self._run(LAW_IDS[self.name], np.ascontiguousarray(q, dtype=float), np.ascontiguousarray(q_dot, dtype=float),
                  np.array([ref.q_ref, ref.q_ref_dot, ref.q_ref_ddot], dtype=float), self.G, self.cm, self.l, float(dt),
                  self.adaptation_enabled, self.theta, self.v, self.centers, self.spacing, self.gaussian, self._w,
                  self._z, u)
        return BatchOutput(u)


def warm() -> float:
    """Compile the laws' kernel into its cache (``scripts/build.sh``); returns seconds."""
    import time

    from contibot_model.dynamics import ContinuumParams, rest_state
    t0 = time.perf_counter()
    q = np.tile(rest_state(ContinuumParams()), (2, 1))
    ref = ReferenceSample(q[0], np.zeros(6), np.zeros(6))
    for name in LAW_IDS:
        law = BatchLaw.make(name, registry.defaults(name), 2)
        if law is None:
            return 0.0
        law.update(0.0, 0.002, q, np.zeros((2, 6)), ref)
    return time.perf_counter() - t0


if __name__ == "__main__":
    seconds = warm()
    print(f"contibot: compiled sweep laws {f'ready in {seconds:.1f} s' if compiled.enabled() else 'off'}")
