"""The offline study's figures and report lines (``study``)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from . import figures

NAMES = {"pd": "PD", "smc": "SMC", "pd_fsmc": "PD+FSMC", "smc_sign": "SMC, sign function"}


def _stats(rows: list[dict], key: str) -> tuple[float, float, float, int]:
    """mean, min, max over the rows that did not diverge, and how many diverged."""
    ok = [r[key] for r in rows if not r["diverged"]]
    n_bad = len(rows) - len(ok)
    if not ok:
        return float("nan"), float("nan"), float("nan"), n_bad
    return float(np.mean(ok)), float(min(ok)), float(max(ok)), n_bad


def _curve(groups: list[list[dict]], key: str):
    stats = [_stats(g, key) for g in groups]
    return ([s[0] for s in stats], [s[1] for s in stats], [s[2] for s in stats], [s[3] for s in stats])


def level_figure(study: dict, out: Path) -> tuple[str, list[str]]:
    panels, lines = [], []
    for key, label in (("overshoot_startup_pct", "start-up overshoot [%]"), ("rms_error_pct", "RMS error / |A| [%]")):
        panel = {"title": f"{label.split(' [')[0]} against the noise level (mean, band: min to max over seeds)",
                 "xlabel": "disturbance level (0.4 = the paper's 40 %)", "ylabel": label, "lines": {}, "marks": {},
                 "log": key == "rms_error_pct"}
        for lv in study["levels"]:
            groups = [[r for r in lv["rows"] if r["level"] == x] for x in lv["levels"]]
            mean, lo, hi, bad = _curve(groups, key)
            name = NAMES[lv["law"]]
            panel["lines"][name] = (lv["levels"], mean, lo, hi)
            marks = [(x, f"{name}: {b} div.") for x, b in zip(lv["levels"], bad) if b]
            if marks:
                panel["marks"][name] = marks
        panels.append(panel)
    figures.curves(panels, out / "sensitivity_level.png", "Sensitivity to the noise level (offline, 4 s runs)")
    lines = ["| controller | " + " | ".join(f"level {x:g}" for x in study["levels"][0]["levels"]) + " |",
             "|---|" + "---|" * len(study["levels"][0]["levels"])]
    for lv in study["levels"]:
        cells = []
        for x in lv["levels"]:
            g = [r for r in lv["rows"] if r["level"] == x]
            ov, rms = _stats(g, "overshoot_startup_pct"), _stats(g, "rms_error_pct")
            cells.append(f"{ov[0]:.2f} / {rms[0]:.2f}" + (f" ({ov[3]} div.)" if ov[3] else ""))
        lines.append(f"| {NAMES[lv['law']]} | " + " | ".join(cells) + " |")
    return "sensitivity_level.png", lines


def lambda_figure(study: dict, out: Path) -> tuple[str, list[str]]:
    lam = study["lambda"]
    pd_rows = next(lv for lv in study["levels"] if lv["law"] == "pd")["rows"]
    pd0 = [r for r in pd_rows if r["level"] == 0]
    pd1 = [r for r in pd_rows if abs(r["level"] - study["level"]) < 1e-12]
    panels = []
    for key, label in (("overshoot_startup_pct", "start-up overshoot [%]"), ("rms_error_pct", "RMS error / |A| [%]")):
        nominal = [[r for r in lam["rows"] if r["lambda"] == x and r["seed"] is None] for x in lam["lambdas"]]
        noisy = [[r for r in lam["rows"] if r["lambda"] == x and r["seed"] is not None] for x in lam["lambdas"]]
        m0, *_ = _curve(nominal, key)
        m1, lo, hi, _ = _curve(noisy, key)
        xs = lam["lambdas"]
        panels.append({"title": f"{label.split(' [')[0]} against lambda", "xlabel": "lambda [1/s]", "ylabel": label,
                       "log": key == "rms_error_pct", "lines": {
                           "PD+FSMC, no disturbance": (xs, m0, None, None),
                           f"PD+FSMC, level {study['level']:g}": (xs, m1, lo, hi),
                           "PD, no disturbance": (xs, [_stats(pd0, key)[0]] * len(xs), None, None),
                           f"PD, level {study['level']:g}": (xs, [_stats(pd1, key)[0]] * len(xs), None, None)}})
    figures.curves(panels, out / "sensitivity_lambda.png",
                   "PD+FSMC against lambda (span re-derived per lambda; offline, 4 s runs)")
    lines = ["| lambda | overshoot % (none / noise) | RMS error % (none / noise) | diverged |", "|---|---|---|---|"]
    for x in lam["lambdas"]:
        g0 = [r for r in lam["rows"] if r["lambda"] == x and r["seed"] is None]
        g1 = [r for r in lam["rows"] if r["lambda"] == x and r["seed"] is not None]
        lines.append(f"| {x:g} | {_stats(g0, 'overshoot_startup_pct')[0]:.2f} / "
                     f"{_stats(g1, 'overshoot_startup_pct')[0]:.2f} | {_stats(g0, 'rms_error_pct')[0]:.2f} / "
                     f"{_stats(g1, 'rms_error_pct')[0]:.2f} | "
                     f"{sum(r['diverged'] for r in g0 + g1)} of {len(g0 + g1)} |")
    return "sensitivity_lambda.png", lines


def model_error_lines(study: dict) -> list[str]:
    """Table of the model-error runs and, per controller, where it breaks."""
    cases = study["model_error"]
    labels = list(dict.fromkeys(c["model_error_label"] for c in cases if c["controller"] != "pd"))
    nominal = {c["controller"]: c["summary"] for c in study["cases"] if c["disturbance"] == 0}
    lines = ["| controllers' model | controller | undisturbed: overshoot % / RMS % | level "
             f"{study['level']:g}, seed 1: overshoot % / RMS % |", "|---|---|---|---|"]
    broke: dict[str, list[str]] = {}
    pd_cells = [f"{c['summary']['overshoot_startup_pct']:.2f} / {c['summary']['rms_error_pct']:.2f}"
                for c in sorted((c for c in cases if c["controller"] == "pd"), key=lambda c: c["disturbance"])]
    if pd_cells:
        lines.append("| any (PD uses no model) | PD | " + " | ".join(pd_cells) + " |")
    for label in labels:
        for law in ("smc", "pd_fsmc"):
            pair = [c for c in cases if c["model_error_label"] == label and c["controller"] == law]
            cells = []
            for c in sorted(pair, key=lambda c: c["disturbance"]):
                s = c["summary"]
                cells.append("**diverged**" if s["diverged"] else
                             f"{s['overshoot_startup_pct']:.2f} / {s['rms_error_pct']:.2f}")
                ref = nominal.get(law)
                if s["diverged"] or (ref and c["disturbance"] == 0 and s["rms_error_pct"] > 2 * ref["rms_error_pct"]
                                     and s["rms_error_pct"] > 1.0):
                    broke.setdefault(law, []).append(f"{label}{'' if c['disturbance'] == 0 else ' (disturbed)'}"
                                                     + (" diverges" if s["diverged"] else
                                                        f" doubles its RMS error to {s['rms_error_pct']:.2f} %"))
            lines.append(f"| {label} | {NAMES[law]} | " + " | ".join(cells) + " |")
    lines += ["", "Where each controller breaks (diverges, or its undisturbed RMS error more than doubles to "
              "above 1 %):", "- PD: uses no model of the robot; model error does not reach it."]
    for law in ("smc", "pd_fsmc"):
        lines.append(f"- {NAMES[law]}: " + ("; ".join(broke[law]) if law in broke else
                                             "nowhere in these cases (-50 % to +100 %)") + ".")
    return lines


def sweep_lines(study: dict) -> tuple[list[str], str | None]:
    if not study["sweep"]:
        return [], None
    lines = ["| controller | level | diverged | start-up overshoot % (median / p90 / max) | "
             "RMS error % (median / p90 / max) |", "|---|---|---|---|---|"]
    panels = {"title": "Plants within +/-20 % (masses, springs): RMS error", "xlabel": "plant (sorted)",
              "ylabel": "RMS error / |A| [%]", "lines": {}, "log": True}
    for sw in study["sweep"]:
        ok = [r for r in sw["rows"] if not r["diverged"]]
        stats = []
        for key in ("overshoot_startup_pct", "rms_error_pct"):
            v = np.array([r["summary"][key] for r in ok]) if ok else np.array([np.nan])
            stats.append(f"{np.median(v):.2f} / {np.percentile(v, 90):.2f} / {v.max():.2f}")
        bad = len(sw["rows"]) - len(ok)
        lines.append(f"| {NAMES[sw['law']]} | {sw['level']:g} | {bad} of {len(sw['rows'])} | {stats[0]} | {stats[1]} |")
        if ok:
            y = sorted(r["summary"]["rms_error_pct"] for r in ok)
            panels["lines"][f"{NAMES[sw['law']]}, level {sw['level']:g} ({bad} diverged)"] = \
                (list(range(len(y))), y, None, None)
    return lines, panels


NAMES = {"pd": "PD", "smc": "SMC", "pd_fsmc": "PD+FSMC"}


def _timing_cell(row: dict | None) -> str:
    if row is None:
        return "-"
    if row["diverged"]:
        return "diverged" + (" (plant fault)" if row.get("fault") else "")
    return f"{row['overshoot_startup_pct']:.2f} / {row['rms_error_pct']:.2f}"


def timing_lines(study: dict) -> list[str]:
    """The controllers on each actuation delay of the timing runs, and what that does to the
    paper's tracking claim (PD+FSMC better than PD)."""
    timing = study.get("timing") or []
    if not timing:
        return []
    delays = sorted({r["delay"] for t in timing for r in t["rows"]})
    slow = sorted({r["rate"] for t in timing for r in t["rows"] if "rate" in r})
    level = study["level"]
    head = []
    for d in delays:
        what = "idealised" if d == 0 else "a real loop" if d == 1 else f"{d} periods"
        head += [f"delay {d} ({what}), undisturbed", f"delay {d}, level {level:g}"]
    lines = ["| controller | " + " | ".join(head) + " |", "|---|" + "---|" * len(head)]
    cell = {}
    for t in timing:
        for r in t["rows"]:
            if "rate" not in r:
                cell[(t["law"], r["delay"], r["disturbance"] > 0)] = r
        lines.append(f"| {NAMES.get(t['law'], t['law'])} | " + " | ".join(
            _timing_cell(cell.get((t["law"], d, noisy))) for d in delays for noisy in (False, True)) + " |")
    said = []
    for d in delays:
        runs = [(cell.get(("pd", d, noisy)), cell.get(("pd_fsmc", d, noisy))) for noisy in (False, True)]
        runs = [(pd, fs) for pd, fs in runs if pd is not None and fs is not None]
        if not runs:
            continue
        pd, fsmc = runs[0]                                   # undisturbed: the figures said
        if any(fs["diverged"] for _, fs in runs):
            verdict = "does not hold (PD+FSMC diverges)"
        elif any(p["diverged"] for p, _ in runs):
            verdict = (f"holds only in that PD diverges (PD+FSMC's RMS error {fsmc['rms_error_pct']:.2f} %"
                       " undisturbed)")
        else:
            better = all(fs["rms_error_pct"] < p["rms_error_pct"] for p, fs in runs)
            verdict = (f"{'holds' if better else 'does not hold'}: RMS error {fsmc['rms_error_pct']:.2f} % "
                       f"against {pd['rms_error_pct']:.2f} % undisturbed, PD's "
                       f"{pd['rms_error_pct'] / max(fsmc['rms_error_pct'], 1e-12):.3g} times PD+FSMC's")
        said.append(f"delay {d}: {verdict}")
    lines += ["", "The paper's claim that PD+FSMC tracks better than PD (lower RMS error, undisturbed and "
              "disturbed, as in the claims table), per delay: " + "; ".join(said) + "."]
    for rate in slow:
        lines += ["", f"At {rate:g} Hz with the same gains, undisturbed (start-up overshoot % / RMS error %):", "",
                  "| controller | " + " | ".join(f"delay {d}" for d in delays) + " |", "|---|" + "---|" * len(delays)]
        for t in timing:
            got = {r["delay"]: r for r in t["rows"] if r.get("rate") == rate}
            lines.append(f"| {NAMES.get(t['law'], t['law'])} | "
                         + " | ".join(_timing_cell(got.get(d)) for d in delays) + " |")
    return lines + margin_lines(timing, delays, slow)


