"""Offline comparison of recorded runs: metrics.json, report.md and figures.

    python -m contibot_analysis.compare [--out DIR | --results-root DIR] BAG [BAG ...]

Each bag holds one run per robot namespace; the controller and the disturbance come from
the bag's ``metadata.yaml`` custom_data or the ``run.yaml`` beside it (``runs``). The
reference's centre, amplitude and frequency are fitted to the recorded reference (its
frequency from its own acceleration), not taken from code defaults. ``--offline`` adds
the offline study (``study``: seeds, sensitivity, model error), ``--calibration`` the
calibration record. Without ``--out`` everything goes into a new folder
``<results root>/<YYYYmmdd-HHMMSS>`` (the naming of run.sh's results), printed at the end.
Errors are one line on stderr and exit code 1.
"""
from __future__ import annotations

import argparse
import json
import multiprocessing
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Callable

import numpy as np

from contibot_bag.bag import BagError, one_line

from . import figures
from .evaluation import evaluate
from .metrics import reference_fit
from .report import report
from .runs import Run, load_runs, read_yaml
from .switch import switch_figure


def fit_of(run: Run, period: float | None):
    frequency = 1.0 / period if period else run.info.get("reference_frequency")
    try:
        fit = reference_fit(run.t, run.q_ref, run.q_ref_ddot, None if frequency is None else float(frequency))
    except ValueError as exc:
        raise BagError(f"{run.label}: {exc}") from None
    return fit


def nominal_of(run: Run, runs: list[Run]) -> np.ndarray | None:
    """The same controller's undisturbed run on the same stamps, if there is one."""
    if run.disturbance == 0:
        return None
    for other in runs:
        if other.controller == run.controller and other.disturbance == 0 and \
                other.namespace == run.namespace and len(other.t) >= len(run.t) and \
                np.allclose(other.t[: len(run.t)], run.t, atol=1e-9):
            return other.q
    return None


def case_of(run: Run, runs: list[Run], period: float | None) -> dict:
    fit = fit_of(run, period)
    fault = str(run.status.get("fault", "") or "")
    ev = evaluate(run.t, run.q, run.q_ref, run.u, fit, nominal_of(run, runs), fault)
    return {"label": run.label, "path": run.path, "namespace": run.namespace,
            "controller": run.controller, "disturbance": run.disturbance,
            "mode": str(run.info.get("disturbance_mode", "multiplicative" if run.disturbance else "none")),
            "seed": _seed(run.info.get("seed")) if run.disturbance > 0 else None,
            "info": run.info, "status": run.status,
            "complete": run.complete, "span": [float(run.t[0]), float(run.t[-1])],
            "fit": {"center": fit.center.tolist(), "amplitude": fit.amplitude.tolist(),
                    "phase": fit.phase.tolist(), "frequency": fit.frequency, "residual": fit.residual},
            **ev}


def _seed(seed):
    """A seed read as a number (custom_data, run.yaml) back to the integer it was, if it was one."""
    return int(seed) if isinstance(seed, float) and seed.is_integer() else seed


def new_results_folder(root: Path) -> Path:
    """A new folder ``root/<YYYYmmdd-HHMMSS>`` (``-2``, ``-3``, ... when that second's is taken)."""
    root.mkdir(parents=True, exist_ok=True)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    for k in range(1, 1000):
        folder = root / (stamp if k == 1 else f"{stamp}-{k}")
        try:
            folder.mkdir()
        except FileExistsError:
            continue
        return folder
    raise OSError(f"{root}: no free results folder for {stamp}")


def lockstep_check(cases: list[dict], runs: list[Run], traces_file: Path) -> None:
    """Offline loop against each recorded run of the same controller and seed: max |dq|."""
    if not traces_file.exists():
        return
    with np.load(traces_file) as traces:
        stored = {k: traces[k] for k in traces.files}
    for case, run in zip(cases, runs):
        key = f"{case['controller']}/{0 if case['disturbance'] == 0 else int(case['seed'] or 0)}"
        if key in stored:
            n = min(len(run.q), len(stored[key]))
            case["offline_max_dq"] = float(np.max(np.abs(run.q[:n] - stored[key][:n])))
            case["offline_samples"] = n


