"""Starts and supervises the contibot graph (what ``ros2 launch`` does, without launch_ros).

``./scripts/launch.sh`` runs this module. It checks every argument before anything
starts, starts the nodes as processes of their own (each its own process group, asked to
die with the launcher), waits until every node answers (bounded), resumes the plants once
the recorder listens, prints ``launch.sh: ready`` and then watches the run: a node that
exits, a plant fault, or a plant whose time stops advancing is reported when it happens
with the piece that is stuck and what it waited for. At the end (``--sim-duration``
reached, ``--duration`` over, Ctrl-C, SIGTERM, SIGHUP, or a failure) it stops every
process it started (SIGINT to each process group, SIGKILL after a grace period), prints
a summary (sim time, late cycles, refused/clamped commands, timeouts, faults, switches,
recorder counts and loss, where the logs are) and exits with the code of
:func:`contibot_bringup.run_report.exit_code` (0 ok, 1 failed, 3 finished with warnings).
While the graph runs it prints a status line per plant every ``--status-interval`` s.
"""
from __future__ import annotations

import argparse
import ctypes
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from contibot_bag.summary import SUMMARY_FILE, read_summary
from contibot_bringup import run_report
from contibot_bringup.robot_graph import PLANT, node_names, start_robot
from contibot_common.cli import number
from contibot_common.procfs import cpu_ticks
from contibot_common.service_call import PendingCall
from contibot_common.stamps import seconds as stamp_seconds
from contibot_control.registry import LAW_NAMES as LAWS  # ROS-free: no rclpy before the spawns
from contibot_control.registry import law_list

PACKAGES = ("contibot_sim", "contibot_control", "contibot_bag", "contibot_bringup", "contibot_viz")
GRACE = 5.0              # seconds between SIGINT and SIGKILL at stop
PR_SET_PDEATHSIG = 1


try:   # resolved once here, not in a forked child
    _PRCTL = ctypes.CDLL(None, use_errno=True).prctl
except (OSError, AttributeError):
    _PRCTL = None


def _die_with_parent(sig: int = signal.SIGTERM) -> None:
    """Linux: deliver ``sig`` to this process when its parent dies."""
    if _PRCTL is not None:
        _PRCTL(PR_SET_PDEATHSIG, int(sig), 0, 0, 0)


def _child_setup(parent: int, nice: int = 0):
    def setup() -> None:
        _die_with_parent(signal.SIGTERM)
        if nice:
            try:
                os.nice(nice)
            except OSError:
                pass         # not permitted: normal priority
        if os.getppid() != parent:       # the launcher died before prctl took effect
            os._exit(1)
    return setup


def _package_prefix(pkg: str) -> Path | None:
    """The install prefix of a package, from the ament index (AMENT_PREFIX_PATH)."""
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix and (Path(prefix) / "share" / "ament_index" / "resource_index" / "packages" / pkg).exists():
            return Path(prefix)
    return None


# -- arguments ------------------------------------------------------------------------


def _namespace(text: str) -> str:
    ns = text.strip("/")
    if not text:
        return ""
    if not ns or not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*(/[A-Za-z][A-Za-z0-9_]*)*", ns):
        raise argparse.ArgumentTypeError(
            f"must be a ROS namespace (letters, digits, _ and /, starting with a letter), got {text!r}")
    return ns


def _custom_item(text: str) -> tuple[str, str]:
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"must be KEY=VALUE with a non-empty key, got {text!r}")
    return key, value


def _laws(text: str) -> tuple[str, ...]:
    try:
        return law_list(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):   # one line, exit 2
        self.exit(2, f"launch.sh: {message} (see --help)\n")


