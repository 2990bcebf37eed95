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


def claims(cases: list[dict], level: float, model_cases: list[dict] | None = None) -> list[Claim]:
    """The paper's claims against ``cases`` (graph + offline) at disturbance ``level``."""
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
        out.append(_robustness(model_cases, cases))
    return out


def _chattering(cases: list[dict], level: float, fs0: dict, sign0: dict | None, smc0: dict | None,
                pd0: dict | None) -> Claim:
    """SMC chatters (the sign-function law the paper means) and PD+FSMC does not."""
    chatter = sign0 or smc0
    name = "SMC (sign function)" if sign0 else "SMC"
    fs, other = by_seed(cases, "pd_fsmc", level), by_seed(cases, "smc_sign" if sign0 else "smc", level)
    frac, n, a, b = _compare(fs, other, "chattering_hf") if fs and other else (float("nan"), 0, [], [])
    quiet = fs0["chattering_hf"] < chatter["chattering_hf"]
    chatters = chatter["chattering_hf"] > 0.01 * chatter["effort"]
    ours = (f"force above the cut-off without disturbance: {name} {chatter['chattering_hf']:.3g} N, PD+FSMC "
            f"{fs0['chattering_hf']:.3g} N" + (f", SMC with its boundary layer {smc0['chattering_hf']:.3g} N"
                                               if sign0 and smc0 else "")
            + (f", PD {pd0['chattering_hf']:.3g} N" if pd0 else "")
            + (f"; disturbed PD+FSMC {spread(a, '{:.3g}')} N, {name} {spread(b, '{:.3g}')} N" if n else ""))
    if not chatters:
        verdict, why = "does not hold", f"{name} does not chatter here."
    else:
        wins = [quiet] + ([frac == 1.0] if n else [])
        verdict = "holds" if all(wins) else "partly" if any(wins) or (n and frac > 0) else "does not hold"
        why = (f"{name} chatters; PD+FSMC has {'less' if quiet else 'more'} high-frequency force without "
               "disturbance" + (f" and less in {frac * n:.0f} of {n} disturbed seeds" if n else "") + ".")
        if sign0 and smc0 and smc0["chattering_hf"] < fs0["chattering_hf"]:
            why += " A boundary layer phi >= K T alone removes SMC's chattering as well."
    return Claim("SMC chatters; the fuzzy compensator removes the chattering", ours, verdict, why)


def _robustness(model_cases: list[dict], cases: list[dict]) -> Claim:
    """PD+FSMC under the model-error cases: stable everywhere and better than PD (which
    uses no model: its run of the same length, disturbance and seed is the baseline)?"""
    mine = [c for c in model_cases if c["controller"] == "pd_fsmc"]
    pd = {(c["disturbance"], c.get("seed")): c["summary"] for c in model_cases if c["controller"] == "pd"}
    stable = [c for c in mine if not c["summary"]["diverged"]]
    better = [c for c in stable if (k := (c["disturbance"], c.get("seed"))) in pd
              and c["summary"]["rms_error_pct"] < pd[k]["rms_error_pct"]]
    worst = max(stable, key=lambda c: c["summary"]["rms_error_pct"]) if stable else None
    labels = sorted({c["model_error_label"] for c in mine})
    ours = (f"{len(stable)} of {len(mine)} runs stable ({len(labels)} model errors from -50 % to +100 %, "
            f"undisturbed and disturbed), {len(better)} with less RMS error than PD; worst "
            f"{worst['summary']['rms_error_pct']:.2f} % ({worst['model_error_label']}, disturbance "
            f"{worst['disturbance']:g})" if worst else f"0 of {len(mine)} stable")
    v = ("holds" if len(stable) == len(mine) and len(better) == len(mine) else
         "does not hold" if not stable else "partly")
    return Claim("PD+FSMC is robust to model uncertainty (the controllers' model off by +/-20 % and more)", ours, v,
                 "Stable under every model error and better than PD in each." if v == "holds" else
                 f"{len(mine) - len(stable)} run(s) diverged, {len(stable) - len(better)} stable run(s) "
                 "no better than PD.")
