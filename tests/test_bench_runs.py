"""The bench runs (its figures are measured by hand, not asserted: see README): a quick
section end to end, its JSON, and its argument checks."""
import json
import subprocess
import sys

from graph import ROOT

BENCH = [sys.executable, str(ROOT / "bench" / "bench.py")]


def test_a_quick_section_writes_its_figures_targets_and_machine(tmp_path):
    out = tmp_path / "bench.json"
    done = subprocess.run([*BENCH, "--only", "dynamics", "--json", str(out)], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    report = json.loads(out.read_text())
    assert report["machine"]["cpus"] >= 1 and report["figures"]["forward_dynamics_us"] > 0
    assert report["targets"]["forward_dynamics_us"]["target"] == "<= 1.5"
    assert "forward_dynamics_us" in done.stdout and "bench: wrote" in done.stdout


def test_bad_arguments_are_one_line_and_exit_2():
    for argv, word in ((["--only", "dynamics,nope"], "unknown section"), (["--graph-seconds", "0"], "--graph-seconds"),
                       (["--robots", "0"], "--robots")):
        done = subprocess.run([*BENCH, *argv], capture_output=True, text=True, timeout=120)
        assert done.returncode == 2 and word in done.stderr and done.stderr.count("\n") == 1, (argv, done.stderr)


def test_sigterm_in_the_middle_of_a_section_stops_the_bench_and_its_graph(tmp_path):
    """SIGTERM while a section runs a launched graph: the bench stops (128 + 15) within a
    bound, does not go on with the next section, and leaves no process of the graph."""
    import signal
    import time

    from graph import kill_marked, marked, marked_env, new_marker, wait_for
    marker = new_marker()
    log = tmp_path / "bench.out"
    proc = subprocess.Popen([*BENCH, "--only", "standby,graph", "--graph-seconds", "30",
                             "--json", str(tmp_path / "bench.json")],
                            stdout=open(log, "w"), stderr=subprocess.STDOUT, env=marked_env(marker))
    try:
        # the bench, launch.sh, its seven nodes and the recorder
        wait_for(lambda: len(marked(marker)) >= 10 or proc.poll() is not None, 120,
                 "the standby section's graph to be up")
        assert proc.poll() is None, log.read_text()
        proc.send_signal(signal.SIGTERM)
        t0 = time.monotonic()
        assert proc.wait(60) == 128 + signal.SIGTERM, log.read_text()
        print(f"bench stopped {time.monotonic() - t0:.1f} s after SIGTERM")
        out = log.read_text()
        assert "stopped by SIGTERM" in out and "bench: graph ..." not in out, out
        assert not (tmp_path / "bench.json").exists()
        wait_for(lambda: not marked(marker), 15, "every process the bench started to end")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        kill_marked(marker)
