"""The controllers' own model of the robot, apart from the plant.

Robustness to model error is the paper's claim, so the nominal model is the default
parameters scaled by an uncertainty setting: ``mass_error = 0.2`` means the controller
believes every mass and inertia is 20 % heavier than the plant's default.
"""
from __future__ import annotations

import math

from contibot_model.dynamics import ContinuumParams


def nominal_model(mass_error: float = 0.0, spring_error: float = 0.0,
                  damping_error: float = 0.0, base: ContinuumParams | None = None) -> ContinuumParams:
    """Base parameters with masses, springs and dampers off by the given fractions (> -1)."""
    for name, value in (("mass_error", mass_error), ("spring_error", spring_error),
                        ("damping_error", damping_error)):
        if not (math.isfinite(value) and value > -1.0):
            raise ValueError(f"{name} must be a finite fraction > -1, got {value}")
    return (base or ContinuumParams()).scaled(1.0 + mass_error, 1.0 + spring_error, 1.0 + damping_error)
