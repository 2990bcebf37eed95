"""Closed loop without DDS: the plant core and a control law, sampled like lockstep.

Each control period T the law sees the state at t_k and its forces, through the plant
node's own command gate (refusal, clamp at ``max_force``, timeout) and delay line
(``actuation_delay``: held over [t_{k+d}, t_{k+d+1}]), are applied — exactly what the
plant node does in lockstep mode, so offline results and recorded lockstep runs agree,
clamp and delay included.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from contibot_model.actuation import DEFAULT_ACTUATION_DELAY, ActuationDelay
from contibot_model.actuators import Actuators, ActuatorSettings
from contibot_model.command_gate import CommandGate
from contibot_model.disturbance import DEFAULT_SIGMA, BandLimitedNoise
from contibot_model.dynamics import ContinuumParams, rest_state
from contibot_model.plant import Plant, PlantFault

from .law_base import ControlLaw
from .reference import Reference


@dataclass
class Trace:
    t: np.ndarray        # (K,) [s]
    q: np.ndarray        # (K, 6)
    q_dot: np.ndarray       # (K, 6)
    q_ref: np.ndarray    # (K, 6) desired positions
    u: np.ndarray        # (K, 6) commanded actuator forces
    surface: np.ndarray  # (K, 6)
    fault: str = ""      # why the plant stopped early ("" when it ran to the end)


def simulate(law: ControlLaw, reference: Reference, duration: float = 4.0, period: float = 0.002,
             plant_params: ContinuumParams | None = None, disturbance: float = 0.0,
             seed: int = 1, dt: float = 0.001, delay_periods: int = DEFAULT_ACTUATION_DELAY,
             max_force: float = 200.0, command_timeout: float = 0.1,
             disturbance_mode: str = "additive", sigma: Sequence[float] = DEFAULT_SIGMA,
             noise: BandLimitedNoise | None = None, stop_on_fault: bool = False,
             actuators: ActuatorSettings | None = None) -> Trace:
    """Run law against a plant starting at rest for ``duration`` seconds.

    delay_periods: the plant's ``actuation_delay``, how many periods after its state a
    command acts (0: the paper's idealised loop; 1: a real stack's read-update-write).
    max_force, command_timeout: the plant node's parameters of the same names (defaults
    equal). disturbance, seed, disturbance_mode, sigma: the plant node's disturbance_level,
    disturbance_seed, disturbance_mode, disturbance_sigma (``contibot_model.disturbance``);
    ``noise`` replaces them with a noise object of the caller's. ``actuators``: the plant's
    ``actuator_*`` parameters (``contibot_model.actuators``; None: ideal). ``u`` in the trace is what
    the law commanded, before the gate. A plant fault raises PlantFault, or with
    ``stop_on_fault`` ends the trace there (``Trace.fault`` says why).
    """
    params = plant_params or ContinuumParams()
    if noise is None and disturbance > 0:
        noise = BandLimitedNoise(disturbance, seed=seed, mode=disturbance_mode, sigma=sigma)
    plant = Plant(params, rest_state(params), [0.0] * 6, dt=dt, disturbance=noise)
    law.reset()
    n = int(round(duration / period))
    rows = []
    fault = ""
    gate = CommandGate(max_force, command_timeout, first_answer_wins=True)
    delay = ActuationDelay(delay_periods)
    drives = Actuators(actuators or ActuatorSettings(), period)
    for k in range(n):
        q, q_dot = np.array(plant.q), np.array(plant.q_dot)
        ref = reference.sample(plant.t)
        # dt = 0 at the first update, as a controller node that has seen no state yet.
        out = law.update(plant.t, period if k else 0.0, q, q_dot, ref)
        rows.append((plant.t, q, q_dot, ref.q_ref, out.u, out.surface))
        gate.receive(int(round(plant.t * 1e9)), out.u, plant.t)
        key, forces, _ = gate.held(plant.t)
        try:
            plant.advance(drives.apply(delay.push(key, forces)[1]), period)
        except PlantFault as exc:
            if not stop_on_fault:
                raise
            fault = str(exc)
            break
    t, q, q_dot, r, u, s = zip(*rows)
    return Trace(np.array(t), np.array(q), np.array(q_dot), np.array(r), np.array(u), np.array(s), fault)
