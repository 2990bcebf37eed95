"""Calibration of what the paper leaves unspecified (docs/model.md section 3), offline.

    python -m contibot_analysis.calibrate --out DIR [--check]     (scripts/calibrate.sh)

The paper prints no gains. A reproduction calibrates them against the paper's own
baseline and states how; every step is a documented, deterministic search on the
undisturbed plant, but the noise's hold time, which is defined by the baseline PD's
disturbed figure (no step looks at a disturbed run of PD+FSMC or SMC):

1. **PD** (``pd_search``): every coordinate's start-up overshoot (the robot at rest, the
   reference starting at its maximum) equal to the paper's 7.8 %, on the loop calibrated
   for (default: 500 Hz with the plant's default actuation delay, one period, a
   ros2_control loop's timing). Stiffness first, on the idealised loop (no delay: what
   the paper's PD is): from the inertia-scaled start kp0, a coordinate whose overshoot
   with kv = 0 does not exceed the target by 2 % gets kp x 1.25 until it does (the least
   stiffness that can show the target); then kv by a joint bisection and Newton steps on
   the six overshoots (finite-difference Jacobian) until each is within 0.05 % of the
   target, searched again on the delayed loop. Margins: without delay the one-period
   map of the real integrator, linearised at the rest state, closed by the PD law, must
   keep a gain margin >= 2 and stay stable with one period of delay; with delay the
   delayed loop's gain and phase margins (``margins.law_margins``) are reported, and
   where they fall short of 2 and 30 deg the paper's overshoot is kept and the shortfall
   said (``python -m contibot_analysis.frontier``: what lower stiffness costs).
2. **Disturbance reference** (``sigma_reference``): sigma_j, the additive noise's force per
   actuator at level 1, is the RMS of the calibrated PD's undisturbed force over the
   analysed window.
3. **Noise hold time** (``hold_search``): the paper's noise has a level (40 %) and no
   bandwidth. The hold time of each sample is searched (a grid from 2 to 500 ms, then a
   bisection between two holds that straddle the target) for PD's disturbed start-up
   overshoot, mean over seeds 1-5, at the paper's 22 %. In additive mode none reaches it
   (the figures are in the log): the plant's default hold stays, and PD+FSMC's disturbed
   overshoot is a prediction to compare with the paper's 1.3 %.
4. **PD+FSMC** (``fsmc_search``), with that same PD part: the fuzzy span of each
   coordinate is the range of S = e' + lambda e seen over the whole run under the PD
   and sliding parts alone (gamma = 0: the range the compensator has to work on), so that
   the rules partition it; lambda and a scale g of the inertia-scaled adaptation gains
   are searched on a log grid and then a finer one around the best, for the least mean
   IAE / (|A| t_end) over the whole undisturbed run among the settings that do not
   chatter (force content above the cut-off below 1 % of the RMS force), overshoot no
   more than their PD part, and keep the graph's runtime switch bumpless: taking over
   from PD at t = 0.5, 1, 1.5 or 2 s (a standby until then, blended over 0.1 s as the
   manager does), no relayed force steps by more than 20 N (10 % of the force limit) in
   one period.
5. **SMC** (``smc_gains``): the same surface slope lambda; the switching gain (an
   acceleration, SMC premultiplies it by D^) per coordinate is margin x (3-sigma bound of
   the disturbance, |D^-1 Fcoeff (level sigma n)|, plus the acceleration error of the
   equivalent control with masses, springs and dampers off by +/- model_error, both
   maxima along the reference), and the boundary layer phi = K T / 0.5, so K T / phi =
   0.5 <= 1 (the discrete boundary layer does not chatter by itself).

Writes ``calibrated.yaml`` (a ROS parameters file: the controllers' gains and the plant's
disturbance reference; scripts/run.sh passes it to every node) and ``calibration.yaml``
(what was searched, the objective, every candidate's figures, the result, report lines).
``--check`` recomputes and compares with the files in --out (exit 1 when they differ).
"""
from __future__ import annotations

import argparse
import hashlib
import itertools
import math
import re
import sys
import time
from collections import deque
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import yaml

from contibot_control import registry
from contibot_control.closed_loop import simulate
from contibot_control.pd import PDLaw
from contibot_control.reference import Reference
from contibot_model.actuation import DEFAULT_ACTUATION_DELAY, MAX_DELAY
from contibot_model.batch import BatchPlant
from contibot_model.disturbance import DEFAULT_SAMPLE_TIME, BandLimitedNoise
from contibot_model.dynamics import ContinuumParams, bias_forces, force_coefficients, mass_matrix, rest_state
from contibot_model.plant import Plant

from .batch_loop import simulate_batch
from .margins import law_margins
from .metrics import high_frequency_rms, startup_overshoot_pct

