"""The PD frontier: the paper's start-up overshoot against stability margins, for the loop
a robot runs (period T, d periods of actuation delay; docs/model.md section 4).

    python -m contibot_analysis.frontier [--rate HZ] [--delay D] [--scales A,B,...] [--json FILE]

The paper's PD is defined by one figure, 7.8 % start-up overshoot on the undisturbed
plant. The calibrated gains reach it on the default loop (500 Hz, one period of delay). A real
stack acts at least a period late, and high stiffness loses stability with that delay.
So the question for each (rate, delay) is whether any PD keeps the paper's figure and a
margin, and if not, what each point on the way costs. The baseline is not bent: the
frontier is the answer.

For each stiffness scale a (kp = a x the calibrated kp), the damping kv is searched
(``calibrate.pd_damping_either``: bisection then Newton, at this T and d) for every
coordinate's start-up overshoot at the target. Each point then reports, from a full
offline run and the linearised loop (``margins.law_margins``):

- the overshoot reached per coordinate, and whether all are within the tolerance;
- the RMS tracking error after the first reference period [% of amplitude];
- the gain margin, phase margin, delay margin (periods and ms) and the whole periods of
  extra delay it stays stable with;
- ``meets``: gain margin >= 2 and phase margin >= 30 degrees (the robustness the
  calibration asks for).

kv is searched in [0, 8 sqrt(a) x the idealised loop's calibrated kv] (eight times its
damping ratio): an unstable run counted as too little damping, and where that misses the target
also as too much (with delay either can destabilise), keeping the search that ends
closer to the target on its worst coordinate. A coordinate whose overshoot stays below the target with kv = 0 ends
with kv = 0 (the springs hold it short of the reference: too little stiffness to
overshoot); one still above it at the top of the range ends there; both show as not
reached, and a loop unstable however little damped shows as unstable.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import asdict, dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from contibot_control.closed_loop import simulate
from contibot_control.pd import DEFAULT_KP, PDLaw
from contibot_control.reference import Reference

from .calibrate import KV0, Overshoots, Settings, delay_arg, overshoots, pd_damping, pd_damping_either, rate_arg
from .evaluation import evaluate
from .margins import law_margins
from .metrics import reference_fit

SCALES = (1.0, 0.7, 0.5, 0.35, 0.25, 0.15, 0.1)
KV_RANGE = 8.0                  # kv searched in [0, KV_RANGE sqrt(scale) x the idealised kv]


@dataclass(frozen=True)
class Point:
    scale: float                # kp = scale x the calibrated kp
    kp: list[float]
    kv: list[float]
    overshoot_pct: list[float]  # start-up overshoot per coordinate (inf: the run diverged)
    reached: bool               # every coordinate within the tolerance of the target
    rms_error_pct: float        # inf: the run left the physical range
    stable: bool
    gain_margin: float
    phase_margin_deg: float
    delay_margin_periods: float
    delay_margin_ms: float
    extra_periods: int
    meets: bool                 # gain margin >= 2 and phase margin >= 30 degrees


@lru_cache(maxsize=1)
def ideal_kv(s: Settings = Settings()) -> np.ndarray:
    """The damping that gives the calibrated stiffness the paper's overshoot on the
    idealised loop at the calibrated rate (500 Hz, no delay), searched as the calibration
    searches it (``pd_damping`` in [0, 8 kv0]): the frontier's damping range at every rate
    and delay scales from this one reference, as the calibration's does (the shipped kv is
    the default loop's, with its delay). A range taken from each rate's own idealised
    damping reaches kv that, with delay, destabilise, and the search ends there."""
    kv, _, _ = pd_damping(Overshoots(s.period, 0), np.array(DEFAULT_KP), s.target_overshoot_pct,
                          s.search_duration, 8.0 * np.array(KV0))
    return kv


def point(scale: float, period: float, delay: int, s: Settings = Settings()) -> Point:
    """One point of the frontier: the stiffness scale, its damping, its figures."""
    kp = np.array(DEFAULT_KP) * scale
    ov = Overshoots(period, delay)
    kv_hi = KV_RANGE * math.sqrt(scale) * ideal_kv(s)
    kv, _ = pd_damping_either(ov, kp, s.target_overshoot_pct, s.search_duration, kv_hi, s.tolerance_pct)
    ref = Reference()
    trace = simulate(PDLaw(kp, kv), ref, duration=s.duration, period=period, delay_periods=delay,
                     stop_on_fault=True)
    over = np.full(6, np.inf) if trace.fault else overshoots(trace, ref)       # as Overshoots does
    t, q_ref = np.asarray(trace.t), np.asarray(trace.q_ref)
    summary = evaluate(t, np.asarray(trace.q), q_ref, np.asarray(trace.u),
                       reference_fit(t, q_ref, frequency=ref.frequency), fault=trace.fault)["summary"]
    rms = math.inf if summary["diverged"] else summary["rms_error_pct"]
    m = law_margins(PDLaw(kp, kv), period, delay)
    return Point(scale=scale, kp=kp.tolist(), kv=kv.tolist(), overshoot_pct=over.tolist(),
                 reached=bool(np.all(np.abs(over - s.target_overshoot_pct) <= s.tolerance_pct)),
                 rms_error_pct=float(rms), stable=bool(m.radius < 1.0 and math.isfinite(rms)),
                 gain_margin=m.gain_margin, phase_margin_deg=m.phase_margin_deg,
                 delay_margin_periods=m.delay_margin_periods, delay_margin_ms=m.delay_margin_ms,
                 extra_periods=m.extra_periods, meets=m.meets())


def frontier(rate: float, delay: int, scales=SCALES) -> list[Point]:
    return [point(a, 1.0 / rate, delay) for a in scales]


def verdict(points: list[Point], rate: float, delay: int, target: float) -> str:
    both = [p for p in points if p.reached and p.stable and p.meets]
    where = f"at {rate:g} Hz with {delay} period(s) of delay"
    if both:
        best = max(both, key=lambda p: p.scale)
        return (f"{where}, kp x{best.scale:g} keeps the paper's {target:g} % start-up overshoot with "
                f"gain margin {best.gain_margin:.2f} and phase margin {best.phase_margin_deg:.1f} deg")
    reached = [p for p in points if p.reached and p.stable]
    if reached:
        best = max(reached, key=lambda p: p.gain_margin)
        return (f"{where}, no PD keeps the paper's {target:g} % with gain margin >= 2 and phase margin "
                f">= 30 deg: the best that keeps the overshoot (kp x{best.scale:g}) has "
                f"{best.gain_margin:.2f} and {best.phase_margin_deg:.1f} deg")
    return (f"{where}, no PD keeps the paper's {target:g} % start-up overshoot on every coordinate "
            "and stays stable: stiff enough to overshoot is unstable, stable is too soft to overshoot")


def table(points: list[Point], target: float) -> str:
    rows = ["| kp scale | overshoot per coordinate [%] | reached | RMS error [%] | gain margin | "
            "phase margin [deg] | delay margin | extra periods | meets |",
            "|---|---|---|---|---|---|---|---|---|"]
    for p in points:
        over = ", ".join("inf" if not math.isfinite(x) else f"{x:.1f}" for x in p.overshoot_pct)
        rms = f"{p.rms_error_pct:.2f}" if math.isfinite(p.rms_error_pct) else "diverged"
        delay = (f"{p.delay_margin_periods:.2f} periods ({p.delay_margin_ms:.1f} ms)" if p.stable
                 else "unstable")
        rows.append(f"| x{p.scale:g} | {over} | {'yes' if p.reached else 'no'} | {rms} | "
                    f"{p.gain_margin:.2f} | {p.phase_margin_deg:.1f} | {delay} | {p.extra_periods} | "
                    f"{'yes' if p.meets else 'no'} |")
    return "\n".join(rows)


def _scales(text: str) -> tuple[float, ...]:
    try:
        scales = tuple(float(x) for x in text.split(","))
    except ValueError:
        scales = ()
    if not scales or not all(0.0 < a <= 4.0 for a in scales):
        raise argparse.ArgumentTypeError(
            f"--scales must be comma-separated stiffness scales above 0 and at most 4, got {text!r}")
    return scales


def _finite(x):
    """inf and nan as null: strict JSON has neither (inf here: a run that diverged)."""
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_finite(v) for v in x]
    return None if isinstance(x, float) and not math.isfinite(x) else x


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m contibot_analysis.frontier", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rate", type=rate_arg, default=200.0, help="control rate [Hz] (default 200)")
    ap.add_argument("--delay", type=delay_arg, default=1, help="actuation delay [periods] (default 1)")
    ap.add_argument("--scales", type=_scales, default=SCALES, metavar="A,B,...",
                    help=f"stiffness scales of the calibrated kp (default {','.join(f'{a:g}' for a in SCALES)})")
    ap.add_argument("--json", type=Path, metavar="FILE", help="also write the points as JSON")
    args = ap.parse_args(argv)
    if args.json is not None and not args.json.parent.is_dir():
        ap.error(f"--json: folder {args.json.parent} does not exist")
    target = Settings().target_overshoot_pct
    points = frontier(args.rate, args.delay, args.scales)
    print(f"PD frontier at {args.rate:g} Hz, actuation delay {args.delay}: kv searched for the paper's "
          f"{target:g} % start-up overshoot at each stiffness\n")
    print(table(points, target))
    print("\n" + verdict(points, args.rate, args.delay, target))
    if args.json is not None:
        try:
            args.json.write_text(json.dumps(_finite({"rate": args.rate, "delay": args.delay, "target_pct": target,
                                                     "points": [asdict(p) for p in points]}), indent=1))
        except OSError as exc:
            print(f"frontier: cannot write {args.json}: {exc.strerror}", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