def parser() -> argparse.ArgumentParser:
    p = _Parser(prog="launch.sh", description="Start the whole contibot graph: plant, reference, "
                "the controllers (all four unless --controllers), controller_manager [, recorder], "
                "supervise it, stop it.",
                epilog=f"Exit code: {run_report.EXIT_OK} ok; {run_report.EXIT_FAILED} failed (a node "
                "exited, a plant fault or stall, the recorder lost messages, ...); 2 a bad argument "
                f"(nothing started); {run_report.EXIT_WARNINGS} finished with warnings (the summary's "
                "'warning:' lines): a switch that was not bumpless (a relayed force stepped by more "
                f"than {run_report.BUMPLESS_STEP:g} N between two commands), clamped commands in more "
                f"than {100 * run_report.CLAMPED_FRACTION:g} % of the periods, or a bag that misses "
                "messages of the loop; 128+N stopped by signal N before the end (Ctrl-C: 130).")
    p.add_argument("--controller", choices=LAWS, default=None,
                   help="initial controller (default smc, or the first of --controllers without "
                        "it: SMC holds a realtime loop's delay at the default rate; PD and PD+FSMC, "
                        "calibrated for 500 Hz, do not, README)")
    p.add_argument("--controllers", type=_laws, default=LAWS, metavar="LIST",
                   help=f"the controllers to start, comma-separated (default all: {','.join(LAWS)}); "
                   "only these can be switched to, as ros2_control switches only loaded controllers")
    p.add_argument("--mode", choices=("realtime", "lockstep"), default="realtime",
                   help="plant mode (default realtime)")
    p.add_argument("--duration", type=number(float, 0, 1e7, "a number of seconds > 0", True),
                   help="stop after this many wall-clock seconds (default: until Ctrl-C)")
    p.add_argument("--sim-duration", type=number(float, 0, 1e7, "a number of seconds > 0", True),
                   help="stop when the plant's simulated time reaches this (e.g. in lockstep)")
    p.add_argument("--disturbance", type=number(float, 0, 10, "a number from 0 to 10"), default=0.0,
                   help="band-limited noise level relative to the input, e.g. 0.4 (default 0)")
    p.add_argument("--seed", type=number(int, 0, 2**31 - 1, "a whole number from 0 to 2147483647"),
                   default=1, help="disturbance seed (default 1)")
    p.add_argument("--rate", type=number(float, run_report.RATE_MIN, 1000, "a rate from 1 to 1000 Hz"),
                   help="plant publish (and control) rate [Hz] (default "
                   f"{run_report.DEFAULT_RATE['realtime']:g} in realtime, what two cores carry; "
                   f"{run_report.DEFAULT_RATE['lockstep']:g} in lockstep, the control period the "
                   "controllers are calibrated for, exact at any speed)")
    p.add_argument("--namespace", type=_namespace, default="", help="namespace of the robot")
    p.add_argument("--robots", type=number(int, 1, 32, "a whole number from 1 to 32"), default=0,
                   help="K robots robot1..robotK (under --namespace if given), one recorder for all")
    p.add_argument("--foxglove", action="store_true",
                   help="also serve the graph to Foxglove (ws://127.0.0.1:8765) and the browser panel "
                        "(http://127.0.0.1:8080/), and publish arm_markers; robot k of --robots K on "
                        "ports 8765+k-1 and 8080+k-1")
    p.add_argument("--foxglove-port", type=number(int, 1024, 65000, "a port from 1024 to 65000"), default=8765,
                   help="WebSocket port of the first robot (default 8765)")
    p.add_argument("--panel-port", type=number(int, 1024, 65000, "a port from 1024 to 65000"), default=8080,
                   help="panel HTTP port of the first robot (default 8080)")
    p.add_argument("--composed", action="store_true",
                   help="each robot's nodes in one process and one executor (a component container)")
    p.add_argument("--params-file", type=Path, help="ROS parameters YAML passed to every node")
    p.add_argument("--record", type=Path, metavar="DIR", help="also run the recorder, into DIR")
    p.add_argument("--record-time", choices=("sim", "wall"),
                   help="with --record: the bag's log times, the graph's sim time from /clock (as ros2 bag "
                   "record --use-sim-time) or the wall clock (default: sim in lockstep, so that the bag "
                   "replays in robot time; wall in realtime, where the two run together)")
    p.add_argument("--custom-data", type=_custom_item, action="append", default=[], metavar="KEY=VALUE",
                   help="with --record: written into the bag's metadata.yaml custom_data (repeatable), "
                   "as ros2 bag record --custom-data does")
    p.add_argument("--logs", type=Path, metavar="DIR",
                   help="node logs, kept (default: a new temporary folder, removed after a run that "
                   "ended ok, kept and named in the summary otherwise)")
    p.add_argument("--ready-timeout", type=number(float, 0, 3600, "seconds > 0", True), default=60.0,
                   help="how long the graph may take to come up (default 60 s)")
    p.add_argument("--stall-timeout", type=number(float, 0, 3600, "seconds > 0", True), default=15.0,
                   help="stop the run when a running plant's time has not advanced for this long "
                   "(default 15 s)")
    p.add_argument("--status-interval", type=number(float, 0, 86400, "a number of seconds >= 0"),
                   default=5.0, metavar="SECONDS",
                   help="while the graph runs, a status line per plant every SECONDS (robot time, rate "
                   "or real-time factor, late cycles, clamped, latency, active controller); 0: none "
                   "(default 5)")
    p.add_argument("--exit-with-parent", action="store_true",
                   help="stop everything when the calling process dies (used by run.sh)")
    return p


def check_args(args: argparse.Namespace) -> None:
    p = parser()
    if args.params_file is not None and not (args.params_file.is_file() and os.access(args.params_file, os.R_OK)):
        p.error(f"--params-file {str(args.params_file)!r} is not a readable file")
    if args.record is not None and args.record.exists() and (not args.record.is_dir() or any(args.record.iterdir())):
        p.error(f"--record {str(args.record)!r} exists and is not an empty folder")
    if args.controller is None:
        args.controller = "smc" if "smc" in args.controllers else args.controllers[0]
    if args.controller not in args.controllers:
        p.error(f"--controller {args.controller} is not among --controllers {','.join(args.controllers)}")
    if args.custom_data and args.record is None:
        p.error("--custom-data needs --record (it goes into the bag's metadata.yaml)")
    if args.record_time is not None and args.record is None:
        p.error("--record-time needs --record")
    if args.record_time == "sim" and args.robots > 1:
        p.error("--record-time sim needs /clock, which no plant publishes with --robots > 1 "
                "(each robot keeps its own time); use --record-time wall")


def record_time(args: argparse.Namespace) -> str:
    """The clock of the bag's log times: --record-time, else sim in lockstep with one plant."""
    if args.record_time is not None:
        return args.record_time
    return "sim" if args.mode == "lockstep" and args.robots <= 1 else "wall"


# -- processes ------------------------------------------------------------------------
@dataclass
class Child:
    name: str           # ns/exe
    proc: subprocess.Popen
    log: Path
    kind: str           # plant, recorder, node (a composed robot is a plant)
    ns: str
    ended: bool = False
    nodes: tuple[str, ...] = ()     # the nodes it hosts (ns/name), when not just itself
    signalled: bool = False         # the launcher sent it a stop signal

    @property
    def node_names(self) -> tuple[str, ...]:
        return self.nodes or (self.name,)

    def reached_end(self) -> bool:
        """A plant that exited 0 without being signalled: it reached its end_time (nodes run
        in process groups of their own, so a terminal's Ctrl-C reaches only the launcher)."""
        return self.proc.poll() == 0 and not self.signalled


