"""Stability margins of the sampled loop the robot runs: period T, d periods of delay.

The loop is linearised at the rest state (docs/model.md section 1):

- the plant by its one-period map under a force held over the period (the real
  integrator, ``contibot_model.plant.Plant``), x_{k+1} = Phi x_k + Gam u, x = (q, q') - rest;
- the law by its output's Jacobian there, u_k = -K x_k (``law_gain``: a law's linear part;
  a term without a finite slope at S = 0, PD+FSMC's super-twisting sqrt|S|, must be
  switched off by the caller, and adaptive states are taken at their reset value);
- the delay by a shift register: the force computed at t_k acts over [t_{k+d}, t_{k+d+1}].

Margins of that loop, broken at the actuator forces (one factor on all six channels,
as a common delay or a common gain error would act):

- gain margin: the largest g with the loop stable under u = -g K x (and ``gain_floor``,
  the smallest g > 0 it stays stable down to, which is 0 for a loop whose open plant is
  stable and whose stability does not need the feedback);
- phase margin: at every crossover w (an eigenvalue of the loop transfer
  L(e^{jwT}) = K (zI - Phi)^-1 Gam z^-d on |lambda| = 1: the characteristic loci), the
  phase lag or lead theta that would carry it onto -1; the least over the crossovers;
- delay margin: the least theta_lag / (w T) over the crossovers, in periods and ms (a
  continuous delay the loop tolerates beyond d; a fast crossover with a large phase
  margin can set it), and ``extra_periods``: the exact number of whole periods more that
  it stays stable with (the loop re-built with d + n).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from functools import lru_cache

import numpy as np

from contibot_control.law_base import ControlLaw, ReferenceSample
from contibot_model.dynamics import ContinuumParams, rest_state
from contibot_model.plant import Plant

MAX_GAIN = 64.0
MAX_EXTRA_PERIODS = 40


@dataclass(frozen=True)
class Margins:
    radius: float                 # spectral radius of the nominal loop (< 1: stable)
    gain_margin: float            # largest common gain factor kept stable (MAX_GAIN: at least that)
    gain_floor: float             # smallest common gain factor kept stable
    phase_margin_deg: float       # 180: no phase lag destabilises it
    crossover_hz: float
    delay_margin_periods: float
    delay_margin_ms: float
    extra_periods: int            # whole periods of delay more that keep it stable

    def as_dict(self) -> dict:
        return {k: float(v) if isinstance(v, float) else v for k, v in asdict(self).items()}

    def meets(self, gain: float = 2.0, phase_deg: float = 30.0) -> bool:
        return self.radius < 1.0 and self.gain_margin >= gain and self.gain_floor <= 1.0 / gain \
            and self.phase_margin_deg >= phase_deg


def loop_matrix(phi: np.ndarray, gam: np.ndarray, gain: np.ndarray, delay: int) -> np.ndarray:
    """One period of the loop x_{k+1} = Phi x_k + Gam u_{k-d}, u_k = -gain x_k, on the state
    (x_k, u_{k-d}, ..., u_{k-1}); gain may be complex (a phase-rotated loop)."""
    n, m = gam.shape
    if delay == 0:
        return phi - gam @ gain
    size = n + m * delay
    a = np.zeros((size, size), dtype=np.result_type(phi, gain))
    a[:n, :n] = phi
    a[:n, n:n + m] = gam
    for i in range(delay - 1):
        a[n + m * i:n + m * (i + 1), n + m * (i + 1):n + m * (i + 2)] = np.eye(m)
    a[n + m * (delay - 1):, :n] = -gain
    return a


def _radius(a: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(a))))


def _edge(stable, lo: float, hi: float, steps: int = 40) -> float:
    """Bisection between a stable lo and an unstable hi."""
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


def loop_margins(phi, gam, gain, delay: int, period: float) -> Margins:
    """Margins of the loop of ``loop_matrix`` (module docstring)."""
    phi, gam, gain = (np.asarray(x, dtype=float) for x in (phi, gam, gain))
    phi, gam, gain = np.atleast_2d(phi), gam.reshape(phi.shape[0], -1), gain.reshape(-1, phi.shape[0])

    def stable_gain(g: float) -> bool:
        return _radius(loop_matrix(phi, gam, g * gain, delay)) < 1.0
    radius = _radius(loop_matrix(phi, gam, gain, delay))
    if radius >= 1.0:
        return Margins(radius, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1)
    hi = 1.0
    while stable_gain(2 * hi) and hi < MAX_GAIN:
        hi *= 2
    gain_margin = hi if hi >= MAX_GAIN else _edge(stable_gain, hi, 2 * hi)
    grid = np.geomspace(1.0, 1e-4, 60)
    low = next((g for g in grid if not stable_gain(g)), None)
    floor = 0.0 if low is None else 1.0 / _edge(lambda inv: stable_gain(1.0 / inv), 1.0, 1.0 / low)

    pm, w, dm = _phase_and_delay(phi, gam, gain, delay)
    extra = 0
    while extra < MAX_EXTRA_PERIODS and _radius(loop_matrix(phi, gam, gain, delay + extra + 1)) < 1.0:
        extra += 1
    return Margins(radius, float(gain_margin), float(floor), float(np.degrees(pm)),
                   float(w / (2 * np.pi * period)), float(dm), float(dm * period * 1e3), extra)


def _loop_eigs(phi, gam, gain, delay: int, w: float) -> np.ndarray:
    """Eigenvalues of the loop transfer L(z) = K (z I - Phi)^-1 Gam z^-d at z = e^{jw}."""
    z = np.exp(1j * w)
    lz = gain @ np.linalg.solve(z * np.eye(phi.shape[0]) - phi, gam) * z ** (-delay)
    return np.linalg.eigvals(lz)


def _phase_and_delay(phi, gam, gain, delay: int, points: int = 4000) -> tuple[float, float, float]:
    """(phase margin [rad], its crossover w [rad/period], delay margin [periods]) from the
    characteristic loci: every w where an eigenvalue of L(e^{jw}) crosses |lambda| = 1
    (the count of those above 1 changes; bisected) gives a lag theta = arg(lambda) + pi
    (mod 2 pi) that would close the loop onto -1; the phase margin is the least
    min(theta, 2 pi - theta), the delay margin the least theta / w."""
    def above(w: float) -> int:
        return int(np.sum(np.abs(_loop_eigs(phi, gam, gain, delay, w)) > 1.0))
    grid = np.linspace(1e-4, np.pi, points)
    counts = [above(w) for w in grid]
    pm, w_pm, dm = np.pi, 0.0, np.inf
    for i in range(points - 1):
        if counts[i] == counts[i + 1]:
            continue
        lo, hi = grid[i], grid[i + 1]
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if above(mid) == counts[i] else (lo, mid)
        w = 0.5 * (lo + hi)
        ev = _loop_eigs(phi, gam, gain, delay, w)
        lam = ev[np.argmin(np.abs(np.abs(ev) - 1.0))]
        lag = float(np.mod(np.angle(lam) + np.pi, 2 * np.pi))
        if min(lag, 2 * np.pi - lag) < pm:
            pm, w_pm = min(lag, 2 * np.pi - lag), w
        dm = min(dm, lag / w)
    return pm, w_pm, dm


@lru_cache(maxsize=8)
def _plant_map(period: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    p = ContinuumParams()
    x0 = np.concatenate([rest_state(p), np.zeros(6)])

    def step(x, u):
        plant = Plant(p, x[:6], x[6:], dt=dt)
        plant.advance(list(u), period)
        return np.array(plant.q + plant.q_dot)
    phi, gam = np.zeros((12, 12)), np.zeros((12, 6))
    for j in range(12):
        dx = np.zeros(12)
        dx[j] = 1e-6
        phi[:, j] = (step(x0 + dx, np.zeros(6)) - step(x0 - dx, np.zeros(6))) / 2e-6
    for j in range(6):
        du = np.zeros(6)
        du[j] = 1e-4
        gam[:, j] = (step(x0, du) - step(x0, -du)) / 2e-4
    return phi, gam


def plant_map(period: float, dt: float = 0.001) -> tuple[np.ndarray, np.ndarray]:
    """(Phi, Gam) of the default plant's one-period map at rest (12 x 12, 12 x 6)."""
    phi, gam = _plant_map(float(period), float(dt))
    return phi.copy(), gam.copy()


def law_gain(law: ControlLaw, period: float, h: float = 1e-7) -> np.ndarray:
    """K (6 x 12) with u = -K x near rest, the reference resting there: central
    differences of the law's output, each from a freshly reset law."""
    rest = rest_state(ContinuumParams())
    ref = ReferenceSample(rest.copy(), np.zeros(6), np.zeros(6))

    def u(dx):
        law.reset()
        return np.asarray(law.update(0.0, period, rest + dx[:6], dx[6:], ref).u, dtype=float)
    k = np.zeros((6, 12))
    for j in range(12):
        dx = np.zeros(12)
        dx[j] = h
        k[:, j] = -(u(dx) - u(-dx)) / (2 * h)
    law.reset()
    return k


def law_margins(law: ControlLaw, period: float, delay: int, dt: float = 0.001) -> Margins:
    """Margins of ``law``'s linear part closing the default plant at period T with d periods of delay."""
    phi, gam = plant_map(period, dt)
    return loop_margins(phi, gam, law_gain(law, period), delay, period)
