"""The plant without ROS: state, integration, input safety and faults.

The node (``plant_node``) only moves messages and time; everything that decides what
the robot does lives here, so that offline experiments run the very same code.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from . import compiled
from .disturbance import BandLimitedNoise
from .dynamics import ContinuumParams, accelerations, force_coefficients
from .integrators import INTEGRATORS, Integrator


@dataclass(frozen=True)
class CommandCheck:
    """Outcome of checking one actuator command."""

    forces: list[float] | None   # the forces to apply, None when refused
    clamped: bool
    reason: str                  # why it was refused or clamped ("" when fine)


def check_command(u: Sequence[float], max_force: float) -> CommandCheck:
    """Refuse non-finite or malformed forces, clamp those beyond +/- max_force [N]."""
    values = list(u)
    if len(values) != 6:
        return CommandCheck(None, False, f"expected 6 actuator forces, got {len(values)}")
    if not all(math.isfinite(x) for x in values):
        return CommandCheck(None, False, f"non-finite actuator force in {values}")
    if all(abs(x) <= max_force for x in values):
        return CommandCheck(values, False, "")
    clamped = [min(max(x, -max_force), max_force) for x in values]
    return CommandCheck(clamped, True, f"forces beyond +/-{max_force} N clamped: {values}")


class PlantFault(RuntimeError):
    """The state left the physical range; integration stops until reset."""


class Plant:
    """One continuum section integrated at a fixed physics step.

    Parameters
    ----------
    params : physical parameters
    q0, q_dot0 : initial state, (6,) each
    dt : physics step [s], > 0
    integrator : name in ``INTEGRATORS``
    disturbance : noise added to the actuator forces, or None
    """

    def __init__(self, params: ContinuumParams, q0: Sequence[float], q_dot0: Sequence[float],
                 dt: float = 1e-3, integrator: str = "rk4",
                 disturbance: BandLimitedNoise | None = None) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be > 0 s, got {dt}")
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {sorted(INTEGRATORS)}, got {integrator!r}")
        self.params = params
        self.dt = float(dt)
        self.integrator = integrator
        self._step: Integrator = INTEGRATORS[integrator]
        self.disturbance = disturbance
        self.q0 = [float(x) for x in q0]
        self.q_dot0 = [float(x) for x in q_dot0]
        if len(self.q0) != 6 or len(self.q_dot0) != 6:
            raise ValueError("initial position and velocity need six values each")
        self.reset()

    def reset(self) -> None:
        """Back to the initial state at t = 0, fault cleared."""
        self.q = list(self.q0)
        self.q_dot = list(self.q_dot0)
        self.t = 0.0
        self.steps = 0
        self.fault = ""
        self.applied = [0.0] * 6
        if self.disturbance is not None:
            self.disturbance.reset()
        self._check_state()

    @property
    def running(self) -> bool:
        return not self.fault

    def _check_state(self) -> None:
        if not all(math.isfinite(x) for x in self.q + self.q_dot):
            self.fault = f"non-finite state q={self.q} q_dot={self.q_dot}"
        elif min(self.q[:3]) <= 0.0:
            self.fault = f"module length at or below zero: s={self.q[:3]}"
        if self.fault:
            raise PlantFault(self.fault)

    def advance(self, u: Sequence[float], duration: float,
                tau_ext: Sequence[float] | None = None) -> None:
        """Integrate ``duration`` seconds (a whole number of dt) with forces u held.

        u: six actuator forces [N], already checked. Raises PlantFault, leaving the last
        good state in place, if the state leaves the physical range. Compiled
        (``compiled``) where available, with the same floats as the numpy path.
        """
        if self.fault:
            raise PlantFault(self.fault)
        n = max(1, round(duration / self.dt))
        ext = None if tau_ext is None else [float(x) for x in tau_ext]
        base = [float(x) for x in u]
        fast = compiled.kernels()
        if fast is not None and self.disturbance is None:
            # All n steps in one compiled call; it stops before a state out of range.
            done, q, q_dot, q_next, q_dot_next = fast.advance(self.integrator, self.q, self.q_dot, base,
                                                        self.params.coeff_array, ext, self.dt, n)
            if done:
                self._accept(list(q), list(q_dot), base, done)
            if done < n:
                self._reject(list(q_next), list(q_dot_next))
            return
        c = self.params.coeffs
        q, q_dot = self.q, self.q_dot
        for _ in range(n):
            applied = base if self.disturbance is None else self.disturbance.apply(self.t, base)
            if fast is not None:
                _, _, _, q_new, q_dot_new = fast.advance(self.integrator, q, q_dot, applied,
                                                      self.params.coeff_array, ext, self.dt, 1)
                q_new, q_dot_new = list(q_new), list(q_dot_new)
            else:
                q_new, q_dot_new = self._step(accelerations, q, q_dot, self.dt, applied, c, ext)
            if not all(math.isfinite(x) for x in q_new + q_dot_new) or min(q_new[:3]) <= 0.0:
                self._reject(q_new, q_dot_new)
            q, q_dot = q_new, q_dot_new
            self._accept(q, q_dot, applied, 1)

    def _accept(self, q: list[float], q_dot: list[float], applied: list[float], steps: int) -> None:
        self.q, self.q_dot = q, q_dot
        self.steps += steps
        # Time from the step count, so that it never drifts by rounding.
        self.t = self.steps * self.dt
        self.applied = applied

    def _reject(self, q_new: list[float], q_dot_new: list[float]) -> None:
        self.fault = (f"state left the physical range at t={self.t + self.dt:.4f} s: "
                      f"q={q_new} q_dot={q_dot_new}")
        raise PlantFault(self.fault)

    def generalized_forces(self) -> np.ndarray:
        """Fcoeff(q) @ applied forces: the efforts published in JointState, (6,)."""
        return force_coefficients(self.q, self.params) @ np.asarray(self.applied)
