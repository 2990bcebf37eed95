"""Every metric against values worked out by hand (docs/model.md section 3, metrics.py)."""
import math

import numpy as np
import pytest

from contibot_analysis.evaluation import evaluate
from contibot_analysis.metrics import (
    fluctuation_pct,
    force_metrics,
    high_frequency_rms,
    peak_reach,
    phase_lag,
    reference_fit,
    settling_time,
    startup_overshoot_pct,
    steady_overshoot_pct,
    total_variation_rate,
)

A, C, T = 0.2, 0.1, 2.0                      # amplitude, centre, period of the test sine
t = np.arange(0.0, 4.0, 0.001)               # two whole periods, endpoint excluded
w = 2 * np.pi / T
ref = C + A * np.sin(w * t)


def test_startup_overshoot_by_hand():
    # A response that peaks 10 % of A above the reference's maximum and 5 % below its minimum.
    q = np.full_like(t, C)
    q[100] = C + 1.1 * A
    q[200] = C - 1.05 * A
    assert startup_overshoot_pct(q, C, A) == pytest.approx(10.0)
    q[300] = C - 1.25 * A                    # now the lower side is the larger: 25 %
    assert startup_overshoot_pct(q, C, A) == pytest.approx(25.0)
    assert startup_overshoot_pct(C + 0.9 * (ref - C), C, A) == 0.0      # inside the extremes
    assert startup_overshoot_pct(q, C, -A) == pytest.approx(25.0)       # the sign of A does not matter


def test_steady_overshoot_by_hand():
    assert steady_overshoot_pct(t, ref + 0.1 * A, ref, C, A, T, 2.0) == pytest.approx(10.0, abs=1e-6)
    lagging = C + A * np.sin(w * (t - 0.1))
    assert steady_overshoot_pct(t, lagging, ref, C, A, T, 2.0) == pytest.approx(0.0, abs=1e-9)
    dip = ref - 0.05 * A * (ref < C)         # 5 % beyond the negative peaks only
    assert steady_overshoot_pct(t, dip, ref, C, A, T, 2.0) == pytest.approx(5.0, abs=1e-6)
    # A start-up excursion before the window is not counted by the steady definition.
    early = ref.copy()
    early[100] = C + 2 * A
    assert steady_overshoot_pct(t, early, ref, C, A, T, 2.0) == pytest.approx(0.0, abs=1e-9)
    assert startup_overshoot_pct(early, C, A) == pytest.approx(100.0)
    # A reference starting at its maximum (phase pi/2): half periods centred on t = 2, 2.5 ...
    cos_ref = C + A * np.cos(w * t)
    late = cos_ref + 0.07 * A * (t > 3.2) * (cos_ref > C)   # 7 % beyond the maximum at t = 4 only
    assert steady_overshoot_pct(t, late, cos_ref, C, A, T, 2.0, math.pi / 2) == pytest.approx(0.0, abs=1e-9)
    longer = np.arange(0.0, 4.5, 0.001)
    cos_ref = C + A * np.cos(w * longer)
    late = cos_ref + 0.07 * A * (longer > 3.2) * (cos_ref > C)
    assert steady_overshoot_pct(longer, late, cos_ref, C, A, T, 2.0, math.pi / 2) == pytest.approx(7.0, abs=1e-6)


def test_peak_reach_and_phase_lag_by_hand():
    q = C + 0.8 * A * np.sin(w * (t - 0.1))
    assert peak_reach(q, ref) == pytest.approx(0.8, rel=1e-5)
    assert phase_lag(t, q, ref, 1 / T) == pytest.approx(0.1, abs=1e-9)
    assert phase_lag(t, ref, q, 1 / T) == pytest.approx(-0.1, abs=1e-9)     # leads
    assert phase_lag(t, ref, ref, 1 / T) == pytest.approx(0.0, abs=1e-12)


def test_settling_time_by_hand():
    e = A * np.exp(-t)
    assert settling_time(t, e, 0.05 * A) == pytest.approx(math.log(20.0), abs=1e-3)   # |e| <= 5 % from ln 20
    assert settling_time(t, np.full_like(t, A), 0.05 * A) == math.inf


