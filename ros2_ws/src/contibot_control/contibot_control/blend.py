"""The manager's bumpless transfer, ROS-free: a switch moves the relayed forces linearly
from the forces last relayed (what the plant applies) to the new controller's output over
``blend_time``.

For the command answering the state at time ``t`` (s), with the blend started at the
first blended command ``t0`` and the previous relayed command at ``t_prev``::

    alpha = clamp((t - t0 + (t - t_prev)) / blend_time, 0, 1)
    u     = (1 - alpha) * u_old + alpha * u_new

so the first blended command already moves one period's share towards the new output,
and the blend ends with the first command at or beyond ``t0 + blend_time`` (at once for
``blend_time <= 0``: a hard switch). ``gap`` is the largest actuator difference between
the two outputs at the start (what a hard switch would apply, N); ``jump`` the largest
change of one relayed force between consecutive commands during the blend (N).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence


@dataclass
class Blend:
    """A switch in progress. ``held``: the forces last relayed, held as the old output
    (the manager passes them at every switch); None: the old controller's own latest
    output (a caller that has it)."""

    previous: str
    reason: str
    held: list[float] | None = None
    start: float | None = None      # stamp [s] of the first blended command
    gap: float = math.nan
    jump: float = 0.0
    # A fallback: (wall [s], plant [s], crossing [s] or NaN) the manager waited (see
    # ControllerSwitch.msg); NaN for any other switch.
    waited: tuple[float, float, float] = (math.nan, math.nan, math.nan)

    def apply(self, t: float, u_new: Sequence[float], u_old: Sequence[float], duration: float,
              t_prev: float | None, last_relayed: Sequence[float] | None) -> tuple[list[float], bool]:
        """The forces to relay for the state at ``t``, and whether the blend is over.

        u_new, u_old : (6,) [N] the new and the old output for this state.
        duration : blend_time [s]; t_prev : stamp of the previous relayed command [s] or None.
        """
        if self.start is None:
            self.start = t
        if math.isnan(self.gap):
            self.gap = max(abs(x - y) for x, y in zip(u_new, u_old))
        step = t - t_prev if t_prev is not None else 0.0
        alpha = 1.0 if duration <= 0.0 else min(1.0, max(0.0, (t - self.start + step) / duration))
        u = list(u_new) if alpha >= 1.0 else [(1.0 - alpha) * y + alpha * x for x, y in zip(u_new, u_old)]
        if last_relayed is not None:
            self.jump = max(self.jump, max(abs(x - y) for x, y in zip(u, last_relayed)))
        return u, duration <= 0.0 or t - self.start >= duration
