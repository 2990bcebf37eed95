"""The one process supervisor of the tests and tools: node processes, bounded waits,
signals, and the check that nothing was left behind.

Used by tools/faults.py and tools/soak.py (scripts/faults.sh, scripts/soak.sh) and, through
``tests/graph.py`` (pytest.ini puts ``tools`` on the tests' path), by every graph test.

- :class:`Processes` starts contibot nodes as real processes (:class:`Proc`, a
  ``subprocess.Popen``), each in its own session (its own process group, so a Ctrl-C in
  the terminal reaches only the harness) and, where util-linux ``setpriv`` is available
  and the start is made from the main thread, with a parent-death signal (SIGTERM) so
  that even a SIGKILLed harness takes its nodes down (the kernel sends it when the
  *thread* that started the child ends, hence main thread only). Every process it starts
  carries the environment marker of its :class:`Processes` (:func:`marked_env`), which
  its own children inherit. :meth:`Processes.close` stops every process it started by
  pid (SIGINT, then SIGKILL after a bounded wait) and returns what is left behind.
- Nothing left behind, one check for all: :func:`marked` lists the live processes whose
  environment carries a marker, however they were started (a node, a node started by
  launch.sh or run.sh, a node of a campaign run by a test); :func:`alive` is the check of
  one pid (not a zombie).
- :func:`install_signal_handlers` turns SIGINT, SIGTERM and SIGHUP into
  :class:`Interrupted` in the main thread, so that ``finally`` blocks stop the graph
  whatever way the harness ends; rclpy's own handlers are not installed.
- the probe node (a node in this process) is :mod:`probe`, beside this module.
- every wait is bounded and says what it waited for (:class:`WaitTimeout`).
"""
from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import threading
import time
import uuid
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Callable, NamedTuple

from contibot_bringup.robot_graph import RobotNode
from contibot_bringup.robot_graph import start_robot as _start_robot
from contibot_common import procfs

ROOT = Path(__file__).resolve().parents[1]
INSTALL = ROOT / "ros2_ws" / "install"
MARK = "CONTIBOT_MARK_"     # + marker: the environment variable that marks a process tree


class Interrupted(BaseException):
    """The harness got SIGINT, SIGTERM or SIGHUP; ``code`` is the exit code to use. A
    BaseException, as KeyboardInterrupt is, so that a tool's ``except Exception`` around
    one of its steps (the bench's sections) cannot swallow a stop."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum
        self.code = 128 + signum


class WaitTimeout(AssertionError):
    """A bounded wait ended without what it waited for (to a test: a failed expectation)."""


STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
_held = [0, None]       # depth of signals_held(), the signal that came meanwhile


def install_signal_handlers() -> None:
    """The first SIGINT/SIGTERM/SIGHUP raises Interrupted; later ones are ignored, so that
    the (bounded) cleanup that follows is never cut short."""
    def handler(signum, frame):
        if _held[0]:
            _held[1] = _held[1] or signum
            return
        ignore_signals()
        raise Interrupted(signum)
    for sig in STOP_SIGNALS:
        signal.signal(sig, handler)


@contextmanager
def signals_held():
    """Around a C call that calls back into Python (deserializing a message): an
    Interrupted raised inside would come out of it as another error (pybind11's "Unable
    to convert function return value", exit 1 instead of 128+N). A stop signal that comes
    meanwhile is raised as Interrupted when the block ends."""
    _held[0] += 1
    try:
        yield
    finally:
        _held[0] -= 1
        if not _held[0] and _held[1]:
            signum, _held[1] = _held[1], None
            ignore_signals()
            raise Interrupted(signum)


def ignore_signals() -> None:
    """While stopping the graph: a second Ctrl-C must not cut the cleanup short (the
    cleanup itself is bounded)."""
    for sig in STOP_SIGNALS:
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
    """A parameter value as ``-p name:=value`` takes it."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ",".join(ros_value(v) for v in value) + "]"
    return str(value)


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


# -- nothing left behind ----------------------------------------------------------------

def new_marker() -> str:
    return uuid.uuid4().hex


def marked_env(marker: str, env: dict[str, str] | None = None) -> dict[str, str]:
    """``env`` (default: this process's environment) with the marker set: whatever runs in
    it, and whatever that starts, is found by :func:`marked`."""
    return {**(os.environ if env is None else env), MARK + marker: "1"}


