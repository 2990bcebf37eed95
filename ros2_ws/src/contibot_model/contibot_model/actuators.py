"""The actuators between a command and the arm, without ROS: what a real drive adds.

The ideal plant applies each commanded force at once, in either direction. Real tendon
drives and pneumatic muscles do not: they respond with a lag, change their force at a
bounded rate, stop at a largest force, ignore small commands (stiction, valve dead band),
and a tendon only pulls. :class:`Actuators` applies these to the six forces (F1i, F2i)
once per control period, after the actuation delay (``contibot_model.actuation``); the
plant node and the offline loop (``contibot_control.closed_loop``) both use it, so that
"offline equals lockstep" holds with the actuators on. Every part is off by default, and
with all of them off the forces pass through untouched (the same float objects).

Per period T, for each actuator, in this order:

1. dead band ``dead_band`` [N]: a command with \\|F\\| below it is 0;
2. saturation ``saturation`` [N] (0: none): the command is clipped to +/- it;
3. first-order lag ``time_constant`` tau [s] (0: none): the drive's force y moves
   toward the command by the exact step response over the period,
   y += (1 - exp(-T / tau)) (command - y);
4. rate limit ``rate_limit`` [N/s] (0: none): y changes by at most rate_limit * T;
5. unilateral (``unilateral``): the force applied is max(y, 0) (a slack tendon pulls
   nothing; the drive itself keeps y).

The force applied is held over the period (zero-order hold), as every command is.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Sequence

MAX_TIME_CONSTANT = 10.0     # s
MAX_FORCE = 1e6              # N, the bound of saturation, dead band
MAX_RATE = 1e9               # N/s


@dataclass(frozen=True)
class ActuatorSettings:
    """The actuator model's settings, each off at its default."""
    time_constant: float = 0.0    # first-order lag [s]; 0: none
    rate_limit: float = 0.0       # largest change of force [N/s]; 0: none
    saturation: float = 0.0       # largest force [N]; 0: none
    dead_band: float = 0.0        # smaller commands act as 0 [N]
    unilateral: bool = False      # each actuator only pulls (F >= 0)

    def __post_init__(self) -> None:
        problem = check_settings(self)
        if problem:
            raise ValueError(problem)

    @property
    def ideal(self) -> bool:
        """Every part off: the command is the force."""
        return self == ActuatorSettings()

    def as_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


def check_settings(s: ActuatorSettings) -> str:
    """'' when the settings make an actuator, else what is wrong and what is allowed (named
    as the plant node's parameters, ``actuator_<field>``)."""
    bounds = {"time_constant": MAX_TIME_CONSTANT, "rate_limit": MAX_RATE,
              "saturation": MAX_FORCE, "dead_band": MAX_FORCE}
    for name, hi in bounds.items():
        value = getattr(s, name)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                or not 0.0 <= value <= hi:
            return f"actuator_{name} must be a number >= 0 and <= {hi:g} (0: off), got {value!r}"
    if not isinstance(s.unilateral, bool):
        return f"actuator_unilateral must be true or false, got {s.unilateral!r}"
    if s.saturation and s.dead_band >= s.saturation:
        return (f"actuator_dead_band ({s.dead_band:g} N) must be below actuator_saturation "
                f"({s.saturation:g} N): every command would act as 0")
    return ""


class Actuators:
    """Six actuators with the same settings, stepped once per ``period`` [s]."""

    def __init__(self, settings: ActuatorSettings, period: float) -> None:
        if not (period > 0.0 and math.isfinite(period)):
            raise ValueError(f"the actuators' period must be > 0 s, got {period!r}")
        self.settings = settings
        self.period = period
        tau = settings.time_constant
        self._alpha = 1.0 if tau == 0.0 else -math.expm1(-period / tau)
        self._max_step = settings.rate_limit * period if settings.rate_limit else math.inf
        self._ideal = settings.ideal     # once: apply() runs every period
        self.reset()

    def reset(self) -> None:
        """At rest: no force, as at t = 0."""
        self.drive = [0.0] * 6       # each drive's force before the tendon (step 4)
        self.applied = [0.0] * 6     # what the arm got last

    def apply(self, command: Sequence[float]) -> list[float]:
        """The forces applied over the period that starts now, for ``command``."""
        s = self.settings
        if self._ideal:
            self.applied = list(command)
            return self.applied
        out = []
        for i, u in enumerate(command):
            if abs(u) < s.dead_band:
                u = 0.0
            if s.saturation:
                u = min(max(u, -s.saturation), s.saturation)
            y = self.drive[i]
            step = self._alpha * (u - y)
            step = min(max(step, -self._max_step), self._max_step)
            y += step
            self.drive[i] = y
            out.append(max(y, 0.0) if s.unilateral else y)
        self.applied = out
        return out
