"""What launch.sh tells a user about a run, from real runs: lockstep's pace as a real-time
factor, status lines while a realtime graph runs, advice that fits the run, the exit code
of a switch that was not bumpless, and temporary logs removed after a good run and kept
after a failed one."""
import re
import subprocess
from pathlib import Path

from graph import ROOT, kill_marked, marked, marked_env, new_marker, wait_for

LAUNCH = str(ROOT / "scripts" / "launch.sh")


def run_launch(tmp_path: Path, *args: str, timeout: float = 120) -> tuple[int, str, Path]:
    """launch.sh with ``args`` and without --logs, its temporary folders under
    tmp_path/tmp (TMPDIR); (exit code, output, that folder). Stops what it left."""
    tmp = tmp_path / "tmp"
    tmp.mkdir(exist_ok=True)
    marker = new_marker()
    env = {**marked_env(marker), "TMPDIR": str(tmp)}
    try:
        done = subprocess.run([LAUNCH, *args], capture_output=True, text=True, timeout=timeout,
                              env=env, start_new_session=True)
        wait_for(lambda: not marked(marker), 10, "every process of the graph to end")
    finally:
        kill_marked(marker)
    return done.returncode, done.stdout + done.stderr, tmp


def logs_folders(tmp: Path) -> list[Path]:
    return sorted(tmp.glob("contibot-logs.*"))


def test_lockstep_summary_says_its_real_time_factor_not_a_rate(tmp_path):
    code, out, _ = run_launch(tmp_path, "--mode", "lockstep", "--composed", "--controllers", "pd",
                              "--sim-duration", "2")
    assert code == 0, out
    plant = [line for line in out.splitlines() if line.startswith("  plant: ")]
    assert len(plant) == 1, out
    found = re.search(r"robot time 2\.000 s in ([\d.]+) s wall: ([\d.]+)x real time, (\d+) steps/s "
                      r"\(lockstep\), (\d+) periods", plant[0])
    assert found, plant[0]
    wall, factor, per_s, periods = (float(found.group(1)), float(found.group(2)), int(found.group(3)),
                                    int(found.group(4)))
    assert periods == 1000, plant[0]         # 2 s at lockstep's default 500 Hz
    # (wall is printed to 10 ms: the factor and steps/s agree with it within that)
    assert wall > 0 and abs(factor - 2.0 / wall) <= 2.0 * 0.005 / wall ** 2 + 0.01, plant[0]
    assert abs(per_s - periods / wall) <= periods * 0.005 / wall ** 2 + 1, plant[0]
    assert " Hz" not in plant[0], plant[0]


def test_temporary_logs_go_after_a_good_run_and_stay_named_after_a_failed_one(tmp_path):
    code, out, tmp = run_launch(tmp_path, "--mode", "lockstep", "--composed", "--controllers", "pd",
                                "--sim-duration", "0.5")
    assert code == 0 and "result: ok" in out, out
    assert "logs: removed" in out and logs_folders(tmp) == [], (logs_folders(tmp), out)
    params = tmp_path / "bad.yaml"
    params.write_text("plant:\n  ros__parameters:\n    max_force: -5.0\n")
    code, out, tmp = run_launch(tmp_path, "--params-file", str(params), "--duration", "30")
    assert code == 1, out
    kept = logs_folders(tmp)
    assert len(kept) == 1 and (kept[0] / "plant.log").is_file(), (kept, out)
    assert f"  logs: {kept[0]}" in out, out


def test_realtime_status_lines_while_it_runs_and_advice_that_fits(tmp_path):
    """A composed realtime run of 6 s at the default rate (200 Hz) with --status-interval 2:
    status lines with robot time, rate, latency and the active controller; a rate warning
    (if this machine does not carry 200 Hz) offers no --composed to a composed run."""
    code, out, _ = run_launch(tmp_path, "--composed", "--controllers", "smc", "--controller", "smc",
                              "--duration", "6", "--status-interval", "2")
    assert code in (0, 3), out          # 3: clamped or not carried on a busy machine; said why
    status = [line for line in out.splitlines() if line.startswith("launch.sh: status plant: ")]
    assert len(status) >= 2, out
    for line in status:
        assert re.search(r"t=[\d.]+ s, [\d.]+/200\.0 Hz, late cycles \d+, clamped \d+, latency p50/p99 "
                         r"[\d.]+/[\d.]+ ms, controller smc$", line), line
    times = [float(re.search(r"t=([\d.]+) s", line).group(1)) for line in status]
    assert times == sorted(times) and times[-1] > times[0], status
    for line in out.splitlines():
        if "does not carry" in line:
            assert "--composed" not in line and "--controllers" not in line, line
    assert "realtime, sim time" in out and "/200.0 Hz" in out, out


def test_a_switch_that_is_not_bumpless_ends_with_exit_3(tmp_path):
    """A hard switch (blend_time 0) from PD to SMC scheduled at robot time 0.3 s, where
    their outputs are about 37 N apart: the step is the gap, beyond the bumpless bound
    (20 N); the summary says so, exit 3, and the logs are kept."""
    params = tmp_path / "hard.yaml"
    params.write_text("controller_manager:\n  ros__parameters:\n    blend_time: 0.0\n"
                      "    scheduled_controller: smc\n    scheduled_time: 0.3\n")
    code, out, tmp = run_launch(tmp_path, "--mode", "lockstep", "--composed", "--controllers", "pd,smc",
                                "--controller", "pd", "--params-file", str(params), "--sim-duration", "1")
    switch = re.search(r"switch t=[\d.]+ s pd -> smc \(\w+\), outputs ([\d.]+) N apart, "
                       r"largest step ([\d.]+) N", out)
    assert switch and float(switch.group(2)) > 20.0, out      # what this test needs of the run
    assert code == 3, out
    assert "warning: switch t=" in out and "was not bumpless" in out and "hard switch" in out, out
    assert "result: finished with 1 warning(s)" in out, out
    kept = logs_folders(tmp)
    assert len(kept) == 1 and f"  logs: {kept[0]}" in out, out
