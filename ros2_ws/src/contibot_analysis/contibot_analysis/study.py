"""The offline study beside the recorded runs: seeds, sensitivity, model error, sweep.

    python -m contibot_analysis.study --params calibrated.yaml --out DIR [--seeds 5] [--workers 2]

Everything runs the offline closed loop (``contibot_control.closed_loop``: the plant core,
the law and the plant node's command gate, sampled like lockstep; the report checks it
against the recorded bags of seed 1) or its batched form (``batch_loop``, checked against
the single loop by a test), with the gains of the parameters file:

- seeds: every controller without disturbance and at ``--level`` for seeds 1..N; also SMC
  with the sign function (phi = K T / 10, the textbook law whose chattering the paper
  names) beside the calibrated boundary layer;
- sensitivity (batched): start-up overshoot and RMS error of PD and PD+FSMC against the
  noise level (0 to 2x) and of PD+FSMC against lambda (span re-derived per lambda by
  the calibration's rule, the rest as calibrated);
- model error (4 s runs): the controllers' model off by +/-20 % in masses, springs,
  dampers (one at a time and all together), and all three together from -50 % to
  +100 %, to see where each model-based controller breaks (PD uses no model);
- the robustness sweep (``sweep``): plants drawn within +/-20 % with the calibrated gains;
- timing: every controller with 0 to 3 periods of actuation delay (the idealised loop,
  a real stack's read-update-write, the plant's default, then one and two periods more:
  the robustness the calibration asks for), undisturbed and at ``--level`` with seed 1,
  and undisturbed at 200 Hz, with each law's margins (gain, phase, delay) on the plant's
  default delay; its 500 Hz delay-0 runs are the claims table's idealised column.

Writes ``study.json`` (cases, curves, report lines, figure names), ``study_traces.npz``
(seed-1 and undisturbed trajectories for the lockstep check) and the figures.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import yaml

from contibot_common.params import file_values
from contibot_control import registry
from contibot_control.closed_loop import simulate
from contibot_control.reference import Reference
from contibot_model.actuation import DEFAULT_ACTUATION_DELAY
from contibot_model.disturbance import DEFAULT_SAMPLE_TIME, SIGMA_REFERENCE, BandLimitedNoise
from contibot_model.dynamics import ContinuumParams

from .batch_loop import simulate_batch
from .evaluation import evaluate
from .margins import law_margins
from .metrics import reference_fit
from .study_report import write_report
from .sweep import chunk_metrics, draw_params, one_compiled_thread

LAWS = ("pd", "smc", "pd_fsmc")
MODEL_CASES = [(f"{name} {sign}20 %", {f"{name}_error": s * 0.2})
               for name in ("mass", "spring", "damping") for sign, s in (("+", 1), ("-", -1))]
MODEL_CASES += [(f"all {100 * x:+.0f} %", {"mass_error": x, "spring_error": x, "damping_error": x})
                for x in (-0.5, -0.3, -0.2, 0.2, 0.4, 0.6, 1.0)]
MODEL_DURATION = 4.0      # model-error and sensitivity runs [s]: two reference periods
LAMBDAS = (5.0, 10.0, 14.14, 20.0, 28.28, 40.0, 56.57)
LEVEL_FACTORS = (0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0)
SWEEP_SPREAD = 0.2        # the sweep's plants: masses and springs within +/- 20 % of the nominal
DELAYS = (0, 1, 2, 3)     # actuation delays of the timing runs [periods]: idealised, a real loop, +1, +2
SLOW_RATE = 200.0         # the timing runs' second rate [Hz], undisturbed (realtime's default)


def gains(params: dict, law: str) -> dict:
    """The law's values: its defaults overridden by the parameters file."""
    return {**registry.defaults(law), **file_values(params, f"{law}_controller")}


def _summary(trace, nominal_q=None) -> dict:
    fit = reference_fit(trace.t, trace.q_ref, frequency=Reference().frequency)
    return evaluate(trace.t, trace.q, trace.q_ref, trace.u, fit, nominal_q, trace.fault)["summary"]


