"""ros_cli's ros2 verbs against real nodes: topic list/echo/hz, node list, param list,
service list, and bag_cli info on a bag the recorder wrote.

One graph for the module: the plant in realtime at 50 Hz and the reference node, started
as processes over DDS on this run's ROS_DOMAIN_ID, stopped at the end, pass or fail. Each
ros_cli is a process of its own, as a user runs it; the ones that only read the graph run
side by side.
"""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from datetime import datetime, timezone

import pytest
import yaml
from rcl_interfaces.srv import ListParameters
from sensor_msgs.msg import JointState

from contibot_model.joints import JOINT_NAMES
from graph import Probe, Processes, wait_for

RATE = 50.0          # the plant's publish rate [Hz]
ROS_CLI = [sys.executable, "-m", "contibot_common.ros_cli"]
BAG_CLI = [sys.executable, "-m", "contibot_bag.bag_cli"]


def run(argv: list[str], timeout: float = 60.0, **env: str) -> subprocess.CompletedProcess:
    return subprocess.run(argv, env={**os.environ, **env}, capture_output=True, text=True, timeout=timeout)


def ros_cli(*args: str) -> subprocess.CompletedProcess:
    return run([*ROS_CLI, *args])


def run_all(commands: list[tuple[str, ...]]) -> dict[tuple[str, ...], subprocess.CompletedProcess]:
    with ThreadPoolExecutor(2) as pool:
        return dict(zip(commands, pool.map(lambda a: ros_cli(*a), commands)))


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    """The plant (realtime, 50 Hz) and the reference node, discovered by a probe."""
    tmp = tmp_path_factory.mktemp("ros_cli")
    procs = Processes(tmp)
    probe = Probe("cli_probe")
    try:
        procs.start("contibot_sim", "plant", {"publish_rate": RATE, "realtime_priority": 0})
        procs.start("contibot_control", "reference")
        wait_for(lambda: probe.node.count_publishers("/joint_states") and probe.node.count_publishers("/reference"),
                 60, "the plant's and the reference's publishers")
        yield procs, probe, tmp
    finally:
        probe.close()
        left = procs.close()
        assert not left, left


def test_help_shows_the_whole_description():
    done = run([*ROS_CLI, "--help"])
    assert done.returncode == 0, done.stderr
    text = " ".join(done.stdout.split())
    assert ("Small command-line clients for a running graph (what `ros2 param set` and `ros2 service call` do, "
            "and the ros2 CLI's first verbs, without the ros2 CLI).") in text, done.stdout
    assert "python -m contibot_common.ros_cli topic echo /joint_states --once\n" in done.stdout   # as laid out
    for verb in ("param-set", "param-get", "trigger", "wait-subscribed", "topic", "node", "param", "service"):
        assert re.search(rf"^    {verb} ", done.stdout, re.M), verb
    assert "python -m contibot_bag.bag_cli info BAG" in text


def test_lists_name_what_the_graph_has(graph):
    procs, probe, tmp = graph
    lists = [("topic", "list"), ("topic", "list", "-t"), ("node", "list"), ("service", "list"),
             ("service", "list", "-t"), ("param", "list", "/plant"), ("param", "list")]
    # --timeout 30: a list waits for discovery up to it (an empty graph: half of it), and
    # discovery takes seconds on a busy machine
    ran = run_all([("--timeout", "30", *args) for args in lists])
    done = {args: ran[("--timeout", "30", *args)] for args in lists}
    for args, r in done.items():
        assert r.returncode == 0 and not r.stderr, (args, r.stdout, r.stderr)
    out = {args: done[args].stdout.splitlines() for args in lists}
    # topic list [-t]: one name a line, sorted, [its type] with -t; ros_cli's own hidden node adds nothing
    topics = out[("topic", "list")]
    assert topics == sorted(topics) and {"/joint_states", "/reference", "/clock", "/status"} <= set(topics), topics
    assert "/joint_states [sensor_msgs/msg/JointState]" in out[("topic", "list", "-t")]
    assert "/reference [contibot_msgs/msg/Reference]" in out[("topic", "list", "-t")]
    assert len(out[("topic", "list", "-t")]) == len(topics)
    # node list: full names, sorted, not ros_cli's own
    nodes = out[("node", "list")]
    assert {"/plant", "/reference", "/cli_probe"} <= set(nodes) and nodes == sorted(nodes), nodes
    assert not [n for n in nodes if "ros_cli" in n], nodes
    # service list [-t]
    services = out[("service", "list")]
    assert {"/plant/resume", "/plant/pause", "/plant/list_parameters", "/reference/set_parameters"} <= set(services)
    assert not [s for s in services if "ros_cli" in s], services
    assert "/plant/resume [std_srvs/srv/Trigger]" in out[("service", "list", "-t")]
    # param list /plant: the names ListParameters gives, sorted, indented (ros2 param list /plant)
    listed = probe.call(ListParameters, "/plant/list_parameters", ListParameters.Request()).result.names
    assert out[("param", "list", "/plant")] == [f"  {n}" for n in sorted(listed)]
    assert "  publish_rate" in out[("param", "list", "/plant")]
    # param list: every node's, each under its name
    every = out[("param", "list")]
    plant = every.index("/plant:")
    assert every[plant + 1:plant + 1 + len(listed)] == out[("param", "list", "/plant")], every
    assert "/reference:" in every and "  amplitude" in every, every