def test_chattering_by_hand():
    dt = 0.001
    slow, fast = 3.0 * np.sin(2 * np.pi * 1.0 * t), 0.5 * np.sin(2 * np.pi * 100.0 * t)
    # Parseval: the RMS above the cut-off is the fast sine's, 0.5 / sqrt(2); nothing above 150 Hz.
    assert high_frequency_rms(slow + fast, dt, 25.0) == pytest.approx(0.5 / math.sqrt(2), rel=1e-9)
    assert high_frequency_rms(slow + fast, dt, 150.0) == pytest.approx(0.0, abs=1e-9)
    assert high_frequency_rms(slow + 7.0, dt, 25.0) == pytest.approx(0.0, abs=1e-9)   # a constant is not chattering
    # A sine of amplitude a and frequency f travels 4 a per period: 4 a f per second.
    assert total_variation_rate(t, slow) == pytest.approx(4 * 3.0 * 1.0, rel=1e-3)
    # Alternating +-1 every sample (chattering at Nyquist): |du| = 2 per sample, all of it HF.
    sign = np.where(np.arange(len(t)) % 2, -1.0, 1.0)
    m = force_metrics(t, sign, start=0.0)
    assert m["effort"] == pytest.approx(1.0)
    assert m["chattering_tv"] == pytest.approx(2.0 * (len(t) - 1) / (t[-1] - t[0]))
    assert m["chattering_hf"] == pytest.approx(1.0, rel=1e-9)


def test_fluctuation_by_hand():
    assert fluctuation_pct(ref + 0.01, ref, A) == pytest.approx(5.0)    # 0.01 / 0.2
    noise = 0.02 * np.sin(2 * np.pi * 10 * t)
    assert fluctuation_pct(ref + noise, ref, A) == pytest.approx(100 * 0.02 / math.sqrt(2) / A, rel=1e-6)


def test_reference_fit_takes_everything_from_the_samples():
    amp = np.array([0.03, 0.01, 0.02, 0.1, 0.3, 0.25])
    center = np.array([0.26, 0.25, 0.24, 0.0, 0.05, -0.02])
    f, phase = 0.7, math.pi / 2
    q_ref = center + amp * np.sin(2 * np.pi * f * t[:, None] + phase)
    q_ref_ddot = -(2 * np.pi * f) ** 2 * (q_ref - center)
    fit = reference_fit(t, q_ref, q_ref_ddot)
    assert fit.frequency == pytest.approx(f, rel=1e-9)
    np.testing.assert_allclose(fit.amplitude, amp, rtol=1e-9)
    np.testing.assert_allclose(fit.center, center, atol=1e-12)
    np.testing.assert_allclose(fit.phase, phase, atol=1e-9)
    with pytest.raises(ValueError, match="does not move"):
        reference_fit(t, np.ones((len(t), 6)), np.zeros((len(t), 6)))


def test_evaluate_averages_relative_figures_and_flags_divergence():
    amp = np.array([0.02] * 3 + [0.2] * 3)
    center = np.array([0.26] * 3 + [0.0] * 3)
    q_ref = center + amp * np.sin(w * t[:, None])
    fit = reference_fit(t, q_ref, frequency=1 / T)
    offsets = np.array([0.1, 0.2, 0.3, 0.0, 0.0, 0.0])     # 10, 20, 30, 0, 0, 0 % of each amplitude
    u = np.tile([1.0, 2.0, 3.0, 4.0, 5.0, 6.0], (len(t), 1))
    ev = evaluate(t, q_ref + offsets * amp, q_ref, u, fit, q_nominal=q_ref)
    s = ev["summary"]
    assert s["rms_error_pct"] == pytest.approx(10.0)                      # (10 + 20 + 30) / 6
    assert s["fluctuation_pct"] == pytest.approx(10.0)
    assert s["overshoot_startup_pct"] == pytest.approx(10.0)
    assert [r["effort"] for r in ev["actuators"]] == pytest.approx([1, 2, 3, 4, 5, 6])
    assert s["chattering_hf"] == pytest.approx(0.0, abs=1e-12) and s["chattering_tv"] == 0.0
    assert s["window"] == pytest.approx([2.0, t[-1]]) and not s["diverged"]
    assert evaluate(t, q_ref + 2 * amp, q_ref, u, fit)["summary"]["diverged"]     # 200 % RMS error
    assert evaluate(t, q_ref, q_ref, u, fit, fault="module length at or below zero")["summary"]["diverged"]
