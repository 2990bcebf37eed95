"""One run's metrics, the same for a recorded bag and an offline trace (ROS-free).

``evaluate`` takes the samples of a run (t, q, q_ref, u) and the reference's fit and
returns per-coordinate tracking rows, per-actuator force rows and a summary averaged over
the coordinates (percentages relative to each coordinate's amplitude, so that metres and
radians average) and over the actuators. The analysed window starts one reference
period after the first sample (``metrics`` module docstring).
"""
from __future__ import annotations

import numpy as np

from contibot_model.joints import JOINT_NAMES

from .metrics import ReferenceFit, fluctuation_pct, force_metrics, joint_metrics

FORCE_NAMES = ("F11", "F21", "F12", "F22", "F13", "F23")
DIVERGED_ERROR_PCT = 100.0   # RMS error beyond the amplitude: the run is not tracking at all
SUMMARY_KEYS = ("overshoot_startup_pct", "overshoot_steady_pct", "rms_error_pct", "peak_reach",
                "phase_lag_s", "settling_time")


def window_start(t: np.ndarray, fit: ReferenceFit) -> float:
    """Start of the analysed window: one reference period after the first sample [s]."""
    return float(t[0]) + 1.0 / fit.frequency


def evaluate(t: np.ndarray, q: np.ndarray, q_ref: np.ndarray, u: np.ndarray, fit: ReferenceFit,
             q_nominal: np.ndarray | None = None, fault: str = "") -> dict:
    """Metrics of one run.

    Parameters
    ----------
    t : (K,) [s]; q, q_ref : (K, 6); u : (K, 6) actuator forces [N]
    fit : the reference's centre, amplitude and frequency (``metrics.reference_fit``)
    q_nominal : (K', 6) the same controller's undisturbed run at the same times (K' >= K),
        for the noise-induced error; None: not computed
    fault : why the run stopped early ("" when it ran to the end)
    """
    start = window_start(t, fit)
    period = 1.0 / fit.frequency
    joints = []
    for j, name in enumerate(JOINT_NAMES):
        m = joint_metrics(t, q[:, j], q_ref[:, j], float(fit.center[j]), float(fit.amplitude[j]),
                          period, start, float(fit.phase[j]))
        w = t >= start - 1e-9
        if q_nominal is not None:
            m["fluctuation_pct"] = (fluctuation_pct(q[w, j], q_nominal[: len(t)][w, j], fit.amplitude[j])
                                    if w.sum() >= 3 else float("nan"))
        joints.append({"joint": name, **m})
    actuators = [{"actuator": name, **force_metrics(t, u[:, i], start)}
                 for i, name in enumerate(FORCE_NAMES)]
    summary = {k: float(np.mean([r[k] for r in joints])) for k in SUMMARY_KEYS}
    summary["overshoot_startup_worst_pct"] = float(max(r["overshoot_startup_pct"] for r in joints))
    if q_nominal is not None:
        summary["fluctuation_pct"] = float(np.mean([r["fluctuation_pct"] for r in joints]))
    for k in ("effort", "chattering_hf", "chattering_tv"):
        summary[k] = float(np.mean([r[k] for r in actuators]))
    diverged = bool(fault) or not np.all(np.isfinite(q)) or not (summary["rms_error_pct"] <= DIVERGED_ERROR_PCT)
    summary["diverged"] = diverged
    summary["fault"] = fault
    summary["window"] = [start, float(t[-1])]
    return {"joints": joints, "actuators": actuators, "summary": summary}
