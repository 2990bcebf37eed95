"""The soak (scripts/soak.sh): one minute of the realtime graph with the recorder, over
real node processes on this test run's own ROS_DOMAIN_ID (conftest); the printed figures
must be sane and no process may be left, also when the soak is stopped by SIGTERM.
"""
import re
import signal
import subprocess
from pathlib import Path
from types import SimpleNamespace

from contibot_bringup.robot_graph import node_names
from graph import alive, run_marked, sigterm_when, started_pids

ROOT = Path(__file__).resolve().parents[1]
SOAK = str(ROOT / "scripts" / "soak.sh")
NODES = ["recorder", *node_names()]     # the soak labels its processes by node name


def bag_counts(bag: Path) -> dict[str, int]:
    """Messages per topic, from the statistics of the bag's MCAP files."""
    from mcap.reader import make_reader
    counts: dict[str, int] = {}
    for f in sorted(bag.glob("*.mcap")):
        with open(f, "rb") as stream:
            summary = make_reader(stream).get_summary()
        for cid, n in summary.statistics.channel_message_counts.items():
            topic = summary.channels[cid].topic
            counts[topic] = counts.get(topic, 0) + n
    return counts


def tables(stdout: str) -> tuple[dict[str, list[str]], dict[str, str]]:
    """The summary's node table (node -> its other columns) and figure table."""
    nodes, figures = {}, {}
    for line in stdout.splitlines():
        if line.startswith("| "):
            cells = [c.strip() for c in line.strip().strip("|").split(" | ")]
            if cells[0] in ("node", "figure"):
                continue
            if len(cells) == 9:
                nodes[cells[0]] = cells[1:]
            elif len(cells) == 2:
                figures[cells[0]] = cells[1]
    return nodes, figures


def test_a_node_that_does_not_exit_0_at_sigint_fails_the_soak():
    """summary() of a run whose figures are all fine: a node's exit code other than 0 at
    the stop (a traceback in its shutdown, a SIGKILL after ignoring SIGINT) is a problem,
    so the soak exits 1 and does not say "clean"."""
    import soak as soak_tool
    figures = {"pid": 1, "rss": 1024, "fds": 10, "cpu": 0.0}
    sample = {"t": 60.0, "nodes": {k: figures for k in NODES}, "status": {}, "bag_bytes": 0}
    procs = {k: SimpleNamespace(escalated=False) for k in NODES}
    run = SimpleNamespace(samples=[{**sample, "t": 0.0}, sample], nodes=procs, died_during=[],
                          faulted=[], switches=SimpleNamespace(items=[]), args=SimpleNamespace(rate=200),
                          procs=SimpleNamespace(log=lambda proc: "", left_behind=lambda: []))
    closing = {"messages": 100, "files": 1, "lost": {}}

    def problems(**codes):
        stopped = dict(recorder_rc=0, closing=closing, left=[], codes={k: 0 for k in NODES} | codes)
        return soak_tool.summary(run, stopped)[1]
    assert problems() == []
    assert problems(controller_manager=1) == [
        "not a clean exit on SIGINT: controller_manager (1) (see their logs)"]
    procs["pd_controller"].escalated = True
    assert problems(pd_controller=-9) == [
        "not a clean exit on SIGINT: pd_controller (SIGKILL after SIGINT) (see their logs)"]