def alive(pid: int) -> bool:
    """A live (not zombie) process with this pid."""
    return procfs.state(pid) not in (None, "Z")


def marked(marker: str) -> list[int]:
    """Pids of the live processes whose environment carries the marker (however started)."""
    needle = f"{MARK}{marker}=".encode()
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            env = (entry / "environ").read_bytes()
        except OSError:
            continue
        if any(var.startswith(needle) for var in env.split(b"\0")) and alive(int(entry.name)):
            found.append(int(entry.name))
    return found


def kill_marked(marker: str) -> list[int]:
    """SIGKILL to every live process with the marker (the last line of defence); their pids."""
    pids = marked(marker)
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    return pids


def started_pids(output: str) -> list[int]:
    """The pids a harness said it started (its ``started LABEL (pid N)`` lines)."""
    return [int(p) for p in re.findall(r"started \S+ \(pid (\d+)\)", output)]


class Left(NamedTuple):
    """A process still there after a stop."""
    label: str
    pid: int

    def __str__(self) -> str:
        return f"{self.label} (pid {self.pid})"


# -- node processes ---------------------------------------------------------------------

class Proc(subprocess.Popen):
    """A node process: a Popen with its label, log file and how it was started."""

    def __init__(self, cmd: list[str], label: str, log: Path, spec: dict, **popen: Any) -> None:
        self.label = label
        self.log_path = log
        self.spec = spec
        self.started = time.monotonic()
        self.escalated = False            # SIGINT was not enough: SIGKILLed at close/stop
        self.stopped_in: float | None = None   # seconds from SIGINT to exit
        super().__init__(cmd, **popen)

    def alive(self) -> bool:
        return self.poll() is None


REGISTRY: list["Processes"] = []


def close_all() -> list[Left]:
    """Stop what every Processes of this program started (the last line of defence)."""
    left = []
    for procs in REGISTRY:
        left += procs.close()
    return left


