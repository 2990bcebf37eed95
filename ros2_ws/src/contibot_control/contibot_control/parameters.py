"""The parameters of contibot_control's nodes, ROS-free: ``reference``,
``controller_manager`` and one ``<law>_controller`` per law (its specs: ``registry.SPECS``).

The one place they are written: the nodes declare them (``ParameterSet``), and
``python -m contibot_bringup.params_doc --write`` writes ``config/<node>.yaml`` and the
README's tables from them. The calibrated gains (scripts/calibrate.sh writes
config/calibrated.yaml) are the laws' defaults (``pd``, ``smc``, ``pd_fsmc``; a test keeps
them equal).
"""
from __future__ import annotations

import math

from contibot_common.params import Spec
from contibot_model.dynamics import ContinuumParams, rest_state

from .reference import DEFAULT_AMPLITUDE, DEFAULT_PHASE
from .registry import LAW_NAMES
from .registry import SPECS as LAW_SPECS

REFERENCE = [
    Spec("kind", "sine", "trajectory shape", choices=("sine", "step", "constant")),
    Spec("amplitude", list(DEFAULT_AMPLITUDE), "amplitude per coordinate [m | rad]", -1.0, 1.0, length=6),
    Spec("frequency", 0.5, "sine frequency [Hz]", 0.0, 100.0, open_lo=True),
    Spec("center", rest_state(ContinuumParams()).tolist(), "centre / constant value "
         "(default: the default robot's rest state)", -2.0, 2.0, length=6),
    Spec("step_time", 0.0, "time of the step [s]", 0.0, 1e6),
    Spec("phase", DEFAULT_PHASE, "sine phase at t = 0 [rad] (default pi/2: the reference starts "
         "at its maximum, a step away from the robot at rest)", -2.0 * math.pi, 2.0 * math.pi),
    Spec("send_ahead", True, "answer each state with the sample for the next state's stamp "
         "too, so that it is at the controllers before that state (false: each state's own "
         "sample on its arrival, one more hop on the path from state to forces)"),
]

MANAGER = [
    Spec("active_controller", "pd", "controller whose forces reach the plant", choices=LAW_NAMES),
    Spec("fallback_controller", "pd", "taken over when the active one falls silent",
         choices=LAW_NAMES),
    Spec("blend_time", 0.05, "bumpless transfer: after a switch the forces move linearly from "
         "the forces last relayed to the new controller's over this time (0: hard switch) [s]",
         0.0, 5.0),
    Spec("fallback_timeout", 0.25, "silence of the active controller before fallback [s]",
         0.0, 10.0, open_lo=True),
    Spec("scheduled_controller", "", "switch to this controller at the first state stamped at "
         "or after scheduled_time (the graph keeps the time, not a client; '' = none; set it "
         "with scheduled_time in one SetParametersAtomically or a parameters file)",
         choices=("",) + tuple(LAW_NAMES)),
    Spec("scheduled_time", 0.0, "robot time of the scheduled switch; refused once the robot "
         "has passed it [s]", 0.0, 1e7),
]

# Every controller node's own parameter beside its law's gains.
STANDBY = Spec("standby", "cold", "what the controller does while the manager relays another: "
               "cold: nothing (no computation, no publishing; as an inactive ros2_control "
               "controller), activated from a reset law on the newest state; hot: computes and "
               "publishes every answer, adaptation frozen, for tools that compare outputs",
               choices=("cold", "hot"))
CONTROLLERS: dict[str, list[Spec]] = {law: LAW_SPECS[law] + [STANDBY] for law in LAW_NAMES}

NODES: dict[str, list[Spec]] = {"reference": REFERENCE, "controller_manager": MANAGER,
                                **{f"{law}_controller": CONTROLLERS[law] for law in LAW_NAMES}}
