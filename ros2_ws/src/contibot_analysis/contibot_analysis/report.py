"""report.md: the paper's claims, the runs, every metric, the calibration, the figures."""
from __future__ import annotations

import math

import yaml

from .claims import PAPER, claims, spread
from .metrics import DEFINITIONS

WINDOWS = "start-up overshoot over the whole run, every other figure over the analysed window W"


def disturbance_text(case: dict) -> str:
    """'none' for an undisturbed run, else the level and the mode ('0.4 additive')."""
    return f"{case['disturbance']:g} {case['mode']}" if case["disturbance"] > 0 else "none"


def _level(case: dict) -> str:
    return f"{case['disturbance']:g}" if case["disturbance"] > 0 else "none"


def seed_text(seed) -> str:
    """A seed as an integer ('1', not '1.0'); '-' for none (an undisturbed run)."""
    if seed is None:
        return "-"
    return f"{int(seed)}" if float(seed).is_integer() else f"{seed}"


def window_text(cases: list[dict]) -> str:
    """What a table's figures cover: the runs' length and the analysed window W."""
    spans = sorted({(round(c["summary"]["window"][0], 2), round(c["summary"]["window"][1], 1))
                    for c in cases if not c["summary"]["diverged"]})
    if not spans:
        return "every run diverged"
    return "; ".join(f"{end:g} s runs, W = [{start:g}, {end:g}] s" for start, end in spans)


def _status(case: dict) -> str:
    s = case.get("status") or {}
    if not s:
        return "no plant status recorded"
    parts = [f"{k.replace('_', ' ')} {s[k]}" for k in ("late_cycles", "refused_commands", "clamped_commands",
                                                       "command_timeouts", "lockstep_timeouts") if k in s]
    return f"{s.get('mode', '?')}, fault {s.get('fault') or 'none'}, " + ", ".join(parts)


