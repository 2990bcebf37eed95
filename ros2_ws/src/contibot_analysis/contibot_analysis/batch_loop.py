"""N closed loops at once: ``BatchPlant`` and a law on (N, 6) arrays, sampled like lockstep.

Each control period T the law sees the N states at t_k; its forces, clamped at
+/- ``max_force`` like the plant's command gate, plus each plant's own disturbance
(``contibot_model.disturbance``, one object per plant, drawn at the control period: the
sample time is a whole number of periods), are held over [t_k, t_k + T]. So plant i of a
batch is the single closed loop (``contibot_control.closed_loop``) of its parameters,
law gains and noise (a test checks it). A plant whose state leaves the physical range is
marked at that time and left alone; the others go on.
"""
from __future__ import annotations

from collections import deque
from collections.abc import Sequence

import numpy as np

from contibot_control.law_base import ControlLaw
from contibot_control.reference import Reference
from contibot_model.actuation import DEFAULT_ACTUATION_DELAY, check_delay
from contibot_model.batch import BatchPlant
from contibot_model.disturbance import BandLimitedNoise
from contibot_model.dynamics import ContinuumParams, rest_state

PERIOD = 0.002


def simulate_batch(law: ControlLaw, params: Sequence[ContinuumParams], reference: Reference,
                   duration: float, noises: Sequence[BandLimitedNoise | None] | None = None,
                   max_force: float = 200.0, period: float = PERIOD,
                   delay_periods: int = DEFAULT_ACTUATION_DELAY) -> dict:
    """One batched closed loop of len(params) plants under ``law`` (built with batch=N).

    delay_periods: the plant's actuation_delay (the clamped command of period k acts over
    period k + d, its noise drawn when it acts, as in the plant node and ``closed_loop``).

    Returns t (K,), q (K, N, 6), ref (K, 6), u (K, N, 6) (commanded, before the clamp)
    and fault_time (N,): when each plant left the physical range (inf: never).
    """
    n = len(params)
    plant = BatchPlant(params, np.array([rest_state(p) for p in params]), np.zeros(6))
    law.reset()
    noises = list(noises) if noises is not None else [None] * n
    for noise in noises:
        if noise is not None:
            noise.reset()
    steps = int(round(duration / period))
    fault_time = np.full(n, np.inf)
    line = deque(np.zeros((n, 6)) for _ in range(check_delay(delay_periods)))
    ts, qs, refs, us = [], [], [], []
    with np.errstate(all="ignore"):
        for k in range(steps):
            t = plant.t
            q, q_dot = plant.state()
            bad = ~(np.all(np.isfinite(q), axis=1) & np.all(np.isfinite(q_dot), axis=1) & np.all(q[:, :3] > 0, axis=1))
            fault_time[bad & np.isinf(fault_time)] = t
            ref = reference.sample(t)
            out = law.update(t, period if k else 0.0, q, q_dot, ref)
            ts.append(t)
            qs.append(q)
            refs.append(ref.q_ref)
            us.append(out.u)
            u = np.clip(out.u, -max_force, max_force)
            if line:
                line.append(u)
                u = line.popleft()
            u = np.stack([u[i] if noises[i] is None else noises[i].apply_array(t, u[i]) for i in range(n)])
            u[bad] = 0.0
            plant.advance(u, period)
    return {"t": np.array(ts), "q": np.array(qs), "ref": np.array(refs), "u": np.array(us),
            "fault_time": fault_time}