KP0 = (3000.0, 3000.0, 3000.0, 30.0, 10.0, 3.0)       # inertia-scaled start (N/m, N m/rad)
KV0 = (30.0, 30.0, 20.0, 1.0, 0.2, 0.02)
GAMMA0 = (9000.0, 9000.0, 9000.0, 90.0, 30.0, 9.0)    # inertia-scaled adaptation gains


@dataclass(frozen=True)
class Settings:
    """What the calibration aims at (the report prints these)."""

    target_overshoot_pct: float = 7.8     # the paper's PD, without disturbance
    tolerance_pct: float = 0.5
    duration: float = 6.0                 # the experiment's run [s]
    search_duration: float = 2.5          # PD search runs: the start-up peak is in the first 0.5 s
    period: float = 0.002                 # control period T [s]
    delay: int = DEFAULT_ACTUATION_DELAY  # the plant's actuation_delay calibrated for [periods]
    level: float = 0.4                    # the paper's disturbance level (for SMC's bound)
    model_error: float = 0.2              # SMC's model-error bound: +/- 20 %
    smc_margin: float = 1.2
    layer_ratio: float = 0.5              # K T / phi
    chatter_fraction: float = 0.01        # HF force / RMS force allowed for PD+FSMC
    switch_times: tuple[float, ...] = (0.5, 1.0, 1.5, 2.0)   # PD -> PD+FSMC, blended over blend_time
    blend_time: float = 0.1
    max_switch_step: float = 20.0         # largest relayed force step in the blend [N] (10 % of 200 N)
    lambdas: tuple[float, ...] = (2.0, 5.0, 10.0, 20.0, 40.0)
    gamma_scales: tuple[float, ...] = (1.0, 3.0, 10.0, 30.0, 100.0)
    # With delay the adaptation, an integrator on S, is what loses stability first: the
    # grid reaches lower gains.
    delay_gamma_scales: tuple[float, ...] = (0.01, 0.03, 0.1, 0.3, 1.0, 3.0)
    # The noise's hold time (its bandwidth, which the paper does not give): PD's disturbed
    # start-up overshoot, mean over these seeds at ``level``, against the paper's 22 %.
    disturbed_overshoot_pct: float = 22.0
    disturbed_tolerance_pct: float = 1.0
    hold_times: tuple[float, ...] = (0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5)
    noise_seeds: tuple[int, ...] = (1, 2, 3, 4, 5)


class CannotServe(RuntimeError):
    """The loop asked for (rate, delay) has no PD with the paper's overshoot."""


def overshoots(trace, ref: Reference) -> np.ndarray:
    return np.array([startup_overshoot_pct(trace.q[:, j], ref.center[j], ref.amplitude[j]) for j in range(6)])


class Overshoots:
    """Start-up overshoot per coordinate [%] of a PD loop at a period and delay, by offline
    runs (counted); inf on every coordinate where the run left the physical range."""

    def __init__(self, period: float, delay: int) -> None:
        self.period, self.delay, self.runs = period, delay, 0
        self.ref = Reference()

    def __call__(self, kp, kv, duration: float) -> np.ndarray:
        self.runs += 1
        trace = simulate(PDLaw(kp, kv), self.ref, duration=duration, period=self.period,
                         delay_periods=self.delay, stop_on_fault=True)
        return np.full(6, np.inf) if trace.fault else overshoots(trace, self.ref)


def pd_damping(ov: Overshoots, kp: np.ndarray, target: float, duration: float,
               kv_hi: np.ndarray, unstable_above: bool = True) -> tuple[np.ndarray, int, np.ndarray]:
    """kv with every coordinate's start-up overshoot at ``target`` for this kp: a joint
    bisection in [0, kv_hi], then Newton steps on the six overshoots (finite-difference
    Jacobian) until each is within 0.05 % of it. A coordinate that cannot reach the target
    ends at a bound (0: the springs hold it short even undamped; kv_hi: no damping in
    range brings it down). An unstable run counts as overshooting (more damping), or with
    ``unstable_above`` False as too much damping (with delay, derivative gain can be what
    destabilises). Returns (kv, Newton steps, its overshoots)."""
    lo, hi = np.zeros(6), np.array(kv_hi, dtype=float)
    for _ in range(12):
        kv = 0.5 * (lo + hi)
        o = ov(kp, kv, duration)
        above = (o > target) if unstable_above else (o > target) & np.isfinite(o)
        lo, hi = np.where(above, kv, lo), np.where(above, hi, kv)
    kv = 0.5 * (lo + hi)
    o = ov(kp, kv, duration)
    newton = 0
    for newton in range(8):
        if np.all(np.abs(o - target) < 0.05) or not np.all(np.isfinite(o)):
            break
        jac = np.zeros((6, 6))
        for j in range(6):
            h = 0.05 * kv[j] if kv[j] > 0 else 1e-4 * KV0[j]
            k = kv.copy()
            k[j] += h
            jac[:, j] = (ov(kp, k, duration) - o) / h
        try:
            step = np.linalg.solve(jac, target - o)
        except np.linalg.LinAlgError:
            break                # a coordinate the gains do not move: stay where bisection left it
        if not np.all(np.isfinite(step)):
            break
        kv = np.clip(kv + step, 0.5 * kv, 2.0 * kv)
        o = ov(kp, kv, duration)
    return kv, newton, o


