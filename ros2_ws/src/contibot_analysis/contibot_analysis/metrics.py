"""Tracking metrics, the same definitions for every controller (pure numpy).

Signals are sampled at times t (K,), one coordinate at a time; e = q_d - q.

- overshoot_pct: on a sine, the largest excursion of q beyond the reference's own
  extreme, per half period, relative to the amplitude: for each half period after the
  first full period, max over the half period of (q - q_d,peak) * sign(peak - center),
  with q_d,peak the reference's extreme in it; the largest of these, as % of the
  amplitude, floored at 0. For a step it is the classic (max beyond target) / step size.
- rms_error, max_abs_error, iae (integral of |e| dt): over the evaluation window
  (after the first full period, so that the start-up transient does not dominate).
- settling_time: first time after which |e| stays within 5 % of the amplitude.
- effort: RMS of the actuator forces [N]; chattering: total variation of the forces per
  second, sum_k |u_k+1 - u_k| / duration [N/s].
"""
from __future__ import annotations

import numpy as np


def overshoot_pct(t: np.ndarray, q: np.ndarray, qd: np.ndarray, center: float, amplitude: float,
                  period: float, start: float) -> float:
    if amplitude == 0:
        return 0.0
    worst = 0.0
    half = period / 2.0
    k0 = int(np.ceil(start / half))
    k1 = int(np.floor(t[-1] / half))
    # Half periods centred on the reference's extremes (sin peaks at T/4 + k T/2).
    for k in range(k0, k1):
        lo, hi = k * half, (k + 1) * half
        m = (t >= lo) & (t < hi)
        if m.sum() < 3:
            continue
        idx = np.argmax(np.abs(qd[m] - center))
        peak = qd[m][idx]
        side = np.sign(peak - center)
        worst = max(worst, float(np.max((q[m] - peak) * side)))
    return max(0.0, 100.0 * worst / abs(amplitude))


def settling_time(t: np.ndarray, e: np.ndarray, band: float) -> float:
    outside = np.nonzero(np.abs(e) > band)[0]
    if outside.size == 0:
        return float(t[0])
    if outside[-1] == len(t) - 1:
        return float("inf")
    return float(t[outside[-1] + 1])


def joint_metrics(t, q, qd, u, center, amplitude, period, start) -> dict:
    m = t >= start
    e = qd - q
    dur = max(t[-1] - t[0], 1e-9)
    return {
        "overshoot_pct": overshoot_pct(t, q, qd, center, amplitude, period, start),
        "rms_error": float(np.sqrt(np.mean(e[m] ** 2))),
        "max_abs_error": float(np.max(np.abs(e[m]))),
        "iae": float(np.trapezoid(np.abs(e[m]), t[m])),
        "settling_time": settling_time(t, e, 0.05 * abs(amplitude)),
        "effort": float(np.sqrt(np.mean(u ** 2))),
        "chattering": float(np.sum(np.abs(np.diff(u))) / dur),
    }
