"""What tools/faults.py and tools/soak.py share: node processes, a probe node, waits.

- :class:`Processes` starts contibot nodes as real processes, each in its own session
  (its own process group, so a Ctrl-C in the terminal reaches only the harness) and,
  where util-linux ``setpriv`` is available, with a parent-death signal (SIGTERM) so
  that even a SIGKILLed harness takes its nodes down. :meth:`Processes.close` stops
  every process it started by pid: SIGINT, then SIGKILL after a bounded wait.
- :func:`install_signal_handlers` turns SIGINT, SIGTERM and SIGHUP into
  :class:`Interrupted` in the main thread, so that ``finally`` blocks stop the graph
  whatever way the harness ends; rclpy's own handlers are not installed.
- :class:`Probe` is a node in the harness process, spun in a background thread, with raw
  (serialized, undecoded) collectors that keep the receive time, the CDR bytes, the
  publisher's sequence number and source timestamp of every message.
- every wait is bounded and says what it waited for (:class:`WaitTimeout`).
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import struct
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

ROOT = Path(__file__).resolve().parents[1]
INSTALL = ROOT / "ros2_ws" / "install"


class Interrupted(Exception):
    """The harness got SIGINT, SIGTERM or SIGHUP; ``code`` is the exit code to use."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum
        self.code = 128 + signum


class WaitTimeout(Exception):
    pass


def install_signal_handlers() -> None:
    """The first SIGINT/SIGTERM/SIGHUP raises Interrupted; later ones are ignored, so that
    the (bounded) cleanup that follows is never cut short."""
    def handler(signum, frame):
        ignore_signals()
        raise Interrupted(signum)
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, handler)