def test_every_argument_is_checked_with_one_line():
    for args, words in (([], "--minutes"), (["--minutes", "0"], "--minutes"),
                        (["--minutes", "abc"], "--minutes"), (["--minutes", "-2"], "--minutes"),
                        (["--minutes", "1", "--rate", "7"], "--rate"),
                        (["--minutes", "1", "--rate", "2.5"], "--rate"),
                        (["--minutes", "1", "--controller", "lqr"], "--controller"),
                        (["--minutes", "1", "--bogus"], "--bogus"),
                        (["--minutes", "1", "--out", SOAK], "--out")):
        done = subprocess.run([SOAK, *args], capture_output=True, text=True, timeout=60)
        assert done.returncode == 2, (args, done.returncode, done.stderr)
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1 and words in lines[0] and lines[0].startswith("soak.sh: "), lines
    done = subprocess.run([SOAK, "--help"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and "--minutes" in done.stdout and "--rate" in done.stdout


def test_one_minute_soak_figures_are_sane_and_nothing_is_left(tmp_path):
    out = tmp_path / "soak"
    returncode, stdout, stray = run_marked([SOAK, "--minutes", "1", "--out", str(out)], timeout=240)
    print(stdout[-5000:])
    assert returncode == 0, stdout[-3000:]
    assert "soak: clean" in stdout
    # start and end figures, with RSS and fds of every node
    for label in ("start (t = ", "end (t = "):
        line = next(x for x in stdout.splitlines() if label in x)
        assert "late cycles" in line and "command timeouts" in line and "recorder:" in line
    fd_lines = [x for x in stdout.splitlines() if "RSS MiB / open fds:" in x]
    assert len(fd_lines) >= 2 and all(all(f" {n} " in x for n in NODES) for x in fd_lines)
    rows, figures = tables(stdout)
    for node in NODES:
        pid, rss0, rss1, growth, fd0, fd1, cpu, code = rows[node]
        assert 10.0 < float(rss0) < 1000.0 and 10.0 < float(rss1) < 1000.0, rows[node]
        assert 3 <= int(fd0) < 1000 and 3 <= int(fd1) < 1000, rows[node]
        # growth is extrapolated from under a minute: only its sign convention and
        # consistency with the two figures are checked
        hours = (60.0 - 10.0) / 3600.0     # from the start figures (after 10 s) to the end
        assert abs(float(growth) - (float(rss1) - float(rss0)) / hours) < 0.3 * abs(float(growth)) + 20.0
        assert 0.0 <= float(cpu) <= 200.0
        assert not alive(int(pid))
    wall = float(figures["wall time"].split()[0])
    periods = int(figures["plant periods"].split()[0])
    assert 55.0 <= wall <= 80.0 and 0.95 * 200 * wall <= periods <= 1.02 * 200 * wall, (wall, periods)
    late = int(figures["late cycles"].split()[0])
    # A count of the periods, not a pass mark: how many come late depends on the machine's
    # load (9 % was seen on an idle 2-core run); the bench measures it against its target.
    assert 0 <= late <= periods, (late, periods)
    print(f"late cycles {late} of {periods} ({100 * late / periods:.1f} %)")
    assert figures["arm faults"] == "none"
    assert "lost during the run 0" in figures["recorder"]
    # Every state the plant published is in the bag (the loop's answers are a figure: on
    # this 2-core machine a realtime 200 Hz controller answered 58-64 % of the states in
    # time, and the plant applied the newest; the bench measures that against its target).
    counts = bag_counts(out / "bag")
    assert counts["/joint_states"] >= periods and counts["/clock"] >= periods, counts
    assert 0 < counts["/actuator_forces"] <= counts["/joint_states"], counts
    messages = int(re.search(r"(\d+) messages", figures["recorder"]).group(1))
    assert messages == sum(counts.values()), (messages, counts)
    assert figures["nodes died during the run"] == "none"
    assert figures["processes left after the stop"] == "none"
    assert (out / "bag" / "metadata.yaml").exists() and (out / "summary.md").exists()
    pids = started_pids(stdout)
    assert len(pids) == 8 and not [p for p in pids if alive(p)]
    assert not stray, stray


def test_sigterm_mid_soak_stops_everything_and_closes_the_bag(tmp_path):
    out = tmp_path / "soak"

    def up(before: str) -> None:
        pids = started_pids(before)
        assert len(pids) == 8 and all(alive(p) for p in pids), pids
    returncode, before, rest, stray = sigterm_when([SOAK, "--minutes", "5", "--out", str(out)],
                                                   "start (t = ", 90, 40, up)
    assert returncode == 128 + signal.SIGTERM, (returncode, rest[-2000:])
    assert "interrupted by SIGTERM" in rest
    assert not [p for p in started_pids(before) if alive(p)]
    assert not stray, stray
    # the recorder was stopped with SIGINT: its bag is complete
    assert (out / "bag" / "metadata.yaml").exists()
