"""The fault campaign's shared pieces (scripts/faults.sh, tools/faults.py): its settings,
its report of checks, and the robot and relays each phase starts."""
from __future__ import annotations

import json
import math
import re
import time
from dataclasses import dataclass, field

from contibot_bringup.robot_graph import MANAGER, PLANT
from contibot_control.registry import LAW_NAMES
from harness import (  # tools/ is on sys.path: the script's own folder
    Processes,
    WaitTimeout,
    table,
    wait_for,
)
from probe import Probe, decode

LAWS = LAW_NAMES
# Realtime at 200 Hz answers one period late (two at p99): SMC and CTC hold with that
# delay, PD+FSMC (default gains) does not at 200 Hz (closed_loop.simulate(period=0.005,
# delay_periods=1) drives it into the force limit), PD not with two periods.
ACTIVE, FALLBACK = "smc", "ctc"
LOCKSTEP_LAW = "pd_fsmc"   # lockstep at 500 Hz with the default delay: the paper's controller holds
RECORDED = ["/joint_states", "/actuator_forces", "/reference", "/status", "/controller_switch"]
COMMAND_TIMEOUT = 0.1      # plant (sim s), passed explicitly
FALLBACK_TIMEOUT = 0.25    # manager (wall s), passed explicitly
CHUNK_SIZE = 262144        # recorder default, passed explicitly
RECORD_OVERHEAD = 31       # MCAP Message record bytes besides the payload
GRACE = 0.1                # s before a kill during which a message may still be in flight
PHASES = ("lockstep", "realtime", "kills")


# -- the report -------------------------------------------------------------------------

@dataclass
class Row:
    phase: str
    subject: str
    check: str
    ok: bool | None       # None: a figure only
    figure: str


@dataclass
class Report:
    t0: float = field(default_factory=time.monotonic)
    rows: list[Row] = field(default_factory=list)

    def say(self, text: str) -> None:
        print(f"[{time.monotonic() - self.t0:6.1f} s] {text}", flush=True)

    def add(self, phase: str, subject: str, check: str, ok: bool | None, figure: str) -> bool:
        self.rows.append(Row(phase, subject, check, ok, figure))
        word = {True: "PASS", False: "FAIL", None: "info"}[ok]
        self.say(f"{word} {subject}: {check} -- {figure}")
        return bool(ok) or ok is None

    @property
    def failed(self) -> list[Row]:
        return [r for r in self.rows if r.ok is False]

    def markdown(self) -> str:
        rows = [[r.phase, r.subject, r.check, {True: "PASS", False: "FAIL", None: "-"}[r.ok], r.figure]
                for r in self.rows]
        return table(rows, ["phase", "fault / run", "check", "result", "figure"])


# -- shared pieces ----------------------------------------------------------------------

def msg_types():
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    from contibot_msgs.msg import ActuatorForces, ControllerSwitch, PlantStatus, Reference
    return dict(JointState=JointState, String=String, ActuatorForces=ActuatorForces,
                ControllerSwitch=ControllerSwitch, PlantStatus=PlantStatus, Reference=Reference)


def unclean_exits(procs: Processes) -> list[str]:
    """The processes that did not end with code 0: SIGKILLed after ignoring SIGINT, or any
    other code but -9 of a kill the campaign made on purpose (none in the other phases)."""
    return [f"{p.label} ({'SIGKILL after SIGINT' if p.escalated else p.returncode})"
            for p in procs.procs if p.escalated or p.returncode not in (0, -9, None)]


def relay_counts(text: str) -> dict | None:
    """The counts a lossy_relay logs when it exits."""
    found = re.findall(r"counts (\{.*\})", text)
    return json.loads(found[-1]) if found else None


def binomial_ok(n: int, k: int, p: float) -> bool:
    """k of n within 5 standard deviations of n p (and none when p is 0)."""
    if p == 0.0:
        return k == 0
    return abs(k - n * p) <= 5.0 * math.sqrt(n * p * (1.0 - p)) + 1.0


def finite_states(stream, JointState) -> tuple[int, int]:
    """(states, non-finite ones) among the joint states a stream holds."""
    bad = 0
    for _, data, _, _ in list(stream.items):
        m = decode(data, JointState)
        if not all(math.isfinite(x) for x in list(m.position) + list(m.velocity) + list(m.effort)):
            bad += 1
    return len(stream.items), bad


def wait_subscribed(probe: Probe, wanted: dict[str, list[str]], timeout: float) -> None:
    """Until each topic has a subscription from each of the named nodes."""
    def short():
        return {t: [n for n in nodes if n not in probe.subscriber_nodes(t)] for t, nodes in wanted.items()}
    try:
        wait_for(lambda: not any(short().values()), timeout, "subscriptions")
    except WaitTimeout:
        missing = {t: n for t, n in short().items() if n}
        raise WaitTimeout(f"timed out after {timeout:g} s waiting for subscriptions: {missing}") from None


def relay_params(s, input_topic: str, output_topic: str, type_name: str, seed: int) -> dict:
    return dict(input_topic=input_topic, output_topic=output_topic, message_type=type_name,
                drop=s.drop, delay_fraction=s.delay_fraction, delay=s.delay, reorder=s.reorder,
                seed=seed)


def start_relays(s, procs: Processes) -> dict:
    return {
        "states_relay": procs.start("contibot_sim", "lossy_relay", node_name="states_relay",
                                    params=relay_params(s, "joint_states", "control/joint_states",
                                                        "sensor_msgs/msg/JointState", s.seed)),
        "forces_relay": procs.start("contibot_sim", "lossy_relay", node_name="forces_relay",
                                    params=relay_params(s, "control/actuator_forces", "actuator_forces",
                                                        "contibot_msgs/msg/ActuatorForces", s.seed + 1)),
    }


CONTROL_SIDE = {"joint_states": "control/joint_states"}
MANAGER_OUT = {"actuator_forces": "control/actuator_forces"}


def start_loop(procs: Processes, laws: tuple[str, ...], lossy: bool, params: dict) -> dict:
    """The robot with the controllers of ``laws``; ``lossy``: its control side (every node
    but the plant) reads and writes the relays' topics (:func:`start_relays`)."""
    def remaps(node):
        return {} if node.role == PLANT or not lossy else \
            {**CONTROL_SIDE, **(MANAGER_OUT if node.role == MANAGER else {})}
    return procs.start_robot(laws, params, remaps=remaps)