def seeds_job(law: str, variant: str, values: dict, level: float, seeds: list[int], mode: str,
              sigma: list[float], duration: float, model_label: str | None = None,
              keep_traces: bool = False) -> dict:
    """One controller without disturbance and for each seed; (cases, traces)."""
    ref = Reference()
    nominal = simulate(registry.build(law, values), ref, duration=duration, stop_on_fault=True)
    meta = {"controller": variant, "mode": mode, "model_error": model_label is not None,
            "model_error_label": model_label}
    cases = [{**meta, "disturbance": 0.0, "seed": None, "summary": _summary(nominal)}]
    traces = {f"{variant}/0": nominal.q, f"{variant}/0/u": nominal.u, f"{variant}/0/t": nominal.t} \
        if keep_traces else {}
    for seed in seeds:
        trace = simulate(registry.build(law, values), ref, duration=duration, disturbance=level, seed=seed,
                         disturbance_mode=mode, sigma=sigma, stop_on_fault=True)
        nominal_q = nominal.q if len(nominal.t) >= len(trace.t) else None
        cases.append({**meta, "disturbance": level, "seed": seed, "summary": _summary(trace, nominal_q)})
        if keep_traces and seed == seeds[0]:
            traces[f"{variant}/{seed}"] = trace.q
    return {"cases": cases, "traces": traces}


def _batch_summaries(law: str, values: dict, noises: list, duration: float) -> list[dict]:
    ref = Reference()
    n = len(noises)
    run = simulate_batch(registry.build(law, values, batch=n), [ContinuumParams()] * n, ref, duration, noises)
    fit = reference_fit(run["t"], run["ref"], frequency=ref.frequency)
    out = []
    for i in range(n):
        fault = "" if np.isinf(run["fault_time"][i]) else f"left the physical range at t={run['fault_time'][i]:.3f} s"
        s = evaluate(run["t"], run["q"][:, i, :], run["ref"], run["u"][:, i, :], fit, fault=fault)["summary"]
        out.append({k: s[k] for k in ("overshoot_startup_pct", "rms_error_pct", "chattering_hf", "diverged")})
    return out


def level_job(law: str, values: dict, level: float, seeds: list[int], mode: str, sigma: list[float],
              duration: float) -> dict:
    """Metrics against the noise level, 0 to 2x ``level``, every seed, one batched run."""
    levels = [f * level for f in LEVEL_FACTORS]
    plan = [(lv, s) for lv in levels for s in (seeds if lv > 0 else [None])]
    noises = [None if s is None else BandLimitedNoise(lv, seed=s, mode=mode, sigma=sigma) for lv, s in plan]
    rows = _batch_summaries(law, values, noises, duration)
    return {"law": law, "levels": levels, "rows": [{"level": lv, "seed": s, **r} for (lv, s), r in zip(plan, rows)]}


def lambda_job(values: dict, level: float, seeds: list[int], mode: str, sigma: list[float],
               duration: float) -> dict:
    """PD+FSMC against lambda: span from the S range under the PD part (the calibration's
    rule) for each lambda, then undisturbed and every seed, batched."""
    ref = Reference()
    n = len(LAMBDAS)
    lam = np.array([[x] * 6 for x in LAMBDAS])
    bare = simulate_batch(registry.build("pd_fsmc", {**values, "lambda": lam, "gamma": [0.0] * 6,
                                                 "span": np.ones((n, 6))}, batch=n),
                          [ContinuumParams()] * n, ref, duration)
    e0 = bare["ref"][:, None, :] - bare["q"]
    span = np.max(np.abs(np.gradient(e0, bare["t"], axis=0) + lam[None] * e0), axis=0)
    plan = [(i, s) for i in range(n) for s in [None, *seeds]]
    noises = [None if s is None else BandLimitedNoise(level, seed=s, mode=mode, sigma=sigma) for _, s in plan]
    batch = {**values, "lambda": np.array([lam[i] for i, _ in plan]), "span": np.array([span[i] for i, _ in plan])}
    rows = _batch_summaries("pd_fsmc", batch, noises, duration)
    return {"lambdas": list(LAMBDAS), "rows": [{"lambda": LAMBDAS[i], "seed": s, **r} for (i, s), r in zip(plan, rows)]}


