"""Tracking and force metrics, the same definitions for every controller (pure numpy).

Signals are sampled at times t (K,), one coordinate (or one actuator) at a time. The
error is e = q_ref - q; A is the reference's amplitude and c its centre (taken from the
run: ``reference_fit``), T its period; the analysed window W = [t0 + T, t_end] leaves
out the first period. Every percentage is relative to |A|, so joints of different units
(m, rad) can be averaged. The formulas (``DEFINITIONS``) are printed in every report.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

CHATTER_CUTOFF_HZ = 25.0   # force content above this counts as chattering

DEFINITIONS = [
    "overshoot `startup` (the paper's, docs/model.md section 3): the robot starts at rest "
    "while the reference starts away from it; over the whole run, "
    "max(max_t q - (c + |A|), (c - |A|) - min_t q, 0) / |A| x 100 %.",
    "overshoot `steady`: for every whole half period inside W centred on a reference extreme q_pk, "
    "max over it of (q - q_pk) sign(q_pk - c); the largest, / |A| x 100 %, floored at 0.",
    "peak reach: (max_W q - min_W q) / (max_W q_ref - min_W q_ref) (1 = full amplitude).",
    "phase lag: arg(Z_ref / Z_q) / (2 pi f), Z_x = sum_W (x - mean_W x) exp(-i 2 pi f t) "
    "(the fundamental of each signal; > 0: q lags) [ms].",
    "RMS error: sqrt(mean_W e^2) / |A| x 100 %; max |e| and IAE = integral_W |e| dt in the "
    "coordinate's units; settling time: the first t after which |e| <= 0.05 |A| for good [s].",
    "effort: sqrt(mean_W u^2) per actuator [N].",
    f"chattering, high-frequency force: the RMS of u's spectrum above {CHATTER_CUTOFF_HZ:g} Hz "
    "over W, sqrt(sum_{f_k > f_c} 2 |U_k|^2) / K with U = rfft(u - mean u) (Parseval) [N]; "
    "and total variation: sum_W |u_k+1 - u_k| / |W| [N/s].",
    "noise-induced error (fluctuation): sqrt(mean_W (q_noisy - q_nominal)^2) / |A| x 100 %, "
    "the same controller, reference and start, with and without the disturbance.",
]


class ReferenceFit(NamedTuple):
    """q_ref(t) = center + amplitude sin(2 pi frequency t + phase), per coordinate."""

    center: np.ndarray      # (6,)
    amplitude: np.ndarray   # (6,) >= 0
    phase: np.ndarray       # (6,) [rad]
    frequency: float        # [Hz]
    residual: float         # largest |fit - q_ref| over all coordinates


def reference_fit(t: np.ndarray, q_ref: np.ndarray, q_ref_ddot: np.ndarray | None = None,
                  frequency: float | None = None) -> ReferenceFit:
    """Centre, amplitude and phase of a sine reference from its samples.

    The frequency, when not given, follows from the reference's own acceleration:
    q_ref'' = -w^2 (q_ref - c), so w^2 = -cov(q_ref'', q_ref) / var(q_ref) on the
    coordinate that moves most. Then a least-squares fit of c + a sin(wt) + b cos(wt).
    Raises ValueError when the reference does not move (nothing to fit).
    """
    t = np.asarray(t, float)
    q_ref = np.asarray(q_ref, float)
    if frequency is None:
        if q_ref_ddot is None:
            raise ValueError("reference_fit needs the frequency or the reference's acceleration")
        j = int(np.argmax(np.var(q_ref, axis=0)))
        x = q_ref[:, j] - q_ref[:, j].mean()
        var = float(np.mean(x * x))
        if var <= 0.0:
            raise ValueError("the reference does not move: no sine to analyse")
        w2 = -float(np.mean(x * (q_ref_ddot[:, j] - q_ref_ddot[:, j].mean()))) / var
        if not w2 > 0.0:
            raise ValueError("the reference's acceleration is not that of a sine")
        frequency = float(np.sqrt(w2) / (2.0 * np.pi))
    if not (np.isfinite(frequency) and frequency > 0):
        raise ValueError(f"reference frequency must be > 0 Hz, got {frequency}")
    w = 2.0 * np.pi * frequency
    basis = np.column_stack([np.ones_like(t), np.sin(w * t), np.cos(w * t)])
    coef, *_ = np.linalg.lstsq(basis, q_ref, rcond=None)
    c, a, b = coef
    residual = float(np.max(np.abs(basis @ coef - q_ref))) if len(t) else 0.0
    return ReferenceFit(c, np.hypot(a, b), np.arctan2(b, a), float(frequency), residual)


def startup_overshoot_pct(q: np.ndarray, center: float, amplitude: float) -> float:
    """Classic overshoot over the whole run beyond the reference's extremes c +/- |A| [%]."""
    a = abs(amplitude)
    if a == 0:
        return 0.0
    beyond = max(float(np.max(q)) - (center + a), (center - a) - float(np.min(q)), 0.0)
    return 100.0 * beyond / a


