"""The graph cannot hang and leaves nothing behind: lockstep start in any order under
load, launch.sh supervision, SIGTERM to launch.sh and run.sh."""
import os
import random
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

from contibot_bringup.robot_graph import nodes
from graph import ROOT, Processes, kill_marked, marked, marked_env, new_marker, wait_for

HOG = "import time\nend = time.monotonic() + {seconds}\nwhile time.monotonic() < end: pass\n"
NODES = [(node.package, node.executable) for node in nodes()]


class Hogs:
    """Every core kept busy by bounded busy loops (they end by themselves)."""

    def __init__(self, seconds: float) -> None:
        self.procs = [subprocess.Popen([sys.executable, "-c", HOG.format(seconds=seconds)])
                      for _ in range(os.cpu_count() or 2)]

    def stop(self) -> None:
        for p in self.procs:
            p.kill()
            p.wait()


def test_lockstep_starts_in_any_order_with_every_core_busy(tmp_path):
    """20 lockstep graphs, nodes started in a shuffled order with random delays 0-2 s,
    with every core busy: each reaches its end time, without a lockstep timeout."""
    rng = random.Random(20261214)
    hogs = Hogs(seconds=600)
    end_time = 0.3
    finals: set[str] = set()
    try:
        for run in range(20):
            order = NODES[:]
            rng.shuffle(order)
            delays = sorted(rng.uniform(0.0, 2.0) for _ in order)
            procs = Processes(tmp_path / f"run{run}", echo=lambda _: None)
            t0 = time.monotonic()
            try:
                for (pkg, exe), delay in zip(order, delays):
                    time.sleep(max(0.0, t0 + delay - time.monotonic()))
                    params = {"mode": "lockstep", "end_time": end_time} if exe == "plant" else {}
                    procs.start(pkg, exe, params)
                plant = next(p for p in procs.procs if p.label == "plant")
                try:
                    code = plant.wait(90)
                except subprocess.TimeoutExpired:
                    raise AssertionError(f"run {run} (order {[e for _, e in order]}): the plant did "
                                         f"not reach t={end_time} s within 90 s; its log:\n"
                                         + procs.log(plant)[-2000:])
                log = procs.log(plant)
                assert code == 0, log[-2000:]
                end = re.search(r"end_time \S+ s reached: stopping; .*lockstep timeouts (\d+), "
                                r"lockstep resends (\d+).*final (q=.*)$", log, re.M)
                assert end, log[-2000:]
                assert end.group(1) == "0", (run, end.group(0))
                finals.add(end.group(3))
                # Every run ends in the same state, bit for bit (repr of the floats).
                assert len(finals) == 1, finals
                print(f"run {run}: {time.monotonic() - t0:.1f} s, order {[e for _, e in order]}, "
                      f"re-sent {end.group(2)}")
            finally:
                left = procs.close()
            assert not left, left
    finally:
        hogs.stop()


def launch(tmp_path: Path, marker: str, *args: str) -> subprocess.Popen:
    return subprocess.Popen([str(ROOT / "scripts" / "launch.sh"), "--logs", str(tmp_path / "logs"), *args],
                            stdout=open(tmp_path / "launch.out", "w"), stderr=subprocess.STDOUT,
                            env=marked_env(marker), start_new_session=True)


def output(tmp_path: Path) -> str:
    return (tmp_path / "launch.out").read_text()


def test_sigterm_to_launch_sh_leaves_no_process(tmp_path):
    marker = new_marker()
    # SMC: it holds realtime's delay on a busy machine, where PD can leave the range (a fault).
    proc = launch(tmp_path, marker, "--controller", "smc", "--mode", "realtime", "--rate", "200",
                  "--record", str(tmp_path / "bag"))
    try:
        wait_for(lambda: "launch.sh: ready" in output(tmp_path) or proc.poll() is not None, 90,
                 "launch.sh: ready")
        assert proc.poll() is None, output(tmp_path)
        time.sleep(1.0)
        proc.send_signal(signal.SIGTERM)         # to launch.sh alone, as `timeout` does
        wait_for(lambda: not marked(marker), 10, "every process of the graph to end")
        assert proc.wait(1) == 128 + signal.SIGTERM
        out = output(tmp_path)
        assert "summary (stopped by SIGTERM)" in out and "recorder: " in out, out
        assert "lost none" in out, out
    finally:
        kill_marked(marker)