def tail(path: Path, lines: int = 15) -> str:
    try:
        text = path.read_text(errors="replace").splitlines()
    except OSError:
        return "(no log)"
    return "\n".join("    " + line for line in text[-lines:])


class Graph:
    def __init__(self, args: argparse.Namespace, prefixes: dict[str, Path], logs: Path) -> None:
        self.args, self.prefixes, self.logs = args, prefixes, logs
        self.children: list[Child] = []

    def start(self, pkg: str, exe: str, ns: str, kind: str, params: dict[str, str],
              params_file: Path | None = None, nodes: tuple[str, ...] = (),
              argv: list[str] = ()) -> Child:
        cmd = [str(self.prefixes[pkg] / "lib" / pkg / exe), *argv, "--ros-args"]
        if ns:
            cmd += ["-r", f"__ns:=/{ns}"]
        if self.args.params_file is not None:
            cmd += ["--params-file", str(self.args.params_file)]
        if params_file is not None:
            cmd += ["--params-file", str(params_file)]
        for key, value in params.items():
            cmd += ["-p", f"{key}:={value}"]
        name = f"{ns}/{exe}" if ns else exe
        log = self.logs / f"{ns.replace('/', '-') + '-' if ns else ''}{exe}.log"
        out = open(log, "w")
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                start_new_session=True,
                                # The recorder is the sink of every topic: ahead of the
                                # nodes it records when the cores are busy (where allowed).
                                preexec_fn=_child_setup(os.getpid(), -5 if kind == "recorder" else 0))
        out.close()
        child = Child(name, proc, log, kind, ns, nodes=nodes)
        self.children.append(child)
        return child

    def stop(self, drain_first: bool = False, interrupted=lambda: False) -> list[str]:
        """SIGINT to every node's process group, the recorder last (so that it records
        everything to the end and closes its bag), SIGKILL after GRACE each. Returns the
        nodes that had to be killed. ``drain_first``: the loop has stopped publishing (every
        plant reached its end): the recorder catches up before any node stops, since what a
        writer has sent but a lagging reader has not yet received dies with the writer's
        process (``interrupted()``, a stop signal, ends that wait early)."""
        killed = []
        nodes = [c for c in reversed(self.children) if c.kind != "recorder"]
        recorders = [c for c in self.children if c.kind == "recorder"]
        if drain_first:
            for c in recorders:
                if c.proc.poll() is None:
                    _drained(c.proc.pid, "the loop ended", interrupted=interrupted)
        for group in (nodes, recorders):
            if group is recorders:
                for c in group:
                    _drained(c.proc.pid)
            for c in group:
                if c.proc.poll() is None:
                    c.signalled = True
                    _signal_group(c.proc.pid, signal.SIGINT)
            deadline = time.monotonic() + GRACE
            for c in group:
                try:
                    c.proc.wait(max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    print(f"launch.sh: {c.name} did not stop within {GRACE:.0f} s of SIGINT: "
                          "SIGKILL", file=sys.stderr, flush=True)
                    killed.append(c.name)
                    _signal_group(c.proc.pid, signal.SIGKILL)   # it and anything it started
                    try:
                        c.proc.wait(2.0)
                    except subprocess.TimeoutExpired:
                        pass
        return killed


def _drained(pid: int, since: str = "the nodes stopped", timeout: float = 30.0,
             interrupted=lambda: False) -> None:
    """Wait (bounded) until a recorder that is still writing what it received has caught
    up: its CPU use falls to almost nothing once the nodes have stopped publishing."""
    end = time.monotonic() + timeout
    last, quiet = cpu_ticks(pid), 0
    while last is not None and time.monotonic() < end and quiet < 2 and not interrupted():
        time.sleep(0.25)
        now = cpu_ticks(pid)
        if now is None:
            return
        quiet = quiet + 1 if now - last <= 2 else 0      # <= 20 ms of CPU in 250 ms
        last = now
    if quiet < 2 and last is not None and not interrupted():
        print(f"launch.sh: the recorder was still busy {timeout:.0f} s after {since}; "
              "going on", file=sys.stderr, flush=True)


def _signal_group(pid: int, sig: int) -> None:
    try:
        os.killpg(pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


# -- supervision over DDS -------------------------------------------------------------
@dataclass
class PlantWatch:
    ns: str
    status: object = None
    last_status_wall: float = field(default_factory=time.monotonic)
    progress_wall: float = field(default_factory=time.monotonic)
    progress_sim: float = -1.0
    progress_timeouts: int = 0
    fault_reported: str = ""
    rate_checked: bool = False
    first_status: object = None      # realtime: the status the rate check counts from
    started_wall: float | None = None    # when time started (resume)
    sim_wall: float | None = None        # when the newest status with advanced sim time came
    shown: tuple[float, float, int] | None = None   # (wall, sim time, steps) of the last status line


@dataclass
class Switch:
    """A ControllerSwitch as the summary needs it (times [s], forces [N])."""

    ns: str
    t: float
    previous: str
    active: str
    reason: str
    blend_time: float
    force_gap: float
    force_jump: float

    def __str__(self) -> str:
        where = f"{self.ns}: " if self.ns else ""
        return (f"{where}t={self.t:.3f} s {self.previous} -> {self.active} ({self.reason}), "
                f"outputs {self.force_gap:.3f} N apart, largest step {self.force_jump:.3f} N")


class Supervisor:
    """A node in the launcher: readiness, plant status, switches; cheap (2 Hz topics)."""

    def __init__(self, namespaces: list[str]) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from rclpy.signals import SignalHandlerOptions

        from contibot_msgs.msg import ControllerSwitch, PlantStatus

        self.rclpy = rclpy
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("contibot_launch")
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.plants = {ns: PlantWatch(ns) for ns in namespaces}
        self.switches: list[Switch] = []
        self.active: dict[str, str] = {}     # the active controller per robot, from the switches
        self.received = 0
        latched = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        for ns in namespaces:
            prefix = f"/{ns}" if ns else ""
            self.node.create_subscription(PlantStatus, f"{prefix}/status",
                                          lambda m, n=ns: self._on_status(n, m), 10)
            self.node.create_subscription(ControllerSwitch, f"{prefix}/controller_switch",
                                          lambda m, n=ns: self._on_switch(n, m), latched)

    def _on_status(self, ns: str, msg) -> None:
        self.received += 1
        w = self.plants[ns]
        now = time.monotonic()
        w.status, w.last_status_wall = msg, now
        timeouts = msg.lockstep_timeouts if msg.mode == "lockstep" else 0
        if msg.sim_time > w.progress_sim:
            w.sim_wall = now
        if (msg.sim_time != w.progress_sim and timeouts == w.progress_timeouts) or msg.paused or msg.fault:
            w.progress_wall = now
        w.progress_sim, w.progress_timeouts = msg.sim_time, timeouts

    def _on_switch(self, ns: str, msg) -> None:
        self.received += 1
        self.active[ns] = msg.active
        if msg.previous:
            self.switches.append(Switch(ns, stamp_seconds(msg.header.stamp), msg.previous, msg.active,
                                        msg.reason, msg.blend_time, msg.force_gap, msg.force_jump))

    def settle(self, seconds: float, quiet: float = 0.1) -> None:
        """Take what has arrived: spin until nothing came for ``quiet`` s, ``seconds`` at most."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            before = self.received
            self.spin(min(quiet, max(0.0, end - time.monotonic())))
            if self.received == before:
                return

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while True:
            left = end - time.monotonic()
            if left <= 0:
                return
            self.executor.spin_once(timeout_sec=min(left, 0.05))

    def parameter_services(self, node_paths: list[str]) -> dict[str, PendingCall]:
        """A ListParameters request to each node's parameter service (it answers once the
        node is up and spinning), sent again until answered; poll each with ``poll()``."""
        from rcl_interfaces.srv import ListParameters
        return {path: PendingCall(self.node.create_client(ListParameters, f"{path}/list_parameters"),
                                  ListParameters.Request(depth=1))
                for path in node_paths}

    def forget(self, pending: PendingCall) -> None:
        pending.cancel()
        self.node.destroy_client(pending.client)

    def trigger(self, services: list[str], timeout: float) -> str:
        """Call std_srvs/Trigger services, all at once once every one is discovered (the
        clients are made first: their discovery costs the graph's processes CPU, which a
        realtime arm already running would feel); the first failure, or ""."""
        from std_srvs.srv import Trigger
        clients = {name: self.node.create_client(Trigger, name) for name in services}
        pending: dict[str, PendingCall] = {}
        try:
            end = time.monotonic() + timeout
            while not all(c.service_is_ready() for c in clients.values()):
                if time.monotonic() > end:
                    missing = [n for n, c in clients.items() if not c.service_is_ready()]
                    return f"service {', '.join(missing)} did not appear within {timeout:.0f} s"
                self.spin(0.05)
            pending = {name: PendingCall(c, Trigger.Request()) for name, c in clients.items()}
            while True:
                answered = {name: p.answer for name, p in pending.items() if p.poll()}
                if len(answered) == len(pending):
                    break
                if time.monotonic() > end:
                    late = [n for n in pending if n not in answered]
                    return f"service {', '.join(late)} did not answer within {timeout:.0f} s"
                self.spin(0.02)
            refused = [f"{name}: {a.message}" for name, a in answered.items() if not a.success]
            return refused[0] if refused else ""
        finally:
            for p in pending.values():
                p.cancel()
            for c in clients.values():
                self.node.destroy_client(c)

    def subscribed_by(self, topic: str, node_name: str) -> bool:
        return any(i.node_name == node_name for i in self.node.get_subscriptions_info_by_topic(topic))

    def watch(self, topics: dict[str, type]) -> tuple[dict[str, float | None], list]:
        """Subscribe now: (the newest stamp [s] seen on each topic, None until one comes;
        the subscriptions, for ``unwatch``)."""
        seen: dict[str, float | None] = {t: None for t in topics}
        subs = []
        for topic, kind in topics.items():
            def on(msg, t=topic):
                seen[t] = stamp_seconds(msg.header.stamp)
            subs.append(self.node.create_subscription(kind, topic, on, 10))
        return seen, subs

    def unwatch(self, subs: list) -> None:
        for s in subs:
            self.node.destroy_subscription(s)

    def wait_seen(self, seen: dict[str, float | None], seconds: float, until=None) -> None:
        """Spin for ``seconds``; with ``until``, stop early once ``until()`` is true or every
        topic of ``seen`` has spoken (without it, the whole time: what came in that time)."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.spin(0.1)
            if until is not None and (until() or all(v is not None for v in seen.values())):
                return

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown()


# -- the run --------------------------------------------------------------------------
class Launch:
    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.failures: list[str] = []
        self.warnings: list[str] = []      # said in the summary, not failures
        self.stop_reason = ""
        self._signal: int | None = None
        self.prefixes = {pkg: _package_prefix(pkg) for pkg in PACKAGES}
        if args.robots >= 1:
            self.namespaces = [f"{args.namespace}/robot{r}" if args.namespace else f"robot{r}"
                               for r in range(1, args.robots + 1)]
        else:
            self.namespaces = [args.namespace]
        # Logs nobody asked for (no --logs) go to a temporary folder, made when the run
        # starts, removed when the result is ok and kept (and named) otherwise.
        self.temporary_logs = args.logs is None
        self.logs: Path | None = args.logs

    def fail(self, line: str) -> None:
        print(f"launch.sh: {line}", file=sys.stderr, flush=True)
        self.failures.append(line)

    def _on_signal(self, signum, frame) -> None:
        self._signal = signum

    def run(self) -> int:
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            signal.signal(sig, self._on_signal)
        if self.args.exit_with_parent:
            _die_with_parent(signal.SIGTERM)
            if os.getppid() == 1:
                return 1
        missing = [pkg for pkg, prefix in self.prefixes.items() if prefix is None]
        if missing:
            print(f"launch.sh: package(s) {', '.join(missing)} not found: build with "
                  "./scripts/build.sh and source scripts/env.sh", file=sys.stderr)
            return 1
        if self.temporary_logs:
            self.logs = Path(tempfile.mkdtemp(prefix="contibot-logs."))
        self.logs.mkdir(parents=True, exist_ok=True)
        self.graph = Graph(self.args, self.prefixes, self.logs)
        self.sup = None
        self._ready = False
        try:
            self._spawn()           # before rclpy starts its threads in this process
            self.sup = Supervisor(self.namespaces)
            self._start()
            if not self.failures and self._signal is None:
                self._supervise()
            if self._signal is not None and not self.stop_reason:
                self.stop_reason = f"stopped by {signal.Signals(self._signal).name}"
        except OSError as exc:      # an executable missing or not runnable: one line, not a traceback
            self.failures.append(f"cannot start a node: {exc}")
        finally:
            interrupted = self._signal
            # A node that needed SIGKILL is reported (stderr and summary), not a failed run:
            # its work was done, and nothing of it is left.
            if self.sup is not None:
                self._check_children()      # what ended by itself is not the stop's doing
            self.killed = self.graph.stop(drain_first=self.sup is not None and self._plants_done(),
                                          interrupted=lambda: self._signal is not None)
            self._check_stopped()
            if self.sup is not None:
                self.sup.settle(0.5)    # the plants' final status, late switch messages
            self._check_lockstep()
            self._summary()
            if self.sup is not None:
                self.sup.close()
        if self.temporary_logs and not self.failures and not self.warnings:
            shutil.rmtree(self.logs, ignore_errors=True)
        ended = self.stop_reason.startswith("every plant")
        return run_report.exit_code(bool(self.failures), len(self.warnings),
                                    None if ended else interrupted)

    # -- start ------------------------------------------------------------------------
    def _spawn(self) -> None:
        a = self.args
        # Every plant starts paused and time starts when the whole graph is up (below), so
        # that no arm runs while the nodes that control it are still starting (in realtime,
        # a robot started first ran with the delays of the others' start-up and diverged).
        if a.record is not None:
            rec_params = {"output": str(a.record)}
            if a.namespace:
                rec_params["namespace"] = f"/{a.namespace}"
            if record_time(a) == "sim":
                rec_params["use_sim_time"] = "true"
            if a.custom_data:
                # JSON inside a YAML double-quoted scalar: the -p value stays one string.
                rec_params["custom_data"] = json.dumps(json.dumps(dict(a.custom_data)))
            self.graph.start("contibot_bag", "recorder", "", "recorder", rec_params)
        clock = "false" if len(self.namespaces) > 1 else "true"
        end = f"{a.sim_duration:.6f}" if a.sim_duration else "0.0"
        for ns in self.namespaces:
            params = {
                "plant": {"start_paused": "true", "publish_clock": clock,
                          "mode": a.mode, "publish_rate": f"{a.rate:.6f}", "end_time": end,
                          "disturbance_level": f"{a.disturbance:.6f}", "disturbance_seed": str(a.seed)},
                "controller_manager": {"active_controller": a.controller, "fallback_controller": a.controller}}
            if a.composed:
                self._spawn_composed(ns, params)
                continue
            start_robot(lambda node, values, ns=ns: self.graph.start(
                node.package, node.executable, ns, "plant" if node.role == PLANT else "node",
                values), a.controllers, params)
        if a.foxglove:
            for k, ns in enumerate(self.namespaces):
                self.graph.start("contibot_viz", "arm_markers", ns, "node", {})
                self.graph.start("contibot_viz", "foxglove_bridge", ns, "node", {
                    "port": str(a.foxglove_port + k), "panel_port": str(a.panel_port + k)})
        with open(self.logs / "nodes.tsv", "w") as f:
            for c in self.graph.children:
                f.write(f"{c.name}\t{c.proc.pid}\t{c.log}\n")
        print(f"launch.sh: starting {sum(len(c.node_names) for c in self.graph.children)} nodes "
              f"in {len(self.graph.children)} process(es) for {len(self.namespaces)} "
              f"robot(s) (ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}, logs in {self.logs})",
              flush=True)

    def _spawn_composed(self, ns: str, params: dict[str, dict[str, str]]) -> None:
        """One process for the robot's nodes; its parameters keyed by node, in a file."""
        prefix = f"/{ns}" if ns else ""
        doc = {f"{prefix}/{node}": {"ros__parameters": {k: yaml.safe_load(v) for k, v in values.items()}}
               for node, values in params.items()}
        path = self.logs / f"{ns.replace('/', '-') + '-' if ns else ''}robot-params.yaml"
        path.write_text(yaml.safe_dump(doc, sort_keys=False))
        names = node_names(self.args.controllers)
        nodes = tuple(f"{ns}/{n}" if ns else n for n in names)
        self.graph.start("contibot_bringup", "robot", ns, "plant", {}, params_file=path, nodes=nodes,
                         argv=["--controllers", ",".join(self.args.controllers)])

    def _start(self) -> None:
        a = self.args
        recording = a.record is not None
        clock = "false" if len(self.namespaces) > 1 else "true"
        deadline = time.monotonic() + a.ready_timeout
        # 1. every node answers its parameter service
        waiting = self.sup.parameter_services(["/" + name for c in self.graph.children for name in c.node_names])
        try:
            while waiting:
                if self._stopping():
                    return
                for path, pending in list(waiting.items()):
                    if pending.poll():
                        self.sup.forget(waiting.pop(path))
                if waiting and time.monotonic() > deadline:
                    return self.fail(f"not ready after {a.ready_timeout:.0f} s: "
                                     f"{', '.join(sorted(p[1:] for p in waiting))} did not answer its "
                                     "parameter service")
                self.sup.spin(0.05)
        finally:
            for pending in waiting.values():
                self.sup.forget(pending)
        # 2. the recorder (if any) listens to every topic of the graph, then time starts
        if recording:
            topics = ["/clock"] if clock == "true" else []
            for ns in self.namespaces:
                p = f"/{ns}" if ns else ""
                topics += [f"{p}/{t}" for t in ("joint_states", "reference", "actuator_forces",
                                                   "status", "controller_switch", "active_controller")]
                topics += [f"{p}/{law}_controller/{t}" for law in a.controllers
                           for t in ("actuator_forces", "state")]
            while True:
                if self._stopping():
                    return
                missing = [t for t in topics if not self.sup.subscribed_by(t, "recorder")]
                if not missing:
                    break
                if time.monotonic() > deadline:
                    return self.fail(f"not ready after {a.ready_timeout:.0f} s: the recorder has not "
                                     f"subscribed to {', '.join(missing[:6])}"
                                     + (" ..." if len(missing) > 6 else ""))
                self.sup.spin(0.1)
            # The recorder's subscriptions are in the graph; each node's writers still have to
            # match them, which this process cannot see (a fast lockstep robot's first 0.4 s of
            # /actuator_forces were lost once). A bounded grace; the bag check below finds
            # what would still slip through.
            self.sup.spin(0.5)
        # 3. time starts; the active controller answers a state (the others, up since 1,
        # are cold standbys that answer nothing until activated; a switch is accepted from
        # then on). What this process subscribes to for that is subscribed before time starts:
        # discovery costs every process of the graph some CPU, and in realtime that delay
        # at the start was enough for arms to leave the range.
        from contibot_msgs.msg import ControllerState
        topics = {f"/{ns}/{law}_controller/state" if ns else f"/{law}_controller/state": ControllerState
                  for ns in self.namespaces for law in [a.controller]}   # standbys: cold
        seen, subs = self.sup.watch(topics)
        try:
            reason = self.sup.trigger([f"/{ns}/plant/resume" if ns else "/plant/resume"
                                       for ns in self.namespaces], 10.0)
            if reason:
                return self.fail(f"could not start time: {reason}")
            for w in self.sup.plants.values():
                w.started_wall = time.monotonic()
            self.sup.wait_seen(seen, max(0.0, deadline - time.monotonic()),
                               until=lambda: self._stopping() or self._plants_done())
        finally:
            self.sup.unwatch(subs)
        if self._signal is not None or self.failures or self._plants_done():
            return
        pending = sorted(t for t, v in seen.items() if v is None)
        if pending:
            return self.fail(f"not ready after {a.ready_timeout:.0f} s: no answer to the "
                             f"plant's states from {', '.join(pending)}")
        self._ready = True
        print(f"launch.sh: ready: {sum(len(c.node_names) for c in self.graph.children)} nodes answer, time runs "
              f"(mode {a.mode}, {a.rate:g} Hz, controller {a.controller})", flush=True)
        if a.foxglove:
            for k, ns in enumerate(self.namespaces):
                robot = f" ({ns})" if ns else ""
                print(f"launch.sh: Foxglove{robot}: connect to ws://127.0.0.1:{a.foxglove_port + k}; "
                      f"panel: http://127.0.0.1:{a.panel_port + k}/", flush=True)

    def _stopping(self) -> bool:
        return self._signal is not None or self._check_children()

    def _plants_done(self) -> bool:
        plants = [c for c in self.graph.children if c.kind == "plant"]
        return bool(self.args.sim_duration) and all(
            c.reached_end() for c in plants)

    def _check_lockstep(self) -> None:
        """A lockstep run with timeouts is not exact: a failure, not a footnote."""
        if self.args.mode != "lockstep":
            return
        for ns, w in (self.sup.plants.items() if self.sup is not None else ()):
            if w.status is not None and w.status.lockstep_timeouts:
                name = f"{ns}/plant" if ns else "plant"
                self.failures.append(f"{name} advanced {w.status.lockstep_timeouts} period(s) "
                                     "without an answer (lockstep timeouts): the run is not exact")

    def _check_stopped(self) -> None:
        """Every node stopped by SIGINT exits 0: a non-zero code (a crash on the way out)
        fails the run, naming the node and the end of its log. (One killed after GRACE is
        reported as such, and a node that ended while the graph ran already was.)"""
        if not self._ready:
            return        # stopped while starting: a node still importing ends as signalled
        for c in self.graph.children:
            if c.ended or c.name in self.killed or c.proc.returncode in (0, None):
                continue
            c.ended = True
            self.fail(f"node {c.name} exited with code {c.proc.returncode} when stopped; "
                      f"the end of its log ({c.log}):\n{tail(c.log)}")

    def _check_children(self) -> bool:
        """Report a node that ended; True when the run must stop."""
        stop = False
        for c in self.graph.children:
            if c.ended or c.proc.poll() is None:
                continue
            c.ended = True
            code = c.proc.returncode
            if c.kind == "plant" and self.args.sim_duration and c.reached_end():
                continue     # reached its end_time
            self.fail(f"node {c.name} exited with code {code} while the graph ran; "
                      f"the end of its log ({c.log}):\n{tail(c.log)}")
            stop = True
        return stop

    # -- supervise --------------------------------------------------------------------
    def _supervise(self) -> None:
        a = self.args
        start = time.monotonic()
        for w in self.sup.plants.values():
            w.progress_wall = w.last_status_wall = time.monotonic()
        while True:
            self.sup.spin(0.2)
            if self._signal is not None:
                self.stop_reason = f"stopped by {signal.Signals(self._signal).name}"
                return
            if self._check_children():
                return
            if self._plants_done():
                self.stop_reason = f"every plant reached its end time {a.sim_duration:g} s"
                return
            if a.duration is not None and time.monotonic() - start >= a.duration:
                self.stop_reason = f"--duration {a.duration:g} s over"
                return
            if self._check_plants():
                return
            if a.mode == "realtime":
                self._check_rate()
            if a.status_interval > 0:
                self._print_status()

    def _print_status(self) -> None:
        """A line per running plant every --status-interval s: its figures, the pace since
        the previous line, and the active controller (from the manager's switches)."""
        a = self.args
        for ns, w in self.sup.plants.items():
            s = w.status
            if s is None or w.started_wall is None:
                continue
            if w.shown is None:
                w.shown = (w.started_wall, 0.0, 0)
            wall, sim, steps = w.shown
            if w.last_status_wall - wall < a.status_interval:
                continue
            w.shown = (w.last_status_wall, s.sim_time, s.steps)
            print(run_report.status_line(
                f"{ns}/plant" if ns else "plant", s.mode, s.sim_time, s.sim_time - sim, s.steps - steps,
                w.last_status_wall - wall, s.publish_rate_achieved, s.publish_rate_target, s.late_cycles,
                s.lockstep_timeouts, s.clamped_commands, s.latency_p50, s.latency_p99,
                self.sup.active.get(ns, a.controller),
                "stopped by a fault" if s.fault else "paused" if s.paused else ""), flush=True)

    def _check_rate(self) -> None:
        """Realtime: say once, early, when this machine does not carry the rate, from what
        the plant measured over its first seconds (late cycles, state-to-force latency),
        instead of leaving the user to find out from a diverging arm."""
        period = 1.0 / self.args.rate
        for ns, w in self.sup.plants.items():
            s = w.status
            if w.rate_checked or s is None or not s.running or s.paused:
                continue
            if w.first_status is None:
                w.first_status = s
                continue
            cycles = s.steps - w.first_status.steps + s.late_cycles - w.first_status.late_cycles
            if s.sim_time - w.first_status.sim_time < 2.0 or cycles <= 0:
                continue
            w.rate_checked = True
            late = 100.0 * (s.late_cycles - w.first_status.late_cycles) / cycles
            if late >= 1.0 or s.latency_p99 > period:
                name = f"{ns}/plant" if ns else "plant"
                a = self.args
                advice = run_report.advice_sentence(run_report.rate_advice(
                    a.mode, a.rate, a.composed, a.robots, a.controllers))
                print(f"launch.sh: warning: this machine does not carry {a.rate:g} Hz for "
                      f"{name}: {late:.1f} % late cycles, state-to-force latency p99 "
                      f"{s.latency_p99 * 1e3:.1f} ms against a {period * 1e3:.1f} ms period; the "
                      "controllers act on older states than they assume and an arm may diverge."
                      + (f" {advice}" if advice else ""), file=sys.stderr, flush=True)

    def _check_plants(self) -> bool:
        now = time.monotonic()
        stall = self.args.stall_timeout
        for ns, w in self.sup.plants.items():
            name = f"{ns}/plant" if ns else "plant"
            plant = next(c for c in self.graph.children if c.kind == "plant" and c.ns == ns)
            if plant.ended:
                continue
            s = w.status
            if s is not None and s.fault and s.fault != w.fault_reported:
                w.fault_reported = s.fault
                self.fail(f"{name} fault at t={s.sim_time:.3f} s: {s.fault}")
                if self.args.sim_duration:
                    return True       # its time cannot reach the end any more
            if now - w.last_status_wall > stall:
                self.fail(f"{name} has published no status for {now - w.last_status_wall:.0f} s "
                          f"(hung?); the end of its log ({plant.log}):\n{tail(plant.log)}")
                return True
            if s is not None and not s.paused and not s.fault and now - w.progress_wall > stall:
                self.fail(self._diagnose_stall(ns, s, now - w.progress_wall))
                return True
        return False

    def _diagnose_stall(self, ns: str, s, waited: float) -> str:
        from sensor_msgs.msg import JointState

        from contibot_msgs.msg import ActuatorForces, Reference
        p = f"/{ns}" if ns else ""
        topics = {f"{p}/joint_states": JointState, f"{p}/reference": Reference,
                  f"{p}/actuator_forces": ActuatorForces}
        laws = self.args.controllers
        topics.update({f"{p}/{law}_controller/actuator_forces": ActuatorForces for law in laws})
        seen, subs = self.sup.watch(topics)
        try:
            self.sup.wait_seen(seen, 1.5)
        finally:
            self.sup.unwatch(subs)

        def said(topic: str) -> str:
            t = seen[topic]
            return "none" if t is None else f"t={t:.3f} s"
        answering = ", ".join(f"{law} {said(f'{p}/{law}_controller/actuator_forces')}" for law in laws)
        name = f"{ns}/plant" if ns else "plant"
        what = ("forces answering its state" if s.mode == "lockstep" else "its loop to advance")
        return (f"stalled: {name} at t={s.sim_time:.3f} s has waited {waited:.0f} s for {what} "
                f"(re-sent {s.lockstep_resends} times); in the last 1.5 s: joint_states "
                f"{said(f'{p}/joint_states')}, reference {said(f'{p}/reference')}, controllers "
                f"{answering}; controller_manager relayed {said(f'{p}/actuator_forces')}. "
                f"Logs in {self.logs}")

    def _check_bag_complete(self, counts: dict[str, int], plants: dict) -> None:
        """Every state a plant published is in the bag (the plant's own count, +1 for its
        t = 0 state): a recorder that fell behind and lost the end shows no sequence gap.
        ``counts``: the recorder's messages per topic (its recording.json)."""
        if self.args.mode != "lockstep" or not self._plants_done():
            return      # only a plant that ended by itself sends its final count (stop())
        for ns, w in plants.items():
            if w.status is None:
                continue
            p = f"/{ns}" if ns else ""
            # Every state the plant published (its periods + the t = 0 state) and a relayed
            # command for each period. (Standby controllers skip states when they are slow:
            # their readers keep the newest only; they are not counted.)
            want = {f"{p}/joint_states": w.status.steps + 1, f"{p}/actuator_forces": w.status.steps}
            short = [f"{t} {counts[t]} of {n}" for t, n in want.items() if t in counts and counts[t] < n]
            if short:    # said in the summary (a warning, not a failed run)
                self.warnings.append(f"the bag misses messages of the loop of {p or '/'} ({', '.join(short)}): "
                                     "the recorder did not get them all")

    # -- summary ----------------------------------------------------------------------
    def _summary(self) -> None:
        lines = [f"launch.sh: summary ({self.stop_reason or 'stopped after a failure'})"]
        plants = self.sup.plants if self.sup is not None else {}   # None: it failed to start
        for ns, w in plants.items():
            s = w.status
            name = f"{ns}/plant" if ns else "plant"
            if s is None:
                lines.append(f"  {name}: no status received")
                continue
            wall = (w.sim_wall - w.started_wall
                    if w.sim_wall is not None and w.started_wall is not None else None)
            pace = run_report.pace(s.mode, s.sim_time, s.steps, wall, s.publish_rate_achieved,
                                   s.publish_rate_target)
            if s.mode != "lockstep":
                pace = f"realtime, sim time {s.sim_time:.3f} s, {pace}"
            clamped = run_report.clamp_warning(name, s.clamped_commands, s.steps)
            if clamped:
                self.warnings.append(clamped)
            lines.append(
                f"  {name}: {pace}, {s.steps} periods, late cycles "
                f"{s.late_cycles}, refused {s.refused_commands}, clamped {s.clamped_commands}, "
                f"command timeouts {s.command_timeouts}, lockstep timeouts {s.lockstep_timeouts}, "
                f"re-sent {s.lockstep_resends}, latency p50/p99 {s.latency_p50 * 1e3:.2f}/"
                f"{s.latency_p99 * 1e3:.2f} ms, fault {s.fault or 'none'}")
        for name in getattr(self, "killed", []):
            lines.append(f"  {name}: did not stop within {GRACE:.0f} s of SIGINT, killed")
        for sw in (self.sup.switches if self.sup is not None else ()):
            lines.append(f"  switch {sw}")
            bump = run_report.switch_warning(f"{sw.ns}: " if sw.ns else "", sw.t, sw.previous, sw.active,
                                             sw.blend_time, sw.force_gap, sw.force_jump)
            if bump:
                self.warnings.append(bump)
        for c in self.graph.children:
            if c.kind == "recorder":
                try:
                    closed = read_summary(self.args.record)
                except ValueError as exc:
                    closed, why = None, str(exc)
                else:
                    why = f"did not close its bag (no {SUMMARY_FILE}; see {c.log})"
                lines.append("  recorder: " + (
                    f"{closed['messages']} messages in {closed['files']} file(s), per topic "
                    f"{closed['per_topic']}; lost {closed['lost'] or 'none'}" if closed else why))
                if not closed:
                    self.failures.append(f"recorder {why}")
                elif closed["lost"]:
                    self.failures.append("the recorder lost messages")
                else:
                    self._check_bag_complete(closed["per_topic"], plants)
        for w in self.warnings:
            lines.append(f"  warning: {w}")
        if self.temporary_logs and not self.failures and not self.warnings:
            lines.append("  logs: removed (the run ended ok; --logs DIR keeps them)")
        else:
            lines.append(f"  logs: {self.logs}")
        lines.append(f"  result: {run_report.result_line(self.failures, len(self.warnings))}")
        print("\n".join(lines), flush=True)


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    check_args(args)
    if args.rate is None:
        args.rate = run_report.DEFAULT_RATE[args.mode]
    return Launch(args).run()


if __name__ == "__main__":
    sys.exit(main())
