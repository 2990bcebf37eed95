"""Lagrangian dynamics of one continuum section of three modules (docs/model.md section 1).

Coordinates ``q = [s1, s2, s3, theta1, theta2, theta3]`` in [m, m, m, rad, rad, rad];
actuator forces ``u = [F11, F21, F12, F22, F13, F23]`` in N. The equations of motion are

    mass_matrix(q) @ q_ddot + bias_forces(q, q_dot) = force_coefficients(q) @ u + tau_ext

Derivation. The point masses sit at (frame N, unit vectors n1, n2)::

    p1 = (0, s1)
    p2 = (s2 sin a1, s1 + s2 cos a1)                         a1  = theta1
    p3 = p2 + (s3 sin a12, s3 cos a12)                       a12 = theta1 + theta2

With the Jacobians ``J_i = dp_i/dq`` (columns written out in ``equations.kernel``), the kinetic
energy ``T = 1/2 sum m_i |J_i q_dot|^2 + 1/2 sum I_k w_k^2`` (w1 = th1', w2 = th1'+th2',
w3 = th1'+th2'+th3') gives ``D = sum m_i J_i^T J_i + sum I_k W_k^T W_k`` and the
Coriolis/centrifugal vector ``sum m_i J_i^T a_i`` with ``a_i = (dJ_i/dt) q_dot`` the
acceleration of mass i at zero ``q_ddot``. ``G = dP/dq`` is the gradient of gravity
(acting along +n2, ``P_g = -sum m_i g y_i``) and of the actuator springs, whose lengths
change by ``s_i +/- (l/2) theta_i``; the damping force is ``dR/dq_dot`` of the Rayleigh
function with the same lengths. ``Fcoeff`` is the Jacobian of those actuator lengths
transposed, expressed through the module frames (paper eqs. 7-12, 14).

The kernel is written with plain arithmetic so that the same code runs on Python floats
(one plant, fast) and on numpy arrays of shape (N,) (N plants at once, ``batch``).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from . import compiled
from . import equations as eq
from .equations import Coeffs, make_coeffs

# The orders are written down once, in joints; re-exported here.
from .joints import FORCE_NAMES, JOINT_NAMES, NDOF  # noqa: F401


def _triple(name: str, value: Sequence[float]) -> tuple[float, float, float]:
    try:
        values = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected three numbers (modules 1..3), got {value!r}") from None
    if len(values) != 3:
        raise ValueError(f"{name}: expected three numbers (modules 1..3), got {len(values)}")
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"{name}: values must be finite, got {values}")
    return values  # type: ignore[return-value]








@dataclass(frozen=True)
class ContinuumParams:
    """Physical parameters of the three-module section (defaults: docs/model.md table).

    Attributes
    ----------
    m : masses of modules 1..3 [kg], > 0
    I : rod inertias [kg m^2], > 0 (default m_i l^2 / 12)
    k1, k2 : spring constants of actuators 1 and 2 of each module [N/m], >= 0
    c1, c2 : damping of actuators 1 and 2 of each module [N s/m], >= 0
    s0 : rest length of each module [m], > 0
    l : spacing of the two actuators [m], > 0
    g : gravity along +n2 [m/s^2], finite
    """

    m: tuple[float, float, float] = (0.5, 0.35, 0.2)
    I: tuple[float, float, float] | None = None
    k1: tuple[float, float, float] = (500.0, 500.0, 500.0)
    k2: tuple[float, float, float] = (500.0, 500.0, 500.0)
    c1: tuple[float, float, float] = (10.0, 10.0, 10.0)
    c2: tuple[float, float, float] = (10.0, 10.0, 10.0)
    s0: tuple[float, float, float] = (0.25, 0.25, 0.25)
    l: float = 0.1
    g: float = 9.81
    coeffs: Coeffs = field(init=False, repr=False, compare=False)
    coeff_array: np.ndarray = field(init=False, repr=False, compare=False)   # coeffs, for compiled

    def __post_init__(self) -> None:
        try:
            l = float(self.l)
            g = float(self.g)
        except (TypeError, ValueError):
            raise ValueError(f"l and g must be numbers, got l={self.l!r}, g={self.g!r}") from None
        if not (math.isfinite(l) and l > 0.0):
            raise ValueError(f"l: actuator spacing must be finite and > 0 m, got {self.l}")
        if not math.isfinite(g):
            raise ValueError(f"g: gravity must be finite, got {self.g}")
        m = _triple("m", self.m)
        inertia = tuple(mi * l * l / 12.0 for mi in m) if self.I is None else _triple("I", self.I)
        values = {"m": m, "I": inertia}
        for name in ("k1", "k2", "c1", "c2", "s0"):
            values[name] = _triple(name, getattr(self, name))
        for name in ("m", "I", "s0"):
            if min(values[name]) <= 0.0:
                raise ValueError(f"{name}: must be > 0 for every module, got {values[name]}")
        for name in ("k1", "k2", "c1", "c2"):
            if min(values[name]) < 0.0:
                raise ValueError(f"{name}: must be >= 0 for every module, got {values[name]}")
        for name, value in values.items():
            object.__setattr__(self, name, value)
        object.__setattr__(self, "l", l)
        object.__setattr__(self, "g", g)
        object.__setattr__(self, "coeffs", make_coeffs(
            values["m"], values["I"], values["k1"], values["k2"], values["c1"],
            values["c2"], values["s0"], l, g))
        object.__setattr__(self, "coeff_array", np.array(self.coeffs, dtype=float))

    def scaled(self, mass: float = 1.0, spring: float = 1.0, damping: float = 1.0) -> ContinuumParams:
        """A copy with masses (and inertias), springs and dampers multiplied by factors."""
        return ContinuumParams(
            m=tuple(mass * v for v in self.m), I=tuple(mass * v for v in self.I),  # type: ignore[union-attr]
            k1=tuple(spring * v for v in self.k1), k2=tuple(spring * v for v in self.k2),
            c1=tuple(damping * v for v in self.c1), c2=tuple(damping * v for v in self.c2),
            s0=self.s0, l=self.l, g=self.g)

    def as_dict(self) -> dict[str, Any]:
        """The parameters as plain lists and floats (for reports and YAML)."""
        return {f.name: (list(getattr(self, f.name)) if isinstance(getattr(self, f.name), tuple)
                         else getattr(self, f.name)) for f in fields(self) if f.init}








_ZERO6 = [0.0] * 6


def _split(q: Any) -> list[float]:
    return [float(v) for v in q]


def mass_matrix(q: Sequence[float], p: ContinuumParams) -> np.ndarray:
    """Inertia matrix D(q), symmetric positive definite.

    q: (6,) [m, m, m, rad, rad, rad]. Returns (6, 6).
    """
    D, _ = eq.kernel(_split(q), _ZERO6, None, p.coeffs, math.sin, math.cos)
    return np.array(D)


def force_coefficients(q: Sequence[float], p: ContinuumParams) -> np.ndarray:
    """Fcoeff(q): generalized forces per actuator force (paper eqs. 7-12, 14).

    q: (6,). Returns (6, 6): rows in the order of q, columns F11, F21, F12, F22, F13, F23.
    Block triangular with ``[[1, 1], [l/2, -l/2]]`` blocks, so invertible when l > 0.
    """
    _, s2, _, t1, t2, _ = _split(q)
    h = 0.5 * p.l
    c1, c12, c2, st2 = math.cos(t1), math.cos(t1 + t2), math.cos(t2), math.sin(t2)
    return np.array([[1.0, 1.0, c1, c1, c12, c12],
                     [0.0, 0.0, 1.0, 1.0, c2, c2],
                     [0.0, 0.0, 0.0, 0.0, 1.0, 1.0],
                     [h, -h, h, -h, h + s2 * st2, -h + s2 * st2],
                     [0.0, 0.0, h, -h, h, -h],
                     [0.0, 0.0, 0.0, 0.0, h, -h]])


def bias_forces(q: Sequence[float], q_dot: Sequence[float], p: ContinuumParams) -> np.ndarray:
    """Coriolis/centrifugal + damping + gravity/spring forces, (6,) [N, N, N, N m, N m, N m].

    q: (6,) positions, q_dot: (6,) velocities.
    """
    _, rhs = eq.kernel(_split(q), _split(q_dot), None, p.coeffs, math.sin, math.cos)
    return -np.array(rhs)


def forward_dynamics(q: Sequence[float], q_dot: Sequence[float], u: Sequence[float],
                     p: ContinuumParams, tau_ext: Sequence[float] | None = None) -> np.ndarray:
    """Accelerations q_ddot (6,) for state (q, q_dot), actuator forces u and external forces.

    q, q_dot: (6,); u: (6,) [F11, F21, F12, F22, F13, F23] in N;
    tau_ext: (6,) generalized forces added to Fcoeff u, or None.
    Compiled (``compiled``, about 1 us a call) where numba is available, else numpy.
    """
    fast = compiled.kernels()
    if fast is not None:
        return fast.forward_dynamics(q, q_dot, u, p.coeff_array, tau_ext)
    return np.array(accelerations(_split(q), _split(q_dot), _split(u), p.coeffs,
                                  None if tau_ext is None else _split(tau_ext)))


def energy(q: Sequence[float], q_dot: Sequence[float], p: ContinuumParams) -> float:
    """Total energy T + P [J] (gravity along +n2, springs at rest length s0)."""
    s1, s2, s3, t1, t2, t3 = _split(q)
    v = np.asarray(q_dot, dtype=float)
    kinetic = 0.5 * float(v @ mass_matrix(q, p) @ v)
    c = p.coeffs
    y2 = s1 + s2 * math.cos(t1)
    y3 = y2 + s3 * math.cos(t1 + t2)
    potential = -c.g * (c.m1 * s1 + c.m2 * y2 + c.m3 * y3)
    hl = 0.5 * c.l
    for s, t, k1, k2, s0 in ((s1, t1, c.k11, c.k21, c.s01), (s2, t2, c.k12, c.k22, c.s02),
                             (s3, t3, c.k13, c.k23, c.s03)):
        potential += 0.5 * k1 * (s + hl * t - s0) ** 2 + 0.5 * k2 * (s - hl * t - s0) ** 2
    return kinetic + potential


def positions(q: Sequence[float]) -> np.ndarray:
    """Positions of the three masses in frame N, (3, 2) [m]: rows p1, p2, p3, columns n1, n2."""
    s1, s2, s3, t1, t2, _ = _split(q)
    p2 = (s2 * math.sin(t1), s1 + s2 * math.cos(t1))
    p3 = (p2[0] + s3 * math.sin(t1 + t2), p2[1] + s3 * math.cos(t1 + t2))
    return np.array([(0.0, s1), p2, p3])


def rest_state(p: ContinuumParams) -> np.ndarray:
    """Static equilibrium under gravity with no input, straight (theta = 0): q (6,).

    Each spring pair carries the weight hanging below it: (k1i + k2i)(s_i - s0i) = g sum_{j>=i} m_j.
    """
    c = p.coeffs
    below = (c.m1 + c.m2 + c.m3, c.m2 + c.m3, c.m3)
    k = (c.k11 + c.k21, c.k12 + c.k22, c.k13 + c.k23)
    s0 = (c.s01, c.s02, c.s03)
    return np.array([s0[i] + c.g * below[i] / k[i] if k[i] > 0 else s0[i] for i in range(3)]
                    + [0.0, 0.0, 0.0])








def accelerations(q: Sequence[Any], q_dot: Sequence[Any], u: Sequence[Any] | None, c: Coeffs,
                  tau_ext: Sequence[Any] | None = None) -> tuple[Any, ...]:
    """q_ddot as six components: the numpy path's hot path (the reference of ``compiled``).

    Components are floats (one plant, ``c`` from ``ContinuumParams``) or (N,) arrays (N
    plants, ``c`` from ``batch_coeffs``); the same kernel and solver serve both.
    """
    if isinstance(q[0], np.ndarray):
        return eq.accelerations(q, q_dot, u, c, tau_ext, np.sin, np.cos)
    return eq.accelerations(q, q_dot, u, c, tau_ext, math.sin, math.cos)


def batch_coeffs(params: Sequence[ContinuumParams]) -> Coeffs:
    """Stack the parameters of N plants into (N,) arrays for ``accelerations``."""
    return Coeffs(*(np.array(col, dtype=float) for col in zip(*(p.coeffs for p in params))))


# -- model operations on one state (6,) or N states (N, 6), for model-based controllers --

def _columns(x) -> list[Any]:
    a = np.asarray(x, dtype=float)
    return [float(v) for v in a] if a.ndim == 1 else [a[:, j] for j in range(NDOF)]


def _stack(cols: list[Any], like: np.ndarray) -> np.ndarray:
    if np.ndim(like) == 1:
        return np.array([float(c) for c in cols])
    n = like.shape[0]
    return np.stack([np.broadcast_to(c, (n,)) for c in cols], axis=1)


class ModelTerms:
    """D(q) and bias(q, q_dot) of one state (6,) or N states (N, 6), from one kernel call.

    For model-based controllers, which need ``D @ a`` for several a and the bias once:
    ``terms.times(a)`` is D(q) @ a, ``terms.bias`` the bias forces, both shaped like q.
    """

    def __init__(self, q, q_dot, p: ContinuumParams) -> None:
        self._like = np.asarray(q, dtype=float)
        qc = _columns(q)
        trig = (np.sin, np.cos) if isinstance(qc[0], np.ndarray) else (math.sin, math.cos)
        self._D, rhs = eq.kernel(qc, _columns(q_dot), None, p.coeffs, *trig)
        self.bias = -_stack(rhs, self._like)

    def times(self, a) -> np.ndarray:
        return _stack(list(eq.times(self._D, _columns(a))), self._like)






def actuator_forces(q, tau, l: float) -> np.ndarray:
    """u = force_coefficients(q)^-1 tau in closed form, for (6,) or (N, 6).

    Fcoeff is block triangular: with p_i = F1i + F2i and n_i = F1i - F2i the rows read
    p3 = tau_s3, p2 = tau_s2 - cos(th2) p3, p1 = tau_s1 - cos(th1) p2 - cos(th1+th2) p3,
    (l/2) n3 = tau_th3, (l/2)(n2 + n3) = tau_th2, (l/2)(n1 + n2 + n3) + s2 sin(th2) p3 = tau_th1.
    """
    qc, tc = _columns(q), _columns(tau)
    trig = (np.sin, np.cos) if isinstance(qc[0], np.ndarray) else (math.sin, math.cos)
    return _stack(list(eq.actuator_forces(qc, tc, l, *trig)), np.asarray(q))