def test_sigterm_to_run_sh_leaves_no_process(tmp_path):
    marker = new_marker()
    proc = subprocess.Popen([str(ROOT / "scripts" / "run.sh"), "--sim-duration", "3"],
                            stdout=open(tmp_path / "run.out", "w"), stderr=subprocess.STDOUT,
                            env=marked_env(marker), start_new_session=True)
    try:
        # Mid-run: the first launch's plant is up (run.sh composes each run's robot: the
        # plant runs in the robot process).
        def plant_up():
            for pid in marked(marker):
                try:
                    if re.search(rb"/(plant|robot)\x00", Path(f"/proc/{pid}/cmdline").read_bytes()):
                        return True
                except OSError:
                    pass
            return proc.poll() is not None
        wait_for(plant_up, 120, "run.sh's first plant")
        assert proc.poll() is None, (tmp_path / "run.out").read_text()
        time.sleep(2.0)
        proc.send_signal(signal.SIGTERM)         # to run.sh alone
        wait_for(lambda: not marked(marker), 10, "every process run.sh started to end")
        assert proc.wait(1) == 128 + signal.SIGTERM
    finally:
        kill_marked(marker)
        named = re.search(r"run.sh: results go to (\S+)", (tmp_path / "run.out").read_text())
        if named and Path(named.group(1)).parent == ROOT / "results":   # the interrupted run's
            subprocess.run(["rm", "-rf", named.group(1)], check=False)


def test_launch_sh_reports_a_killed_node_and_fails(tmp_path):
    marker = new_marker()
    # Lockstep: in realtime a busy machine can delay PD's forces until the arm leaves its
    # range, and the run then fails on that plant fault before the node is killed.
    proc = launch(tmp_path, marker, "--mode", "lockstep", "--rate", "200")
    try:
        wait_for(lambda: "launch.sh: ready" in output(tmp_path) or proc.poll() is not None, 90,
                 "launch.sh: ready")
        assert proc.poll() is None, output(tmp_path)
        # A switch right after ready is accepted (every controller is up by then).
        done = subprocess.run([sys.executable, "-m", "contibot_common.ros_cli", "param-set",
                               "/controller_manager", "active_controller", "pd"],
                              capture_output=True, text=True, timeout=60)
        assert done.returncode == 0, done.stdout + done.stderr
        time.sleep(1.0)          # the 0.05 s blend of the switch ends and is announced
        nodes = dict(line.split("\t")[:2] for line in (tmp_path / "logs" / "nodes.tsv").read_text().splitlines())
        os.kill(int(nodes["reference"]), signal.SIGKILL)
        assert proc.wait(30) == 1
        out = output(tmp_path)
        assert "node reference exited with code -9" in out, out
        assert "result: FAILED" in out and "switch t=" in out, out
        wait_for(lambda: not marked(marker), 10, "every process of the graph to end")
    finally:
        kill_marked(marker)


def test_launch_sh_reports_a_plant_that_fails_at_start(tmp_path):
    marker = new_marker()
    params = tmp_path / "bad.yaml"
    params.write_text("plant:\n  ros__parameters:\n    max_force: -5.0\n")
    proc = launch(tmp_path, marker, "--params-file", str(params), "--duration", "30")
    try:
        assert proc.wait(60) == 1
        out = output(tmp_path)
        assert "node plant exited with code 2" in out and "max_force" in out, out
        wait_for(lambda: not marked(marker), 10, "every process of the graph to end")
    finally:
        kill_marked(marker)


def test_launch_sh_and_run_sh_check_their_arguments_first(tmp_path):
    cases = [(["launch.sh", "--rate", "0"], "--rate"), (["launch.sh", "--record"], "--record"),
             (["launch.sh", "--robots", "0"], "--robots"), (["launch.sh", "--mode", "fast"], "--mode"),
             (["launch.sh", "--duration", "abc"], "--duration"), (["launch.sh", "--bogus"], "--bogus"),
             (["launch.sh", "--controllers", "pd,lqr"], "--controllers"),
             (["launch.sh", "--controllers", "pd,pd"], "--controllers"),
             (["launch.sh", "--controllers", "pd", "--controller", "smc"], "--controllers"),
             (["run.sh", "--sim-duration", "abc"], "--sim-duration"), (["run.sh", "--help2"], "--help2")]
    results = ROOT / "results"
    before = set(results.iterdir()) if results.exists() else set()
    for argv, word in cases:
        done = subprocess.run([str(ROOT / "scripts" / argv[0]), *argv[1:]], capture_output=True,
                              text=True, timeout=120, cwd=tmp_path)
        assert done.returncode == 2, (argv, done.stdout, done.stderr)
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1 and word in lines[0], (argv, done.stderr)
    assert (set(results.iterdir()) if results.exists() else set()) == before   # nothing started
    done = subprocess.run([str(ROOT / "scripts" / "run.sh"), "--help"], capture_output=True, text=True, timeout=30)
    assert done.returncode == 0 and "usage: run.sh" in done.stdout


