"""Fixed-step integrators for ``qdd = accel(q, qd)``.

States are lists of six components, each a float (one plant) or an (N,) array (N plants
stepped at once); the same code serves both, so batched and single runs agree.
"""
from __future__ import annotations

from typing import Any, Callable, Protocol

Accel = Callable[[list[Any], list[Any]], list[Any]]


class Integrator(Protocol):
    """One fixed step of length dt [s]: returns the new (q, qd)."""

    def __call__(self, accel: Accel, q: list[Any], qd: list[Any],
                 dt: float) -> tuple[list[Any], list[Any]]: ...


def rk4_step(accel: Accel, q: list[Any], qd: list[Any], dt: float) -> tuple[list[Any], list[Any]]:
    """Classic fourth-order Runge-Kutta step of the second-order system."""
    h = 0.5 * dt
    a1 = accel(q, qd)
    q2 = [x + h * v for x, v in zip(q, qd)]
    v2 = [v + h * a for v, a in zip(qd, a1)]
    a2 = accel(q2, v2)
    q3 = [x + h * v for x, v in zip(q, v2)]
    v3 = [v + h * a for v, a in zip(qd, a2)]
    a3 = accel(q3, v3)
    q4 = [x + dt * v for x, v in zip(q, v3)]
    v4 = [v + dt * a for v, a in zip(qd, a3)]
    a4 = accel(q4, v4)
    s = dt / 6.0
    q_next = [x + s * (va + 2.0 * vb + 2.0 * vc + vd)
              for x, va, vb, vc, vd in zip(q, qd, v2, v3, v4)]
    qd_next = [v + s * (aa + 2.0 * ab + 2.0 * ac + ad)
               for v, aa, ab, ac, ad in zip(qd, a1, a2, a3, a4)]
    return q_next, qd_next


def semi_implicit_euler_step(accel: Accel, q: list[Any], qd: list[Any],
                             dt: float) -> tuple[list[Any], list[Any]]:
    """Symplectic Euler: first order, one evaluation; for comparison only."""
    a = accel(q, qd)
    qd_next = [v + dt * x for v, x in zip(qd, a)]
    return [x + dt * v for x, v in zip(q, qd_next)], qd_next


INTEGRATORS: dict[str, Integrator] = {"rk4": rk4_step, "semi_implicit_euler": semi_implicit_euler_step}