def margin_lines(timing: list[dict], delays: list[int], slow: list[float]) -> list[str]:
    """Per controller and rate: gain, phase and delay margin of the linear part on the
    plant's default delay, and the delays of the timing runs it stayed stable with."""
    if not any(t.get("margins") is not None for t in timing):
        return []
    d0 = next((t["margins_delay"] for t in timing if "margins_delay" in t), 1)
    rates = [500.0, *slow]
    head = [f"{r:g} Hz: gain margin, phase margin, delay margin; stable with" for r in rates]
    lines = ["", f"Margins of each controller's linear part at rest with {d0} period(s) of actuation delay "
             "(`contibot_analysis.margins.law_margins`; the delay margin is how much more delay it keeps "
             "stable), and the delays of the runs above it stayed stable with (undisturbed):", "",
             "| controller | " + " | ".join(head) + " |", "|---|" + "---|" * len(rates)]
    for t in timing:
        cells = []
        for rate in rates:
            stable = [r["delay"] for r in t["rows"] if r["disturbance"] == 0 and not r["diverged"]
                      and (r.get("rate") == rate if rate != 500.0 else "rate" not in r)]
            ran = f"{', '.join(map(str, stable)) or 'none'} of {', '.join(map(str, delays))}"
            m = (t.get("margins") or {}).get(f"{rate:g}")
            if m is None:
                cells.append(f"adaptive: no fixed linear part; stable with delay {ran}")
            elif m["radius"] >= 1.0:
                cells.append(f"unstable; stable with delay {ran}")
            else:
                cells.append(f"{m['gain_margin']:.2f}, {m['phase_margin_deg']:.0f} deg, "
                             f"{m['delay_margin_periods']:.2f} periods ({m['delay_margin_ms']:.1f} ms); "
                             f"stable with delay {ran}")
        lines.append(f"| {NAMES.get(t['law'], t['law'])} | " + " | ".join(cells) + " |")
    return lines