def pd_damping_either(ov: Overshoots, kp: np.ndarray, target: float, duration: float, kv_hi: np.ndarray,
                      tolerance: float) -> tuple[np.ndarray, int]:
    """``pd_damping`` with an unstable run counted as overshooting; when that misses the
    target by more than ``tolerance`` on a coordinate, also counted as too much damping,
    keeping the search that ends closer on its worst coordinate."""
    tried = []
    for unstable_above in (True, False):
        kv, newton, o = pd_damping(ov, kp, target, duration, kv_hi, unstable_above)
        miss = float(np.max(np.abs(o - target)))      # inf: unstable
        tried.append((miss, kv, newton))
        if miss <= tolerance:
            break
    _, kv, newton = min(tried, key=lambda item: item[0])
    return kv, newton


def pd_search(s: Settings, log: list[str]) -> tuple[np.ndarray, np.ndarray, dict]:
    """PD gains with every coordinate's start-up overshoot at the target (module docstring).
    With delay: the stiffness of the idealised loop at the same rate (what the paper's PD
    is), and the damping searched again for the target on the delayed loop, in [0, 8 x the
    idealised damping]."""
    target = s.target_overshoot_pct
    if s.delay > 0:
        kp, kv_ideal, _ = pd_search(replace(s, delay=0), [])
        ov = Overshoots(s.period, s.delay)
        kv, newton = pd_damping_either(ov, kp, target, s.search_duration, 8.0 * kv_ideal, s.tolerance_pct)
    else:
        ov = Overshoots(s.period, 0)
        kp = np.array(KP0)
        for _ in range(30):
            o = ov(kp, np.zeros(6), s.search_duration)
            low = o <= target + 2.0
            if not low.any():
                break
            kp[low] *= 1.25
        else:
            raise RuntimeError(f"PD search: no stiffness up to {kp.tolist()} shows {target} % overshoot with kv = 0")
        kv, newton, _ = pd_damping(ov, kp, target, s.search_duration, 8.0 * np.array(KV0))
    kp, kv = _round(kp), _round(kv)
    final = ov(kp, kv, s.duration)
    if np.any(np.abs(final - target) > s.tolerance_pct):
        # (the default rate, idealised or with the default delay, is known to serve)
        other = s.delay not in (0, Settings.delay) or s.period != Settings.period
        raise (CannotServe if other else RuntimeError)(
            f"PD search: start-up overshoots {final.round(2).tolist()} % miss {target} +/- "
            f"{s.tolerance_pct} % over the full {s.duration} s run with {s.delay} period(s) of delay at "
            f"{1 / s.period:g} Hz" + (" (python -m contibot_analysis.frontier shows why)" if other else ""))
    log.append(f"PD: {ov.runs} offline runs; kp {kp.tolist()}, kv {kv.tolist()}; start-up overshoot per "
               f"coordinate {final.round(2).tolist()} % (mean {final.mean():.2f} %)")
    return kp, kv, {"runs": ov.runs, "newton_steps": newton, "overshoot_pct": final.tolist()}


def _round(x: np.ndarray, digits: int = 6) -> np.ndarray:
    return np.array([float(f"{v:.{digits}g}") for v in x])


def _one_period(p: ContinuumParams, x: np.ndarray, u: np.ndarray, period: float) -> np.ndarray:
    plant = Plant(p, x[:6], x[6:], dt=0.001)
    plant.advance(list(u), period)
    return np.array(plant.q + plant.q_dot)


def pd_margins(kp, kv, period: float = 0.002) -> dict:
    """Spectral radius of the PD loop linearised at rest, its gain margins (lockstep, and
    with one period of delay), from the real integrator's one-period map."""
    p = ContinuumParams()
    x0 = np.concatenate([rest_state(p), np.zeros(6)])
    phi, gam = np.zeros((12, 12)), np.zeros((12, 6))
    zero = np.zeros(6)
    for j in range(12):
        dx = np.zeros(12)
        dx[j] = 1e-6
        phi[:, j] = (_one_period(p, x0 + dx, zero, period) - _one_period(p, x0 - dx, zero, period)) / 2e-6
    for j in range(6):
        du = np.zeros(6)
        du[j] = 1e-4
        gam[:, j] = (_one_period(p, x0, du, period) - _one_period(p, x0, -du, period)) / 2e-4
    fc = force_coefficients(x0[:6], p)

    def radius(g: float, delay: bool) -> float:
        gain = np.linalg.solve(fc, np.hstack([np.diag(g * np.asarray(kp)), np.diag(g * np.asarray(kv))]))
        m = (np.block([[phi, gam], [-gain, np.zeros((6, 6))]]) if delay else phi - gam @ gain)
        return float(max(abs(np.linalg.eigvals(m))))

    def margin(delay: bool) -> float:
        lo, hi = 0.0, 1.0
        while radius(hi, delay) < 1.0 and hi < 64:
            lo, hi = hi, 2 * hi
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if radius(mid, delay) < 1.0 else (lo, mid)
        return lo
    return {"radius": radius(1.0, False), "radius_delayed": radius(1.0, True),
            "gain_margin": margin(False), "gain_margin_delayed": margin(True)}