def timing_job(law: str, values: dict, level: float, seed: int, mode: str, sigma: list[float],
               duration: float) -> dict:
    """One controller on each actuation delay of DELAYS (the plant's actuation_delay, the
    offline loop equal to lockstep), undisturbed and at ``level`` with ``seed``, at the
    calibrated 500 Hz; then undisturbed at SLOW_RATE. Each 500 Hz row has the table's
    figures and the whole summary (the claims on the idealised loop). With them, the
    margins of the law's linear part at both rates on the plant's default delay
    (``margins.law_margins``; PD+FSMC adapts and has none)."""
    ref = Reference()
    keys = ("overshoot_startup_pct", "rms_error_pct", "diverged", "fault")
    rows = []
    for delay in DELAYS:
        nominal_q = None
        for lv in (0.0, level) if level > 0 else (0.0,):
            trace = simulate(registry.build(law, values), ref, duration=duration, delay_periods=delay,
                             disturbance=lv, seed=seed, disturbance_mode=mode, sigma=sigma, stop_on_fault=True)
            summary = _summary(trace, nominal_q if nominal_q is not None and len(nominal_q) >= len(trace.t)
                               else None)
            nominal_q = trace.q if lv == 0.0 else nominal_q
            rows.append({"delay": delay, "disturbance": lv, **{k: summary[k] for k in keys}, "summary": summary})
    for delay in DELAYS:
        trace = simulate(registry.build(law, values), ref, duration=duration, period=1.0 / SLOW_RATE,
                         delay_periods=delay, stop_on_fault=True)
        summary = _summary(trace)
        rows.append({"delay": delay, "disturbance": 0.0, "rate": SLOW_RATE, **{k: summary[k] for k in keys}})
    margins = {} if law == "pd_fsmc" else {
        f"{rate:g}": law_margins(registry.build(law, values), 1.0 / rate, DEFAULT_ACTUATION_DELAY).as_dict()
        for rate in (500.0, SLOW_RATE)}
    return {"law": law, "seed": seed, "rows": rows, "margins": margins, "margins_delay": DEFAULT_ACTUATION_DELAY}


def sweep_job(law: str, values: dict, plants: int, level: float, mode: str, duration: float) -> dict:
    params = draw_params(plants, SWEEP_SPREAD, seed=1)
    seeds = [100000 + i for i in range(plants)]
    rows = chunk_metrics(law, params, duration, level, seeds, mode, values)
    return {"law": law, "level": level, "spread": SWEEP_SPREAD, "duration": duration, "rows": rows}


def run_study(params: dict, level: float, seeds: list[int], duration: float, workers: int,
              sweep_plants: int) -> tuple[dict, dict]:
    plant = params.get("/**/plant", {}).get("ros__parameters", {})
    mode = plant.get("disturbance_mode", "additive")
    sigma = plant["disturbance_sigma"]
    values = {law: gains(params, law) for law in LAWS}
    sign = dict(values["smc"], phi=[k * 0.002 / 10.0 for k in values["smc"]["k"]])
    jobs = [(seeds_job, (law, law, values[law], level, seeds, mode, sigma, duration), {"keep_traces": True})
            for law in LAWS]
    jobs.append((seeds_job, ("smc", "smc_sign", sign, level, seeds, mode, sigma, duration), {"keep_traces": True}))
    # PD uses no model: one run of it at the same length is every model-error case's baseline.
    jobs.append((seeds_job, ("pd", "pd", values["pd"], level, seeds[:1], mode, sigma, MODEL_DURATION,
                             "any (PD uses no model)"), {}))
    for label, error in MODEL_CASES:
        for law in ("smc", "pd_fsmc"):
            jobs.append((seeds_job, (law, law, {**values[law], **error}, level, seeds[:1], mode, sigma,
                                     MODEL_DURATION, label), {}))
    jobs += [(level_job, (law, values[law], level, seeds[:3], mode, sigma, MODEL_DURATION), {}) for law in LAWS]
    jobs.append((lambda_job, (values["pd_fsmc"], level, seeds[:3], mode, sigma, MODEL_DURATION), {}))
    jobs += [(sweep_job, (law, values[law], sweep_plants, lv, mode, MODEL_DURATION), {})
             for law in LAWS for lv in (0.0, level) if sweep_plants > 0]
    jobs += [(timing_job, (law, values[law], level, seeds[0], mode, sigma, duration), {}) for law in LAWS]
    # One compiled thread per worker: the workers share the cores (numba's parallel
    # kernels with a thread per core in each worker oversubscribe them several times).
    with ProcessPoolExecutor(max_workers=workers, initializer=one_compiled_thread) as pool:
        futures = [pool.submit(fn, *args, **kw) for fn, args, kw in jobs]
        results = [(fn.__name__, f.result()) for (fn, _, _), f in zip(jobs, futures)]
    study = {"level": level, "mode": mode, "sigma": sigma, "seeds": seeds, "duration": duration,
             "disturbance_text": (f"band-limited white noise added to each actuator force, sigma_j = level x "
                                  f"{sigma} N ({SIGMA_REFERENCE}), held {DEFAULT_SAMPLE_TIME:g} s, one seeded "
                                  "sequence for every controller" if mode == "additive" else
                                  "band-limited white noise, level x |u_j| on each actuator force"),
             "cases": [], "model_error": [], "levels": [], "lambda": None, "sweep": [], "timing": []}
    traces: dict = {}
    for name, r in results:
        if name == "seeds_job":
            for c in r["cases"]:
                (study["model_error"] if c["model_error"] else study["cases"]).append(c)
            traces.update(r["traces"])
        elif name == "level_job":
            study["levels"].append(r)
        elif name == "lambda_job":
            study["lambda"] = r
        elif name == "timing_job":
            study["timing"].append(r)
        else:
            study["sweep"].append(r)
    return study, traces


