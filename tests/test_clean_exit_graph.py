"""Every node exits 0 at SIGINT and SIGTERM, whenever they come, however many.

Real node processes, separate and composed (the ``robot`` process of ``launch.sh
--composed``), beside the recorder, player, lossy relay, markers and bridge. Each
process gets SIGINT or SIGTERM at a seeded random moment, from the instant its main()
has taken over the stop signals (rclpy.init, the nodes' construction) to a few seconds
into the run, and half of them a second one within 50 ms (the shutdown under way). Every
exit code must be 0, and no log may hold a traceback or an abort.

The moment main() takes over is read from /proc/PID/status (SigCgt has SIGTERM): before
it the interpreter is still importing, where a signal has Python's default effect.
"""
from __future__ import annotations

import random
import signal
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import yaml

from bridge_graph import free_port
from contibot_control.registry import LAW_NAMES
from graph import Proc, Processes, joint_state_bag

SEED = 20260612
ROUND_BOUND = 60.0            # s for one round's processes to take their signals and exit
BAD_LINES = ("Traceback (most recent call last)", "terminate called", "Fatal Python error",
             "Exception ignored", "RCLError")


def catches_sigterm(pid: int) -> bool:
    """The process has a handler for SIGTERM (its main() has taken the stop signals)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("SigCgt:"):
                return bool(int(line.split()[1], 16) >> (signal.SIGTERM - 1) & 1)
    except (OSError, ValueError, IndexError):
        pass
    return False


@dataclass
class Plan:
    """When and what one process is sent, from the moment it catches SIGTERM."""

    proc: Proc
    delay: float                        # s after it catches SIGTERM (and its log has ``up``)
    first: signal.Signals
    second: signal.Signals | None       # sent ``gap`` s after the first, if still running
    gap: float
    up: str | None = None
    ready: float | None = None
    sent: float | None = None
    done: bool = False

    def __str__(self) -> str:
        twice = f", then {self.second.name} after {self.gap * 1e3:.0f} ms" if self.second else ""
        since = f"{self.up!r} in its log" if self.up else "start-up"
        return f"{self.proc.label}: {self.first.name} {self.delay:.3f} s after {since}{twice}"


def plan(proc: Proc, rng: random.Random, up: str | None = None, kind: int | None = None) -> Plan:
    """Signalled at once (rclpy.init, ``kind`` 0), within the nodes' construction (1) or
    running (2; once its log has ``up``, if given); a third of each when ``kind`` is None."""
    signals = (signal.SIGINT, signal.SIGTERM)
    first, second = rng.choice(signals), rng.choice(signals) if rng.random() < 0.5 else None
    gap = rng.uniform(0.0, 0.05)
    kind = rng.randrange(3) if kind is None else kind
    if kind < 2:
        return Plan(proc, rng.uniform(0.0, 0.3) if kind else 0.0, first, second, gap)
    return Plan(proc, rng.uniform(0.3, 3.0), first, second, gap, up=up)


def signal_all(procs: Processes, plans: list[Plan]) -> list[str]:
    """Runs every plan (bounded); what went wrong, one line per process."""
    deadline = time.monotonic() + ROUND_BOUND
    while not all(p.done for p in plans) and time.monotonic() < deadline:
        now = time.monotonic()
        for p in plans:
            if p.done:
                continue
            if p.ready is None:
                if catches_sigterm(p.proc.pid) and (p.up is None or p.up in procs.log(p.proc)):
                    p.ready = now
                elif p.proc.poll() is not None:
                    p.done = True           # ended before it was signalled: reported below
            elif p.sent is None:
                if now >= p.ready + p.delay:
                    p.proc.send_signal(p.first)
                    p.sent = now
                    p.done = p.second is None
            elif now >= p.sent + p.gap:
                if p.proc.poll() is None:
                    p.proc.send_signal(p.second)
                p.done = True
        time.sleep(0.001)
    problems = []
    for p in plans:
        print(p)
        try:
            code = p.proc.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:       # stopped by Processes.close()
            problems.append(f"{p} -> still running {ROUND_BOUND:g} s on")
            continue
        log = procs.log(p.proc)
        bad = [line for line in BAD_LINES if line in log]
        if p.sent is None:
            problems.append(f"{p} -> ended with {code} before it was signalled:\n{log[-1500:]}")
        elif code != 0 or bad:
            problems.append(f"{p} -> exit code {code}{', log has ' + repr(bad) if bad else ''}:\n{log[-1500:]}")
    return problems


def separate_processes(procs: Processes, tmp: Path, round_: int) -> list[Proc]:
    bag = joint_state_bag(tmp / f"played{round_}", "/joint_states", 100)
    started = list(procs.start_robot(LAW_NAMES, {"plant": {"mode": "lockstep", "realtime_priority": 0},
                                                 "controller_manager": {"active_controller": "pd"}}).values())
    started += [
        procs.start("contibot_bag", "recorder", {"output": str(tmp / f"rec{round_}")}),
        procs.start("contibot_bag", "player", {"bag": str(bag), "start_paused": True}),
        procs.start("contibot_sim", "lossy_relay", {
            "input_topic": "joint_states", "output_topic": "relayed/joint_states",
            "message_type": "sensor_msgs/msg/JointState", "drop": 0.1}, node_name="states_relay"),
        procs.start("contibot_viz", "arm_markers"),
        procs.start("contibot_viz", "foxglove_bridge", {"port": free_port(), "panel_port": free_port()}),
    ]
    return started


def test_separate_processes_exit_0_at_any_stop_signal(tmp_path):
    """Two rounds of the separate graph (11 processes) and its companions, each process
    signalled at its own moment."""
    rng = random.Random(SEED)
    problems = []
    for round_ in range(2):
        procs = Processes(tmp_path / f"round{round_}", echo=lambda _: None)
        try:
            plans = [plan(p, rng) for p in separate_processes(procs, tmp_path, round_)]
            problems += signal_all(procs, plans)
        finally:
            left = procs.close()
        assert not left, left
    assert not problems, "\n\n".join(problems)


def test_composed_robot_exits_0_at_any_stop_signal(tmp_path):
    """Six composed robots (plant, reference, four controllers and the manager in one
    process, running lockstep), each beside a recorder, both signalled at their own moment:
    two robots in rclpy.init, two in the nodes' construction, two running."""
    rng = random.Random(SEED + 1)
    problems = []
    for round_ in range(6):
        ns = f"robot{round_}"
        procs = Processes(tmp_path / f"round{round_}", echo=lambda _: None)
        try:
            params = tmp_path / f"{ns}-params.yaml"      # node-keyed, as launch.sh writes it
            params.write_text(yaml.safe_dump({f"/{ns}/plant": {"ros__parameters": {
                "mode": "lockstep", "realtime_priority": 0}}}))
            robot = procs.start("contibot_bringup", "robot", namespace=f"/{ns}",
                                extra=["--params-file", str(params)], label="robot")
            recorder = procs.start("contibot_bag", "recorder", {"output": str(tmp_path / f"rec{round_}"),
                                                                "namespace": f"/{ns}"})
            up = "ctc controller ready"     # the last controller made, before the manager
            problems += signal_all(procs, [plan(robot, rng, up, kind=round_ % 3), plan(recorder, rng)])
        finally:
            left = procs.close()
        assert not left, left
    assert not problems, "\n\n".join(problems)
