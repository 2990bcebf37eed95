"""What every control law shares: the reference sample, the output, the interface.

Every law works on one state (q of shape (6,)) or on N states at once ((N, 6), one
plant each, for batched sweeps): the same code, so batched and single runs agree.

Sign convention (docs/model.md section 2): e = q_ref - q, e' = q_ref' - q'. Every law computes a
generalized force tau (6,) [N, N, N, N m, N m, N m] and maps it to actuator forces with
``u = force_coefficients(q)^-1 tau`` (u = [F11, F21, F12, F22, F13, F23] in N).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple, Protocol

import numpy as np

from contibot_model.dynamics import ContinuumParams, actuator_forces

ZERO = np.zeros(6)


class ReferenceSample(NamedTuple):
    """Desired position, velocity, acceleration: (6,) each."""

    q_ref: np.ndarray
    q_ref_dot: np.ndarray
    q_ref_ddot: np.ndarray


@dataclass
class ControlOutput:
    """Actuator forces and the parts of the law that produced them."""

    u: np.ndarray                      # (6,) actuator forces [N]
    tau: np.ndarray                    # (6,) total generalized force
    error: np.ndarray
    error_rate: np.ndarray
    tau_pd: np.ndarray = field(default_factory=lambda: ZERO.copy())
    tau_model: np.ndarray = field(default_factory=lambda: ZERO.copy())
    tau_fuzzy: np.ndarray = field(default_factory=lambda: ZERO.copy())
    tau_sliding: np.ndarray = field(default_factory=lambda: ZERO.copy())
    surface: np.ndarray = field(default_factory=lambda: ZERO.copy())


class ControlLaw(Protocol):
    """reset() then update() once per control period, like a ros2_control controller."""

    name: str
    adaptation_enabled: bool   # False holds the adaptive states, where a law has any (a standby
                               # controller: anti-windup); laws without any ignore it

    def reset(self) -> None:
        """Forget internal state (integrators, adapted weights)."""

    def update(self, t: float, dt: float, q: np.ndarray, q_dot: np.ndarray,
               ref: ReferenceSample) -> ControlOutput:
        """Output for state (q, q_dot) at time t [s]; dt [s] since the last update."""


def to_actuators(q: np.ndarray, tau: np.ndarray, geometry: ContinuumParams) -> np.ndarray:
    """u = Fcoeff(q)^-1 tau, for (6,) or (N, 6). Fcoeff depends only on q and l, which a
    controller knows."""
    return actuator_forces(q, tau, geometry.l)


def errors(q: np.ndarray, q_dot: np.ndarray, ref: ReferenceSample) -> tuple[np.ndarray, np.ndarray]:
    return ref.q_ref - q, ref.q_ref_dot - q_dot


def positive(name: str, values, length: int = 6, rows: int | None = None) -> np.ndarray:
    """Validate a gain vector: finite, > 0, of the right length.

    rows: for a batched law (N states at once), also accept one vector per state,
    (rows, length), so that the N plants of a batch may run with different gains.
    """
    arr = _gain_vector(name, values, length, rows)
    if np.any(arr <= 0):
        raise ValueError(f"{name} must be > 0, got {arr.tolist()}")
    return arr


def non_negative(name: str, values, length: int = 6, rows: int | None = None) -> np.ndarray:
    """Validate a gain vector: finite, >= 0, of the right length (``rows`` as in ``positive``)."""
    arr = _gain_vector(name, values, length, rows)
    if np.any(arr < 0):
        raise ValueError(f"{name} must be >= 0, got {arr.tolist()}")
    return arr


def _gain_vector(name: str, values, length: int, rows: int | None) -> np.ndarray:
    """values as a finite float array of ``length`` (a scalar repeated), or (rows, length)."""
    arr = np.asarray(values, dtype=float)
    if rows is not None and arr.ndim == 2 and arr.shape[0] > 1:
        if arr.shape != (rows, length):
            raise ValueError(f"{name} needs {length} values or ({rows}, {length}), got shape {arr.shape}")
    else:
        arr = arr.reshape(-1)
        if arr.size == 1:
            arr = np.full(length, float(arr[0]))
        if arr.size != length:
            raise ValueError(f"{name} needs {length} values, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return arr
