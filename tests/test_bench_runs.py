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
