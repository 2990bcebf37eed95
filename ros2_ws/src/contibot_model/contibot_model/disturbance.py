"""Band-limited white noise on the actuator forces (docs/model.md section 3).

Like Simulink's band-limited white noise block: Gaussian samples n ~ N(0, 1), one per
actuator, drawn at t = 0, T_s, 2 T_s, ... and held for ``sample_time`` T_s. Seeded, so a
run repeats. Two modes:

- ``additive`` (the default, the paper's reading: a fixed level, "40 % relative to the
  input signal amplitude"): the force applied is ``u_j + level * sigma_j * n_j``, where
  ``sigma`` is a fixed reference force per actuator [N] (scripts/calibrate.sh sets it to
  the RMS of the calibrated PD's undisturbed force on that actuator, see
  ``SIGMA_REFERENCE``). The disturbance is then one seeded sequence, the same whatever
  the controller does.
- ``multiplicative`` (the project's first reading, kept for comparison): ``u_j + level *
  |u_j| * n_j``: each controller gets a disturbance of its own, zero wherever u_j = 0.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from enum import Enum

import numpy as np

# The reference force of the additive mode at level 1 [N], F11 F21 F12 F22 F13 F23:
# the RMS of the calibrated PD's force without disturbance over the analysed window
# (written by scripts/calibrate.sh into the controllers' parameters file; this default
# and config/plant.yaml hold the same values, a test checks it).
SIGMA_REFERENCE = "RMS of the calibrated PD's undisturbed force per actuator (analysed window)"
DEFAULT_SIGMA = (4.347, 4.249, 0.5299, 1.2566, 9.2149, 3.194)
# How long one noise sample is held [s]: the paper gives no bandwidth. The calibration
# looks for the hold at which PD's disturbed start-up overshoot is the paper's 22 % and
# finds none in additive mode (contibot_analysis.calibrate, step 3): so this stays.
DEFAULT_SAMPLE_TIME = 0.01


class Mode(str, Enum):
    ADDITIVE = "additive"
    MULTIPLICATIVE = "multiplicative"


class BandLimitedNoise:
    """Sample-and-hold Gaussian noise for six actuator forces.

    Parameters
    ----------
    level : noise level, >= 0 (0 disables the noise; 0.4 is the paper's 40 %)
    sample_time : how long one sample is held [s], > 0
    seed : seed of the generator
    mode : ``additive`` (level x sigma) or ``multiplicative`` (level x |u|)
    sigma : (6,) reference force per actuator of the additive mode [N], > 0
    """

    def __init__(self, level: float, sample_time: float = DEFAULT_SAMPLE_TIME, seed: int = 0,
                 mode: Mode | str = Mode.ADDITIVE, sigma: Sequence[float] = DEFAULT_SIGMA) -> None:
        if not (math.isfinite(level) and level >= 0.0):
            raise ValueError(f"disturbance level must be finite and >= 0, got {level}")
        if not (math.isfinite(sample_time) and sample_time > 0.0):
            raise ValueError(f"disturbance sample_time must be > 0 s, got {sample_time}")
        try:
            self.mode = Mode(mode)
        except ValueError:
            raise ValueError(f"disturbance mode must be one of {[m.value for m in Mode]}, got {mode!r}") from None
        sig = [float(x) for x in sigma]
        if len(sig) != 6 or not all(math.isfinite(x) and x > 0.0 for x in sig):
            raise ValueError(f"disturbance sigma needs six finite forces > 0 N, got {list(sigma)}")
        self.level = float(level)
        self.sample_time = float(sample_time)
        self.seed = int(seed)
        self.sigma = sig
        self._scale = [self.level * s for s in sig]
        self.reset()

    def reset(self) -> None:
        """Start the sequence again from the seed."""
        self._rng = np.random.default_rng(self.seed)
        self._sample = [0.0] * 6
        self._next_draw = 0.0

    def sample(self, t: float) -> list[float]:
        """The held standard normal sample n (6,) at simulated time t [s] (t never decreases)."""
        # A small tolerance keeps the draw times exact multiples despite float steps.
        while t >= self._next_draw - 1e-12:
            self._sample = self._rng.standard_normal(6).tolist()
            self._next_draw += self.sample_time
        return self._sample

    def force(self, t: float, u: Sequence[float]) -> list[float]:
        """The disturbance force d (6,) [N] at time t for commanded forces u."""
        n = self.sample(t)
        if self.mode is Mode.ADDITIVE:
            return [s * x for s, x in zip(self._scale, n)]
        return [self.level * abs(a) * x for a, x in zip(u, n)]

    def apply(self, t: float, u: list[float]) -> list[float]:
        """Forces with noise at simulated time t [s]; u: six forces [N]."""
        if self.level == 0.0:
            return u
        return [a + d for a, d in zip(u, self.force(t, u))]

    def apply_array(self, t: float, u: np.ndarray) -> np.ndarray:
        """``apply`` for a (6,) array: the same arithmetic, element by element."""
        if self.level == 0.0:
            return u
        return u + np.asarray(self.force(t, u))
