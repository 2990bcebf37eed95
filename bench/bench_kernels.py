"""Bench sections ``dynamics``, ``offline``, ``batched``: compiled kernels beside numpy.

Every compiled figure is measured in the same run as its numpy baseline (the key with
``_numpy``), alternating the two paths (``contibot_model.compiled.use_compiled``) and
keeping the best of a few repeats of each, as the machine is shared and noisy. The load
average at the start and end of each section is recorded with it.
"""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
import timeit
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _load() -> float:
    """The 1-minute load average (other engineers' work shares the two cores)."""
    try:
        return float(Path("/proc/loadavg").read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return float("nan")


def _best_us(fn, number: int, repeat: int = 7) -> float:
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def _both(measure, repeat: int = 3) -> tuple[float, float]:
    """(compiled, numpy) figures of measure(), a smaller-is-better time, alternating the
    two paths and keeping the best of each."""
    from contibot_model import compiled
    best = {True: float("inf"), False: float("inf")}
    for _ in range(repeat):
        for flag in (True, False):
            previous = compiled.use_compiled(flag)
            try:
                best[flag] = min(best[flag], measure())
            finally:
                compiled.use_compiled(previous)
    return best[True], best[False]


def _ready(out: dict, section: str) -> None:
    from contibot_model import compiled
    from contibot_model.warm import warm
    out[f"{section}_loadavg_start"] = _load()
    t0 = time.perf_counter()
    warm()                           # compiled (or from the cache) before anything is timed
    out[f"{section}_compiled_warm_s"] = time.perf_counter() - t0
    if not compiled.enabled():
        print(f"bench: compiled kernels off ({compiled.unavailable}); compiled figures are numpy's", flush=True)


def bench_dynamics(out: dict) -> None:
    from contibot_model.dynamics import ContinuumParams, accelerations, forward_dynamics, rest_state
    from contibot_model.symbolic import SymbolicDynamics
    _ready(out, "dynamics")
    p = ContinuumParams()
    rng = np.random.default_rng(3)
    q = [float(x) for x in rest_state(p) + rng.uniform(-0.1, 0.1, 6)]
    q_dot = [float(x) for x in rng.uniform(-1, 1, 6)]
    u = [float(x) for x in rng.uniform(-5, 5, 6)]
    t0 = time.perf_counter()
    sym = SymbolicDynamics(p)
    derive_s = time.perf_counter() - t0
    fast, ref = _both(lambda: _best_us(lambda: forward_dynamics(q, q_dot, u, p), 5000, 5))
    out["forward_dynamics_us"] = fast
    out["forward_dynamics_numpy_us"] = ref
    out["forward_dynamics_speedup"] = ref / fast
    out["accelerations_hot_path_numpy_us"] = _best_us(lambda: accelerations(q, q_dot, u, p.coeffs), 5000)
    out["symbolic_lambdify_us"] = _best_us(lambda: sym.forward_dynamics(q, q_dot, u), 1000)
    # sympy's lambdify against the hand-derived numpy path (the figure's meaning before
    # the compiled path existed)
    out["symbolic_ratio"] = out["symbolic_lambdify_us"] / ref
    out["symbolic_derivation_s"] = derive_s
    out["symbolic_max_abs_difference"] = float(np.abs(sym.forward_dynamics(q, q_dot, u)
                                                      - forward_dynamics(q, q_dot, u, p)).max())
    out["dynamics_loadavg_end"] = _load()


def bench_offline(out: dict) -> None:
    from contibot_control.closed_loop import simulate
    from contibot_control.reference import Reference
    from contibot_control.registry import build, defaults
    from contibot_model.dynamics import ContinuumParams, rest_state
    from contibot_model.plant import Plant
    _ready(out, "offline")
    p = ContinuumParams()
    q0 = rest_state(p) + np.array([0, 0, 0, 0.3, -0.2, 0.1])
    u = [2.0, 1.0, 1.5, 0.5, 0.3, 0.2]

    def plant_seconds_per_sim_second() -> float:
        from contibot_model import compiled
        sim = 30.0 if compiled.enabled() else 3.0
        plant = Plant(p, q0, [0.0] * 6, dt=1e-3)
        t0 = time.perf_counter()
        plant.advance(u, sim)
        return (time.perf_counter() - t0) / sim

    fast, ref = _both(plant_seconds_per_sim_second)
    out["offline_realtime_factor"] = 1.0 / fast
    out["offline_realtime_factor_numpy"] = 1.0 / ref
    out["offline_us_per_step"] = fast * 1e3       # 1000 steps per simulated second
    out["offline_us_per_step_numpy"] = ref * 1e3

    def closed_loop() -> float:
        t0 = time.perf_counter()
        simulate(build("pd_fsmc", defaults("pd_fsmc")), Reference(), duration=4.0)
        return (time.perf_counter() - t0) / 4.0

    fast, ref = _both(closed_loop, repeat=1)
    out["offline_closed_loop_pd_fsmc_realtime_factor"] = 1.0 / fast
    out["offline_closed_loop_pd_fsmc_realtime_factor_numpy"] = 1.0 / ref
    _startup(out)
    out["offline_loadavg_end"] = _load()


FIRST_STEP = """
import time
t0 = time.perf_counter()
from contibot_model.dynamics import ContinuumParams, rest_state
from contibot_model.plant import Plant
p = ContinuumParams()
plant = Plant(p, rest_state(p), [0.0] * 6)
plant.advance([1.0] * 6, 0.002)
print(time.perf_counter() - t0)
"""


def _startup(out: dict) -> None:
    """Start-up: a fresh process's imports and first plant step, and the plant node's
    time to its first stepped joint state, compiled (from the cache) and numpy."""
    runs: dict[str, list[float]] = {"compiled": [], "numpy": []}
    for _ in range(3):
        for path in runs:
            env = {**os.environ, "CONTIBOT_NO_NUMBA": "1" if path == "numpy" else "0"}
            done = subprocess.run([sys.executable, "-c", FIRST_STEP], capture_output=True, text=True,
                                  env=env, timeout=300, check=True)
            runs[path].append(float(done.stdout.strip().splitlines()[-1]))
    out["plant_import_first_step_s"] = min(runs["compiled"])
    out["plant_import_first_step_numpy_s"] = min(runs["numpy"])
    node: dict[str, list[float]] = {"compiled": [], "numpy": []}
    for _ in range(2):
        for path in node:
            seconds = _node_first_state(path == "numpy")
            if seconds is not None:
                node[path].append(seconds)
    for path, values in node.items():
        key = "plant_node_first_state_s" + ("_numpy" if path == "numpy" else "")
        out[key] = min(values) if values else float("nan")


def _node_first_state(numpy_path: bool, timeout: float = 120.0) -> float | None:
    """Seconds from starting the plant node to its first joint state after a step."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState
    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("bench_kernels_startup", context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    got: list[float] = []
    node.create_subscription(JointState, "joint_states",
                             lambda m: got.append(time.perf_counter())
                             if m.header.stamp.sec or m.header.stamp.nanosec else None, 10)
    exe = ROOT / "ros2_ws" / "install" / "contibot_sim" / "lib" / "contibot_sim" / "plant"
    env = {**os.environ, "CONTIBOT_NO_NUMBA": "1" if numpy_path else "0"}
    log = tempfile.TemporaryFile()
    t0 = time.perf_counter()
    proc = subprocess.Popen([str(exe), "--ros-args", "-p", "mode:=realtime", "-p", "publish_rate:=100.0"],
                            env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        while not got and time.perf_counter() - t0 < timeout and proc.poll() is None:
            executor.spin_once(timeout_sec=0.05)
        if not got:
            log.seek(0)
            print(f"bench: the plant node sent no stepped state within {timeout:.0f} s: "
                  f"{log.read().decode(errors='replace')[-400:]}", flush=True)
            return None
        return got[0] - t0
    finally:
        proc.send_signal(2)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        log.close()
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)


def bench_batched(out: dict) -> None:
    from contibot_model import compiled
    from contibot_model.batch import BatchPlant
    from contibot_model.dynamics import ContinuumParams, rest_state
    _ready(out, "batched")
    rng = np.random.default_rng(5)
    base = ContinuumParams()
    for n in (1, 10, 100, 1000, 10000):
        params = [base.scaled(*rng.uniform(0.8, 1.2, 2)) for _ in range(n)]
        plant = BatchPlant(params, rest_state(base), np.zeros(6))
        u = rng.uniform(-2, 2, (n, 6))

        def per_plant_step() -> float:
            steps = max(20, (2_000_000 if compiled.enabled() else 20_000) // n)
            plant.reset()
            t0 = time.perf_counter()
            plant.advance(u, steps * plant.dt)
            return (time.perf_counter() - t0) / (steps * n) * 1e6

        fast, ref = _both(per_plant_step, repeat=3 if n >= 100 else 2)
        out[f"batched_us_per_plant_step_N{n}"] = fast
        out[f"batched_us_per_plant_step_N{n}_numpy"] = ref
        if n == 10000 and compiled.enabled():
            import numba
            threads = numba.get_num_threads()
            numba.set_num_threads(1)
            try:
                out["batched_us_per_plant_step_N10000_1thread"] = min(per_plant_step() for _ in range(2))
            finally:
                numba.set_num_threads(threads)
            out["batched_threads"] = {"numba_threads": threads, "layer": numba.threading_layer()}
    out["batched_loadavg_end"] = _load()


def _sweep_run(plants: int, numpy_path: bool, out_dir: Path) -> dict:
    """``python -m contibot_analysis.sweep`` as a user runs it (3 laws, 6 s, spread 0.2):
    wall and CPU seconds of the whole process and its workers."""
    import resource
    env = {**os.environ, "CONTIBOT_NO_NUMBA": "1" if numpy_path else "0"}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "contibot_analysis.sweep", "--plants", str(plants),
                           "--duration", "6", "--out", str(out_dir)], capture_output=True, text=True,
                          env=env, timeout=3600)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise RuntimeError(f"sweep failed: {done.stderr[-800:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"plants": plants, "wall_s": wall, "cpu_s": cpu, "plant_seconds_per_s": plants * 3 * 6.0 / wall}


def bench_sweep(out: dict) -> None:
    """The robustness sweep, 10000 plants x 3 laws x 6 s compiled, beside the numpy sweep
    on 40 plants (the full size would take the numpy path hours) in the same run."""
    out["sweep_loadavg_start"] = _load()
    work = Path(tempfile.mkdtemp(prefix="contibot-bench-sweep-"))
    fast = _sweep_run(10000, False, work / "compiled")
    slow = _sweep_run(40, True, work / "numpy")
    out["sweep_10000x3x6s_wall_s"] = fast["wall_s"]
    out["sweep_10000x3x6s_cpu_s"] = fast["cpu_s"]
    out["sweep_plant_seconds_per_s"] = fast["plant_seconds_per_s"]
    out["sweep_plant_seconds_per_s_numpy"] = slow["plant_seconds_per_s"]
    out["sweep_10000x3x6s_wall_s_numpy_extrapolated"] = 10000 * 3 * 6.0 / slow["plant_seconds_per_s"]
    out["sweep_runs"] = {"compiled": fast, "numpy": slow}
    out["sweep_loadavg_end"] = _load()
