"""Margins of the sampled, delayed loop, against cases worked by hand."""
import math

import numpy as np
import pytest

from contibot_analysis.margins import law_margins, loop_margins
from contibot_control.pd import PDLaw


def test_integrator_with_one_period_of_delay():
    """x' = u, u = -k x, T = 1, d = 1: x_{k+1} = x_k - k x_{k-1}, z^2 - z + k = 0, whose
    complex roots have |z|^2 = k: stable up to k = 1, so k = 0.5 has a gain margin of 2.
    L(e^{jw}) = k / (e^{jw} (e^{jw} - 1)): |L| = 1 at 2 sin(w/2) = k, arg L = -(pi/2 + 3 w/2),
    so the phase margin is pi/2 - 3 w/2 and the delay margin (pi/2 - 3 w/2) / w periods."""
    w = 2 * math.asin(0.25)
    pm = math.pi / 2 - 1.5 * w
    m = loop_margins([[1.0]], [[1.0]], [[0.5]], delay=1, period=1.0)
    assert m.gain_margin == pytest.approx(2.0, rel=1e-6)
    assert m.gain_floor == 0.0
    assert m.phase_margin_deg == pytest.approx(math.degrees(pm), abs=1e-4)
    assert m.crossover_hz == pytest.approx(w / (2 * math.pi), rel=1e-4)
    assert m.delay_margin_periods == pytest.approx(pm / w, rel=1e-4)
    # 1.61 periods more: with d = 2 (z^3 - z^2 + 0.5) stable, with d = 3 not.
    assert m.extra_periods == 1
    assert max(abs(np.roots([1, -1, 0, 0.5]))) < 1 < max(abs(np.roots([1, -1, 0, 0, 0.5])))


def test_double_integrator_pd_with_one_period_of_delay():
    """x'' = u, u = -g (kp x + kv x'), T = 1, d = 1: Phi = [[1, 1], [0, 1]], Gam = [1/2, 1],
    characteristic z^3 - 2 z^2 + (1 + g a) z + g b with a = kp/2 + kv, b = kp/2 - kv. A pair
    on the unit circle factors it as (z^2 - 2 c z + 1)(z + g b): 1 + g a = 1 - g b (g b + 2),
    g = -(a + 2 b) / b^2. kp = 0.1, kv = 0.3: a = 0.35, b = -0.25, g = 2.4 (c = 0.7, the third
    root 0.6; z = +/-1 are never roots for g > 0)."""
    m = loop_margins([[1.0, 1.0], [0.0, 1.0]], [[0.5], [1.0]], [[0.1, 0.3]], delay=1, period=1.0)
    assert m.gain_margin == pytest.approx(2.4, rel=1e-6)
    assert m.radius < 1.0 and m.phase_margin_deg > 0


def test_unstable_loop_has_no_margin():
    m = loop_margins([[1.0]], [[1.0]], [[1.5]], delay=1, period=1.0)
    assert m.radius >= 1.0 and m.gain_margin == 0.0 and m.extra_periods == -1


def test_pd_on_the_plant_margins_shrink_with_delay_and_period():
    a = law_margins(PDLaw(), 0.002, 0)
    b = law_margins(PDLaw(), 0.002, 1)
    assert a.radius < 1.0 and a.gain_margin > b.gain_margin
    assert a.delay_margin_ms == pytest.approx(b.delay_margin_ms + 2.0, abs=0.2)
