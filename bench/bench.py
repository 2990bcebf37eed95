"""contibot benchmark suite: prints a table and writes JSON.

Sections (``--only a,b``): dynamics, offline, batched, sweep, realtime, lockstep, startup, graph,
recorder, player, robots, runsh.
The DDS sections start real node processes (the built workspace) on this run's
ROS_DOMAIN_ID, bounded in time, and stop every process they started.
Run through ``scripts/bench.sh``, which sets up, builds and sets the environment.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import sys
import tempfile
import time
import timeit
from pathlib import Path

import numpy as np

from contibot_bringup.robot_graph import CONTROLLER, MANAGER, nodes
from contibot_common import procfs
from contibot_common.stamps import seconds as stamp_seconds
from contibot_control.registry import LAW_NAMES

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))   # the process supervisor (harness), its probe, the bridge client
sys.path.insert(0, str(Path(__file__).resolve().parent))   # the bench's own sections

SECTIONS = ("dynamics", "offline", "batched", "sweep", "realtime", "lockstep", "startup", "standby", "graph",
            "recorder", "player", "robots", "runsh")
GRAPH_SECONDS = 60.0
ROBOT_COUNTS = (1, 2, 4, 8)
RECORDER_SECONDS = 60.0
TARGETS = {
    "forward_dynamics_us": ("<=", 1.5),
    "symbolic_ratio": (">=", 14.0),
    "offline_realtime_factor": (">=", 500.0),
    "batched_us_per_plant_step_N1000": ("<=", 0.1),
    "batched_us_per_plant_step_N10000": ("<=", 0.05),
    "sweep_10000x3x6s_wall_s": ("<=", 60.0),
    "realtime_1000Hz_late_pct": ("<", 1.0),
    "lockstep_steps_per_s": (">=", 1000.0),
    "lockstep_with_manager_steps_per_s": (">=", 2000.0),
    "lockstep_launch_one_controller_composed_steps_per_s": (">=", 2000.0),
    "runsh_wall_s": ("<=", 60.0),
    "recorder_max_lossless_rate": (">=", 20000.0),
    "recorder_20k_60s_lost": ("<=", 0.0),
    "robots_200Hz_largest_K_ok_composed": (">=", 8.0),
    # rows (200 and 500 Hz x the four controllers) that hold: p99 <= period, < 1 % late
    "realtime_full_graph_recorded_holding": (">=", 8.0),
    "realtime_full_graph_recorded_composed_holding": (">=", 8.0),
    # the full graph with the recorder at 200 Hz (four controllers, three of them standbys)
    "standby_cold_200Hz_cpu_cores": ("<=", 0.6),
    "standby_cold_200Hz_latency_p99_ms": ("<=", 2.5),
}


def best_us(fn, number: int, repeat: int = 7) -> float:
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def bench_dynamics(out: dict) -> None:
    from bench_kernels import bench_dynamics as run
    run(out)


def bench_offline(out: dict) -> None:
    from bench_kernels import bench_offline as run
    run(out)


def bench_batched(out: dict) -> None:
    from bench_kernels import bench_batched as run
    run(out)


def bench_sweep(out: dict) -> None:
    from bench_kernels import bench_sweep as run
    run(out)


class Graph:
    """Node processes and a probe node for one DDS measurement."""

    def __init__(self, tag: str) -> None:
        from harness import Processes
        from probe import Probe
        self.dir = Path(tempfile.mkdtemp(prefix=f"contibot-bench-{tag}-"))
        self.procs = Processes(self.dir)
        self.probe = Probe(f"bench_{tag}")

    def loop(self, mode: str, rate: float, direct: bool = False) -> None:
        """plant + reference + pd controller (+ manager unless direct)."""
        params = {"plant": {"mode": mode, "publish_rate": float(rate), "status_rate": 1.0},
                  "controller_manager": {"active_controller": "pd", "fallback_controller": "pd"}}
        for node in nodes(("pd",)):
            if direct and node.role == MANAGER:
                continue
            remap = ["-r", "~/actuator_forces:=actuator_forces"] if direct and node.role == CONTROLLER else None
            self.procs.start(node.package, node.executable, params.get(node.name), extra=remap)

    def close(self) -> None:
        self.procs.close()
        self.probe.close()


def _status_window(graph: Graph, warmup: float, window: float):
    from contibot_msgs.msg import PlantStatus
    from harness import wait_for
    status = graph.probe.collect(PlantStatus, "status")
    wait_for(lambda: any(m.steps > 0 for _, m in status), 30, "the plant to run")
    time.sleep(warmup)
    first = status[-1][1]
    t0 = time.monotonic()
    time.sleep(window)
    n = len(status)
    wait_for(lambda: len(status) > n, 5, "a fresh status")
    last = status[-1][1]
    return first, last, time.monotonic() - t0


def bench_realtime(out: dict) -> None:
    for rate in (500, 1000):
        graph = Graph(f"rt{rate}")
        try:
            graph.loop("realtime", rate)
            first, last, _ = _status_window(graph, 3.0, 10.0)
            cycles = max(1, last.steps - first.steps)
            out[f"realtime_{rate}Hz_late_pct"] = 100.0 * (last.late_cycles - first.late_cycles) / cycles
            out[f"realtime_{rate}Hz_achieved_hz"] = last.publish_rate_achieved
            out[f"realtime_{rate}Hz_latency_p50_ms"] = last.latency_p50 * 1e3
            out[f"realtime_{rate}Hz_latency_p99_ms"] = last.latency_p99 * 1e3
            out[f"realtime_{rate}Hz_command_timeouts"] = last.command_timeouts
        finally:
            graph.close()


def bench_lockstep(out: dict) -> None:
    for direct in (True, False):
        graph = Graph("lock")
        try:
            graph.loop("lockstep", 500, direct=direct)
            first, last, wall = _status_window(graph, 2.0, 10.0)
            key = "lockstep_steps_per_s" if direct else "lockstep_with_manager_steps_per_s"
            out[key] = (last.steps - first.steps) / wall
            out[key.replace("steps_per_s", "latency_p50_ms")] = last.latency_p50 * 1e3
        finally:
            graph.close()


SCRATCH_BAG = "<scratch bag>"      # an argument of _launch: a bag in the launch's own folder


def _launch(args: list[str], env: dict | None = None):
    import subprocess
    log = Path(tempfile.mkdtemp(prefix="contibot-bench-launch-"))
    args = [str(log / "bag") if a == SCRATCH_BAG else a for a in args]
    proc = subprocess.Popen([str(ROOT / "scripts" / "launch.sh"), "--logs", str(log / "logs"), *args],
                            stdout=open(log / "out.txt", "w"), stderr=subprocess.STDOUT,
                            start_new_session=True, env={**os.environ, **(env or {})})
    return proc, log / "out.txt"


def _stop_launch(proc, out_txt: Path, keep: bool) -> None:
    """Stops a launch of :func:`_launch`; its temporary folder (output and node logs) is
    removed after a measurement that went well, kept and named after one that did not."""
    import signal
    import subprocess
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
    try:
        proc.wait(60)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(10)
    if keep:
        print(f"bench: the launch's output and logs are kept in {out_txt.parent}", flush=True)
    else:
        shutil.rmtree(out_txt.parent, ignore_errors=True)


def _launch_status(args: list[str], warmup: float, window: float, env: dict | None = None):
    """launch.sh with ``args``: (first, last PlantStatus of a window, wall seconds, cpu cores)."""
    from contibot_msgs.msg import PlantStatus
    from harness import wait_for
    from probe import Probe
    probe = Probe("bench_launch")
    status = probe.collect(PlantStatus, "status")
    proc, log = _launch(args, env)
    measured = False
    try:
        wait_for(lambda: any(m.steps > 0 for _, m in status) or proc.poll() is not None, 180,
                 "the launched plant to run")
        if proc.poll() is not None:
            raise AssertionError(f"launch.sh ended: {log.read_text()[-800:]}")
        time.sleep(warmup)
        first = status[-1][1]
        pids = _descendants(proc.pid)
        c0, t0 = _cpu_ticks(pids), time.monotonic()
        time.sleep(window)
        n = len(status)
        wait_for(lambda: len(status) > n, 5, "a fresh status")
        wall = time.monotonic() - t0
        cores = (_cpu_ticks(pids) - c0) / os.sysconf("SC_CLK_TCK") / wall
        measured = True
        return first, status[-1][1], wall, cores
    finally:
        _stop_launch(proc, log, keep=not measured)
        probe.close()


def bench_standby(out: dict) -> None:
    """The full graph with the recorder, realtime 200 Hz, SMC active, as separate
    processes, ``--graph-seconds`` each: the standby controllers hot (every controller
    answers every state) and the reference sent on each state's arrival (the baselines),
    then cold with the reference on arrival, then the defaults (cold, the reference sent
    one state ahead). CPU cores of the graph's processes, state-to-force latency, late
    cycles."""
    import tempfile

    from contibot_control.registry import LAW_NAMES as LAWS
    for mode, ahead, key in (("hot", False, "hot"), ("cold", False, "cold_on_arrival"), ("cold", True, "cold")):
        with tempfile.NamedTemporaryFile("w", suffix=".yaml", delete=False) as f:
            f.write("".join(f"/**/{law}_controller:\n  ros__parameters:\n    standby: {mode}\n"
                            for law in LAWS)
                    + f"/**/reference:\n  ros__parameters:\n    send_ahead: {str(ahead).lower()}\n")
        try:
            first, last, wall, cores = _launch_status(
                ["--mode", "realtime", "--rate", "200", "--controller", "smc", "--record", SCRATCH_BAG,
                 "--params-file", f.name], 3.0, GRAPH_SECONDS)
        finally:
            os.unlink(f.name)
        cycles = max(1, last.steps - first.steps)
        out[f"standby_{key}_200Hz_cpu_cores"] = cores
        out[f"standby_{key}_200Hz_latency_p50_ms"] = last.latency_p50 * 1e3
        out[f"standby_{key}_200Hz_latency_p99_ms"] = last.latency_p99 * 1e3
        out[f"standby_{key}_200Hz_late_pct"] = 100.0 * (last.late_cycles - first.late_cycles) / cycles
        print(f"bench: standby {mode}, reference {'ahead' if ahead else 'on arrival'}: {cores:.2f} cores, "
              f"latency p50/p99 {last.latency_p50 * 1e3:.2f}/{last.latency_p99 * 1e3:.2f} ms, late "
              f"{out[f'standby_{key}_200Hz_late_pct']:.2f} %", flush=True)


def bench_graph(out: dict) -> None:
    """The graphs launch.sh starts, as users start them: lockstep steps per second of the
    full graph (four controllers) as separate processes and composed, and of one controller
    composed (how run.sh runs); realtime at 200 and 500 Hz with the recorder, each
    controller, as processes and composed, ``--graph-seconds`` each: late cycles,
    state-to-force latency, faults."""
    for key, extra in (("full_processes", []), ("full_composed", ["--composed"]),
                       ("one_controller_composed", ["--composed", "--controllers", "pd"]),
                       ("one_controller_composed_recorded", ["--composed", "--controllers", "pd", "--record",
                                                             SCRATCH_BAG])):
        first, last, wall, cores = _launch_status(["--mode", "lockstep", "--sim-duration", "100000", *extra], 2.0, 10.0)
        out[f"lockstep_launch_{key}_steps_per_s"] = (last.steps - first.steps) / wall
        out[f"lockstep_launch_{key}_cpu_cores"] = cores
        print(f"bench: lockstep {key}: {out[f'lockstep_launch_{key}_steps_per_s']:.0f} steps/s", flush=True)
    # The same graph as separate processes (launch.sh's default) and composed.
    for suffix, layout in (("", []), ("_composed", ["--composed"])):
        rows = {}
        for rate in (200, 500):
            for law in LAW_NAMES:
                try:
                    first, last, wall, cores = _launch_status(
                        ["--mode", "realtime", "--rate", str(rate), "--controller", law, "--record", SCRATCH_BAG,
                         *layout], 3.0, GRAPH_SECONDS)
                except AssertionError as exc:
                    rows[f"{rate}Hz_{law}"] = {"error": str(exc)[:300]}
                    continue
                cycles = max(1, last.steps - first.steps)
                row = {"late_pct": 100.0 * (last.late_cycles - first.late_cycles) / cycles,
                       "latency_p99_ms": last.latency_p99 * 1e3, "period_ms": 1e3 / rate,
                       "clamped": last.clamped_commands - first.clamped_commands,
                       "faulted": bool(last.fault), "cpu_cores": cores, "seconds": wall}
                row["holds"] = (row["late_pct"] < 1.0 and row["latency_p99_ms"] <= row["period_ms"]
                                and not row["faulted"])
                rows[f"{rate}Hz_{law}"] = row
                print(f"bench: realtime full graph{suffix.replace('_', ' ')} + recorder {rate} Hz {law}: {row}",
                      flush=True)
        out[f"realtime_full_graph_recorded{suffix}"] = rows
        out[f"realtime_full_graph_recorded{suffix}_holding"] = float(sum(1 for r in rows.values() if r.get("holds")))


def bench_startup(out: dict) -> None:
    """Seconds from launch.sh's start to its ``ready`` (every node answers, time runs) for
    run.sh's graph (lockstep, recorder): full graph as processes, composed, one controller
    composed; and the composed graph on the numpy path (no compiled kernels to load)."""
    for key, extra, env in (("full_processes", [], None), ("full_composed", ["--composed"], None),
                            ("one_controller_composed", ["--composed", "--controllers", "pd"], None),
                            ("one_controller_composed_numpy", ["--composed", "--controllers", "pd"],
                             {"CONTIBOT_NO_NUMBA": "1"})):
        t0 = time.monotonic()
        proc, log = _launch(["--mode", "lockstep", "--sim-duration", "1", "--record", SCRATCH_BAG, *extra], env)
        measured = False
        try:
            from harness import wait_for
            wait_for(lambda: "launch.sh: ready" in log.read_text() or proc.poll() is not None, 180,
                     "launch.sh: ready")
            if "launch.sh: ready" not in log.read_text():
                raise AssertionError(f"launch.sh ({key}) ended before ready: {log.read_text()[-600:]}")
            out[f"startup_ready_s_{key}"] = time.monotonic() - t0
            if proc.wait(120) != 0:
                raise AssertionError(f"launch.sh ({key}) failed: {log.read_text()[-600:]}")
            out[f"startup_whole_run_1s_s_{key}"] = time.monotonic() - t0
            measured = True
        finally:
            _stop_launch(proc, log, keep=not measured)


def bench_runsh(out: dict) -> None:
    """./scripts/run.sh (set-up and build done), its wall time and where it went."""
    import re
    import signal
    import subprocess
    t0 = time.monotonic()
    proc = subprocess.Popen([str(ROOT / "scripts" / "run.sh")], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True)
    try:
        stdout, _ = proc.communicate(timeout=1800)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGTERM)     # run.sh stops what it started
        stdout, _ = proc.communicate(timeout=60)
        raise AssertionError("run.sh did not finish within 1800 s") from None
    wall = time.monotonic() - t0
    if proc.returncode != 0:
        raise AssertionError(f"run.sh failed (exit {proc.returncode}): {stdout[-800:]}")
    out["runsh_wall_s"] = wall
    marks = [int(m) for m in re.findall(r"\[7/7\] done, (\d+) s so far", stdout)]
    if marks:
        out["runsh_runs_s"] = float(marks[-1])
        out["runsh_report_s"] = out["runsh_wall_s"] - marks[-1]


def bench_recorder(out: dict) -> None:
    from bench_recorder import bench_recorder as run
    run(out, headline_seconds=RECORDER_SECONDS)


def bench_player(out: dict) -> None:
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from contibot_bag.bag import BagWriter
    from contibot_common.conversions import joint_state_msg
    from harness import wait_for
    graph = Graph("play")
    try:
        bag = graph.dir / "bag"
        writer = BagWriter(bag)
        writer.add_topic("/joint_states", "sensor_msgs/msg/JointState", "")
        n, period = 2500, 0.002                       # 5 s at 500 Hz
        for k in range(n):
            t = k * period
            data = serialize_message(joint_state_msg(t, [0.3] * 6, [0.0] * 6, [0.0] * 6))
            writer.write("/joint_states", data, int(1e9 + t * 1e9), int(1e9 + t * 1e9))
        writer.close()
        got = graph.probe.collect(JointState, "joint_states", qos=1000)
        from std_srvs.srv import Trigger

        player = graph.procs.start("contibot_bag", "player", {"bag": str(bag), "start_paused": True})
        wait_for(lambda: graph.probe.node.count_publishers("joint_states") > 0, 30, "the player")
        time.sleep(1.0)
        graph.probe.call(Trigger, "player/resume", Trigger.Request())
        wait_for(lambda: len(got) >= n, 30, "the played messages")
        recv = np.array([t for t, _ in got])
        sent = np.array([stamp_seconds(m.header.stamp) for _, m in got])
        # Arrival time against recorded time, both from the first message; the constant
        # transport delay (the median) taken out.
        drift = (recv - recv[0]) - (sent - sent[0])
        err = np.abs(drift - np.median(drift)) * 1e3
        out["player_timing_error_p50_ms"] = float(np.percentile(err, 50))
        out["player_timing_error_p99_ms"] = float(np.percentile(err, 99))
        out["player_messages"] = len(got)
        wait_for(lambda: player.poll() is not None, 15, "the player to finish")
        import re
        found = re.search(r"p50 ([0-9.]+) ms, p99 ([0-9.]+) ms", graph.procs.log(player))
        if found:
            out["player_own_lateness_p50_ms"] = float(found.group(1))
            out["player_own_lateness_p99_ms"] = float(found.group(2))
        # rate 4: the span of the arrivals against the bag's span / 4 (a figure of this
        # machine, not asserted in the graph tests)
        fast = graph.probe.collect(JointState, "/bench_rate4", qos=1000)
        player = graph.procs.start("contibot_bag", "player", {
            "bag": str(bag), "rate": 4.0, "start_paused": True, "wait_for_subscribers": 1},
            remaps={"/joint_states": "/bench_rate4"})
        wait_for(lambda: graph.probe.node.count_publishers("/bench_rate4") > 0, 30, "the rate-4 player")
        graph.probe.call(Trigger, "player/resume", Trigger.Request())
        wait_for(lambda: player.poll() is not None, 30, "the rate-4 player to finish")
        wait_for(lambda: len(fast) >= n, 5, "the rate-4 messages")
        sent = [stamp_seconds(m.header.stamp) for _, m in fast]
        out["player_rate4_span_s"] = fast[-1][0] - fast[0][0]
        out["player_rate4_span_error_pct"] = 100 * (out["player_rate4_span_s"] / ((sent[-1] - sent[0]) / 4) - 1)
    finally:
        graph.close()


def _descendants(pid: int) -> list[int]:
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(entry.name))
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        todo.extend(children.get(p, []))
    return out


def _cpu_ticks(pids: list[int]) -> int:
    total = 0
    for p in pids:
        total += procfs.cpu_ticks(p) or 0        # (a process gone counts nothing)
    return total


def bench_robots(out: dict) -> None:
    """K robots (plant, reference, 4 controllers, manager each) in realtime at 200 Hz,
    each robot as seven processes and as one composed process, in the same run."""
    rows = {}
    for composed in (False, True):
        rows["composed" if composed else "processes"] = _robots(composed)
    out["robots_realtime_200Hz"] = rows
    for kind, by_k in rows.items():
        ok = [k for k, r in by_k.items()
              if "error" not in r and not r["robots_faulted"] and r["late_pct"] is not None and r["late_pct"] < 1.0]
        out[f"robots_200Hz_largest_K_ok_{kind}"] = max(ok) if ok else 0


def _robots(composed: bool) -> dict:
    from contibot_msgs.msg import PlantStatus
    from harness import wait_for
    from probe import Probe
    rate = 200
    rows = {}
    for k in ROBOT_COUNTS:
        probe = Probe(f"bench_robots{k}")
        boxes = {r: probe.collect(PlantStatus, f"/robot{r}/status") for r in range(1, k + 1)}
        launch, out_txt = _launch(["--robots", str(k), "--rate", str(rate)] + (["--composed"] if composed else []))
        logs = out_txt.parent / "logs"
        measured = False
        try:
            # Every robot running for a second, or stopped by a fault (an arm that left the
            # range is a result, measured like the others, not a failed bench).
            def settled(b) -> bool:
                return any(m.steps > rate or (not m.running and m.fault) for _, m in b)
            try:
                wait_for(lambda: all(settled(b) for b in boxes.values()), 120,
                         f"{k} robots running or faulted")
            except AssertionError as exc:
                rows[k] = {"error": str(exc), "logs": str(logs)}
                print(f"bench: {k} robot(s){' composed' if composed else ''}: {exc}", flush=True)
                continue
            time.sleep(3.0)
            pids = _descendants(launch.pid)
            first = {r: b[-1][1] for r, b in boxes.items()}
            c0, t0 = _cpu_ticks(pids), time.monotonic()
            time.sleep(10.0)
            c1, wall = _cpu_ticks(pids), time.monotonic() - t0
            last = {r: b[-1][1] for r, b in boxes.items()}
            # Late over the cycles that should have run (skipped ones count as late), of the
            # robots still running.
            alive = [r for r in boxes if last[r].running]
            cycles = len(alive) * rate * wall
            late = sum(last[r].late_cycles - first[r].late_cycles for r in alive)
            rows[k] = {"processes": len(pids) - 1,
                       "cpu_cores_used": (c1 - c0) / os.sysconf("SC_CLK_TCK") / wall,
                       "late_pct": 100.0 * late / max(1, cycles) if alive else None,
                       "faulted_at_sim_s": sorted(round(last[r].sim_time, 3) for r in boxes if not last[r].running),
                       "achieved_hz_mean": float(np.mean([last[r].publish_rate_achieved for r in boxes])),
                       # robots whose arm went unstable and whose plant stopped (fault until reset)
                       "robots_faulted": sum(1 for r in boxes if not last[r].running),
                       "latency_p50_ms_max": max(last[r].latency_p50 for r in boxes) * 1e3,
                       "latency_p99_ms_max": max(last[r].latency_p99 for r in boxes) * 1e3}
            print(f"bench: {k} robot(s){' composed' if composed else ''}: {rows[k]}", flush=True)
            measured = True
        finally:
            _stop_launch(launch, out_txt, keep=not measured)
            probe.close()
    return rows


def check(out: dict) -> dict:
    verdicts = {}
    for key, (op, target) in TARGETS.items():
        if key in out:
            v = out[key]
            verdicts[key] = {"target": f"{op} {target:g}",
                             "met": bool(v <= target if op == "<=" else v >= target if op == ">=" else v < target)}
    return verdicts


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default=",".join(SECTIONS),
                    help=f"comma-separated sections out of {', '.join(SECTIONS)}")
    ap.add_argument("--robots", default="1,2,4,8", help="robot counts for the robots section (default 1,2,4,8)")
    ap.add_argument("--recorder-seconds", type=float, default=60.0,
                    help="length of the recorder's 20000 msg/s run (default 60)")
    ap.add_argument("--graph-seconds", type=float, default=60.0,
                    help="length of each realtime full-graph window of the graph section (default 60)")
    ap.add_argument("--json", type=Path, help="where to write the JSON (default results/bench-<time>.json)")
    args = ap.parse_args(argv)
    chosen = [s.strip() for s in args.only.split(",") if s.strip()]
    unknown = [s for s in chosen if s not in SECTIONS]
    if unknown:
        print(f"bench: unknown section(s) {unknown}; choose from {', '.join(SECTIONS)}", file=sys.stderr)
        return 2
    global ROBOT_COUNTS, RECORDER_SECONDS, GRAPH_SECONDS
    RECORDER_SECONDS = args.recorder_seconds
    GRAPH_SECONDS = args.graph_seconds
    if not 1.0 <= GRAPH_SECONDS <= 3600.0:
        print(f"bench: --graph-seconds must be from 1 to 3600, got {GRAPH_SECONDS}", file=sys.stderr)
        return 2
    try:
        ROBOT_COUNTS = tuple(int(x) for x in args.robots.split(","))
        if not all(1 <= k <= 32 for k in ROBOT_COUNTS):
            raise ValueError
    except ValueError:
        print(f"bench: --robots must be counts from 1 to 32 separated by commas, got {args.robots!r}",
              file=sys.stderr)
        return 2
    out: dict = {}
    errors: dict = {}
    needs_ros = any(s in chosen for s in ("realtime", "lockstep", "startup", "standby", "graph", "recorder",
                                          "player", "robots"))
    from harness import Interrupted, install_signal_handlers
    if needs_ros:
        import rclpy
        from rclpy.signals import SignalHandlerOptions
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    # A stop signal ends the bench, with every section's cleanup (Interrupted is a
    # BaseException: a section's `except Exception` does not keep it going).
    install_signal_handlers()
    try:
        for section in SECTIONS:
            if section in chosen:
                print(f"bench: {section} ...", flush=True)
                t0 = time.perf_counter()
                try:
                    globals()[f"bench_{section}"](out)
                except Exception as exc:   # noqa: BLE001 - the other sections' figures are kept
                    import traceback
                    traceback.print_exc()
                    errors[section] = f"{type(exc).__name__}: {exc}"
                    print(f"bench: {section} FAILED: {errors[section]}", flush=True)
                    continue
                print(f"bench: {section} done in {time.perf_counter() - t0:.1f} s", flush=True)
    except Interrupted as exc:
        print(f"bench: stopped by {exc} in a section; its processes are stopped, no figures written",
              file=sys.stderr, flush=True)
        return exc.code
    finally:
        if needs_ros:
            import rclpy
            rclpy.try_shutdown()
    verdicts = check(out)
    machine = {"cpus": os.cpu_count(), "machine": platform.machine(), "python": platform.python_version(),
               "processor": platform.processor() or platform.machine(),
               "ros_domain_id": os.environ.get("ROS_DOMAIN_ID")}
    report = {"machine": machine, "time": time.strftime("%Y-%m-%dT%H:%M:%S"), "figures": out,
              "targets": verdicts, "errors": errors}
    print(f"\n{'figure':48s} {'value':>14s}  target")
    for key, value in out.items():
        if isinstance(value, dict):
            for sub, row in value.items():
                print(f"  {key}[{sub}]: {row}")
            continue
        v = verdicts.get(key)
        mark = "" if v is None else f"{v['target']:>10s}  {'met' if v['met'] else 'NOT MET'}"
        print(f"{key:48s} {value:14.4g}  {mark}")
    path = args.json or ROOT / "results" / f"bench-{time.strftime('%Y%m%d-%H%M%S')}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(report, indent=2))
    print(f"\nbench: wrote {path}")
    if errors:
        print(f"bench: {len(errors)} section(s) failed: {', '.join(errors)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