def chattering_figure(study: dict, traces: dict, out: Path) -> None:
    """The forces of SMC with the sign function, SMC with its boundary layer and PD+FSMC,
    undisturbed: a stretch of the analysed window and the spectra."""
    from . import figures
    from .metrics import CHATTER_CUTOFF_HZ
    series = []
    for key, label in (("smc_sign", "SMC, sign function"), ("smc", "SMC, boundary layer"), ("pd_fsmc", "PD+FSMC")):
        if f"{key}/0/u" in traces:
            t = traces[f"{key}/0/t"]
            series.append({"label": label, "t": t, "u": traces[f"{key}/0/u"], "window": [t[0] + 2.0, t[-1]]})
    if len(series) < 2:
        return
    figures.chattering(series, out / "chattering_offline.png", "Chattering without disturbance (offline)",
                       (2.0, 2.2), CHATTER_CUTOFF_HZ)
    study["figures"].append("chattering_offline.png")


def background() -> None:
    """Lower this study's priority. Where the kernel schedules by session (autogroup), nice
    acts only within a session and each session gets an equal share, so a study started with
    setsid would take half the machine from the runs beside it whatever its nice: then its
    session's group gets nice 10 (only when this process leads its session, so that a user's
    terminal is never lowered), which whoever started it can set back to 0 by writing to
    /proc/PID/autogroup (run.sh does, after its runs). The process gets nice 10 as well,
    for kernels that do not group by session (autogroup off, or cpu cgroups)."""
    os.nice(max(0, 10 - os.nice(0)))
    group = Path("/proc/self/autogroup")
    if os.getsid(0) == os.getpid() and group.exists():
        try:
            group.write_text("10")
        except OSError as exc:
            print(f"study: --background: cannot lower the session's group ({exc})", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Offline study: seeds, sensitivity, model error, sweep.")
    ap.add_argument("--params", type=Path, required=True, help="ROS parameters file (calibrated.yaml)")
    ap.add_argument("--out", type=Path, required=True, help="output folder")
    ap.add_argument("--level", type=float, default=0.4, help="disturbance level (default 0.4)")
    ap.add_argument("--seeds", type=int, default=5, help="seeds 1..N per disturbed case (default 5, >= 1)")
    ap.add_argument("--duration", type=float, default=6.0, help="robot time per run [s] (default 6, >= 3)")
    ap.add_argument("--sweep-plants", type=int, default=24, help="plants of the robustness sweep (0: none)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--background", action="store_true",
                    help="low priority, beside runs that must not be slowed: nice 10, and its "
                         "session's scheduling group at nice 10 when it leads its session (setsid)")
    args = ap.parse_args(argv)
    problems = [msg for bad, msg in (
        (not 0 < args.level <= 5, "--level must be in (0, 5]"), (args.seeds < 1, "--seeds must be >= 1"),
        (not 3 <= args.duration <= 600, "--duration must be 3 to 600 s"),
        (args.sweep_plants < 0, "--sweep-plants must be >= 0"), (args.workers < 1, "--workers must be >= 1"))
        if bad]
    if problems:
        print("study: " + "; ".join(problems), file=sys.stderr)
        return 2
    try:
        params = yaml.safe_load(args.params.read_text())
        if not isinstance(params, dict) or "disturbance_sigma" not in params.get("/**/plant", {}).get(
                "ros__parameters", {}):
            raise ValueError("no /**/plant disturbance_sigma (a calibrated.yaml is expected)")
    except (OSError, yaml.YAMLError, ValueError, AttributeError) as exc:
        print(f"study: {args.params}: {exc}", file=sys.stderr)
        return 1
    if args.background:
        background()
    t0 = time.monotonic()
    study, traces = run_study(params, args.level, list(range(1, args.seeds + 1)), args.duration,
                              args.workers, args.sweep_plants)
    args.out.mkdir(parents=True, exist_ok=True)
    write_report(study, args.out)
    chattering_figure(study, traces, args.out)
    study["seconds"] = round(time.monotonic() - t0, 1)
    (args.out / "study.json").write_text(json.dumps(study, indent=1, default=float))
    np.savez_compressed(args.out / "study_traces.npz", **traces)
    print(f"study: {len(study['cases']) + len(study['model_error'])} runs and the sensitivity and sweep "
          f"batches in {study['seconds']} s -> {args.out}/study.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