def readme_cli(*argv: str) -> subprocess.CompletedProcess:
    """A README command against the running graph: a script of scripts/, or ros_cli."""
    cmd = ([str(ROOT / "scripts" / argv[0]), *argv[1:]] if argv[0].endswith(".sh")
           else [sys.executable, "-m", "contibot_common.ros_cli", *argv])
    return subprocess.run(cmd, capture_output=True, text=True, timeout=60)


def test_readme_realtime_launch_switch_and_trigger(tmp_path):
    """The README's realtime launch, as written, and the commands it shows against a
    running graph: ./scripts/switch_controller.sh smc, ros_cli param-get
    /controller_manager active_controller, ros_cli trigger /plant/pause and /plant/resume.
    The launch ends by itself after --duration and exits 0."""
    marker = new_marker()
    proc = launch(tmp_path, marker, "--controller", "smc", "--mode", "realtime", "--rate", "200",
                  "--duration", "30")
    try:
        wait_for(lambda: "launch.sh: ready" in output(tmp_path) or proc.poll() is not None, 90,
                 "launch.sh: ready")
        assert proc.poll() is None, output(tmp_path)
        done = readme_cli("switch_controller.sh", "ctc")
        assert done.returncode == 0, done.stdout + done.stderr
        done = readme_cli("param-get", "/controller_manager", "active_controller")
        # ctc, unless a starved machine delayed ctc's answers past the fallback timeout and
        # the manager fell back to smc (its specified behaviour, checked in the summary below)
        assert done.returncode == 0 and done.stdout.strip() in ("ctc", "smc"), done.stdout + done.stderr
        fell_back = done.stdout.strip() != "ctc"
        done = readme_cli("switch_controller.sh", "smc")
        assert done.returncode == 0, done.stdout + done.stderr
        for service in ("/plant/pause", "/plant/resume"):
            done = readme_cli("trigger", service)
            assert done.returncode == 0, (service, done.stdout + done.stderr)
        # 0, or 3 (finished with warnings) when a machine that does not carry 200 Hz made a
        # switch's step or the clamping exceed launch.sh's bounds: said in the summary.
        code = proc.wait(90)
        out = output(tmp_path)
        assert code == 0 or (code == 3 and "  warning: " in out), out
        assert "switch t=" in out and "smc -> ctc (parameter)" in out and "result: FAILED" not in out, out
        assert not fell_back or "ctc -> smc (fallback)" in out, out
        wait_for(lambda: not marked(marker), 10, "every process of the graph to end")
    finally:
        kill_marked(marker)


def test_launch_sh_robots_records_every_robot(tmp_path):
    """launch.sh --robots K --composed --rate R --duration D --record BAG (the README's fleet,
    with two robots for a few seconds): each robot's topics under /robotk in one bag; exit 0.
    As 15 processes, realtime SMC at 200 Hz can leave the range on two cores (p99 86 ms)."""
    from contibot_bag.bag import iter_records
    marker = new_marker()
    bag = tmp_path / "fleet"
    proc = launch(tmp_path, marker, "--robots", "2", "--composed", "--controller", "smc", "--rate", "200",
                  "--duration", "8", "--record", str(bag))
    try:
        code = proc.wait(150)     # 3: finished, with warnings (clamping on a busy machine)
        assert code == 0 or (code == 3 and "  warning: " in output(tmp_path)), output(tmp_path)
        topics = {channel.topic for _, channel, _ in iter_records(bag)}
        assert {"/robot1/joint_states", "/robot2/joint_states", "/robot1/actuator_forces",
                "/robot2/actuator_forces"} <= topics, sorted(topics)
        wait_for(lambda: not marked(marker), 10, "every process of the graph to end")
    finally:
        kill_marked(marker)


