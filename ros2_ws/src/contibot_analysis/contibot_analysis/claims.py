"""The paper's claims, each checked against the runs: our figure, a verdict, the reason.

A case is one run's metrics (``evaluation.evaluate``) with controller, disturbance and
seed. The recorded (graph) runs give the headline figures; with several seeds per
disturbed case (the graph's seed plus offline seeds, ``study``) every comparison states
the fraction of seeds in which it holds, and mean [min, max] over the seeds.
Verdicts: *holds* (in every seed), *partly* (in some, or the ranking without the
magnitude), *does not hold* (in none).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PAPER = {("pd", False): 7.8, ("pd_fsmc", False): 0.0, ("pd", True): 22.0, ("pd_fsmc", True): 1.3}
CHATTER_SHARE = 0.01     # a force chatters when its content above the cut-off exceeds 1 % of its RMS
TAIL_FACTOR = 2.0        # a sweep plant in the tail: RMS error above twice the median plant's ...
TAIL_FLOOR_PCT = 1.0     # ... and above 1 % of the amplitude


@dataclass
class Claim:
    claim: str
    ours: str
    verdict: str
    reason: str


def spread(values: list[float], fmt: str = "{:.2f}") -> str:
    """'mean [min, max]' (one value: just it)."""
    if not values:
        return "-"
    if len(values) == 1:
        return fmt.format(values[0])
    return f"{fmt.format(np.mean(values))} [{fmt.format(min(values))}, {fmt.format(max(values))}]"


def by_seed(cases: list[dict], controller: str, level: float) -> dict:
    """seed -> summary of the disturbed cases of one controller at one level (nominal model)."""
    return {c["seed"]: c["summary"] for c in cases
            if c["controller"] == controller and abs(c["disturbance"] - level) < 1e-12
            and not c.get("model_error")}


def nominal(cases: list[dict], controller: str) -> dict | None:
    for c in cases:
        if c["controller"] == controller and c["disturbance"] == 0 and not c.get("model_error"):
            return c["summary"]
    return None


def _verdict(fraction: float) -> str:
    return "holds" if fraction == 1.0 else "does not hold" if fraction == 0.0 else "partly"


def _compare(a: dict, b: dict, key: str, factor: float = 1.0) -> tuple[float, int, list, list]:
    """Fraction of the common seeds where a[key] < factor * b[key] (a diverged run loses)."""
    seeds = sorted(set(a) & set(b))
    wins = [(not a[s]["diverged"]) and (b[s]["diverged"] or a[s][key] < factor * b[s][key]) for s in seeds]
    return (sum(wins) / len(seeds) if seeds else float("nan"), len(seeds),
            [a[s][key] for s in seeds], [b[s][key] for s in seeds])


def claims(cases: list[dict], level: float, model_cases: list[dict] | None = None,
           sweep: list[dict] | None = None) -> list[Claim]:
    """The paper's claims against ``cases`` (graph + offline) at disturbance ``level``;
    robustness from ``model_cases`` and the robustness ``sweep`` (``study``)."""
    out = []
    pd0, fs0, smc0 = nominal(cases, "pd"), nominal(cases, "pd_fsmc"), nominal(cases, "smc")
    if pd0 and fs0:
        a, b = fs0["overshoot_startup_pct"], pd0["overshoot_startup_pct"]
        v = "holds" if a <= 0.5 and a < b else "partly" if a < b else "does not hold"
        out.append(Claim("Without disturbance PD+FSMC does not overshoot (0 %) where PD overshoots 7.8 %",
                         f"PD+FSMC {a:.2f} %, PD {b:.2f} % (start-up, mean of the coordinates)", v,
                         "PD's gains are calibrated to the paper's 7.8 %; PD+FSMC keeps that PD part and "
                         + ("stays within 0.5 % of the reference's extremes." if a <= 0.5 else
                            f"{'still' if a < b else 'but'} overshoots {a:.2f} % (worst coordinate "
                            f"{fs0['overshoot_startup_worst_pct']:.2f} %).")))
    fs, pd = by_seed(cases, "pd_fsmc", level), by_seed(cases, "pd", level)
    if fs and pd:
        frac, n, a, b = _compare(fs, pd, "overshoot_startup_pct")
        near = (np.mean(a) <= 2 * PAPER[("pd_fsmc", True)] and
                PAPER[("pd", True)] / 2 <= np.mean(b) <= 2 * PAPER[("pd", True)]) if n else False
        v = _verdict(frac)
        if v == "holds" and not near:
            v = "partly"
        pd_nominal = (pd0 or {}).get("overshoot_startup_pct", float("nan"))
        out.append(Claim(f"With the {100 * level:.0f} % disturbance PD+FSMC overshoots 1.3 %, PD 22 %",
                         f"PD+FSMC {spread(a)} %, PD {spread(b)} % (mean [min, max] over {n} seeds)", v,
                         f"PD+FSMC overshoots less than PD in {frac * n:.0f} of {n} seeds; the figures are "
                         f"{'within' if near else 'not within'} a factor 2 of the paper's (PD rises from its "
                         f"undisturbed {pd_nominal:.2f} % to {np.mean(b):.2f} %, the paper's from 7.8 to 22 %)."))
        if all("fluctuation_pct" in s for s in list(fs.values()) + list(pd.values())):
            frac, n, a, b = _compare(fs, pd, "fluctuation_pct", 0.5)
            less, *_ = _compare(fs, pd, "fluctuation_pct")
            v = _verdict(frac) if frac > 0 else ("partly" if less > 0 else "does not hold")
            out.append(Claim("PD fluctuates under the disturbance, PD+FSMC does not",
                             f"noise-induced error PD+FSMC {spread(a)} %, PD {spread(b)} % of the amplitude",
                             v, f"PD+FSMC's noise-induced error is below half of PD's in {frac * n:.0f} of {n} "
                             f"seeds and below PD's in {less * n:.0f}."))
        frac, n, a, b = _compare(fs, pd, "rms_error_pct")
        nom = (f"; undisturbed {fs0['rms_error_pct']:.2f} % vs {pd0['rms_error_pct']:.2f} %"
               if pd0 and fs0 else "")
        out.append(Claim("PD+FSMC tracks better than PD", f"RMS error PD+FSMC {spread(a)} %, PD {spread(b)} % "
                         f"under the disturbance{nom}", _verdict(frac) if not (fs0 and pd0 and
                         fs0["rms_error_pct"] >= pd0["rms_error_pct"]) else "partly",
                         f"Lower RMS error than PD in {frac * n:.0f} of {n} disturbed seeds"
                         + (" and without disturbance." if fs0 and pd0 and fs0["rms_error_pct"] <
                            pd0["rms_error_pct"] else ".")))
    sign0 = nominal(cases, "smc_sign")
    if fs0 and (sign0 or smc0):
        out.append(_chattering(cases, level, fs0, sign0, smc0, pd0))
    if model_cases:
        out.append(_robustness(model_cases, cases, sweep))
    return out


def _chattering(cases: list[dict], level: float, fs0: dict, sign0: dict | None, smc0: dict | None,
                pd0: dict | None) -> Claim:
    """SMC chatters (the sign-function law the paper means) and PD+FSMC does not: against
    the SMC (undisturbed, and per disturbed seed) and against PD, the law without a
    switching term (per disturbed seed: high-frequency force and total variation)."""
    chatter = sign0 or smc0
    name = "SMC (sign function)" if sign0 else "SMC"
    fs = by_seed(cases, "pd_fsmc", level)
    other, pd = by_seed(cases, "smc_sign" if sign0 else "smc", level), by_seed(cases, "pd", level)
    frac, n, a, b = _compare(fs, other, "chattering_hf") if fs and other else (float("nan"), 0, [], [])
    pd_hf, m, a_pd, b_pd = _compare(fs, pd, "chattering_hf") if fs and pd else (float("nan"), 0, [], [])
    pd_tv, _, tv_fs, tv_pd = _compare(fs, pd, "chattering_tv") if m else (float("nan"), 0, [], [])
    quiet = fs0["chattering_hf"] <= CHATTER_SHARE * fs0["effort"]
    chatters = chatter["chattering_hf"] > CHATTER_SHARE * chatter["effort"]
    ours = (f"force above the cut-off without disturbance: {name} {chatter['chattering_hf']:.3g} N, PD+FSMC "
            f"{fs0['chattering_hf']:.3g} N" + (f", SMC with its boundary layer {smc0['chattering_hf']:.3g} N"
                                               if sign0 and smc0 else "")
            + (f", PD {pd0['chattering_hf']:.3g} N" if pd0 else "")
            + (f"; disturbed PD+FSMC {spread(a, '{:.3g}')} N, {name} {spread(b, '{:.3g}')} N" if n else "")
            + (f", PD {spread(b_pd, '{:.3g}')} N; force variation disturbed PD+FSMC {spread(tv_fs, '{:.4g}')}"
               f" N/s, PD {spread(tv_pd, '{:.4g}')} N/s" if m else ""))
    if not chatters:
        return Claim("SMC chatters; the fuzzy compensator removes the chattering", ours, "does not hold",
                     f"{name} does not chatter here.")
    # Per comparison, the fraction of cases in which PD+FSMC's force is the quieter one.
    against_smc = [1.0 if quiet and fs0["chattering_hf"] < chatter["chattering_hf"] else 0.0] + ([frac] if n else [])
    against_pd = [pd_hf, pd_tv] if m else []
    why = (f"{_against(against_smc).capitalize()} against {name}: it chatters ({chatter['chattering_hf']:.3g} N "
           f"above the cut-off, {100 * chatter['chattering_hf'] / chatter['effort']:.0f} % of its effort), PD+FSMC "
           f"{'does not chatter' if quiet else 'chatters too'} without disturbance "
           f"({100 * fs0['chattering_hf'] / fs0['effort']:.2g} % of its effort; a force chatters above "
           f"{100 * CHATTER_SHARE:g} %)"
           + (f" and has less high-frequency force in {frac * n:.0f} of {n} disturbed seeds" if n else "") + ".")
    if m:
        why += (f" {_against(against_pd).capitalize()} against PD under the disturbance: PD+FSMC has less "
                f"high-frequency force than PD in {pd_hf * m:.0f} of {m} seeds (mean {np.mean(a_pd):.3g} against "
                f"{np.mean(b_pd):.3g} N) and less force variation in {pd_tv * m:.0f} of {m} "
                f"(mean {np.mean(tv_fs):.4g} against {np.mean(tv_pd):.4g} N/s).")
    verdict = _overall(against_smc + against_pd)
    if sign0 and smc0 and smc0["chattering_hf"] < fs0["chattering_hf"]:
        why += " A boundary layer phi >= K T alone removes SMC's chattering as well."
    return Claim("SMC chatters; the fuzzy compensator removes the chattering", ours, verdict, why)


def _overall(fractions: list[float]) -> str:
    """Of several comparisons, each the fraction of the cases in which it held: *holds*
    when every one held in every case, *does not hold* when none held in any."""
    return "holds" if min(fractions) == 1.0 else "does not hold" if max(fractions) == 0.0 else "partly"


def _against(fractions: list[float]) -> str:
    """``_overall`` as the start of a sentence: 'holds', 'partly holds', 'does not hold'."""
    verdict = _overall(fractions)
    return "partly holds" if verdict == "partly" else verdict


def _sweep_level(fs_rows: list[dict], pd_rows: list[dict]) -> dict:
    """One level of the sweep: PD+FSMC's plants against PD's on the same plants (same seed)."""
    pd = {r["seed"]: r for r in pd_rows}
    ok = [r for r in fs_rows if not r["diverged"]]
    rms = np.array([r["summary"]["rms_error_pct"] for r in ok])
    median = float(np.median(rms)) if ok else float("nan")
    paired = [(r, pd[r["seed"]]) for r in ok if r["seed"] in pd and not pd[r["seed"]]["diverged"]]
    better = sum(all(r["joints"][j]["rms_error"] < p["joints"][j]["rms_error"] for j in r["joints"])
                 for r, p in paired)
    # A plant in the tail: the rule of the model-error table (its RMS error more than
    # doubles, to above 1 %), against the sweep's median plant.
    tail = int(np.sum((rms > TAIL_FACTOR * median) & (rms > TAIL_FLOOR_PCT))) if ok else 0
    return {"plants": len(fs_rows), "stable": len(ok), "paired": len(paired), "better": better,
            "tail": tail, "median": median, "p90": float(np.percentile(rms, 90)) if ok else float("nan"),
            "max": float(rms.max()) if ok else float("nan")}


def _robustness(model_cases: list[dict], cases: list[dict], sweep: list[dict] | None = None) -> Claim:
    """PD+FSMC under the model-error cases (the controllers' model off, the plant nominal)
    and on the sweep's plants (the plant off, the controllers' model nominal): stable
    everywhere, better than PD (which uses no model: its run of the same length,
    disturbance and seed, or on the same plant, is the baseline) and without a tail of
    plants where its error grows?"""
    mine = [c for c in model_cases if c["controller"] == "pd_fsmc"]
    pd = {(c["disturbance"], c.get("seed")): c["summary"] for c in model_cases if c["controller"] == "pd"}
    stable = [c for c in mine if not c["summary"]["diverged"]]
    better = [c for c in stable if (k := (c["disturbance"], c.get("seed"))) in pd
              and c["summary"]["rms_error_pct"] < pd[k]["rms_error_pct"]]
    worst = max(stable, key=lambda c: c["summary"]["rms_error_pct"]) if stable else None
    labels = sorted({c["model_error_label"] for c in mine})
    ours = (f"model error: {len(stable)} of {len(mine)} runs stable ({len(labels)} model errors from -50 % to "
            f"+100 %, undisturbed and disturbed), {len(better)} with less RMS error than PD; worst "
            f"{worst['summary']['rms_error_pct']:.2f} % ({worst['model_error_label']}, disturbance "
            f"{worst['disturbance']:g})" if worst else f"model error: 0 of {len(mine)} stable")
    levels = []
    for sw in sorted(sweep or [], key=lambda sw: sw["level"]):
        pd_sw = next((x for x in sweep or [] if x["law"] == "pd" and x["level"] == sw["level"]), None)
        if sw["law"] == "pd_fsmc" and pd_sw:
            levels.append((sw, _sweep_level(sw["rows"], pd_sw["rows"])))
    plants = ""
    if levels:
        sw0 = levels[0][0]
        plants = f" within +/-{100 * sw0['spread']:.0f} % (masses, springs)" if "spread" in sw0 else ""
        ours += (f"; sweep of {levels[0][1]['plants']} plants{plants}"
                 + (f", {sw0['duration']:g} s runs" if "duration" in sw0 else "") + ": "
                 + "; ".join(f"level {sw['level']:g}: {s['stable']} stable, RMS error median / p90 / max "
                             f"{s['median']:.2f} / {s['p90']:.2f} / {s['max']:.2f} %, lower than PD's on every "
                             f"joint for {s['better']} of {s['paired']} plants" for sw, s in levels))
    every = len(stable) == len(mine) and len(better) == len(mine)
    sweep_ok = all(s["stable"] == s["plants"] and s["better"] == s["paired"] == s["plants"] and not s["tail"]
                   for _, s in levels)
    none = not stable and not any(s["stable"] for _, s in levels)
    v = "holds" if every and sweep_ok else "does not hold" if none else "partly"
    reason = ("Stable under every model error and better than PD in each." if every else
              f"{len(mine) - len(stable)} model-error run(s) diverged, {len(stable) - len(better)} stable run(s) "
              "no better than PD.")
    tail = f"more than {TAIL_FACTOR:g} times the median plant's RMS error and above {TAIL_FLOOR_PCT:g} %"
    for sw, s in levels:
        if s["stable"] == s["better"] == s["plants"] and not s["tail"]:
            reason += (f" Sweep at level {sw['level']:g}: every plant stable and better than PD on every joint, "
                       f"none with {tail}.")
            continue
        reason += (f" Sweep at level {sw['level']:g}: {s['plants'] - s['stable']} of {s['plants']} plants diverged, "
                   f"{s['paired'] - s['better']} not better than PD on every joint, {s['tail']} with {tail}"
                   + (f" (up to {s['max']:.2f} % against a median of {s['median']:.2f} %)" if s["tail"] else "") + ".")
    return Claim("PD+FSMC is robust to model uncertainty (the controllers' model off by +/-20 % and more"
                 + (f"; the plant's masses and springs within +/-{100 * levels[0][0]['spread']:.0f} %"
                    if levels and "spread" in levels[0][0] else "") + ")", ours, v, reason)