def ignore_signals() -> None:
    """While stopping the graph: a second Ctrl-C must not cut the cleanup short (the
    cleanup itself is bounded)."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.SIG_IGN)


def wait_for(predicate: Callable[[], Any], timeout: float, what: str, poll: float = 0.02):
    """Until predicate() is truthy (returned); WaitTimeout naming ``what`` after timeout s."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() >= deadline:
            raise WaitTimeout(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(poll)


def ros_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ",".join(ros_value(v) for v in value) + "]"
    if isinstance(value, str):
        return value
    return repr(value)


def executable(package: str, name: str) -> str:
    path = INSTALL / package / "lib" / package / name
    if not path.exists():
        raise FileNotFoundError(f"{path} is missing: run ./scripts/build.sh")
    return str(path)


def _pdeathsig_prefix() -> list[str]:
    exe = shutil.which("setpriv")
    if exe is None:
        return []
    try:
        text = subprocess.run([exe, "--help"], capture_output=True, text=True, timeout=5).stdout
    except (OSError, subprocess.TimeoutExpired):
        return []
    return [exe, "--pdeathsig", "TERM", "--"] if "--pdeathsig" in text else []


@dataclass
class Proc:
    label: str
    popen: subprocess.Popen
    log: Path
    spec: dict
    started: float = field(default_factory=time.monotonic)
    escalated: bool = False     # SIGINT was not enough: SIGKILLed at close/stop
    stopped_in: float | None = None   # seconds from SIGINT to exit

    @property
    def pid(self) -> int:
        return self.popen.pid

    def alive(self) -> bool:
        return self.popen.poll() is None


REGISTRY: list["Processes"] = []


def close_all() -> list["Proc"]:
    """Stop what every Processes of this program started (the last line of defence)."""
    left = []
    for procs in REGISTRY:
        left += procs.close()
    return left


class Processes:
    """Starts node processes and stops every one of them by pid."""

    def __init__(self, log_dir: Path, echo: Callable[[str], None] = print) -> None:
        REGISTRY.append(self)
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.echo = echo
        self.procs: list[Proc] = []
        self._prefix = _pdeathsig_prefix()

    def start(self, package: str, exe: str, label: str | None = None,
              params: dict[str, Any] | None = None, remaps: dict[str, str] | None = None,
              node_name: str | None = None) -> Proc:
        cmd = self._prefix + [executable(package, exe), "--ros-args"]
        for key, value in (params or {}).items():
            cmd += ["-p", f"{key}:={ros_value(value)}"]
        if node_name:
            cmd += ["-r", f"__node:={node_name}"]
        for src, dst in (remaps or {}).items():
            cmd += ["-r", f"{src}:={dst}"]
        label = label or node_name or exe
        log = self.log_dir / f"{len(self.procs):03d}-{label}.log"
        with open(log, "w") as out:
            popen = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                     start_new_session=True, cwd=self.log_dir)
        proc = Proc(label, popen, log, dict(package=package, exe=exe, params=dict(params or {}),
                                            remaps=dict(remaps or {}), node_name=node_name))
        self.procs.append(proc)
        self.echo(f"  started {label} (pid {popen.pid})")
        return proc

    def restart(self, proc: Proc, **changes) -> Proc:
        """The same node again (params updated with ``changes``), as a new process."""
        spec = proc.spec
        params = {**spec["params"], **changes}
        return self.start(spec["package"], spec["exe"], proc.label, params, spec["remaps"],
                          spec["node_name"])

    def kill(self, proc: Proc, timeout: float = 5.0) -> float:
        """SIGKILL; returns the monotonic time the signal was sent."""
        t = time.monotonic()
        if proc.alive():
            proc.popen.send_signal(signal.SIGKILL)
        try:
            proc.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            raise WaitTimeout(f"{proc.label} (pid {proc.pid}) still there {timeout} s after SIGKILL")
        self.echo(f"  SIGKILLed {proc.label} (pid {proc.pid})")
        return t

    def stop(self, proc: Proc, timeout: float = 5.0) -> int:
        """SIGINT, then SIGKILL after ``timeout`` s; the exit code."""
        if proc.alive():
            t = time.monotonic()
            proc.popen.send_signal(signal.SIGINT)
            try:
                proc.popen.wait(timeout)
                proc.stopped_in = time.monotonic() - t
            except subprocess.TimeoutExpired:
                self.echo(f"  {proc.label} (pid {proc.pid}) ignored SIGINT for {timeout} s: SIGKILL")
                proc.escalated = True
                proc.popen.kill()
                proc.popen.wait(5.0)
        return proc.popen.returncode

    def close(self, timeout: float = 5.0) -> list[Proc]:
        """Stop every process still running: SIGINT to all (newest first), then SIGKILL
        to whatever is left after ``timeout`` s. Returns the processes still there
        afterwards (none, unless the kernel refuses to reap them)."""
        running = [p for p in reversed(self.procs) if p.alive()]
        t = time.monotonic()
        for p in running:
            try:
                p.popen.send_signal(signal.SIGINT)
            except ProcessLookupError:
                pass
        deadline = t + timeout
        for p in running:
            try:
                p.popen.wait(max(0.0, deadline - time.monotonic()))
                p.stopped_in = time.monotonic() - t
            except subprocess.TimeoutExpired:
                self.echo(f"  {p.label} (pid {p.pid}) ignored SIGINT for {timeout} s: SIGKILL")
                p.escalated = True
                p.popen.kill()
        left = []
        for p in self.procs:
            try:
                p.popen.wait(5.0)
            except subprocess.TimeoutExpired:
                left.append(p)
        return left

    def pids(self) -> list[int]:
        return [p.pid for p in self.procs]

    def log_text(self, proc: Proc) -> str:
        try:
            return proc.log.read_text(errors="replace")
        except OSError:
            return ""


# -- CDR helpers ----------------------------------------------------------------------

def cdr_stamp(data: bytes) -> int:
    """header.stamp [ns] of a serialized message whose first field is std_msgs/Header."""
    fmt = "<iI" if data[1] == 1 else ">iI"
    sec, nanosec = struct.unpack_from(fmt, data, 4)
    return sec * 1_000_000_000 + nanosec


# -- the probe --------------------------------------------------------------------------

class Stream:
    """Every message of one topic as the probe received it."""

    def __init__(self, topic: str) -> None:
        self.topic = topic
        # (receive time [monotonic s], CDR bytes, publication sequence number, source ts [ns])
        self.items: list[tuple[float, bytes, int, int]] = []

    def on_message(self, data: bytes, info) -> None:
        self.items.append((time.monotonic(), data, int(info.get("publication_sequence_number") or 0),
                           int(info.get("source_timestamp") or 0)))

    def since(self, t: float) -> list[tuple[float, bytes, int, int]]:
        items = self.items
        lo, hi = 0, len(items)
        while lo < hi:              # receive times are increasing: bisect
            mid = (lo + hi) // 2
            if items[mid][0] < t:
                lo = mid + 1
            else:
                hi = mid
        return items[lo:]

    def between(self, t0: float, t1: float):
        return [m for m in self.since(t0) if m[0] < t1]

    def last(self):
        return self.items[-1] if self.items else None