def sigma_reference(kp, kv, s: Settings) -> list[float]:
    """RMS of the calibrated PD's undisturbed force per actuator over the analysed window [N]."""
    ref = Reference()
    trace = simulate(PDLaw(kp, kv), ref, duration=s.duration, period=s.period, delay_periods=s.delay)
    w = trace.t >= trace.t[0] + 1.0 / ref.frequency - 1e-9
    return [round(float(x), 4) for x in np.sqrt(np.mean(trace.u[w] ** 2, axis=0))]


def hold_search(kp, kv, sigma, s: Settings, log: list[str]) -> tuple[float, dict]:
    """The noise's hold time at which PD's disturbed start-up overshoot (additive noise at
    ``s.level`` with ``sigma``, mean over ``s.noise_seeds``) is the paper's 22 %: each hold
    of the grid, then a bisection (on a log scale) between two that straddle the target.
    None reaching it within the tolerance: the plant's default hold stays, and the curve
    says why. Only the baseline PD is run: PD+FSMC's disturbed figures stay predictions."""
    ref = Reference()
    target = s.disturbed_overshoot_pct

    def mean_overshoot(h: float) -> dict:
        ovs = []
        for seed in s.noise_seeds:
            noise = BandLimitedNoise(s.level, sample_time=h, seed=seed, sigma=sigma)
            trace = simulate(PDLaw(kp, kv), ref, duration=s.duration, period=s.period, delay_periods=s.delay,
                             noise=noise, stop_on_fault=True)
            if not trace.fault:
                ovs.append(float(np.mean(overshoots(trace, ref))))
        # A hold at which a seed's run faults has no mean (None): it is no candidate.
        faulted = len(s.noise_seeds) - len(ovs)
        return {"hold_time": h, "overshoot_pct": None if faulted else float(np.mean(ovs)),
                "faulted_seeds": faulted, "min_pct": min(ovs, default=None), "max_pct": max(ovs, default=None)}

    def figure(c: dict) -> str:
        return (f"{c['hold_time']:g} s {c['overshoot_pct']:.2f} %" if c["overshoot_pct"] is not None
                else f"{c['hold_time']:g} s faulted ({c['faulted_seeds']} seed(s))")

    curve = [mean_overshoot(h) for h in s.hold_times]
    valued = [c for c in curve if c["overshoot_pct"] is not None]
    near = [c for c in valued if abs(c["overshoot_pct"] - target) <= s.disturbed_tolerance_pct]
    straddle = [(a, b) for a, b in zip(curve, curve[1:]) if a in valued and b in valued
                and (a["overshoot_pct"] - target) * (b["overshoot_pct"] - target) < 0]
    faulted_between = None
    if not near and straddle:
        lo, hi = straddle[0]
        for _ in range(8):
            mid = mean_overshoot(math.sqrt(lo["hold_time"] * hi["hold_time"]))
            curve.append(mid)
            if mid["overshoot_pct"] is None:
                faulted_between = (lo["hold_time"], hi["hold_time"])
                break
            if abs(mid["overshoot_pct"] - target) <= s.disturbed_tolerance_pct:
                near = [mid]
                break
            lo, hi = (mid, hi) if (mid["overshoot_pct"] - target) * (lo["overshoot_pct"] - target) > 0 else (lo, mid)
    curve.sort(key=lambda c: c["hold_time"])
    figures = ", ".join(figure(c) for c in curve)
    if near:
        best = min(near, key=lambda c: abs(c["overshoot_pct"] - target))
        hold = round(best["hold_time"], 6)
        log.append(f"Noise hold time {hold:g} s: PD's disturbed start-up overshoot {best['overshoot_pct']:.2f} % "
                   f"(the paper's {target:g} %; mean of seeds {list(s.noise_seeds)} at level {s.level:g}); "
                   f"per hold: {figures}")
    else:
        hold = DEFAULT_SAMPLE_TIME
        top = max((c for c in curve if c["overshoot_pct"] is not None), key=lambda c: c["overshoot_pct"],
                  default=None)
        why = ("PD's run faults with this noise at every hold" if top is None else
               f"the curve crosses it between {faulted_between[0]:g} s and {faulted_between[1]:g} s, but a "
               "hold between them faults PD's run" if faulted_between else
               f"the most is {top['overshoot_pct']:.2f} % at {top['hold_time']:g} s: once a sample is held "
               "over the start-up peak (the first few tenths of a second) a longer hold changes nothing, and "
               f"noise of {100 * s.level:.0f} % of PD's RMS force is small beside its start-up forces")
        log.append(f"Noise hold time: none reaches the paper's {target:g} % with PD (mean of seeds "
                   f"{list(s.noise_seeds)}, additive noise at level {s.level:g}: {figures}); {why}. The "
                   f"plant's default {hold:g} s stays")
    return hold, {"target_pct": target, "hold_time": hold, "reached": bool(near),
                  "curve": curve}


