"""The equations of motion as plain arithmetic on six components: the model's one source.

``kernel`` gives the entries of the inertia matrix D(q) and of
``rhs = Fcoeff(q) u - bias(q, q_dot)``; ``solve`` solves ``D q_ddot = rhs`` by D's
structure; ``accelerations`` is the two with external forces; ``actuator_forces``
inverts Fcoeff in closed form; ``times`` is D @ a. The derivation is in ``dynamics``
(docs/model.md section 1).

Every function here is straight arithmetic, with sin and cos passed in, so that one text
serves three callers: Python floats (one plant, ``dynamics``), numpy arrays of shape
(N,) (N plants at once, ``batch``), and numba, which compiles these very functions
(``compiled``, on tuples of six floats; ``plus`` and ``plus_forces`` have twins there for
the ``None`` cases). A leaf: it imports nothing of the project's, nor numpy.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple


class Coeffs(NamedTuple):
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


N_COEFFS = len(Coeffs._fields)   # the length of a plant's coefficient array (the compiled kernels')


def make_coeffs(m, inertia, k1, k2, c1, c2, s0, l, g) -> Coeffs:
    return Coeffs(*m, *inertia, *k1, *k2, *c1, *c2, *s0, l, g,
                   0.5 * l, m[1] + m[2], m[0] + m[1] + m[2], inertia[1] + inertia[2],
                   inertia[0] + inertia[1] + inertia[2], m[1] * g, m[2] * g, (m[1] + m[2]) * g,
                   (m[0] + m[1] + m[2]) * g)


def kernel(q: Sequence[Any], q_dot: Sequence[Any], u: Sequence[Any] | None, c: Coeffs,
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
    return kernel_trig(q, q_dot, u, c, sin(t1), cos(t1), sin(a12), cos(a12))


def kernel_trig(q, q_dot, u, c, sa1, ca1, sa12, ca12):
    """``kernel`` given sin and cos of theta1 and of theta1 + theta2: arithmetic only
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
    return D, plus_forces((r0, r1, r2, r3, r4, r5), u, hl, s2, sa1, ca1, sa12, ca12)


def plus_forces(rhs, u, hl, s2, sa1, ca1, sa12, ca12):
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


def solve(D: Sequence[Sequence[Any]], rhs: Sequence[Any]) -> tuple[Any, ...]:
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


def plus(x: Sequence[Any], y: Sequence[Any]) -> list[Any]:
    """x + y, component by component (``compiled`` gives numba a tuple twin)."""
    return [a + b for a, b in zip(x, y)]


def accelerations(q, q_dot, u, c, tau_ext, sin, cos):
    """Kernel, external forces, solve: the body shared by the numpy and compiled paths."""
    D, rhs = kernel(q, q_dot, u, c, sin, cos)
    if tau_ext is not None:
        rhs = plus(rhs, tau_ext)
    return solve(D, rhs)


def times(D, a):
    """D @ a for the nested D of ``kernel``: floats or (N,) arrays; compiled as it is."""
    return (dot6(D[0], a), dot6(D[1], a), dot6(D[2], a), dot6(D[3], a), dot6(D[4], a), dot6(D[5], a))


def dot6(row, a):
    return 0.0 + row[0] * a[0] + row[1] * a[1] + row[2] * a[2] + row[3] * a[3] + row[4] * a[4] + row[5] * a[5]


def actuator_forces(q, tau, l, sin, cos):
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
