"""The launcher's node processes: each in its own process group, asked to die with the
launcher, its output in a log file; stopped by SIGINT to every group (the recorder last),
SIGKILL after a grace period, and a check that nothing is left."""
from __future__ import annotations

import argparse
import ctypes
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from contibot_common.procfs import cpu_ticks

PACKAGES = ("contibot_sim", "contibot_control", "contibot_bag", "contibot_bringup", "contibot_viz")
GRACE = 5.0              # seconds between SIGINT and SIGKILL at stop
PR_SET_PDEATHSIG = 1


try:   # resolved once here, not in a forked child
    _PRCTL = ctypes.CDLL(None, use_errno=True).prctl
except (OSError, AttributeError):
    _PRCTL = None


def die_with_parent(sig: int = signal.SIGTERM) -> None:
    """Linux: deliver ``sig`` to this process when its parent dies."""
    if _PRCTL is not None:
        _PRCTL(PR_SET_PDEATHSIG, int(sig), 0, 0, 0)


def child_setup(parent: int, nice: int = 0):
    def setup() -> None:
        die_with_parent(signal.SIGTERM)
        if nice:
            try:
                os.nice(nice)
            except OSError:
                pass         # not permitted: normal priority
        if os.getppid() != parent:       # the launcher died before prctl took effect
            os._exit(1)
    return setup


def package_prefix(pkg: str) -> Path | None:
    """The install prefix of a package, from the ament index (AMENT_PREFIX_PATH)."""
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix and (Path(prefix) / "share" / "ament_index" / "resource_index" / "packages" / pkg).exists():
            return Path(prefix)
    return None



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
                                preexec_fn=child_setup(os.getpid(), -5 if kind == "recorder" else 0))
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
                    drained(c.proc.pid, "the loop ended", interrupted=interrupted)
        for group in (nodes, recorders):
            if group is recorders:
                for c in group:
                    drained(c.proc.pid)
            for c in group:
                if c.proc.poll() is None:
                    c.signalled = True
                    signal_group(c.proc.pid, signal.SIGINT)
            deadline = time.monotonic() + GRACE
            for c in group:
                try:
                    c.proc.wait(max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    print(f"launch.sh: {c.name} did not stop within {GRACE:.0f} s of SIGINT: "
                          "SIGKILL", file=sys.stderr, flush=True)
                    killed.append(c.name)
                    signal_group(c.proc.pid, signal.SIGKILL)   # it and anything it started
                    try:
                        c.proc.wait(2.0)
                    except subprocess.TimeoutExpired:
                        pass
        return killed


def drained(pid: int, since: str = "the nodes stopped", timeout: float = 30.0,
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


def signal_group(pid: int, sig: int) -> None:
    try:
        os.killpg(pid, sig)
    except (ProcessLookupError, PermissionError):
        pass
