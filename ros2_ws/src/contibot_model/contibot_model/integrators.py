"""Fixed-step integrators for ``q_ddot = accel(q, q_dot, u, c, tau_ext)``.

States are six components, each a float (one plant) or an (N,) array (N plants stepped
at once); the same code serves both, so batched and single runs agree. numba compiles
these very functions for the compiled path (``compiled``), on tuples of six floats: the
component-wise helpers ``axpy`` and ``rk4_sum`` are the only parts it replaces (by
their tuple twins there), so the arithmetic of a step is written once.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol

Accel = Callable[[Any, Any, Any, Any, Any], Sequence[Any]]


class Integrator(Protocol):
    """One fixed step of length dt [s]: returns the new (q, q_dot).

    ``accel(q, q_dot, u, c, tau_ext)`` gives the accelerations (``dynamics.accelerations``);
    u, c and tau_ext are passed through as they are, so that no closure is built per
    step (and numba can inline the whole step: no ``*args``).
    """

    def __call__(self, accel: Accel, q: Sequence[Any], q_dot: Sequence[Any], dt: float,
                 u: Any, c: Any, tau_ext: Any) -> tuple[list[Any], list[Any]]: ...


def axpy(x: Sequence[Any], a: float, y: Sequence[Any]) -> list[Any]:
    """x + a y, component by component."""
    return [xi + a * yi for xi, yi in zip(x, y)]


def rk4_sum(x: Sequence[Any], s: float, a: Sequence[Any], b: Sequence[Any], c: Sequence[Any],
             d: Sequence[Any]) -> list[Any]:
    """x + s (a + 2 b + 2 c + d), component by component."""
    return [xi + s * (ai + 2.0 * bi + 2.0 * ci + di) for xi, ai, bi, ci, di in zip(x, a, b, c, d)]


def rk4_step(accel: Accel, q: Sequence[Any], q_dot: Sequence[Any], dt: float, u: Any, c: Any,
             tau_ext: Any) -> tuple[list[Any], list[Any]]:
    """Classic fourth-order Runge-Kutta step of the second-order system."""
    h = 0.5 * dt
    a1 = accel(q, q_dot, u, c, tau_ext)
    v2 = axpy(q_dot, h, a1)
    a2 = accel(axpy(q, h, q_dot), v2, u, c, tau_ext)
    v3 = axpy(q_dot, h, a2)
    a3 = accel(axpy(q, h, v2), v3, u, c, tau_ext)
    v4 = axpy(q_dot, dt, a3)
    a4 = accel(axpy(q, dt, v3), v4, u, c, tau_ext)
    s = dt / 6.0
    return rk4_sum(q, s, q_dot, v2, v3, v4), rk4_sum(q_dot, s, a1, a2, a3, a4)


def semi_implicit_euler_step(accel: Accel, q: Sequence[Any], q_dot: Sequence[Any], dt: float, u: Any,
                             c: Any, tau_ext: Any) -> tuple[list[Any], list[Any]]:
    """Symplectic Euler: first order, one evaluation; for comparison only."""
    q_dot_next = axpy(q_dot, dt, accel(q, q_dot, u, c, tau_ext))
    return axpy(q, dt, q_dot_next), q_dot_next


INTEGRATORS: dict[str, Integrator] = {"rk4": rk4_step, "semi_implicit_euler": semi_implicit_euler_step}