def smc_gains(sigma, lam, s: Settings) -> tuple[list[float], list[float], dict]:
    """Switching gain per coordinate from the disturbance and model-error bounds, and phi."""
    p, ref = ContinuumParams(), Reference()
    noise = s.level * np.asarray(sigma)
    dist, model = np.zeros(6), np.zeros(6)
    for t in np.arange(0.0, 1.0 / ref.frequency, 0.01):
        r = ref.sample(t)
        d = mass_matrix(r.q_ref, p)
        m = np.linalg.solve(d, force_coefficients(r.q_ref, p))
        dist = np.maximum(dist, 3.0 * np.sqrt((m ** 2) @ noise ** 2))
        b = bias_forces(r.q_ref, r.q_ref_dot, p)
        for fm, fk, fc in itertools.product((1 - s.model_error, 1 + s.model_error), repeat=3):
            ph = p.scaled(fm, fk, fc)
            err = np.linalg.solve(d, (mass_matrix(r.q_ref, ph) - d) @ r.q_ref_ddot
                                  + bias_forces(r.q_ref, r.q_ref_dot, ph) - b)
            model = np.maximum(model, np.abs(err))
    k = _round(s.smc_margin * (dist + model), 4)
    phi = _round(k * s.period / s.layer_ratio, 4)
    return k.tolist(), phi.tolist(), {"disturbance_bound": dist.tolist(), "model_error_bound": model.tolist(),
                                      "lambda": list(lam)}


def _fsmc_grid(kp, kv, lams, gammas, s: Settings) -> list[dict]:
    """Every (lambda, g) of the grid in two batched runs: spans, then the candidates."""
    ref = Reference()
    grid = list(itertools.product(lams, gammas))
    n = len(grid)
    base = {**registry.defaults("pd_fsmc"), "kp": list(kp), "kv": list(kv)}
    lam = np.array([[a] * 6 for a, _ in grid])
    gam = np.array([g * np.array(GAMMA0) for _, g in grid])
    plants = [ContinuumParams()] * n
    bare = simulate_batch(registry.build("pd_fsmc", {**base, "lambda": lam, "gamma": 0 * gam,
                                                 "span": np.ones((n, 6))}, batch=n), plants, ref, s.duration,
                          period=s.period, delay_periods=s.delay)
    e0 = bare["ref"][:, None, :] - bare["q"]
    span = np.max(np.abs(np.gradient(e0, bare["t"], axis=0) + lam[None] * e0), axis=0)
    span = np.array([_round(row, 4) for row in span])
    values = {**base, "lambda": lam, "gamma": gam, "span": span}
    run = simulate_batch(registry.build("pd_fsmc", values, batch=n), plants, ref, s.duration,
                         period=s.period, delay_periods=s.delay)
    jumps = switch_steps(kp, kv, values, n, s)
    t = run["t"]
    w = t >= t[0] + 1.0 / ref.frequency - 1e-9        # the analysed window
    e = run["ref"][:, None, :] - run["q"]
    amp = np.abs(ref.amplitude)
    out = []
    for i, (a, g) in enumerate(grid):
        q = run["q"][:, i, :]
        ok = bool(np.isinf(run["fault_time"][i]) and np.all(np.isfinite(q)))
        iae = np.trapezoid(np.abs(e[:, i, :]), t, axis=0) / (amp * t[-1]) if ok else np.full(6, np.inf)
        u = run["u"][w, i, :]
        hf = float(np.mean([high_frequency_rms(u[:, k], s.period) for k in range(6)])) if ok else np.inf
        effort = float(np.sqrt(np.mean(u ** 2))) if ok else np.inf
        ov = float(np.mean([startup_overshoot_pct(q[:, j], ref.center[j], ref.amplitude[j]) for j in range(6)]))
        rms = float(np.mean(np.sqrt(np.mean(e[w, i, :] ** 2, axis=0)) / amp * 100)) if ok else np.inf
        out.append({"lambda": a, "gamma_scale": g, "span": span[i].tolist(),
                    "objective_iae_pct": 100 * float(iae.mean()),
                    "rms_error_pct": rms, "overshoot_startup_pct": ov, "hf_force": hf, "effort": effort,
                    "switch_step": float(jumps[i]), "stable": ok})
    return out