def _seeds(rows: list[dict]) -> str:
    return ", ".join(str(s) for s in sorted({r["seed"] for r in rows if r["seed"] is not None})) or "-"


def write_report(study: dict, out: Path) -> None:
    """Figures into out/, report lines and figure names into the study."""
    figs = []
    lines = [f"## Offline study ({study['duration']:g} s runs unless marked)", "",
             "Start-up overshoot over the whole run, every other figure over the analysed window W "
             "(from one reference period after the start to the end of the run).", ""]
    name, table = level_figure(study, out)
    figs.append(name)
    level_seeds = _seeds([r for lv in study["levels"] for r in lv["rows"]])
    lines += ["### Sensitivity to the noise level (start-up overshoot % / RMS error %, mean over seeds "
              f"{level_seeds}; 4 s runs)", "", *table, ""]
    name, table = lambda_figure(study, out)
    figs.append(name)
    lines += [f"### PD+FSMC against lambda (mean over seeds {_seeds(study['lambda']['rows'])}; 4 s runs)", "",
              *table, ""]
    lines += ["### Model error: the controllers' model off, the plant nominal (4 s runs)", "",
              *model_error_lines(study), ""]
    table, panel = sweep_lines(study)
    if table:
        figures.curves([panel], out / "sweep.png", "Robustness sweep with the calibrated gains (offline, 4 s runs)")
        figs.append("sweep.png")
        sw = study["sweep"][0]
        lines += [f"### Robustness sweep: plants within +/-{100 * sw.get('spread', 0.2):.0f} % (masses and springs), "
                  f"calibrated gains, {sw.get('duration', 4.0):g} s runs", "", *table, ""]
    timing = timing_lines(study)
    if timing:
        lines += [f"### On a real stack's timing: actuation delay (start-up overshoot % / RMS error %; "
                  f"seed {study['timing'][0]['seed']} at level {study['level']:g}; {study['duration']:g} s runs)",
                  "",
                  "The plant's actuation_delay: a command computed from the state of period k acts from "
                  "period k + d (0: the paper's idealised loop; 1: a ros2_control loop's read-update-write). "
                  "The offline loop equals lockstep at every delay. The gains are the calibrated ones, "
                  "chosen on the default loop, 500 Hz with one period of delay "
                  "(`python -m contibot_analysis.frontier` for PD's).", "",
                  *timing, ""]
    study["figures"] = figs
    study["report_lines"] = lines
