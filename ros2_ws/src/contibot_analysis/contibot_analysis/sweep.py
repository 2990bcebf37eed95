"""Monte Carlo robustness sweep: N plants around the nominal, batched, under each law.

Every plant's masses (and inertias) and springs are drawn independently per module,
uniformly within +/- spread of the nominal (seeded); the controllers keep the nominal
model. Each chunk of plants is one batched simulation (``BatchPlant`` + the laws on
(N, 6) arrays, sampled like lockstep: forces held for one control period), so plant i
of a chunk is exactly the single-plant run of its parameters. Where numba is available
the plants and the laws run compiled (``contibot_model.compiled``, ``sweep_kernels``).
Chunks run in parallel on
every core (a process pool), or on a Dask cluster with ``--dask ADDRESS`` (optional:
``pip install "dask[distributed]"``; the chunk function is a plain picklable function,
so any ``concurrent.futures``-style executor serves). Checked against a two-worker
LocalCluster on 127.0.0.1: the same rows as the local pool, to the bit.

    python -m contibot_analysis.sweep --plants 200 --spread 0.2 --out results/sweep

Writes ``sweep.json`` (per plant, controller and joint: start-up overshoot %, RMS error),
``summary.md`` and ``sweep.png``.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

from contibot_control import registry
from contibot_control.reference import Reference
from contibot_model import compiled
from contibot_model.disturbance import BandLimitedNoise
from contibot_model.dynamics import JOINT_NAMES, ContinuumParams

from . import sweep_kernels
from .batch_loop import simulate_batch
from .evaluation import evaluate
from .metrics import reference_fit

LAWS = ("pd", "smc", "pd_fsmc")
SAMPLE_TIME = 0.01


def draw_params(n: int, spread: float, seed: int) -> list[ContinuumParams]:
    """n parameter sets: masses/inertias and springs per module within +/- spread."""
    base = ContinuumParams()
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        fm, fk1, fk2 = (rng.uniform(1 - spread, 1 + spread, 3) for _ in range(3))
        out.append(ContinuumParams(m=tuple(fm * base.m), I=tuple(fm * np.asarray(base.I)),
                                   k1=tuple(fk1 * base.k1), k2=tuple(fk2 * base.k2),
                                   c1=base.c1, c2=base.c2, s0=base.s0, l=base.l, g=base.g))
    return out


def chunk_metrics(law_name: str, params: list[ContinuumParams], duration: float,
                  disturbance: float, seeds: list[int], mode: str = "additive",
                  values: dict | None = None) -> list[dict]:
    """Per-plant metrics of one chunk (runs in a worker process). values: the law's
    parameters (default: its defaults, the calibrated values)."""
    n = len(params)
    values = values or registry.defaults(law_name)
    # compiled where numba is available (``sweep_kernels``: the same law, to 1e-12)
    law = sweep_kernels.BatchLaw.make(law_name, values, n) or registry.build(law_name, values, batch=n)
    reference = Reference()
    noises = [BandLimitedNoise(disturbance, SAMPLE_TIME, s, mode) if disturbance > 0 else None for s in seeds]
    run = simulate_batch(law, params, reference, duration, noises)
    fit = reference_fit(run["t"], run["ref"], frequency=reference.frequency)
    rows = []
    for i in range(n):
        q = run["q"][:, i, :]
        ev = evaluate(run["t"], q, run["ref"], run["u"][:, i, :], fit,
                      fault="" if np.isinf(run["fault_time"][i]) else f"left the physical range at "
                      f"t={run['fault_time'][i]:.3f} s")
        diverged = ev["summary"]["diverged"]
        row = {"controller": law_name, "seed": seeds[i], "diverged": bool(diverged), "joints": {},
               "summary": {k: ev["summary"][k] for k in ("overshoot_startup_pct", "rms_error_pct")}}
        if not diverged:
            for r in ev["joints"]:
                row["joints"][r["joint"]] = {"overshoot_pct": r["overshoot_startup_pct"],
                                             "rms_error": r["rms_error"], "rms_error_pct": r["rms_error_pct"]}
        rows.append(row)
    return rows


def make_executor(dask: str | None, workers: int) -> Executor:
    if dask:
        try:
            from dask.distributed import Client
        except ImportError:
            raise SystemExit("sweep: --dask needs dask.distributed (pip install 'dask[distributed]')")
        return Client(dask).get_executor()
    return ProcessPoolExecutor(max_workers=workers, initializer=one_compiled_thread)


def one_compiled_thread() -> None:
    """Pool workers share the cores: one compiled thread each."""
    if compiled.enabled():
        import numba
        numba.set_num_threads(1)


def summarize(rows: list[dict], args) -> str:
    lines = [f"# Robustness sweep: {args.plants} plants, masses and springs within "
             f"+/-{args.spread * 100:.0f} % (seed {args.seed}), disturbance {args.disturbance} "
             f"({args.disturbance_mode})",
             "",
             "Each plant is drawn independently; every controller keeps the nominal model and its "
             "default (calibrated) gains. Start-up overshoot and RMS error as defined in the comparison "
             "report. Figures: median / 90th percentile / worst over the plants that did not diverge.",
             "", "| controller | diverged | joint | overshoot % (med / p90 / max) | RMS error (med / p90 / max) |",
             "|---|---|---|---|---|"]
    for law in LAWS:
        mine = [r for r in rows if r["controller"] == law]
        ok = [r for r in mine if not r["diverged"]]
        for name in JOINT_NAMES:
            if not ok:
                lines.append(f"| {law} | {len(mine)}/{len(mine)} | {name} | - | - |")
                continue
            ov = np.array([r["joints"][name]["overshoot_pct"] for r in ok])
            rms = np.array([r["joints"][name]["rms_error"] for r in ok])
            lines.append(f"| {law} | {len(mine) - len(ok)}/{len(mine)} | {name} | "
                         f"{np.median(ov):.2f} / {np.percentile(ov, 90):.2f} / {ov.max():.2f} | "
                         f"{np.median(rms):.2e} / {np.percentile(rms, 90):.2e} / {rms.max():.2e} |")
    by = {(r["controller"], r["seed"]): r for r in rows}
    wins = [all(by[("pd_fsmc", s)]["joints"][j]["rms_error"] < by[("pd", s)]["joints"][j]["rms_error"]
                for j in JOINT_NAMES)
            for s in {r["seed"] for r in rows}
            if not by[("pd_fsmc", s)]["diverged"] and not by[("pd", s)]["diverged"]]
    if wins:
        lines += ["", f"PD+FSMC has a lower RMS error than PD on every joint for "
                  f"{sum(wins)} of {len(wins)} plants."]
    return "\n".join(lines) + "\n"


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, 3, figsize=(12, 6), constrained_layout=True)
    counts = {law: (sum(r["diverged"] for r in rows if r["controller"] == law),
                    sum(1 for r in rows if r["controller"] == law)) for law in LAWS}
    ticks = [f"{law}\n{counts[law][0]}/{counts[law][1]} diverged" for law in LAWS]
    for ax, name in zip(axes.flat, JOINT_NAMES):
        data = [[r["joints"][name]["rms_error_pct"] for r in rows if r["controller"] == law and not r["diverged"]]
                for law in LAWS]
        ax.boxplot([d if d else [np.nan] for d in data], tick_labels=ticks)
        ax.set_yscale("log")
        ax.set_ylabel("RMS error / amplitude [%]")
        ax.set_title(f"{name}: RMS error (plants that did not diverge)", fontsize=9)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None, prog: str | None = None) -> int:
    ap = argparse.ArgumentParser(prog=prog, description="Monte Carlo robustness sweep of PD, SMC and PD+FSMC.")
    ap.add_argument("--plants", type=int, default=120, help="number of plants (default 120)")
    ap.add_argument("--spread", type=float, default=0.2, help="relative spread of masses and springs (default 0.2)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--duration", type=float, default=4.0, help="simulated seconds per run (default 4)")
    ap.add_argument("--disturbance", type=float, default=0.0, help="noise level, e.g. 0.4 (default 0)")
    ap.add_argument("--disturbance-mode", choices=("additive", "multiplicative"), default="additive",
                    help="noise mode (contibot_model.disturbance; default additive)")
    ap.add_argument("--chunk", type=int, default=500, help="plants per batched simulation (default 500)")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="worker processes (default: every core)")
    ap.add_argument("--dask", help="address of a Dask scheduler to run the chunks on instead")
    ap.add_argument("--out", type=Path, default=Path("results") / time.strftime("sweep-%Y%m%d-%H%M%S"))
    args = ap.parse_args(argv)
    problems = [msg for bad, msg in (
        (args.plants < 1, "--plants must be >= 1"), (not 0 <= args.spread < 1, "--spread must be in [0, 1)"),
        (not args.duration >= 2.5, "--duration must be >= 2.5 s (metrics start after the first 2 s period)"),
        (not 0 <= args.disturbance <= 10, "--disturbance must be in [0, 10]"),
        (args.chunk < 1, "--chunk must be >= 1"), (args.workers < 1, "--workers must be >= 1")) if bad]
    if problems:
        print("sweep: " + "; ".join(problems), file=sys.stderr)
        return 2
    params = draw_params(args.plants, args.spread, args.seed)
    seeds = [args.seed * 100000 + i for i in range(args.plants)]
    jobs = [(law, params[i:i + args.chunk], seeds[i:i + args.chunk])
            for law in LAWS for i in range(0, args.plants, args.chunk)]
    rows: list[dict] = []
    t0 = time.perf_counter()
    with make_executor(args.dask, args.workers) as pool:
        futures = [pool.submit(chunk_metrics, law, p, args.duration, args.disturbance, s, args.disturbance_mode)
                   for law, p, s in jobs]
        for done, future in enumerate(as_completed(futures), 1):
            rows.extend(future.result())
            print(f"sweep: {done}/{len(jobs)} chunks ({time.perf_counter() - t0:.1f} s)", flush=True)
    wall = time.perf_counter() - t0
    args.out.mkdir(parents=True, exist_ok=True)
    rows.sort(key=lambda r: (LAWS.index(r["controller"]), r["seed"]))
    (args.out / "sweep.json").write_text(json.dumps({"plants": args.plants, "spread": args.spread,
                                                      "seed": args.seed, "disturbance": args.disturbance,
                                                      "disturbance_mode": args.disturbance_mode,
                                                      "duration": args.duration, "wall_s": wall,
                                                      "rows": rows}, indent=1))
    summary = summarize(rows, args)
    where = f"the Dask cluster at {args.dask}" if args.dask else f"{args.workers} worker process(es)"
    summary += (f"\n{len(jobs)} batched chunks on {where} in {wall:.1f} s "
                f"({args.plants * len(LAWS) * args.duration / wall:.1f} plant-seconds per second).\n")
    (args.out / "summary.md").write_text(summary)
    plot(rows, args.out / "sweep.png")
    print(summary)
    print(f"sweep: wrote {args.out}/summary.md, sweep.json, sweep.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
