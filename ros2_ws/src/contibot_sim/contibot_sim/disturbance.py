"""Band-limited white noise on the actuator forces (docs/model.md section 3).

Like Simulink's band-limited white noise block: Gaussian samples held for
``sample_time``. The level is relative to the input: the force actually applied is
``u_j + level * |u_j| * n_j`` with n_j ~ N(0, 1), so 0.4 is the paper's 40 %.
Seeded, so a run repeats.
"""
from __future__ import annotations

import math

import numpy as np


class BandLimitedNoise:
    """Relative, sample-and-hold Gaussian noise for six actuator forces.

    Parameters
    ----------
    level : relative standard deviation, >= 0 (0 disables the noise)
    sample_time : how long one sample is held [s], > 0
    seed : seed of the generator
    """

    def __init__(self, level: float, sample_time: float = 0.01, seed: int = 0) -> None:
        if not (math.isfinite(level) and level >= 0.0):
            raise ValueError(f"disturbance level must be finite and >= 0, got {level}")
        if not (math.isfinite(sample_time) and sample_time > 0.0):
            raise ValueError(f"disturbance sample_time must be > 0 s, got {sample_time}")
        self.level = float(level)
        self.sample_time = float(sample_time)
        self.seed = int(seed)
        self.reset()

    def reset(self) -> None:
        """Start the sequence again from the seed."""
        self._rng = np.random.default_rng(self.seed)
        self._sample = [0.0] * 6
        self._next_draw = 0.0

    def apply(self, t: float, u: list[float]) -> list[float]:
        """Forces with noise at simulated time t [s]; u: six forces [N]."""
        if self.level == 0.0:
            return u
        # A small tolerance keeps the draw times exact multiples despite float steps.
        while t >= self._next_draw - 1e-12:
            self._sample = self._rng.standard_normal(6).tolist()
            self._next_draw += self.sample_time
        lv = self.level
        return [x + lv * abs(x) * n for x, n in zip(u, self._sample)]