def switch_steps(kp, kv, values: dict, n: int, s: Settings) -> np.ndarray:
    """The graph's runtime switch (the manager, ``contibot_control.blend``), batched: PD
    drives from rest, each candidate runs as a standby (adaptation frozen) and takes over
    at each of ``switch_times``, blended over ``blend_time``. Returns each candidate's
    largest step of the relayed forces between consecutive periods in any blend [N]."""
    return np.max([_switch_steps(kp, kv, values, n, s, t) for t in s.switch_times], axis=0)


def _switch_steps(kp, kv, values: dict, n: int, s: Settings, switch_time: float) -> np.ndarray:
    ref = Reference()
    plant = BatchPlant([ContinuumParams()] * n, np.tile(rest_state(ContinuumParams()), (n, 1)), np.zeros(6))
    pd = registry.build("pd", {"kp": list(kp), "kv": list(kv)}, batch=n)
    fsmc = registry.build("pd_fsmc", values, batch=n)
    fsmc.reset()
    fsmc.adaptation_enabled = False
    jump = np.zeros(n)
    last = None
    line = deque(np.zeros((n, 6)) for _ in range(s.delay))     # the plant's actuation delay
    with np.errstate(all="ignore"):
        for k in range(int(round((switch_time + 2 * s.blend_time) / s.period))):
            t = k * s.period
            q, q_dot = plant.state()
            r = ref.sample(t)
            dt = s.period if k else 0.0
            if t >= switch_time - 1e-12:
                fsmc.adaptation_enabled = True
            u_pd, u_fs = pd.update(t, dt, q, q_dot, r).u, fsmc.update(t, dt, q, q_dot, r).u
            alpha = min(1.0, max(0.0, (t - switch_time + s.period) / s.blend_time))
            u = (1.0 - alpha) * u_pd + alpha * u_fs
            if last is not None and switch_time - 1e-12 <= t <= switch_time + s.blend_time + 1e-12:
                jump = np.maximum(jump, np.max(np.abs(u - last), axis=1))
            last = u
            applied = np.clip(u, -200.0, 200.0)
            if line:
                line.append(applied)
                applied = line.popleft()
            plant.advance(applied, s.period)
    return np.where(np.isfinite(jump), jump, np.inf)


def fsmc_search(kp, kv, pd_overshoot: float, s: Settings, log: list[str]) -> tuple[dict, list[dict]]:
    """lambda, adaptation gains and span of PD+FSMC (module docstring)."""
    def admissible(c: dict) -> bool:
        return c["stable"] and c["hf_force"] <= s.chatter_fraction * c["effort"] and \
            c["overshoot_startup_pct"] <= pd_overshoot and c["switch_step"] <= s.max_switch_step
    coarse = _fsmc_grid(kp, kv, s.lambdas, s.gamma_scales if s.delay == 0 else s.delay_gamma_scales, s)
    ok = [c for c in coarse if admissible(c)]
    if not ok:
        raise RuntimeError("PD+FSMC search: no candidate of the coarse grid is stable without chattering")
    best = min(ok, key=lambda c: c["objective_iae_pct"])
    r = np.sqrt(2.0)
    fine = _fsmc_grid(kp, kv, [_round(np.array([best["lambda"] * f]), 4)[0] for f in (1 / r, 1.0, r)],
                      [_round(np.array([best["gamma_scale"] * f]), 4)[0] for f in (1 / r, 1.0, r)], s)
    ok = [c for c in fine if admissible(c)] or [best]
    best = min(ok, key=lambda c: c["objective_iae_pct"])
    gamma = _round(best["gamma_scale"] * np.array(GAMMA0), 6).tolist()
    log.append(f"PD+FSMC: {len(coarse) + len(fine)} candidates in 4 batched runs; lambda {best['lambda']:g}, "
               f"gamma {best['gamma_scale']:g} x {list(GAMMA0)}, span {best['span']}; objective "
               f"{best['objective_iae_pct']:.3f} %, RMS error {best['rms_error_pct']:.2f} %, start-up "
               f"overshoot {best['overshoot_startup_pct']:.2f} % (undisturbed)")
    return {"lambda": [best["lambda"]] * 6, "gamma": gamma, "span": best["span"]}, coarse + fine