def runs_section(cases: list[dict]) -> list[str]:
    lines = ["## Runs: analysed window and plant status", "",
             "| run | controller | disturbance | seed | samples cover [s] | analysed window [s] | "
             "reference fit (f, max residual) | offline loop: max abs q difference | plant status (last) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for c in cases:
        span = f"{c['span'][0]:.3f} to {c['span'][1]:.3f}"
        expected = c["info"].get("sim_duration")
        if not c["complete"]:
            span += " (recovered bag: no metadata.yaml; only this part of the run)"
        elif expected and c["span"][1] < float(expected) - 0.01:
            span += f" (the run was to last {float(expected):g} s)"
        w = c["summary"]["window"]
        lines.append(f"| {c['label']} | {c['controller']} | {disturbance_text(c)} | "
                     f"{seed_text(c['seed'])} | {span} | {w[0]:.3f} to {w[1]:.3f} | "
                     f"{c['fit']['frequency']:.4g} Hz, {c['fit']['residual']:.1e} | "
                     + (f"{c['offline_max_dq']:.1e} over {c['offline_samples']} states"
                        if "offline_max_dq" in c else "-") + f" | {_status(c)} |")
    return lines


def headline(cases: list[dict]) -> list[str]:
    seeds = sorted({int(c["seed"]) for c in cases if c["seed"] is not None})
    lines = ["## The recorded runs, mean over the six coordinates (percentages of each amplitude)", "",
             "One run per case" + (f" (seed {', '.join(map(str, seeds))} of the disturbed ones; the claims and "
                                   "the seeds table give every seed)" if seeds else "")
             + f"; {window_text(cases)}: {WINDOWS}.", "",
             "| controller | disturbance | paper overshoot % | start-up overshoot % (worst coordinate) | "
             "steady overshoot % | RMS error % | peak reach | phase lag ms | HF force N | force TV N/s | "
             "effort N |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for c in sorted(cases, key=lambda c: (c["disturbance"], c["controller"])):
        s = c["summary"]
        paper = PAPER.get((c["controller"], c["disturbance"] > 0))
        flag = " **diverged**" if s["diverged"] else ""
        lines.append(f"| {c['controller']}{flag} | {disturbance_text(c)} | "
                     f"{'' if paper is None else f'{paper:g}'} | {s['overshoot_startup_pct']:.2f} "
                     f"({s['overshoot_startup_worst_pct']:.2f}) | {s['overshoot_steady_pct']:.2f} | "
                     f"{s['rms_error_pct']:.2f} | {s['peak_reach']:.3f} | {1e3 * s['phase_lag_s']:.1f} | "
                     f"{s['chattering_hf']:.3g} | {s['chattering_tv']:.4g} | {s['effort']:.3g} |")
    return lines


def seeds_section(all_cases: list[dict], level: float) -> list[str]:
    seeds = sorted({c["seed"] for c in all_cases if c["disturbance"] == level and c["seed"] is not None})
    lines = [f"## Every seed at disturbance {level:g}: mean [min, max] over {len(seeds)} seeds", "",
             f"Seeds {', '.join(str(int(s)) for s in seeds)}: the recorded (graph) run for the first, the "
             "offline loop (the same code as the lockstep graph: the runs table below gives the largest "
             "difference from each bag) for the others. smc_sign: SMC with the sign function (phi = K T / 10), "
             f"offline only. {window_text([c for c in all_cases if c['disturbance'] == level])}: {WINDOWS}.", "",
             "| controller | start-up overshoot % | steady overshoot % | RMS error % | noise-induced error % | "
             "HF force N | diverged |", "|---|---|---|---|---|---|---|"]
    for law in ("pd", "smc", "smc_sign", "pd_fsmc"):
        mine = [c["summary"] for c in all_cases if c["controller"] == law and c["disturbance"] == level
                and not c.get("model_error")]
        if not mine:
            continue
        ok = [s for s in mine if not s["diverged"]]
        lines.append(f"| {law} | " + " | ".join(spread([s[k] for s in ok if k in s]) for k in (
            "overshoot_startup_pct", "overshoot_steady_pct", "rms_error_pct", "fluctuation_pct",
            "chattering_hf")) + f" | {len(mine) - len(ok)} of {len(mine)} |")
    return lines


def details(cases: list[dict]) -> list[str]:
    lines = ["## Every metric, per coordinate", "",
             "| controller | dist. | joint | start-up os % | steady os % | reach | lag ms | RMS % | RMS | "
             "max abs | IAE | settling s |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for c in cases:
        for r in c["joints"]:
            lines.append(f"| {c['controller']} | {_level(c)} | {r['joint']} | "
                         f"{r['overshoot_startup_pct']:.2f} | {r['overshoot_steady_pct']:.2f} | "
                         f"{r['peak_reach']:.3f} | {1e3 * r['phase_lag_s']:.1f} | {r['rms_error_pct']:.2f} | "
                         f"{r['rms_error']:.3g} | {r['max_abs_error']:.3g} | {r['iae']:.3g} | "
                         f"{r['settling_time']:.3g} |")
    lines += ["", "## Forces, per actuator", "",
              "| controller | dist. | actuator | effort N | HF force N | total variation N/s |",
              "|---|---|---|---|---|---|"]
    for c in cases:
        for r in c["actuators"]:
            lines.append(f"| {c['controller']} | {_level(c)} | {r['actuator']} | {r['effort']:.3g} | "
                         f"{r['chattering_hf']:.3g} | {r['chattering_tv']:.4g} |")
    return lines


def _robustness_runs(model_cases: list[dict] | None, sweep: list[dict] | None) -> str:
    """Which runs the robustness claim's figures come from."""
    parts = [f"the offline model-error runs ({window_text(model_cases)})"] if model_cases else []
    durations = sorted({sw["duration"] for sw in sweep or [] if "duration" in sw})
    if sweep:
        runs = f" ({', '.join(f'{d:g}' for d in durations)} s runs)" if durations else ""
        parts.append(f"the sweep's plants{runs}")
    return f" Robustness: {' and '.join(parts)}." if parts else ""


def timing_cases(study: dict, delay: int) -> list[dict]:
    """The study's timing runs at one delay as cases (``claims.claims`` takes them): one seed each."""
    return [{"controller": t["law"], "disturbance": r["disturbance"], "mode": study.get("mode"),
             "seed": t["seed"] if r["disturbance"] > 0 else None, "model_error": False, "summary": r["summary"]}
            for t in study.get("timing") or [] for r in t["rows"]
            if r["delay"] == delay and "summary" in r and "rate" not in r]


def runs_delay(cases: list[dict]) -> int | None:
    """The runs' actuation delay, from their plants' own status: one for every run, or None."""
    delays = {(c.get("status") or {}).get("actuation_delay") for c in cases}
    return next(iter(delays)) if len(delays) == 1 and None not in delays else None


def runs_timing(cases: list[dict]) -> str:
    """How the runs' loop was timed, from their plants' own status: lockstep applies
    ``actuation_delay`` exactly, realtime at least that, plus what the loop's latency adds
    (the applied commands' age at p99, the largest of the runs')."""
    delay = runs_delay(cases)
    if delay is None:
        return "the runs' timing"
    statuses = [c.get("status") or {} for c in cases]
    modes = {s.get("mode") for s in statuses}
    if "realtime" not in modes:
        return f"{delay} period(s) of actuation delay"
    ages = [s.get("command_age_p99") for s in statuses if s.get("mode") == "realtime"]
    ages = [a for a in ages if isinstance(a, (int, float)) and math.isfinite(a)]
    return (("realtime" if modes == {"realtime"} else "lockstep and realtime")
            + f", at least {delay} period(s) of actuation delay"
            + (f", commands up to {max(ages):.1f} periods old at p99" if ages else ""))


def claims_section(all_cases: list[dict], level: float, model_cases: list[dict] | None,
                   sweep: list[dict] | None = None, ideal_cases: list[dict] | None = None,
                   timing: str = "the runs' timing") -> list[str]:
    """The claims table; with ``ideal_cases`` (the offline loop without actuation delay,
    one seed) a column pair beside the runs' own timing (``timing``: :func:`runs_timing`)."""
    seeds = sorted({int(c["seed"]) for c in all_cases if c["seed"] is not None and c["disturbance"] == level})
    lines = ["## Claims of the paper", "",
             "Every figure by the definitions at the end (a mean over the six coordinates, in % of each "
             "amplitude, or over the six actuators): without disturbance the one run of each controller, at "
             f"level {level:g} mean [min, max] over seeds {', '.join(map(str, seeds)) or '-'}"
             + (" (the recorded run and the offline loop)" if len(seeds) > 1 else "")
             + f"; {window_text(all_cases)}; {WINDOWS}."
             + _robustness_runs(model_cases, sweep)]
    ideal = {c.claim: c for c in claims(ideal_cases, level)} if ideal_cases else {}
    if not ideal:
        return lines + ["", "| claim | our figure | verdict | reason |", "|---|---|---|---|"] + [
            f"| {c.claim} | {c.ours} | **{c.verdict}** | {c.reason} |"
            for c in claims(all_cases, level, model_cases, sweep)]
    lines[-1] += (f" Two timings: the runs' ({timing}: a real stack's loop) and the paper's idealised "
                  "loop (no delay: the offline loop, equal to lockstep, seed "
                  f"{', '.join(sorted({str(c['seed']) for c in ideal_cases if c['seed'] is not None})) or '-'}; "
                  "'-' where it has no figure), with the same gains. The reason is the runs'.")
    lines += ["", f"| claim | our figure ({timing}) | verdict | idealised loop (no delay) | verdict | reason |",
              "|---|---|---|---|---|---|"]
    for c in claims(all_cases, level, model_cases, sweep):
        i = ideal.get(c.claim)
        lines.append(f"| {c.claim} | {c.ours} | **{c.verdict}** | {i.ours if i else '-'} | "
                     f"{f'**{i.verdict}**' if i else '-'} | {c.reason} |")
    return lines


def report(cases: list[dict], figs: list[str], params: dict, offline: dict | None = None,
           calibration: dict | None = None, switch_notes: list[str] | None = None) -> str:
    lines = ["# contibot: the paper's comparison, reproduced", "",
             "Generated by `scripts/compare.sh` from recorded MCAP bags"
             + (" and the offline study" if offline else "") + "; nothing here is typed in.", ""]
    disturbed = sorted({c["disturbance"] for c in cases if c["disturbance"] > 0})
    level = disturbed[0] if disturbed else 0.0
    modes = sorted({c["mode"] for c in cases if c["disturbance"] > 0})
    if modes:
        lines += [f"Disturbance mode: **{', '.join(modes)}** (level {', '.join(f'{d:g}' for d in disturbed)})"
                  + (f": {offline['disturbance_text']}" if offline and offline.get("disturbance_text") else "."), ""]
    all_cases = list(cases) + [c for c in (offline or {}).get("cases", [])
                               if not any(c["controller"] == g["controller"] and c["disturbance"] == g["disturbance"]
                                          and c["seed"] == g["seed"] for g in cases)]
    model_cases = (offline or {}).get("model_error")
    delay = runs_delay(cases)
    lines += claims_section(all_cases, level, model_cases, (offline or {}).get("sweep"),
                            timing_cases(offline, 0) if offline and delay != 0 else None,
                            runs_timing(cases)) + [""]
    lines += headline(cases) + [""]
    if offline:
        lines += seeds_section(all_cases, level) + [""]
        lines += offline.get("report_lines", []) + [""]
    lines += runs_section(cases) + [""]
    if calibration:
        lines += ["## Calibration (scripts/calibrate.sh)", ""] + calibration.get("report_lines", []) + [""]
    if switch_notes:
        lines += ["## Runtime switching", "", "Switched by the controller manager while the arm moved "
                  "(a parameter switch, or one scheduled at a robot time; the reason is in brackets; "
                  "figure `switch_demo.png`):", *switch_notes, ""]
    lines += details(cases) + [""]
    lines += ["## Definitions", "", *[f"- {d}" for d in DEFINITIONS], ""]
    lines += ["## Figures", ""] + [f"![{f}]({f})" for f in figs]
    if offline:
        lines += [f"![{f}]({f})" for f in offline.get("figures", [])]
    if params:
        lines += ["", "## Parameters used", "", "```yaml", yaml.safe_dump(params, sort_keys=False).rstrip(), "```"]
    return "\n".join(lines) + "\n"