class Processes:
    """Starts node processes and stops every one of them by pid.

    Parameters
    ----------
    log_dir
        Each process's output goes to a file here (created); it is also their working folder.
    echo
        Says what was started and what had to be SIGKILLed.
    """

    def __init__(self, log_dir: Path, echo: Callable[[str], None] = print) -> None:
        REGISTRY.append(self)
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.echo = echo
        self.marker = new_marker()
        self.procs: list[Proc] = []
        self._prefix = _pdeathsig_prefix()

    def start_robot(self, laws: tuple[str, ...], params: dict[str, dict] | None = None, *,
                    namespace: str | None = None,
                    remaps: Callable[[RobotNode], dict[str, str]] | None = None) -> dict[str, Proc]:
        """The robot's nodes (:mod:`contibot_bringup.robot_graph`) with the controllers of
        ``laws``, one process each, in its start order; ``params`` keyed by node name (and
        ``"controller"`` for every controller), ``remaps`` a node's remappings. By node name."""
        return _start_robot(lambda node, values: self.start(
            node.package, node.executable, values, namespace=namespace,
            remaps=remaps(node) if remaps else None), laws, params)

    def start(self, package: str, exe: str, params: dict[str, Any] | None = None, *,
              node_name: str | None = None, namespace: str | None = None,
              remaps: dict[str, str] | None = None, extra: list[str] | None = None,
              label: str | None = None) -> Proc:
        """``exe`` of ``package`` with ``-p`` params, ``__node``/``__ns`` and other remaps
        and ``extra`` ROS arguments."""
        cmd = [executable(package, exe), "--ros-args"]
        for key, value in (params or {}).items():
            cmd += ["-p", f"{key}:={ros_value(value)}"]
        if node_name:
            cmd += ["-r", f"__node:={node_name}"]
        if namespace:
            cmd += ["-r", f"__ns:={namespace}"]
        for src, dst in (remaps or {}).items():
            cmd += ["-r", f"{src}:={dst}"]
        cmd += extra or []
        if threading.current_thread() is threading.main_thread():
            cmd = self._prefix + cmd
        label = label or node_name or exe
        log = self.log_dir / f"{len(self.procs):03d}-{label}.log"
        spec = dict(package=package, exe=exe, params=dict(params or {}), node_name=node_name,
                    namespace=namespace, remaps=dict(remaps or {}), extra=list(extra or []))
        with open(log, "w") as out:
            proc = Proc(cmd, label, log, spec, stdout=out, stderr=subprocess.STDOUT,
                        stdin=subprocess.DEVNULL, start_new_session=True, cwd=self.log_dir,
                        env=marked_env(self.marker))
        self.procs.append(proc)
        self.echo(f"  started {label} (pid {proc.pid})")      # read back by started_pids
        return proc

    def restart(self, proc: Proc, **changes: Any) -> Proc:
        """The same node again (params updated with ``changes``), as a new process."""
        spec = proc.spec
        return self.start(spec["package"], spec["exe"], {**spec["params"], **changes},
                          node_name=spec["node_name"], namespace=spec["namespace"], remaps=spec["remaps"],
                          extra=spec["extra"], label=proc.label)

    def kill(self, proc: Proc, timeout: float = 5.0) -> float:
        """SIGKILL; returns the monotonic time the signal was sent."""
        t = time.monotonic()
        if proc.alive():
            proc.send_signal(signal.SIGKILL)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            raise WaitTimeout(f"{proc.label} (pid {proc.pid}) still there {timeout} s after SIGKILL") from None
        self.echo(f"  SIGKILLed {proc.label} (pid {proc.pid})")
        return t

    def stop(self, proc: Proc, sig: int = signal.SIGINT, timeout: float = 5.0) -> int:
        """``sig`` (SIGINT), then SIGKILL after ``timeout`` s; the exit code."""
        if proc.alive():
            t = time.monotonic()
            proc.send_signal(sig)
            try:
                proc.wait(timeout)
                proc.stopped_in = time.monotonic() - t
            except subprocess.TimeoutExpired:
                self.echo(f"  {proc.label} (pid {proc.pid}) ignored {signal.Signals(sig).name} for "
                          f"{timeout} s: SIGKILL")
                proc.escalated = True
                proc.kill()
                try:
                    proc.wait(5.0)
                except subprocess.TimeoutExpired:
                    raise WaitTimeout(f"{proc.label} (pid {proc.pid}) still there 5 s after SIGKILL") from None
        return proc.returncode

    def close(self, timeout: float = 5.0) -> list[Left]:
        """Stop every process still running: SIGINT to all (newest first), then SIGKILL
        to whatever is left after ``timeout`` s. Returns what is left behind afterwards
        (:meth:`left_behind`: none, unless the kernel refuses to reap them)."""
        running = [p for p in reversed(self.procs) if p.alive()]
        t = time.monotonic()
        for p in running:
            try:
                p.send_signal(signal.SIGINT)
            except ProcessLookupError:
                pass
        deadline = t + timeout
        for p in running:
            try:
                p.wait(max(0.0, deadline - time.monotonic()))
                p.stopped_in = time.monotonic() - t
            except subprocess.TimeoutExpired:
                self.echo(f"  {p.label} (pid {p.pid}) ignored SIGINT for {timeout} s: SIGKILL")
                p.escalated = True
                p.kill()
        for p in self.procs:
            try:
                p.wait(5.0)
            except subprocess.TimeoutExpired:
                pass
        for pid in kill_marked(self.marker):      # a child of a node, if any
            self.echo(f"  SIGKILLed pid {pid}, left behind by a node")
        return self.left_behind()

    def left_behind(self) -> list[Left]:
        """Every live process this Processes started, or that one of them started."""
        labels = {p.pid: p.label for p in self.procs}
        return [Left(labels.get(pid, "?"), pid) for pid in marked(self.marker)]

    def pids(self) -> list[int]:
        return [p.pid for p in self.procs]

    def log(self, proc: Proc) -> str:
        """What the process wrote (stdout and stderr) so far."""
        try:
            return proc.log_path.read_text(errors="replace")
        except OSError:
            return ""


# -- /proc ----------------------------------------------------------------------------

def rss_kib(pid: int) -> int | None:
    return procfs.status_kib(pid, "VmRSS")


open_fds, cpu_seconds = procfs.open_fds, procfs.cpu_seconds


def table(rows: list[list[str]], header: list[str]) -> str:
    """A Markdown table, columns padded."""
    cells = [header] + [[str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    fmt = lambda r: "| " + " | ".join(c.ljust(w) for c, w in zip(r, widths)) + " |"  # noqa: E731
    return "\n".join([fmt(cells[0]), "|" + "|".join("-" * (w + 2) for w in widths) + "|"]
                     + [fmt(r) for r in cells[1:]])


def dump_json(path: Path, data) -> None:
    path.write_text(json.dumps(data, indent=1, default=str))