def calibrate(s: Settings) -> tuple[dict, dict]:
    """(ROS parameters file content, calibration record)."""
    t0 = time.monotonic()
    log: list[str] = []
    kp, kv, pd_record = pd_search(s, log)
    margins = pd_margins(kp, kv, s.period)
    if s.delay == 0 and (margins["gain_margin"] < 2.0 or margins["radius_delayed"] >= 1.0):
        default = s.period == Settings.period and s.delay == Settings.delay
        raise (RuntimeError if default else CannotServe)(
            f"PD gains without the required margins at {1 / s.period:g} Hz: {margins}")
    if s.delay > 0:
        # The paper's overshoot is the baseline's definition: kept, and what it costs said.
        at = law_margins(PDLaw(kp, kv), s.period, s.delay)
        margins["at_delay"] = at.as_dict()
        if not at.meets():
            short = [what for what, ok in ((f"gain margin {at.gain_margin:.2f} < 2", at.gain_margin >= 2.0),
                                           (f"phase margin {at.phase_margin_deg:.1f} deg < 30 deg",
                                            at.phase_margin_deg >= 30.0)) if not ok]
            log.append(f"PD keeps the paper's {s.target_overshoot_pct} % with {s.delay} period(s) of delay at "
                       f"gain margin {at.gain_margin:.2f}, phase margin {at.phase_margin_deg:.1f} deg: short on "
                       f"{' and '.join(short) or 'the gain floor'} (python -m contibot_analysis.frontier "
                       "shows what lower stiffness costs)")
    sigma = sigma_reference(kp, kv, s)
    hold, hold_record = hold_search(kp, kv, sigma, s, log)
    if hold != DEFAULT_SAMPLE_TIME:
        # (The offline study and the sweep draw their noise with the default hold.)
        raise RuntimeError(f"the noise hold {hold:g} s reaches PD's {s.disturbed_overshoot_pct:g} %, but the "
                           f"offline study carries only the default {DEFAULT_SAMPLE_TIME:g} s")
    fsmc, candidates = fsmc_search(kp, kv, float(np.mean(pd_record["overshoot_pct"])), s, log)
    k, phi, smc_record = smc_gains(sigma, fsmc["lambda"], s)
    log.append(f"SMC: lambda {fsmc['lambda'][0]:g} (PD+FSMC's surface), K {k} (acceleration units), "
               f"phi {phi}: K T / phi = {s.layer_ratio}")
    log.append(f"Disturbance reference sigma {sigma} N (RMS of the calibrated PD's undisturbed force)")
    params = plain({
        "/**/pd_controller": {"ros__parameters": {"kp": kp.tolist(), "kv": kv.tolist()}},
        "/**/pd_fsmc_controller": {"ros__parameters": {"kp": kp.tolist(), "kv": kv.tolist(), **fsmc}},
        "/**/smc_controller": {"ros__parameters": {"lambda": fsmc["lambda"], "k": k, "phi": phi}},
        "/**/plant": {"ros__parameters": {"disturbance_mode": "additive", "disturbance_sigma": sigma}},
    })
    record = plain({"settings": asdict(s), "pd": {**pd_record, "margins": margins},
              "pd_fsmc_candidates": candidates, "smc": smc_record, "sigma": sigma, "noise_hold": hold_record,
              "seconds": round(time.monotonic() - t0, 1), "result_hash": params_hash(params), "log": log})
    record["report_lines"] = report_lines(record, params)
    return params, record


def plain(x):
    """numpy scalars and arrays inside x as Python floats and lists (for YAML)."""
    if isinstance(x, dict):
        return {k: plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple, np.ndarray)):
        return [plain(v) for v in x]
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    return x


def params_hash(params: dict) -> str:
    """sha256 of the parameters as YAML (sorted keys): what a bag records as custom_data."""
    return hashlib.sha256(yaml.safe_dump(params, sort_keys=True).encode()).hexdigest()[:16]


def report_lines(record: dict, params: dict) -> list[str]:
    s, m = record["settings"], record["pd"]["margins"]
    lines = ["What the paper does not print is calibrated offline, on the undisturbed plant only "
             "(`contibot_analysis.calibrate`, module docstring for every step):", "",
             *[f"- {line}" for line in record["log"]],
             f"- PD loop linearised at rest: spectral radius {m['radius']:.4f} at T = {s['period']} s, gain "
             f"margin {m['gain_margin']:.2f} (lockstep), {m['gain_margin_delayed']:.2f} with one period of delay "
             f"(radius {m['radius_delayed']:.4f}).",
             f"- SMC bounds (acceleration units): disturbance (3 sigma at level {s['level']}) "
             f"{[round(x, 1) for x in record['smc']['disturbance_bound']]}, model error "
             f"(+/-{100 * s['model_error']:.0f} %) "
             f"{[round(x, 1) for x in record['smc']['model_error_bound']]}, margin {s['smc_margin']}.",
             f"- Parameters hash {record['result_hash']}; the search took {record['seconds']} s.", "",
             "PD+FSMC candidates (objective: mean IAE / (|A| t_end) over the undisturbed run; admissible: "
             f"stable, HF force <= {100 * s['chatter_fraction']:g} % of the RMS force, start-up overshoot "
             f"<= PD's, the switch from PD steps the forces by <= {s['max_switch_step']:g} N):", "",
             "| lambda | gamma scale | objective % | RMS error % | start-up overshoot % | HF force N | "
             "switch step N | stable |", "|---|---|---|---|---|---|---|---|"]
    for c in record["pd_fsmc_candidates"]:
        lines.append(f"| {c['lambda']:g} | {c['gamma_scale']:g} | {c['objective_iae_pct']:.3f} | "
                     f"{c['rms_error_pct']:.2f} | {c['overshoot_startup_pct']:.2f} | {c['hf_force']:.3g} | "
                     f"{c['switch_step']:.3g} | {'yes' if c['stable'] else 'no'} |")
    return lines