def test_switch_at_a_robot_time_in_a_fast_lockstep_run(tmp_path):
    """ros_cli --at-sim-time T param-set /controller_manager active_controller X, with every
    core busy: the manager keeps the time, and the switch lands on the state of T exactly,
    however fast or loaded lockstep runs. A lockstep robot can pass T before a command
    started after it is up gets there (it then says the robot's time and schedules
    nothing): started first, the command waits for the manager, which is up before time
    starts, and T leaves seconds of wall time for the service's discovery under load."""
    marker = new_marker()
    hogs = Hogs(seconds=180)
    cli = subprocess.Popen([sys.executable, "-m", "contibot_common.ros_cli", "--timeout", "120",
                            "--at-sim-time", "10", "param-set", "/controller_manager",
                            "active_controller", "smc"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                           text=True)
    proc = launch(tmp_path, marker, "--mode", "lockstep", "--composed", "--controllers", "pd,smc",
                  "--controller", "pd", "--sim-duration", "14")
    try:
        said = cli.communicate(timeout=150)[0]
        assert cli.returncode == 0, said
        assert "Scheduled: /controller_manager switches to smc" in said, said
        assert proc.wait(120) in (0, 3), output(tmp_path)      # 3: a hard switch's step, said
        out = output(tmp_path)
        switch = [line for line in out.splitlines() if "switch t=" in line]
        assert len(switch) == 1 and "pd -> smc (scheduled)" in switch[0], out
        assert "switch t=10.000 s" in switch[0], switch
        wait_for(lambda: not marked(marker), 10, "every process of the graph to end")
    finally:
        hogs.stop()
        if cli.poll() is None:
            cli.kill()
            cli.wait(10)
        kill_marked(marker)


def test_at_sim_time_checks_its_value_and_bounds_its_wait():
    cli = [sys.executable, "-m", "contibot_common.ros_cli"]
    done = subprocess.run([*cli, "--at-sim-time", "nan", "trigger", "/plant/pause"],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and "--at-sim-time must be" in done.stderr, done.stderr
    # No graph on this domain: a command finds its service first and says when there is none;
    # one that needs no service waits for the clock, then says what it waited for.
    done = subprocess.run([*cli, "--timeout", "1", "--at-sim-time", "1", "param-get", "/nobody", "x"],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 1 and "service /nobody/get_parameters is not available" in done.stderr, done.stderr
    done = subprocess.run([*cli, "--timeout", "1", "--at-sim-time", "1", "wait-subscribed", "/nobody=0"],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 1 and "waited 1.0 s for /clock to reach 1.0 s: no /clock message" in done.stderr, \
        done.stderr


def test_a_node_that_cannot_start_ends_the_launch_with_one_line_and_nothing_left(tmp_path):
    """contibot_control's executables shadowed by a prefix whose ``reference`` cannot be
    run: the launcher says "cannot start a node" with the reason, stops what it had
    started (the plant), prints its summary and exits 1, without a traceback."""
    fake = tmp_path / "prefix"
    index = fake / "share" / "ament_index" / "resource_index" / "packages"
    index.mkdir(parents=True)
    (index / "contibot_control").write_text("")
    (fake / "lib" / "contibot_control").mkdir(parents=True)
    (fake / "lib" / "contibot_control" / "reference").write_text("not a program\n")   # not executable
    env = dict(os.environ, AMENT_PREFIX_PATH=f"{fake}{os.pathsep}{os.environ['AMENT_PREFIX_PATH']}")
    marker = new_marker()
    try:
        done = subprocess.run([sys.executable, "-m", "contibot_bringup.launcher", "--mode", "lockstep",
                               "--sim-duration", "1", "--logs", str(tmp_path / "logs")],
                              env=marked_env(marker, env), capture_output=True, text=True, timeout=120)
        out = done.stdout + done.stderr
        assert done.returncode == 1, out
        assert re.search(r"cannot start a node: \[Errno 13\] Permission denied: '.*reference'", out), out
        assert "launch.sh: summary" in out and "Traceback" not in out, out
        assert not marked(marker), marked(marker)          # the plant it had started is gone
    finally:
        kill_marked(marker)
