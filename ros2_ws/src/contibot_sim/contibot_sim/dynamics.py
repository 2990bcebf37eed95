"""Lagrangian dynamics of one continuum section of three modules (docs/model.md section 1).

Coordinates ``q = [s1, s2, s3, theta1, theta2, theta3]`` in [m, m, m, rad, rad, rad];
actuator forces ``u = [F11, F21, F12, F22, F13, F23]`` in N. The equations of motion are

    mass_matrix(q) @ q_ddot + bias_forces(q, q_dot) = force_coefficients(q) @ u + tau_ext

Derivation. The point masses sit at (frame N, unit vectors n1, n2)::

    p1 = (0, s1)
    p2 = (s2 sin a1, s1 + s2 cos a1)                         a1  = theta1
    p3 = p2 + (s3 sin a12, s3 cos a12)                       a12 = theta1 + theta2

With the Jacobians ``J_i = dp_i/dq`` (columns written out in ``_kernel``), the kinetic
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
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields
from typing import Any, NamedTuple

import numpy as np

# The orders are written down once, in contibot_common.joints; re-exported here.
from contibot_common.joints import FORCE_NAMES, JOINT_NAMES, NDOF  # noqa: F401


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


class _Coeffs(NamedTuple):
    """Flat scalar (or (N,) array) view of the parameters, as the kernel reads them."""

    m1: Any
    m2: Any
    m3: Any
    I1: Any
    I2: Any
    I3: Any
    k11: Any
    k12: Any
    k13: Any
    k21: Any
    k22: Any
    k23: Any
    c11: Any
    c12: Any
    c13: Any
    c21: Any
    c22: Any
    c23: Any
    s01: Any
    s02: Any
    s03: Any
    l: Any
    g: Any
    # derived once per parameter set (the kernel would recompute them at every call)
    hl: Any     # l / 2
    m23: Any    # m2 + m3
    mtot: Any   # m1 + m2 + m3
    i23: Any    # I2 + I3
    i123: Any   # I1 + I2 + I3
    gy2: Any    # m2 g
    gy3: Any    # m3 g
    gy23: Any   # (m2 + m3) g
    gtot: Any   # (m1 + m2 + m3) g


N_COEFFS = len(_Coeffs._fields)   # the length of a plant's coefficient array (the compiled kernels')


def _make_coeffs(m, inertia, k1, k2, c1, c2, s0, l, g) -> _Coeffs:
    return _Coeffs(*m, *inertia, *k1, *k2, *c1, *c2, *s0, l, g,
                   0.5 * l, m[1] + m[2], m[0] + m[1] + m[2], inertia[1] + inertia[2],
                   inertia[0] + inertia[1] + inertia[2], m[1] * g, m[2] * g, (m[1] + m[2]) * g,
                   (m[0] + m[1] + m[2]) * g)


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
    _coeffs: _Coeffs = field(init=False, repr=False, compare=False)
    _carray: np.ndarray = field(init=False, repr=False, compare=False)   # _coeffs, for compiled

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
        object.__setattr__(self, "_coeffs", _make_coeffs(
            values["m"], values["I"], values["k1"], values["k2"], values["c1"],
            values["c2"], values["s0"], l, g))
        object.__setattr__(self, "_carray", np.array(self._coeffs, dtype=float))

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


def _kernel(q: Sequence[Any], q_dot: Sequence[Any], u: Sequence[Any] | None, c: _Coeffs,
            sin: Callable[[Any], Any], cos: Callable[[Any], Any]):
    """Entries of D and of ``rhs = Fcoeff(q) u - bias(q, q_dot)``.

    Works elementwise: q, q_dot, u may hold floats or (N,) arrays; with ``u=None`` the
    actuator part is left out (rhs = -bias). Returns ``(D, rhs)``: D a 6x6 nested tuple
    (structural zeros are the float 0.0), rhs a tuple of 6.

    The same function, compiled by numba, is the compiled path's kernel
    (``compiled``): tuples rather than lists so that it allocates nothing there.
    """
    t1 = q[3]
    a12 = t1 + q[4]
    return _kernel_trig(q, q_dot, u, c, sin(t1), cos(t1), sin(a12), cos(a12))


def _kernel_trig(q, q_dot, u, c, sa1, ca1, sa12, ca12):
    """``_kernel`` given sin and cos of theta1 and of theta1 + theta2: arithmetic only
    (the compiled batch computes the four for many plants first, then this on SIMD lanes)."""
    s1, s2, s3, t1, t2, t3 = q
    v1, v2, v3, w1, w2, w3 = q_dot
    _m1, m2, m3, _i1, _i2, i3, k11, k12, k13, k21, k22, k23, \
        c11, c12, c13, c21, c22, c23, s01, s02, s03, _l, _g, \
        hl, m23, mtot, i23, i123, gy2, gy3, gy23, gtot = c

    # Jacobian columns (x, y) of p2 and p3; p1 only moves with s1: (0, 1).
    #   p2: ds1 (0, 1), ds2 (sa1, ca1), dth1 (s2 ca1, -s2 sa1)
    #   p3: ds1 (0, 1), ds2 (sa1, ca1), ds3 (sa12, ca12),
    #       dth1 (x3t1, y3t1), dth2 (x3t2, y3t2)
    x2t1 = s2 * ca1
    y2t1 = -s2 * sa1
    x3t2 = s3 * ca12
    y3t2 = -s3 * sa12
    x3t1 = x2t1 + x3t2
    y3t1 = y2t1 + y3t2

    # D = sum m_i J_i^T J_i + sum I_k W_k^T W_k: inner products of the columns above.
    d01 = m23 * ca1
    d02 = m3 * ca12
    d03 = m2 * y2t1 + m3 * y3t1
    d04 = m3 * y3t2
    d12 = m3 * (sa1 * sa12 + ca1 * ca12)
    d13 = m2 * (sa1 * x2t1 + ca1 * y2t1) + m3 * (sa1 * x3t1 + ca1 * y3t1)
    d14 = m3 * (sa1 * x3t2 + ca1 * y3t2)
    d23 = m3 * (sa12 * x3t1 + ca12 * y3t1)
    d33 = m2 * (x2t1 * x2t1 + y2t1 * y2t1) + m3 * (x3t1 * x3t1 + y3t1 * y3t1) + i123
    d34 = m3 * (x3t1 * x3t2 + y3t1 * y3t2) + i23
    d44 = m3 * (x3t2 * x3t2 + y3t2 * y3t2) + i23
    D = ((mtot, d01, d02, d03, d04, 0.0),
         (d01, m23, d12, d13, d14, 0.0),
         (d02, d12, m3, d23, 0.0, 0.0),
         (d03, d13, d23, d33, d34, i3),
         (d04, d14, 0.0, d34, d44, i3),
         (0.0, 0.0, 0.0, i3, i3, i3))

    # Accelerations of the masses at zero q_ddot: a_i = (dJ_i/dt) q_dot.
    w12 = w1 + w2
    ax2 = 2.0 * v2 * ca1 * w1 + y2t1 * w1 * w1
    ay2 = -2.0 * v2 * sa1 * w1 - x2t1 * w1 * w1
    ax3 = ax2 + 2.0 * v3 * ca12 * w12 + y3t2 * w12 * w12
    ay3 = ay2 - 2.0 * v3 * sa12 * w12 - x3t2 * w12 * w12

    # Spring + damper force of each actuator along its length s_i +/- (l/2) theta_i;
    # d/ds_i of P and R gives f1 + f2, d/dtheta_i gives (l/2)(f1 - f2).
    e1, e2, e3 = s1 - s01, s2 - s02, s3 - s03          # extension beyond rest
    b1, b2, b3 = hl * t1, hl * t2, hl * t3              # length change from bending
    r1_, r2_, r3_ = hl * w1, hl * w2, hl * w3           # its rate
    f11 = k11 * (e1 + b1) + c11 * (v1 + r1_)
    f21 = k21 * (e1 - b1) + c21 * (v1 - r1_)
    f12 = k12 * (e2 + b2) + c12 * (v2 + r2_)
    f22 = k22 * (e2 - b2) + c22 * (v2 - r2_)
    f13 = k13 * (e3 + b3) + c13 * (v3 + r3_)
    f23 = k23 * (e3 - b3) + c23 * (v3 - r3_)

    # -bias = -(sum m_i J_i^T a_i + dR/dq_dot + dP/dq); gravity enters dP/dq as -m g dy/dq.
    r0 = -(m2 * ay2 + m3 * ay3) + gtot - f11 - f21
    r1 = -(m2 * (sa1 * ax2 + ca1 * ay2) + m3 * (sa1 * ax3 + ca1 * ay3)) \
        + gy23 * ca1 - f12 - f22
    r2 = -m3 * (sa12 * ax3 + ca12 * ay3) + gy3 * ca12 - f13 - f23
    r3 = -(m2 * (x2t1 * ax2 + y2t1 * ay2) + m3 * (x3t1 * ax3 + y3t1 * ay3)) \
        + gy2 * y2t1 + gy3 * y3t1 - hl * (f11 - f21)
    r4 = -m3 * (x3t2 * ax3 + y3t2 * ay3) + gy3 * y3t2 - hl * (f12 - f22)
    r5 = -hl * (f13 - f23)
    return D, _plus_forces((r0, r1, r2, r3, r4, r5), u, hl, s2, sa1, ca1, sa12, ca12)


def _plus_forces(rhs, u, hl, s2, sa1, ca1, sa12, ca12):
    """rhs + Fcoeff(q) u, the rows of force_coefficients applied without building it;
    rhs itself for u None (a function of its own, so that numba picks one of the two
    by the type of u: see ``compiled``)."""
    if u is None:
        return rhs
    r0, r1, r2, r3, r4, r5 = rhs
    u11, u21, u12, u22, u13, u23 = u
    p1 = u11 + u21
    p2 = u12 + u22
    p3 = u13 + u23
    n3 = u13 - u23
    r0 = r0 + ca1 * p2 + ca12 * p3 + p1
    # cos/sin of theta2 from those of theta1 and theta1 + theta2 (two products
    # instead of two transcendental calls, which dominate the batched cost)
    ct2 = ca12 * ca1 + sa12 * sa1
    st2 = sa12 * ca1 - ca12 * sa1
    r1 = r1 + p2 + ct2 * p3
    r2 = r2 + p3
    r3 = r3 + hl * (u11 - u21 + u12 - u22 + n3) + s2 * st2 * p3
    r4 = r4 + hl * (u12 - u22 + n3)
    r5 = r5 + hl * n3
    return (r0, r1, r2, r3, r4, r5)


_ZERO6 = [0.0] * 6


def _split(q: Any) -> list[float]:
    return [float(v) for v in q]


def mass_matrix(q: Sequence[float], p: ContinuumParams) -> np.ndarray:
    """Inertia matrix D(q), symmetric positive definite.

    q: (6,) [m, m, m, rad, rad, rad]. Returns (6, 6).
    """
    D, _ = _kernel(_split(q), _ZERO6, None, p._coeffs, math.sin, math.cos)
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
    _, rhs = _kernel(_split(q), _split(q_dot), None, p._coeffs, math.sin, math.cos)
    return -np.array(rhs)


def forward_dynamics(q: Sequence[float], q_dot: Sequence[float], u: Sequence[float],
                     p: ContinuumParams, tau_ext: Sequence[float] | None = None) -> np.ndarray:
    """Accelerations q_ddot (6,) for state (q, q_dot), actuator forces u and external forces.

    q, q_dot: (6,); u: (6,) [F11, F21, F12, F22, F13, F23] in N;
    tau_ext: (6,) generalized forces added to Fcoeff u, or None.
    Compiled (``compiled``, about 1 us a call) where numba is available, else numpy.
    """
    fast = _compiled.kernels()
    if fast is not None:
        return fast.forward_dynamics(q, q_dot, u, p._carray, tau_ext)
    return np.array(accelerations(_split(q), _split(q_dot), _split(u), p._coeffs,
                                  None if tau_ext is None else _split(tau_ext)))


def energy(q: Sequence[float], q_dot: Sequence[float], p: ContinuumParams) -> float:
    """Total energy T + P [J] (gravity along +n2, springs at rest length s0)."""
    s1, s2, s3, t1, t2, t3 = _split(q)
    v = np.asarray(q_dot, dtype=float)
    kinetic = 0.5 * float(v @ mass_matrix(q, p) @ v)
    c = p._coeffs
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
    c = p._coeffs
    below = (c.m1 + c.m2 + c.m3, c.m2 + c.m3, c.m3)
    k = (c.k11 + c.k21, c.k12 + c.k22, c.k13 + c.k23)
    s0 = (c.s01, c.s02, c.s03)
    return np.array([s0[i] + c.g * below[i] / k[i] if k[i] > 0 else s0[i] for i in range(3)]
                    + [0.0, 0.0, 0.0])


def _solve(D: Sequence[Sequence[Any]], rhs: Sequence[Any]) -> tuple[Any, ...]:
    """Solve ``D q_ddot = rhs`` by the structure of D, elementwise (floats or (N,) arrays).

    The theta3 row ``I3 (a3 + a4 + a5) = r5`` eliminates a5 (its Schur complement takes
    I3 off the theta1/theta2 block), and the remaining 5x5 matrix, symmetric positive
    definite like D, is factored ``L diag(d) L^T`` in straight-line code without
    pivoting. Several times faster than ``numpy.linalg.solve`` on one 6x6 system, and
    the same code solves N systems at once (and, compiled, one system in ~30 ns).
    """
    (a00, a01, a02, a03, a04, _), (_, a11, a12, a13, a14, _), (_, _, a22, a23, a24, _), \
        (_, _, _, a33, a34, i3), (_, _, _, _, a44, _), _ = D
    r0, r1, r2, r3, r4, r5 = rhs
    a33 = a33 - i3
    a34 = a34 - i3
    a44 = a44 - i3
    r3 = r3 - r5
    r4 = r4 - r5
    # u_ij = L_ij d_j, accumulated column by column.
    l10 = a01 / a00
    l20 = a02 / a00
    l30 = a03 / a00
    l40 = a04 / a00
    d1 = a11 - l10 * a01
    u21 = a12 - l20 * a01
    u31 = a13 - l30 * a01
    u41 = a14 - l40 * a01
    l21 = u21 / d1
    l31 = u31 / d1
    l41 = u41 / d1
    d2 = a22 - l20 * a02 - l21 * u21
    u32 = a23 - l30 * a02 - l31 * u21
    u42 = a24 - l40 * a02 - l41 * u21
    l32 = u32 / d2
    l42 = u42 / d2
    d3 = a33 - l30 * a03 - l31 * u31 - l32 * u32
    u43 = a34 - l40 * a03 - l41 * u31 - l42 * u32
    l43 = u43 / d3
    d4 = a44 - l40 * a04 - l41 * u41 - l42 * u42 - l43 * u43
    y1 = r1 - l10 * r0
    y2 = r2 - l20 * r0 - l21 * y1
    y3 = r3 - l30 * r0 - l31 * y1 - l32 * y2
    y4 = r4 - l40 * r0 - l41 * y1 - l42 * y2 - l43 * y3
    x4 = y4 / d4
    x3 = y3 / d3 - l43 * x4
    x2 = y2 / d2 - l32 * x3 - l42 * x4
    x1 = y1 / d1 - l21 * x2 - l31 * x3 - l41 * x4
    x0 = r0 / a00 - l10 * x1 - l20 * x2 - l30 * x3 - l40 * x4
    return (x0, x1, x2, x3, x4, r5 / i3 - x3 - x4)


def _plus(x: Sequence[Any], y: Sequence[Any]) -> list[Any]:
    """x + y, component by component (``compiled`` gives numba a tuple twin)."""
    return [a + b for a, b in zip(x, y)]


def _accelerations(q, q_dot, u, c, tau_ext, sin, cos):
    """Kernel, external forces, solve: the body shared by the numpy and compiled paths."""
    D, rhs = _kernel(q, q_dot, u, c, sin, cos)
    if tau_ext is not None:
        rhs = _plus(rhs, tau_ext)
    return _solve(D, rhs)


def accelerations(q: Sequence[Any], q_dot: Sequence[Any], u: Sequence[Any] | None, c: _Coeffs,
                  tau_ext: Sequence[Any] | None = None) -> tuple[Any, ...]:
    """q_ddot as six components: the numpy path's hot path (the reference of ``compiled``).

    Components are floats (one plant, ``c`` from ``ContinuumParams``) or (N,) arrays (N
    plants, ``c`` from ``batch_coeffs``); the same kernel and solver serve both.
    """
    if isinstance(q[0], np.ndarray):
        return _accelerations(q, q_dot, u, c, tau_ext, np.sin, np.cos)
    return _accelerations(q, q_dot, u, c, tau_ext, math.sin, math.cos)


def batch_coeffs(params: Sequence[ContinuumParams]) -> _Coeffs:
    """Stack the parameters of N plants into (N,) arrays for ``accelerations``."""
    return _Coeffs(*(np.array(col, dtype=float) for col in zip(*(p._coeffs for p in params))))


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
        self._D, rhs = _kernel(qc, _columns(q_dot), None, p._coeffs, *trig)
        self.bias = -_stack(rhs, self._like)

    def times(self, a) -> np.ndarray:
        return _stack(list(_times(self._D, _columns(a))), self._like)


def _times(D, a):
    """D @ a for the nested D of ``_kernel``: floats or (N,) arrays; compiled as it is."""
    return (_dot6(D[0], a), _dot6(D[1], a), _dot6(D[2], a), _dot6(D[3], a), _dot6(D[4], a), _dot6(D[5], a))


def _dot6(row, a):
    return 0.0 + row[0] * a[0] + row[1] * a[1] + row[2] * a[2] + row[3] * a[3] + row[4] * a[4] + row[5] * a[5]


def actuator_forces(q, tau, l: float) -> np.ndarray:
    """u = force_coefficients(q)^-1 tau in closed form, for (6,) or (N, 6).

    Fcoeff is block triangular: with p_i = F1i + F2i and n_i = F1i - F2i the rows read
    p3 = tau_s3, p2 = tau_s2 - cos(th2) p3, p1 = tau_s1 - cos(th1) p2 - cos(th1+th2) p3,
    (l/2) n3 = tau_th3, (l/2)(n2 + n3) = tau_th2, (l/2)(n1 + n2 + n3) + s2 sin(th2) p3 = tau_th1.
    """
    qc, tc = _columns(q), _columns(tau)
    trig = (np.sin, np.cos) if isinstance(qc[0], np.ndarray) else (math.sin, math.cos)
    return _stack(list(_actuator_forces(qc, tc, l, *trig)), np.asarray(q))


def _actuator_forces(q, tau, l, sin, cos):
    """``actuator_forces`` on six components (floats or (N,) arrays); compiled as it is."""
    _, s2, _, t1, t2, _ = q
    h = 0.5 * l
    p3 = tau[2]
    p2 = tau[1] - cos(t2) * p3
    p1 = tau[0] - cos(t1) * p2 - cos(t1 + t2) * p3
    n3 = tau[5] / h
    n2 = tau[4] / h - n3
    n1 = (tau[3] - s2 * sin(t2) * p3) / h - n2 - n3
    return (0.5 * (p1 + n1), 0.5 * (p1 - n1), 0.5 * (p2 + n2), 0.5 * (p2 - n2),
            0.5 * (p3 + n3), 0.5 * (p3 - n3))


# The compiled twins of the functions above (numba), used where available; imported last
# because ``compiled`` compiles this module's own functions.
from . import compiled as _compiled  # noqa: E402