def test_topic_echo_once_prints_a_joint_state(graph):
    done = ros_cli("topic", "echo", "/joint_states", "--once")
    assert done.returncode == 0, done.stderr
    assert done.stdout.endswith("\n---\n") and done.stdout.count("---") == 1, done.stdout
    msg = yaml.safe_load(done.stdout.rsplit("---", 1)[0])
    assert list(msg) == ["header", "name", "position", "velocity", "effort"]     # message order
    assert msg["name"] == list(JOINT_NAMES) and len(msg["position"]) == len(msg["velocity"]) == 6, msg
    assert set(msg["header"]) == {"stamp", "frame_id"} and set(msg["header"]["stamp"]) == {"sec", "nanosec"}
    assert "name:\n- s1\n- s2\n- s3\n- theta1\n" in done.stdout       # block style, as ros2 topic echo
    # relative names are the node's namespace's, as in ros2
    again = ros_cli("topic", "echo", "joint_states", "--once", "--timeout", "20")
    assert again.returncode == 0 and yaml.safe_load(again.stdout.rsplit("---", 1)[0])["name"] == list(JOINT_NAMES)


REPORT = re.compile(r"^average rate: (\d+\.\d{3})\n\tmin: (\d+\.\d{3})s max: (\d+\.\d{3})s "
                    r"std dev: (\d+\.\d{5})s window: (\d+)$", re.M)


def test_topic_hz_reports_the_publish_rate_and_ends_by_itself(graph):
    done = ros_cli("topic", "hz", "/joint_states", "--window", "40", "--count", "3")
    assert done.returncode == 0, done.stderr
    reports = REPORT.findall(done.stdout)
    assert len(reports) == 3 and len(done.stdout.splitlines()) == 6, done.stdout
    for rate, low, high, std_dev, window in reports:
        assert 0.7 * RATE < float(rate) < 1.3 * RATE, done.stdout
        # (min and max are printed to the millisecond, as ros2 topic hz prints them)
        assert float(low) - 5e-4 <= 1 / float(rate) <= float(high) + 5e-4, done.stdout
        assert 0 < int(window) <= 40
    assert int(reports[-1][4]) == 40, done.stdout     # a full window after three seconds at 50 Hz
    print(done.stdout)


