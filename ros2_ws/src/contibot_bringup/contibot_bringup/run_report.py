"""What launch.sh tells its user about a run, ROS-free: the advice when realtime is not
carried, the pace of a run (rate or real-time factor), the periodic status line, the
checks that a run was bumpless, and the exit code.

The exit code of launch.sh (:func:`exit_code`):

- 0: the run ended as asked and nothing in the summary is a warning;
- 1: it failed (a node exited, a plant fault or stall, the recorder lost messages, ...);
- 2: a bad argument, before anything started (argparse);
- 3: it finished, with warnings (``warning:`` lines of the summary): a switch that was not
  bumpless (its largest step beyond :data:`BUMPLESS_STEP`), clamped commands in more than
  :data:`CLAMPED_FRACTION` of the periods, a bag that misses messages of the loop;
- 128 + N: stopped by signal N (Ctrl-C: 130), unless every plant had reached its end.
"""
from __future__ import annotations

import math
from typing import Sequence

RATE_MIN = 1.0           # the lowest --rate [Hz]
# The default --rate per mode [Hz]: realtime at what a two-core machine carries with the
# full graph; lockstep at the 2 ms period the controllers are calibrated for (it is exact
# at any speed, and run.sh's bags and the determinism tests are at that period).
DEFAULT_RATE = {"realtime": 200.0, "lockstep": 500.0}
EXIT_OK, EXIT_FAILED, EXIT_WARNINGS = 0, 1, 3
# The manager blends the forces linearly over blend_time (0.05 s: 25 commands at 500 Hz,
# 10 at 200 Hz), so a bumpless switch moves each force by a share of the outputs' gap per
# command, plus what the outputs move by themselves in a period. A relayed force that steps
# by more than a tenth of the plant's default max_force (200 N) between two commands is a
# bump, whatever its cause (a hard switch, or a new output that jumps with realtime's delay).
BUMPLESS_STEP = 20.0     # [N]
# Clamped commands are not what the controller asked for: in more than this share of the
# periods, the run is not the controller's.
CLAMPED_FRACTION = 0.05


def rate_advice(mode: str, rate: float, composed: bool, robots: int,
                controllers: Sequence[str]) -> list[str]:
    """What would lighten a graph that does not carry its rate: only the options that
    change something from what the run used (``robots``: the --robots value, 0 = one
    robot without a robotN namespace)."""
    advice = []
    if rate > RATE_MIN:
        advice.append("a lower --rate")
    if not composed:
        advice.append("--composed")
    if robots > 1:
        advice.append("fewer --robots")
    if len(controllers) > 1:
        advice.append("only the controllers you switch to (--controllers)")
    if mode != "lockstep":
        advice.append("--mode lockstep (exact at any speed)")
    return advice


def advice_sentence(advice: Sequence[str]) -> str:
    """``Try a, b, or c.``; "" when there is nothing left to try."""
    if not advice:
        return ""
    if len(advice) == 1:
        return f"Try {advice[0]}."
    return f"Try {', '.join(advice[:-1])}, or {advice[-1]}."


def pace(mode: str, sim_time: float, steps: int, wall: float | None,
         achieved: float, target: float) -> str:
    """How fast the robot's time ran. Realtime: the achieved rate against the target [Hz].
    Lockstep, which runs as fast as the graph answers: robot time per wall second (the
    real-time factor) and steps per second over ``wall`` seconds (None: not measured)."""
    if mode != "lockstep":
        return f"rate {achieved:.1f}/{target:.1f} Hz"
    if wall is None or wall <= 0.0:
        return f"robot time {sim_time:.3f} s (lockstep; wall time not measured)"
    return (f"robot time {sim_time:.3f} s in {wall:.2f} s wall: {sim_time / wall:.2f}x real time, "
            f"{steps / wall:.0f} steps/s (lockstep)")


def status_line(name: str, mode: str, sim_time: float, d_sim: float, d_steps: int, d_wall: float,
                achieved: float, target: float, late: int, lockstep_timeouts: int, clamped: int,
                p50: float, p99: float, controller: str, held: str = "") -> str:
    """One line of a running plant's figures (as ``ros2 bag record`` prints while it runs):
    ``d_*`` are the changes since the previous line, over ``d_wall`` wall seconds;
    latencies [s]; ``held``: why its time does not run ("paused", "fault"), or ""."""
    if mode == "lockstep":
        factor = d_sim / d_wall if d_wall > 0 else math.nan
        rate = f"{factor:.2f}x real time ({d_steps / d_wall if d_wall > 0 else math.nan:.0f} steps/s)"
        late_text = f"lockstep timeouts {lockstep_timeouts}"
    else:
        rate = f"{achieved:.1f}/{target:.1f} Hz"
        late_text = f"late cycles {late}"
    return (f"launch.sh: status {name}: t={sim_time:.3f} s{f' ({held})' if held else ''}, {rate}, "
            f"{late_text}, clamped {clamped}, latency p50/p99 {p50 * 1e3:.2f}/{p99 * 1e3:.2f} ms, "
            f"controller {controller or '?'}")


def switch_warning(where: str, t: float, previous: str, active: str, blend_time: float,
                   force_gap: float, force_jump: float) -> str:
    """Why a switch was not bumpless (largest step beyond :data:`BUMPLESS_STEP` N), or ""."""
    if not math.isfinite(force_jump) or force_jump <= BUMPLESS_STEP:
        return ""
    how = ("a hard switch (blend_time 0)" if blend_time <= 0.0
           else f"blended over {blend_time:g} s, outputs {force_gap:.1f} N apart")
    return (f"{where}switch t={t:.3f} s {previous} -> {active} was not bumpless: largest step "
            f"{force_jump:.1f} N > {BUMPLESS_STEP:g} N ({how})")


def clamp_warning(name: str, clamped: int, steps: int) -> str:
    """Clamped commands in more than :data:`CLAMPED_FRACTION` of the periods, or ""."""
    if clamped <= CLAMPED_FRACTION * max(steps, 1):
        return ""
    return (f"{name} clamped {clamped} of {steps} commands ({100.0 * clamped / max(steps, 1):.1f} % > "
            f"{100.0 * CLAMPED_FRACTION:g} %): the forces were not the controller's")


def exit_code(failed: bool, warnings: int, signal_number: int | None) -> int:
    """launch.sh's exit code (see the module docstring); ``signal_number``: the signal
    that stopped a run before its end, or None."""
    if signal_number is not None:
        return 128 + signal_number
    if failed:
        return EXIT_FAILED
    return EXIT_WARNINGS if warnings else EXIT_OK


def result_line(failures: Sequence[str], warnings: int) -> str:
    """The summary's last line: ``ok``, ``ok, with N warning(s)`` or ``FAILED: ...``."""
    if failures:
        return "FAILED: " + "; ".join(f.splitlines()[0] for f in failures)
    return f"finished with {warnings} warning(s) (exit {EXIT_WARNINGS})" if warnings else "ok"