def figure_jobs(cases: list[dict], runs: list[Run], out: Path) -> list[tuple[str, Callable, tuple, dict]]:
    """The figures of the recorded runs (paper style), per disturbance level, still to draw:
    (file name, function, args, kwargs)."""
    made = []
    by_label = {r.label: r for r in runs}
    for disturbed in (False, True):
        chosen = [c for c in cases if (c["disturbance"] > 0) == disturbed]
        if not chosen:
            continue
        tag = "disturbance" if disturbed else "no_disturbance"
        series = [{"label": c["controller"] if len({x["controller"] for x in chosen}) == len(chosen)
                   else c["label"], "t": by_label[c["label"]].t, "q": by_label[c["label"]].q,
                   "ref": by_label[c["label"]].q_ref, "u": by_label[c["label"]].u,
                   "amplitude": np.array(c["fit"]["amplitude"]),
                   "diverged": c["summary"]["diverged"], "window": c["summary"]["window"]}
                  for c in chosen]
        what = (f"with disturbance {chosen[0]['disturbance']:g} ({chosen[0]['mode']})" if disturbed
                else "without disturbance")
        name = f"fig{7 if disturbed else 6}_{tag}.png"
        made.append((name, figures.trajectories, (series, out / name, f"Trajectories {what}"), {}))
        zoom = f"fig{7 if disturbed else 6}_{tag}_zoom.png"
        made.append((zoom, figures.trajectories, (series, out / zoom, f"Start-up, {what} (zoom: first 1 s)"),
                     {"zoom": (0.0, 1.0)}))
        for kind in ("errors", "forces"):
            name = f"{kind}_{tag}.png"
            made.append((name, figures.signals, (series, out / name, f"{kind.capitalize()} {what}", kind), {}))
        pair = [s for s in series if s["label"] in ("smc", "pd_fsmc")]
        if len(pair) == 2:
            name = f"chattering_{tag}.png"
            w0 = pair[0]["window"][0]
            from .metrics import CHATTER_CUTOFF_HZ
            made.append((name, figures.chattering, (pair, out / name, f"SMC vs PD+FSMC forces {what}",
                                                    (w0, w0 + 0.2), CHATTER_CUTOFF_HZ), {}))
    return made


def draw(jobs: list[tuple[str, Callable, tuple, dict]], workers: int,
         beside: Callable[[], object] | None = None):
    """Draw the figures, ``workers`` processes at a time (forked: each has its own
    matplotlib state; the figures are the same either way), and run ``beside`` here
    meanwhile; its result. A figure that fails raises here, as drawn in this process."""
    if workers <= 1:
        for _, function, args, kwargs in jobs:
            function(*args, **kwargs)
        return beside() if beside is not None else None
    with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("fork")) as pool:
        futures = [pool.submit(function, *args, **kwargs) for _, function, args, kwargs in jobs]
        result = beside() if beside is not None else None
        for future in futures:
            future.result()
    return result


def main(argv: list[str] | None = None, prog: str | None = None) -> int:
    parser = argparse.ArgumentParser(prog=prog, description="Compare controllers from recorded bags.")
    parser.add_argument("bags", nargs="+", help="bag folders or .mcap files")
    parser.add_argument("--out", help="output folder (default: a new <results root>/<YYYYmmdd-HHMMSS>/)")
    parser.add_argument("--results-root", default="results",
                        help="where the new folder goes without --out (default results/; compare.sh: the "
                             "workspace's results/, beside run.sh's)")
    parser.add_argument("--period", type=float, help="reference period [s] (default: from the "
                        "recorded reference)")
    parser.add_argument("--params", help="YAML of the parameters used, copied into the report")
    parser.add_argument("--offline", help="offline study (study.json) to add to the report")
    parser.add_argument("--calibration", help="calibration record (YAML) to show in the report")
    parser.add_argument("--switch-demo", help="bag of a run with runtime controller switches, plotted apart")
    parser.add_argument("--jobs", type=int, default=1,
                        help="figures drawn side by side, in that many processes (default 1; run.sh: 2)")
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error(f"--jobs must be at least 1, got {args.jobs}")
    try:
        if args.period is not None and not (np.isfinite(args.period) and args.period > 0):
            raise BagError(f"--period must be > 0, got {args.period}")
        runs = [run for b in args.bags for run in load_runs(Path(b))]
        cases = [case_of(run, runs, args.period) for run in runs]
        if args.out:
            out = Path(args.out)
            out.mkdir(parents=True, exist_ok=True)
        else:
            out = new_results_folder(Path(args.results_root))
        params = read_yaml(Path(args.params), "--params") if args.params else {}
        offline = json.loads(Path(args.offline).read_text()) if args.offline else None
        if args.offline:
            lockstep_check(cases, runs, Path(args.offline).with_name("study_traces.npz"))
        calibration = read_yaml(Path(args.calibration), "--calibration") if args.calibration else None
        jobs = figure_jobs(cases, runs, out)
        switch = draw(jobs, args.jobs, (lambda: switch_figure(Path(args.switch_demo), out))
                      if args.switch_demo else None)
        figs = [name for name, *_ in jobs]
        switch_notes: list[str] = []
        if switch is not None:
            fig, switch_notes = switch
            figs.append(fig)
        (out / "metrics.json").write_text(json.dumps(cases, indent=1, default=float))
        (out / "report.md").write_text(report(cases, figs, params, offline, calibration, switch_notes))
    except (BagError, OSError, json.JSONDecodeError) as exc:
        print(f"compare: {one_line(exc)}", file=sys.stderr)
        return 1
    except BrokenProcessPool as exc:
        print(f"compare: a figure process died ({one_line(exc)}); try --jobs 1", file=sys.stderr)
        return 1
    print(f"compare: {len(runs)} runs -> {out}/report.md, metrics.json, {len(figs)} figures")
    print(f"compare: results in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