def test_ctrl_c_ends_a_wait_for_a_service_at_once_with_exit_130():
    """A command waiting (up to --timeout) for a service that is not there: Ctrl-C ends it
    at once, as an interrupted command (130), not when the timeout runs out."""
    proc = subprocess.Popen([sys.executable, "-m", "contibot_common.ros_cli", "--timeout", "60", "param-get",
                             "/nobody_here", "x"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(3.0)                  # imported, initialised, waiting for the service
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(signal.SIGINT)
        t = time.monotonic()
        out, err = proc.communicate(timeout=10)
        assert proc.returncode == 130 and time.monotonic() - t < 5.0, (proc.returncode, err)
        assert "Traceback" not in err, err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)


def test_ctrl_c_ends_hz_and_echo_with_exit_0(graph):
    procs, probe, tmp = graph
    for args, shown in ((["topic", "hz", "/joint_states"], "average rate: "),
                        (["topic", "echo", "/joint_states"], "---\n")):
        out = tmp / f"{args[1]}.out"
        with open(out, "w") as stdout:
            proc = subprocess.Popen([*ROS_CLI, *args], stdout=stdout, stderr=subprocess.PIPE, text=True)
        try:
            wait_for(lambda: shown in out.read_text() or proc.poll() is not None, 30, f"ros_cli {args} output")
            assert proc.poll() is None, out.read_text()
            proc.send_signal(signal.SIGINT)
            assert proc.wait(20) == 0, (args, proc.stderr.read())
            assert "Traceback" not in proc.stderr.read()
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait(10)
            proc.stderr.close()


def test_bad_input_is_one_line_and_its_exit_code(graph, tmp_path):
    procs, probe, tmp = graph
    probe.node.create_publisher(JointState, "/silent", 10)        # a publisher that never publishes
    wait_for(lambda: probe.node.count_publishers("/silent"), 10, "the probe's /silent publisher")
    # --timeout 6 where the answer needs the graph: discovery alone can take 3 s here
    cases = {   # arguments -> (exit code, the line)
        ("--timeout", "6", "topic", "echo", "/no_such_topic", "--once"):
            (1, r"ros_cli: topic /no_such_topic did not appear within 6\.0 s \(topics: .*/joint_states.*\)"),
        ("topic", "hz", "/no_such_topic", "--timeout", "6"):
            (1, r"ros_cli: topic /no_such_topic did not appear within 6\.0 s .*"),
        ("--timeout", "6", "topic", "echo", "/actuator_forces"):
            (1, r"ros_cli: topic /actuator_forces has 1 subscriber\(s\) but no publisher after 6\.0 s"),
        ("--timeout", "6", "topic", "echo", "/silent", "--once"): (1, r"ros_cli: no message on /silent within 6\.0 s"),
        ("--timeout", "2", "param", "list", "/no_such_node"):
            (1, r"ros_cli: node /no_such_node not found: no answer from /no_such_node/list_parameters within "
                r"2\.0 s \(ros_cli node list shows the nodes\)"),
        ("topic", "hz", "/joint_states", "--window", "0"):
            (2, r"ros_cli: --window must be a whole number of at least 1, got 0"),
        ("topic", "hz", "/joint_states", "--count", "-1"):
            (2, r"ros_cli: --count must be a whole number of at least 1, got -1"),
        ("topic", "echo", "no such topic"):
            (2, r"ros_cli: 'no such topic' is not a topic name \(topic name 'no such topic' is invalid: topic name "
                r"must not contain characters other than alphanumerics, '_', '~', '\{', or '\}'\)"),
    }
    done = run_all(list(cases))
    problems = []
    for args, (code, line) in cases.items():
        r = done[args]
        if (r.returncode, r.stdout) != (code, "") or len(r.stderr.splitlines()) != 1 \
                or not re.fullmatch(line, r.stderr.strip()):
            problems.append(f"{args}: exit {r.returncode}, stdout {r.stdout!r}, stderr {r.stderr!r}")
        print(r.stderr.strip())
    for path, line in ((tmp_path / "no_such_bag", f"bag_cli: {tmp_path / 'no_such_bag'}: no such bag"),
                       (tmp_path / "empty.mcap", f"bag_cli: {tmp_path / 'empty.mcap'}: empty file")):
        if path.suffix:
            path.write_bytes(b"")
        r = run([*BAG_CLI, "info", str(path)])
        if (r.returncode, r.stdout, r.stderr.strip()) != (1, "", line):
            problems.append(f"bag_cli info {path}: exit {r.returncode}, stdout {r.stdout!r}, stderr {r.stderr!r}")
    assert not problems, "\n".join(problems)


def test_bag_info_of_a_recorded_bag(graph):
    """What the recorder wrote, as ros2 bag info prints it: every field from metadata.yaml
    and the files, times in the local time zone (UTC here)."""
    procs, probe, tmp = graph
    bag = tmp / "recorded"
    rec = procs.start("contibot_bag", "recorder", {
        "output": str(bag), "topics": ["/joint_states", "/status"],
        # a YAML string holding the JSON text (as launch.sh passes it): -p reads YAML
        "custom_data": json.dumps(json.dumps({"controller": "none", "case": "ros_cli"}))})
    probe.wait_recording(["/joint_states", "/status"])
    time.sleep(1.5)
    assert procs.stop(rec) == 0, procs.log(rec)
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    done = run([*BAG_CLI, "info", str(bag)], TZ="UTC")
    assert done.returncode == 0, done.stderr
    print(done.stdout)

    def utc(ns: int) -> str:
        t = datetime.fromtimestamp(ns // 10**9, timezone.utc)
        return f"{t:%b} {t.day:2d} {t:%Y %H:%M:%S}.{ns % 10**9:09d} ({ns // 10**9}.{ns % 10**9:09d})"
    start = meta["starting_time"]["nanoseconds_since_epoch"]
    duration = meta["duration"]["nanoseconds"]
    size = sum((bag / f).stat().st_size for f in meta["relative_file_paths"])
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    assert counts["/joint_states"] > 0.5 * RATE and counts["/status"] >= 1, counts
    types = {"/joint_states": "sensor_msgs/msg/JointState", "/status": "contibot_msgs/msg/PlantStatus"}
    topic_rows = [f"Topic: {name} | Type: {types[name]} | Count: {n} | Serialization Format: cdr"
                  for name, n in counts.items()]                         # in metadata.yaml's order
    assert meta["custom_data"] == {"controller": "none", "case": "ros_cli"}
    custom_rows = [f"{key}: {value}" for key, value in meta["custom_data"].items()]
    expected = ["",
                f"Files:             {meta['relative_file_paths'][0]}",
                f"Bag size:          {size / 1024:.1f} KiB",
                "Storage id:        mcap",
                "ROS Distro:        jazzy",
                f"Duration:          {duration // 10**9}.{duration % 10**9:09d}s",
                f"Start:             {utc(start)}",
                f"End:               {utc(start + duration)}",
                f"Messages:          {meta['message_count']}",
                f"Topic information: {topic_rows[0]}",
                f"                   {topic_rows[1]}",
                "Service:           0",
                "Service information: ",
                f"Custom data:       {custom_rows[0]}",
                f"                   {custom_rows[1]}"]
    assert done.stdout.split("\n")[:-1] == expected and done.stdout.endswith("\n"), done.stdout
