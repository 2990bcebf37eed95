"""Reference trajectories for the six coordinates: sine (the paper's), step, constant.

``sample(t)`` returns ReferenceSample(q_ref, q_ref_dot, q_ref_ddot), (6,) each, at time t [s].
Default sine: q_ref = center + A sin(2 pi f t + phase), A = 0.02 m on s, 0.2 rad on theta,
f = 0.5 Hz, phase = pi/2: the reference starts at its maximum while the robot rests at the
centre (its gravity rest state), so the first peak is a step of A, the classic start-up
transient whose overshoot the paper reports (docs/model.md section 3).
"""
from __future__ import annotations

import math
from enum import Enum

import numpy as np

from contibot_model.dynamics import ContinuumParams, rest_state

from .law_base import ReferenceSample

DEFAULT_AMPLITUDE = [0.02, 0.02, 0.02, 0.2, 0.2, 0.2]
DEFAULT_PHASE = math.pi / 2


class Kind(str, Enum):
    SINE = "sine"
    STEP = "step"
    CONSTANT = "constant"


class Reference:
    """center + amplitude * shape(t); shape = sin(2 pi f t + phase), a unit step at step_time, or 0."""

    def __init__(self, kind: str = "sine", amplitude=DEFAULT_AMPLITUDE, frequency: float = 0.5,
                 center=None, step_time: float = 0.0, phase: float = DEFAULT_PHASE) -> None:
        self.kind = Kind(kind)
        self.amplitude = np.asarray(amplitude, dtype=float)
        self.center = rest_state(ContinuumParams()) if center is None else np.asarray(center, float)
        if self.amplitude.shape != (6,) or self.center.shape != (6,):
            raise ValueError("amplitude and center need six values each")
        if not (math.isfinite(frequency) and frequency > 0):
            raise ValueError(f"frequency must be > 0 Hz, got {frequency}")
        if not math.isfinite(phase):
            raise ValueError(f"phase must be finite, got {phase}")
        self.frequency = float(frequency)
        self.step_time = float(step_time)
        self.phase = float(phase)

    def sample(self, t: float) -> ReferenceSample:
        zero = np.zeros(6)
        if self.kind is Kind.SINE:
            w = 2.0 * math.pi * self.frequency
            s, c = math.sin(w * t + self.phase), math.cos(w * t + self.phase)
            return ReferenceSample(self.center + self.amplitude * s, self.amplitude * (w * c),
                                   self.amplitude * (-w * w * s))
        if self.kind is Kind.STEP and t >= self.step_time:
            return ReferenceSample(self.center + self.amplitude, zero, zero.copy())
        return ReferenceSample(self.center.copy(), zero, zero.copy())