def steady_overshoot_pct(t: np.ndarray, q: np.ndarray, q_ref: np.ndarray, center: float,
                         amplitude: float, period: float, start: float, phase: float = 0.0) -> float:
    """Largest excursion beyond the reference's extreme per half period from ``start`` [%].

    The half periods are centred on the extremes of c + A sin(2 pi t / period + phase),
    at t_k = (1/4 + k/2) period - phase period / (2 pi); those wholly inside
    [start, t_end] count.
    """
    if amplitude == 0 or len(t) < 3:
        return 0.0
    worst = 0.0
    half = period / 2.0
    step = float(np.median(np.diff(t)))
    shift = (0.25 - phase / (2.0 * np.pi)) * period      # time of the extreme k = 0
    k0 = int(np.ceil((start - 1e-9 + half / 2 - shift) / half))
    k1 = int(np.floor((t[-1] + 1.5 * step - half / 2 - shift) / half))
    for k in range(k0, k1 + 1):
        mid = shift + k * half
        m = (t >= mid - half / 2 - 1e-9) & (t < mid + half / 2 - 1e-9)
        if m.sum() < 3:
            continue
        idx = np.argmax(np.abs(q_ref[m] - center))
        peak = q_ref[m][idx]
        side = np.sign(peak - center)
        worst = max(worst, float(np.max((q[m] - peak) * side)))
    return max(0.0, 100.0 * worst / abs(amplitude))


def peak_reach(q: np.ndarray, q_ref: np.ndarray) -> float:
    """Peak-to-peak of the response over that of the reference (same samples)."""
    span = float(np.ptp(q_ref))
    return float(np.ptp(q)) / span if span > 0 else float("nan")


def phase_lag(t: np.ndarray, q: np.ndarray, q_ref: np.ndarray, frequency: float) -> float:
    """Delay of q's fundamental behind the reference's [s], in (-T/2, T/2]."""
    rot = np.exp(-2j * np.pi * frequency * t)
    zq = np.sum((q - q.mean()) * rot)
    zr = np.sum((q_ref - q_ref.mean()) * rot)
    if abs(zq) == 0 or abs(zr) == 0:
        return float("nan")
    return float(np.angle(zr / zq) / (2.0 * np.pi * frequency))


def settling_time(t: np.ndarray, e: np.ndarray, band: float) -> float:
    """First time after which |e| <= band for the rest of the run (inf: never)."""
    outside = np.nonzero(np.abs(e) > band)[0]
    if outside.size == 0:
        return float(t[0])
    if outside[-1] == len(t) - 1:
        return float("inf")
    return float(t[outside[-1] + 1])


def high_frequency_rms(u: np.ndarray, dt: float, cutoff: float = CHATTER_CUTOFF_HZ) -> float:
    """RMS of u's content above ``cutoff`` [Hz], by Parseval on the rfft of u - mean(u)."""
    n = len(u)
    if n < 4:
        return 0.0
    spectrum = np.fft.rfft(u - np.mean(u))
    f = np.fft.rfftfreq(n, dt)
    weight = np.full(len(f), 2.0)
    weight[0] = 1.0
    if n % 2 == 0:
        weight[-1] = 1.0             # the Nyquist bin appears once
    power = weight * np.abs(spectrum) ** 2 / n ** 2
    return float(np.sqrt(np.sum(power[f > cutoff])))


def total_variation_rate(t: np.ndarray, u: np.ndarray) -> float:
    """sum |u_k+1 - u_k| / (t_end - t_0) [units of u per s]."""
    dur = float(t[-1] - t[0]) if len(t) > 1 else 0.0
    return float(np.sum(np.abs(np.diff(u)))) / dur if dur > 0 else 0.0


def joint_metrics(t: np.ndarray, q: np.ndarray, q_ref: np.ndarray, center: float,
                  amplitude: float, period: float, start: float, phase: float = 0.0) -> dict:
    """Every tracking metric of one coordinate (see DEFINITIONS); the window's figures are
    NaN when the run ended before the window (a run stopped by a plant fault)."""
    w = t >= start - 1e-9
    e = q_ref - q
    a = abs(amplitude)
    rel = 100.0 / a if a > 0 else float("nan")
    out = {"overshoot_startup_pct": startup_overshoot_pct(q, center, amplitude),
           "settling_time": settling_time(t, e, 0.05 * a)}
    if w.sum() < 3:
        nan = float("nan")
        return {**out, "overshoot_steady_pct": nan, "peak_reach": nan, "phase_lag_s": nan,
                "rms_error": nan, "rms_error_pct": nan, "max_abs_error": nan, "iae": nan}
    rms = float(np.sqrt(np.mean(e[w] ** 2)))
    return {**out,
            "overshoot_steady_pct": steady_overshoot_pct(t, q, q_ref, center, amplitude, period, start, phase),
            "peak_reach": peak_reach(q[w], q_ref[w]),
            "phase_lag_s": phase_lag(t[w], q[w], q_ref[w], 1.0 / period),
            "rms_error": rms, "rms_error_pct": rms * rel,
            "max_abs_error": float(np.max(np.abs(e[w]))),
            "iae": float(np.trapezoid(np.abs(e[w]), t[w]))}


def force_metrics(t: np.ndarray, u: np.ndarray, start: float,
                  cutoff: float = CHATTER_CUTOFF_HZ) -> dict:
    """Effort and chattering of one actuator's force over [start, end] (see DEFINITIONS)."""
    w = t >= start - 1e-9
    if w.sum() < 4:
        return {"effort": float("nan"), "chattering_hf": float("nan"), "chattering_tv": float("nan")}
    dt = float(np.median(np.diff(t[w])))
    return {
        "effort": float(np.sqrt(np.mean(u[w] ** 2))),
        "chattering_hf": high_frequency_rms(u[w], dt, cutoff),
        "chattering_tv": total_variation_rate(t[w], u[w]),
    }


def fluctuation_pct(q_noisy: np.ndarray, q_nominal: np.ndarray, amplitude: float) -> float:
    """RMS of the difference the disturbance made, relative to |A| [%] (same samples)."""
    a = abs(amplitude)
    d = np.asarray(q_noisy) - np.asarray(q_nominal)
    return 100.0 * float(np.sqrt(np.mean(d * d))) / a if a > 0 else float("nan")
