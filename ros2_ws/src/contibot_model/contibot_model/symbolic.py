"""The same Lagrangian, derived symbolically with sympy: a reference and a baseline.

``dynamics`` derives the equations by hand from the mass Jacobians; this module lets
sympy do it from T, P and R alone (Lagrange's equations, no Jacobian by hand), and
evaluates the result with ``lambdify``. Tests use it as an independent check of
``dynamics``; ``bench`` uses it as the speed baseline the issue asks for.

sympy is imported here only: the plant and the controllers never need it.
"""
from __future__ import annotations

from functools import lru_cache
from typing import Callable

import numpy as np

from .dynamics import ContinuumParams


@lru_cache(maxsize=1)
def _derive() -> tuple[Callable, Callable]:
    import sympy as sp

    q = sp.symbols("s1 s2 s3 th1 th2 th3")
    q_dot = sp.symbols("v1 v2 v3 w1 w2 w3")
    u = sp.symbols("F11 F21 F12 F22 F13 F23")
    m = sp.symbols("m1:4")
    inertia = sp.symbols("I1:4")
    k1, k2, c1, c2, s0 = (sp.symbols(f"{n}_1:4") for n in ("k1", "k2", "c1", "c2", "s0"))
    l, g = sp.symbols("l g")
    s, th = q[:3], q[3:]
    t = sp.Symbol("t")
    # Coordinates as functions of time, to differentiate the positions.
    qt = [sp.Function(f"x{i}")(t) for i in range(6)]
    sub_q = dict(zip(qt, q))
    sub_q_dot = {sp.diff(x, t): v for x, v in zip(qt, q_dot)}

    st, tht = qt[:3], qt[3:]
    p1 = sp.Matrix([0, st[0]])
    p2 = sp.Matrix([st[1] * sp.sin(tht[0]), st[0] + st[1] * sp.cos(tht[0])])
    p3 = p2 + sp.Matrix([st[2] * sp.sin(tht[0] + tht[1]), st[2] * sp.cos(tht[0] + tht[1])])
    kinetic = 0
    for mi, pi in zip(m, (p1, p2, p3)):
        vel = pi.diff(t)
        kinetic += mi * (vel.T * vel)[0] / 2
    w = sp.diff(tht[0], t), sp.diff(tht[0] + tht[1], t), sp.diff(tht[0] + tht[1] + tht[2], t)
    kinetic += sum(ik * wk ** 2 / 2 for ik, wk in zip(inertia, w))
    kinetic = kinetic.subs(sub_q_dot).subs(sub_q)

    hl = l / 2
    potential = -m[0] * g * s[0] - m[1] * g * (s[0] + s[1] * sp.cos(th[0])) \
        - m[2] * g * (s[0] + s[1] * sp.cos(th[0]) + s[2] * sp.cos(th[0] + th[1]))
    rayleigh = 0
    for i in range(3):
        potential += k1[i] * (s[i] + hl * th[i] - s0[i]) ** 2 / 2 \
            + k2[i] * (s[i] - hl * th[i] - s0[i]) ** 2 / 2
        rayleigh += c1[i] * (q_dot[i] + hl * q_dot[3 + i]) ** 2 / 2 \
            + c2[i] * (q_dot[i] - hl * q_dot[3 + i]) ** 2 / 2

    qv, q_dot_vec = sp.Matrix(q), sp.Matrix(q_dot)
    D = sp.hessian(kinetic, q_dot)
    dT_dq_dot = sp.Matrix([kinetic]).jacobian(q_dot_vec).T
    # d/dt(dT/dq_dot) at zero q_ddot is (d/dq dT/dq_dot) q_dot; the q_ddot part is D q_ddot.
    coriolis = dT_dq_dot.jacobian(qv) * q_dot_vec - sp.Matrix([kinetic]).jacobian(qv).T
    bias = coriolis + sp.Matrix([rayleigh]).jacobian(q_dot_vec).T + sp.Matrix([potential]).jacobian(qv).T
    c12, c1_, c2_, st2 = sp.cos(th[0] + th[1]), sp.cos(th[0]), sp.cos(th[1]), sp.sin(th[1])
    fcoeff = sp.Matrix([[1, 1, c1_, c1_, c12, c12],
                        [0, 0, 1, 1, c2_, c2_],
                        [0, 0, 0, 0, 1, 1],
                        [hl, -hl, hl, -hl, hl + s[1] * st2, -hl + s[1] * st2],
                        [0, 0, hl, -hl, hl, -hl],
                        [0, 0, 0, 0, hl, -hl]])
    rhs = fcoeff * sp.Matrix(u) - bias
    args = (q, q_dot, u, m, inertia, k1, k2, c1, c2, s0, l, g)
    return sp.lambdify(args, D, "numpy"), sp.lambdify(args, rhs, "numpy")


class SymbolicDynamics:
    """forward_dynamics from the sympy derivation, for one parameter set.

    Building it takes a few seconds (the derivation runs once per process).
    """

    def __init__(self, p: ContinuumParams) -> None:
        self._D, self._rhs = _derive()
        self._p = (p.m, p.I, p.k1, p.k2, p.c1, p.c2, p.s0, p.l, p.g)

    def mass_matrix(self, q) -> np.ndarray:
        return np.asarray(self._D(q, [0.0] * 6, [0.0] * 6, *self._p), dtype=float)

    def forward_dynamics(self, q, q_dot, u) -> np.ndarray:
        D = np.asarray(self._D(q, q_dot, u, *self._p), dtype=float)
        rhs = np.asarray(self._rhs(q, q_dot, u, *self._p), dtype=float).reshape(6)
        return np.linalg.solve(D, rhs)
