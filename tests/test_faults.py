"""The fault campaign (scripts/faults.sh --quick): every node killed and restarted in a
realtime robot, and lockstep and realtime loops through lossy relays, over real node
processes on this test run's own ROS_DOMAIN_ID (conftest). The campaign makes the checks
(PASS/FAIL in its table); here: that it ran them all, passed, and left no process.
"""
import signal
import subprocess
import time
from pathlib import Path
from types import SimpleNamespace

from graph import alive, run_marked, sigterm_when, started_pids

ROOT = Path(__file__).resolve().parents[1]
FAULTS = str(ROOT / "scripts" / "faults.sh")

# Checks the quick campaign must have made (a substring of the check column each).
REQUIRED = [
    ("lockstep", "joint_states bit-identical to the clean run"),
    ("lockstep", "no lockstep timeout; the plant re-sent instead"),
    ("lockstep", "states_relay counted its losses"),
    ("lockstep", "forces_relay counted its losses"),
    ("realtime", "the loop held"),
    ("realtime", "states_relay lost what it was told to"),
    ("realtime", "forces_relay lost what it was told to"),
    ("kills", "fallback within fallback_timeout + 2 periods"),
    ("kills", "active_controller parameter is the fallback (GetParameters)"),
    ("kills", "zero force within command_timeout of the last command, and after"),
    ("kills", "the loop resumes: forces reach the plant again"),
    ("kills", "bag_cli recover OLD NEW"),
    ("kills", "recovered bag: per publisher an unbroken run"),
    ("kills", "lost tail within the last unfinished chunk"),
    ("kills", "a new recorder records into a new bag"),
    ("kills", "no fallback while no state arrives"),
    ("kills", "plant published only finite states"),
    ("kills", "the last recorder's bag is complete"),
    ("kills", "every process stopped"),
    ("kills", "every process exited 0 at SIGINT"),
    ("lockstep", "every process exited 0"),
    ("realtime", "every process exited 0"),
]


def test_an_exit_code_other_than_0_is_unclean_but_a_kill_on_purpose_is_not():
    import fault_common
    procs = SimpleNamespace(procs=[
        SimpleNamespace(label=label, returncode=code, escalated=escalated)
        for label, code, escalated in (("plant", 0, False), ("pd_controller", -9, False),
                                       ("recorder", None, False), ("controller_manager", 1, False),
                                       ("reference", -9, True), ("smc_controller", -6, False))])
    assert fault_common.unclean_exits(procs) == ["controller_manager (1)", "reference (SIGKILL after SIGINT)",
                                           "smc_controller (-6)"]


def table_rows(stdout: str) -> list[list[str]]:
    rows = []
    for line in stdout.splitlines():
        if line.startswith("| ") and not line.startswith("| phase"):
            rows.append([c.strip() for c in line.strip().strip("|").split(" | ")])
    return rows


def test_every_argument_is_checked_with_one_line():
    for args, words in ((["--rate", "5"], "--rate"), (["--drop", "x"], "--drop"),
                        (["--only", "foo"], "--only"), (["--bogus"], "--bogus"),
                        (["--delay", "0"], "--delay"), (["--rounds", "9"], "--rounds"),
                        (["--seed", "-3"], "--seed"), (["--out", FAULTS], "--out")):
        done = subprocess.run([FAULTS, *args], capture_output=True, text=True, timeout=60)
        assert done.returncode == 2, (args, done.returncode, done.stderr)
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1 and words in lines[0] and lines[0].startswith("faults.sh: "), lines
        assert done.stdout == ""
    done = subprocess.run([FAULTS, "--help"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and "--quick" in done.stdout and "--out" in done.stdout


def test_quick_campaign_passes_and_leaves_no_process(tmp_path):
    out = tmp_path / "out"
    start = time.monotonic()
    returncode, stdout, stray = run_marked([FAULTS, "--quick", "--out", str(out)], timeout=150, stop_wait=20)
    elapsed = time.monotonic() - start
    print(stdout[-6000:])
    rows = table_rows(stdout)
    failed = [r for r in rows if len(r) == 5 and r[3] == "FAIL"]
    assert returncode == 0 and not failed, failed or stdout[-3000:]
    for phase, check in REQUIRED:
        assert any(r[0] == phase and check in r[2] and r[3] == "PASS" for r in rows), (phase, check)
    pids = started_pids(stdout)
    assert len(pids) >= 20, pids          # 6 + 7 + 14 node processes
    left = [p for p in pids if alive(p)]
    assert not left, left
    assert not stray, stray
    assert (out / "faults.md").read_text().count("| PASS") == sum(r[3] == "PASS" for r in rows)
    assert (out / "bags" / "rec0-recovered" / "metadata.yaml").exists()
    print(f"quick campaign: {len(rows)} rows in {elapsed:.0f} s")


def test_sigterm_stops_every_node_it_started(tmp_path):
    def up(before: str) -> None:
        pids = started_pids(before)
        assert len(pids) == 8 and all(alive(p) for p in pids), pids
    returncode, before, rest, stray = sigterm_when(
        [FAULTS, "--quick", "--only", "kills", "--out", str(tmp_path / "out")], "graph up", 60, 30, up)
    assert returncode == 128 + signal.SIGTERM, (returncode, rest[-2000:])
    assert "interrupted by SIGTERM" in rest
    left = [p for p in started_pids(before) if alive(p)]
    assert not left, left
    assert not stray, stray