class Probe:
    def __init__(self, name: str) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        self.rclpy = rclpy
        self.node = rclpy.create_node(name)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self._stop = False
        self._thread = threading.Thread(target=self._spin, name="probe-spin", daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop and self.rclpy.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception as exc:   # never die silently: say it and go on
                if self._stop or not self.rclpy.ok():
                    return
                print(f"probe: callback failed: {exc!r}", file=sys.stderr, flush=True)

    def stream(self, msg_type, topic: str, depth: int = 1000, latched: bool = False) -> Stream:
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
        s = Stream(topic)
        s.subscription = self.node.create_subscription(msg_type, topic, s.on_message, qos, raw=True)
        return s

    def drop(self, stream: Stream) -> None:
        self.node.destroy_subscription(stream.subscription)

    def subscriber_nodes(self, topic: str) -> list[str]:
        return [i.node_name for i in self.node.get_subscriptions_info_by_topic(topic)]

    def publisher_nodes(self, topic: str) -> list[str]:
        return [i.node_name for i in self.node.get_publishers_info_by_topic(topic)]

    def call(self, srv_type, name: str, request, timeout: float = 10.0, attempts: int = 3):
        """A service call; each attempt with a new client (a client made before the server
        was discovered, or matched to a killed server's leftover, may never be answered)."""
        last = ""
        for _ in range(attempts):
            client = self.node.create_client(srv_type, name)
            try:
                if not client.wait_for_service(timeout_sec=timeout):
                    last = f"service {name} not available within {timeout} s"
                    continue
                future = client.call_async(request)
                deadline = time.monotonic() + timeout
                while not future.done() and time.monotonic() < deadline:
                    time.sleep(0.01)
                if future.done():
                    return future.result()
                last = f"no answer from {name} within {timeout} s"
            finally:
                self.node.destroy_client(client)
        raise WaitTimeout(f"{last} ({attempts} attempts)")

    def get_parameter(self, node: str, name: str, timeout: float = 5.0):
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python
        response = self.call(GetParameters, f"{node}/get_parameters",
                             GetParameters.Request(names=[name]), timeout)
        return parameter_value_to_python(response.values[0])

    def set_parameter(self, node: str, name: str, value, timeout: float = 5.0):
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        request = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
        return self.call(SetParameters, f"{node}/set_parameters", request, timeout).results[0]

    def trigger(self, name: str, timeout: float = 10.0):
        from std_srvs.srv import Trigger
        return self.call(Trigger, name, Trigger.Request(), timeout)

    def close(self) -> None:
        self._stop = True
        self._thread.join(timeout=2.0)
        try:
            self.executor.shutdown(timeout_sec=1.0)
            self.node.destroy_node()
        except Exception:
            pass


def decode(data: bytes, msg_type):
    from rclpy.serialization import deserialize_message
    return deserialize_message(data, msg_type)


# -- /proc ----------------------------------------------------------------------------

def rss_kib(pid: int) -> int | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        return None
    return None


def open_fds(pid: int) -> int | None:
    try:
        return len(os.listdir(f"/proc/{pid}/fd"))
    except OSError:
        return None


def cpu_seconds(pid: int) -> float | None:
    """utime + stime of a process [s]."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return None


def pid_exists(pid: int) -> bool:
    """A live (not zombie) process with this pid."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"


def table(rows: list[list[str]], header: list[str]) -> str:
    """A Markdown table, columns padded."""
    cells = [header] + [[str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    fmt = lambda r: "| " + " | ".join(c.ljust(w) for c, w in zip(r, widths)) + " |"  # noqa: E731
    return "\n".join([fmt(cells[0]), "|" + "|".join("-" * (w + 2) for w in widths) + "|"]
                     + [fmt(r) for r in cells[1:]])


def dump_json(path: Path, data) -> None:
    path.write_text(json.dumps(data, indent=1, default=str))