def write(out: Path, params: dict, record: dict) -> None:
    out.mkdir(parents=True, exist_ok=True)
    head = ("# Generated by scripts/calibrate.sh (contibot_analysis.calibrate); do not edit by hand.\n"
            f"# Parameters hash {record['result_hash']}. The search: calibration.yaml beside this file.\n")
    (out / "calibrated.yaml").write_text(head + yaml.safe_dump(params, sort_keys=False, default_flow_style=None))
    (out / "calibration.yaml").write_text(head + yaml.safe_dump(record, sort_keys=False, width=120,
                                                                default_flow_style=None))


PLANT_STEP_MS = 1               # the offline plant integrates in 1 ms steps


RATE_RANGE = (50.0, 1000.0)     # [Hz]: periods of 1 to 20 plant steps


def rate_arg(text: str) -> float:
    """--rate: a control rate from 50 to 1000 Hz whose period is a whole number of the
    plant's 1 ms step (a plain decimal number, as calibrate.sh checks it)."""
    plain = re.fullmatch(r"[0-9]+(\.[0-9]+)?", text.strip()) is not None
    rate = float(text) if plain else math.nan
    steps = 1000.0 / rate if RATE_RANGE[0] <= rate <= RATE_RANGE[1] else math.nan
    if not (math.isfinite(steps) and abs(steps - round(steps)) < 1e-9):
        raise argparse.ArgumentTypeError(
            f"--rate must be a rate from {RATE_RANGE[0]:g} to {RATE_RANGE[1]:g} Hz whose period is a whole "
            f"number of the plant's {PLANT_STEP_MS} ms step (1000, 500, 250, 200, 125, 100 ... 50), "
            f"got {text!r}")
    return rate


def delay_arg(text: str) -> int:
    """--delay: the plant's actuation_delay, whole periods within its bound."""
    if not text.strip().isdigit() or int(text) > MAX_DELAY:
        raise argparse.ArgumentTypeError(
            f"--delay must be a whole number of periods from 0 to {MAX_DELAY}, got {text!r}")
    return int(text)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Calibrate the gains the paper leaves unspecified (offline).")
    ap.add_argument("--out", type=Path, required=True, help="folder of calibrated.yaml and calibration.yaml "
                    "(scripts/calibrate.sh: the contibot_control package's config)")
    ap.add_argument("--check", action="store_true", help="recompute and compare with the files in --out")
    ap.add_argument("--rate", type=rate_arg, default=1.0 / Settings.period,
                    help=f"control rate calibrated for [Hz] (default {1.0 / Settings.period:g})")
    ap.add_argument("--delay", type=delay_arg, default=Settings.delay,
                    help=f"actuation delay calibrated for [periods] (default {Settings.delay})")
    args = ap.parse_args(argv)
    try:
        params, record = calibrate(Settings(period=round(1.0 / args.rate, 12), delay=args.delay))
    except CannotServe as exc:
        print(f"calibrate: cannot calibrate for {args.rate:g} Hz with {args.delay} period(s) of delay: {exc}",
              file=sys.stderr)
        return 2
    except RuntimeError as exc:
        print(f"calibrate: {exc}", file=sys.stderr)
        return 1
    if args.check:
        path = args.out / "calibrated.yaml"
        try:
            stored = yaml.safe_load(path.read_text())
        except (OSError, yaml.YAMLError) as exc:
            print(f"calibrate: cannot read {path}: {exc}", file=sys.stderr)
            return 1
        if stored != params:
            print(f"calibrate: {path} differs from a new calibration (hash {params_hash(params)})", file=sys.stderr)
            return 1
        print(f"calibrate: {path} reproduced (hash {params_hash(params)})")
        return 0
    write(args.out, params, record)
    print("\n".join(record["log"]))
    print(f"calibrate: wrote {args.out}/calibrated.yaml and calibration.yaml in {record['seconds']} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
