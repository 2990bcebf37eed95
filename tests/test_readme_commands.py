"""Every command the README shows works as written (issue 12, section 5).

The commands are the lines of the README's ```sh blocks (a trailing backslash joins the
next line; ``# ...`` is a comment); a code block must be fenced and say ``sh`` or
``text`` (output, listings), so that no command hides in an unmarked block. Each
command is in exactly one class, by the longest token prefix that matches it:

1. ``STANDALONE``: needs no running graph, so it runs here for real, from the
   repository's root after ``source scripts/env.sh`` (what the README assumes), with
   its placeholders (``BAG``, ``DIR``, ...) replaced by things this test makes in its
   own temporary folder, bounded timeouts, and this run's ROS_DOMAIN_ID (conftest).
   Besides, every script and ``python -m`` module the README shows answers ``--help``
   (exit 0, a usage line) unless ``NO_HELP`` says why not.
2. ``COVERED``: needs a running graph, or is the graph: the graph test named runs it.
   Checked here: that test exists, and its file names the program and every option
   (``--x``, ``-p name:=``) of the command (for a command without options, every word
   that is not a placeholder).
3. ``MAIN_JOBS``: the experiment, the suite itself, benchmarks and long runs: what
   covers them (tests, CI steps) is named and checked to exist.

A README command in no class fails ``test_every_readme_command_is_classified``: a new
command must be put in one.
"""
from __future__ import annotations

import ast
import os
import re
import shlex
import signal
import subprocess
from pathlib import Path

import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from contibot_bag.bag import BagWriter, bag_files
from contibot_common.conversions import joint_state_msg
from graph import ROOT, kill_marked, marked_env, new_marker, wait_for

README = ROOT / "README.md"
FENCE = re.compile(r"^```(\S*)\s*$")
OPTIONAL = re.compile(r"\[(--[^\]]*)\]")          # [--rate 0.5]: an optional part
PLACEHOLDER = re.compile(r"^[A-Z][A-Z_]*(\.\.\.)?$|\|")   # BAG, BAG..., NEW_BAG_DIR, FILE.gif|FILE.mp4


# -- the README's commands ------------------------------------------------------------

def code_blocks(text: str) -> list[tuple[int, str, list[str]]]:
    """(first line number, language, lines) of every fenced block."""
    blocks, lines, i = [], text.splitlines(), 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        j = i + 1
        while j < len(lines) and not lines[j].startswith("```"):
            j += 1
        assert j < len(lines), f"README.md:{i + 1}: a code block that is never closed"
        blocks.append((i + 1, m.group(1), lines[i + 1:j]))
        i = j + 1
    return blocks


def unfenced_code(text: str) -> list[int]:
    """Line numbers of indented (unfenced) code blocks: after a blank line, four spaces,
    and not the continuation of a list item."""
    found, inside, last = [], False, ""
    lines = text.splitlines()
    for n, line in enumerate(lines, 1):
        if FENCE.match(line) or (inside and line.startswith("```")):
            inside = not inside
            continue
        if inside:
            continue
        if line.startswith("    ") and n > 1 and not lines[n - 2].strip() and not last.startswith(("- ", "  ")):
            found.append(n)
        if line.strip():
            last = line
    return found


def readme_commands() -> list[tuple[int, str, list[str]]]:
    """(line number, text, tokens) of every command of the README's sh blocks; optional
    parts ``[--x ...]`` are kept as their content in the tokens."""
    commands = []
    for start, lang, lines in code_blocks(README.read_text()):
        if lang != "sh":
            continue
        pending, first = "", 0
        for k, line in enumerate(lines):
            if not pending:
                first = start + 1 + k
            pending += line.rstrip()
            if pending.endswith("\\"):
                pending = pending[:-1] + " "
                continue
            tokens = shlex.split(OPTIONAL.sub(r"\1", pending), comments=True)
            if tokens:
                commands.append((first, " ".join(tokens), tokens))
            pending = ""
    return commands


def matches(tokens: list[str], prefix: tuple[str, ...]) -> bool:
    return tuple(tokens[:len(prefix)]) == prefix


def classes_of(tokens: list[str]) -> list[str]:
    """The classes whose longest matching prefix is the longest of all (one, normally)."""
    best: dict[str, int] = {}
    for name, table in (("standalone", STANDALONE), ("covered", COVERED), ("main job", MAIN_JOBS)):
        lengths = [len(p) for p in table if matches(tokens, p)]
        if lengths:
            best[name] = max(lengths)
    top = max(best.values(), default=0)
    return [name for name, n in best.items() if n == top]


def entry(table: dict, tokens: list[str]):
    return table[max((p for p in table if matches(tokens, p)), key=len)]


# -- class 1: run here ------------------------------------------------------------------

AS_A_USER = 'source scripts/env.sh >/dev/null && exec "$@"'


def run(tokens: list[str], tmp: Path, timeout: float) -> subprocess.CompletedProcess:
    """A README command as a user runs it: from the root, after ``source scripts/env.sh``.
    In a session of its own and marked: whatever it started (animate.sh's python, ...) is
    gone when this returns, also when it timed out."""
    marker = new_marker()
    proc = subprocess.Popen(["bash", "-c", AS_A_USER, "bash", *tokens], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True, env=marked_env(marker))
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate(timeout=10)
        raise
    finally:
        kill_marked(marker)
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def substitute(tokens: list[str], values: dict[str, str]) -> list[str]:
    out = []
    for token in tokens:
        for key in sorted(values, key=len, reverse=True):
            token = re.sub(rf"(?<![\w.]){re.escape(key)}(?![\w])", values[key], token)
        out.append(token)
    return out


def joint_state_bag(path: Path, seconds: float = 2.0, chunk_size: int = 1024 * 1024) -> Path:
    """A bag of /joint_states at 500 Hz, moving, as the recorder writes it."""
    writer = BagWriter(path, chunk_size=chunk_size)
    writer.add_topic("/joint_states", "sensor_msgs/msg/JointState", "")
    for k in range(int(seconds * 500)):
        t = k * 0.002
        q = [0.3 + 0.01 * t, 0.3, 0.3, 0.2 * t, -0.1 * t, 0.05]
        data = serialize_message(joint_state_msg(t, q, [0.0] * 6, [0.0] * 6))
        writer.write("/joint_states", data, int(1e9 + t * 1e9), int(1e9 + t * 1e9))
    writer.close()
    return path


def run_env(tokens, tmp, probe):
    """Sourced (as written) in a shell that then uses what it set up."""
    check = ('python -c "import rclpy, contibot_common, contibot_msgs.msg" && '
             'echo "discovery=$ROS_AUTOMATIC_DISCOVERY_RANGE"')
    done = subprocess.run(["bash", "-c", f"{shlex.join(tokens)} && {check}"], cwd=ROOT, capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 0 and "discovery=LOCALHOST" in done.stdout, done.stdout + done.stderr


def run_help(tokens, tmp, probe):
    done = run(tokens, tmp, 120)
    assert done.returncode == 0 and "usage: " in done.stdout, (tokens, done.stdout, done.stderr)


def run_animate(tokens, tmp, probe):
    bag = joint_state_bag(tmp / "bag", seconds=0.4)
    for out in ("arm.gif", "arm.mp4"):
        argv = substitute(tokens, {"BAG...": str(bag), "FILE.gif|FILE.mp4": str(tmp / out)})
        done = run(argv, tmp, 300)
        assert done.returncode == 0, (argv, done.stdout, done.stderr)
        assert (tmp / out).stat().st_size > 1000, argv


def run_params_doc(tokens, tmp, probe):
    """--check: the committed config files and README tables are what the specs give."""
    done = run(tokens, tmp, 120)
    assert done.returncode == 0 and not done.stdout, (tokens, done.stdout, done.stderr)


def run_recover(tokens, tmp, probe):
    bag = joint_state_bag(tmp / "killed", seconds=2.0, chunk_size=4096)
    (bag / "metadata.yaml").unlink()                   # as a SIGKILLed recorder leaves it
    mcap = bag_files(bag)[0]
    data = mcap.read_bytes()
    mcap.write_bytes(data[:len(data) * 2 // 3])
    argv = substitute(tokens, {"BROKEN_BAG": str(bag), "NEW_BAG_DIR": str(tmp / "recovered")})
    done = run(argv, tmp, 120)
    assert done.returncode == 0, done.stdout + done.stderr
    count = int(re.search(r"^bag_cli: recovered (\d+) messages", done.stdout, re.M).group(1))
    assert 0 < count < 1000 and (tmp / "recovered" / "metadata.yaml").exists(), done.stdout


def run_bag_info(tokens, tmp, probe):
    """On a bag as the recorder writes it: ros2 bag info's fields, its topic line."""
    bag = joint_state_bag(tmp / "bag", seconds=0.4)
    done = run(substitute(tokens, {"BAG": str(bag)}), tmp, 60)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "\nMessages:          200\nTopic information: Topic: /joint_states | Type: sensor_msgs/msg/JointState | " \
        "Count: 200 | Serialization Format: cdr\n" in done.stdout, done.stdout


def run_player(tokens, tmp, probe):
    """As written (paused, looping, remapped, at twice the speed from 1 s on), then
    resumed with ``ros_cli trigger`` (the README's form for any Trigger service): the
    remapped topic carries the bag's joint states; SIGINT ends it with 0."""
    bag = joint_state_bag(tmp / "bag", seconds=2.0)
    got = probe.collect(JointState, "/replay/joint_states", qos=100)
    marker = new_marker()
    argv = substitute(tokens, {"BAG": str(bag)})
    with open(tmp / "player.log", "w") as log:
        player = subprocess.Popen(["bash", "-c", AS_A_USER, "bash", *argv],
                                  cwd=ROOT, stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
                                  env=marked_env(marker))
    try:
        wait_for(lambda: ", loop, paused" in (tmp / "player.log").read_text() or player.poll() is not None,
                 60, "the player's start line")
        assert player.poll() is None, (tmp / "player.log").read_text()
        wait_for(lambda: probe.node.count_publishers("/replay/joint_states") > 0, 30,
                 "the player's publisher of /replay/joint_states")
        assert not got                                  # paused: nothing yet
        done = run(["python", "-m", "contibot_common.ros_cli", "trigger", "/player/resume"], tmp, 60)
        assert done.returncode == 0, done.stdout + done.stderr
        wait_for(lambda: len(got) > 50, 30, "joint states on /replay/joint_states")
        first = got[0][1].header.stamp
        assert first.sec + first.nanosec * 1e-9 >= 0.99, first     # start_offset 1.0 s
        player.send_signal(signal.SIGINT)
        assert player.wait(20) == 0, (tmp / "player.log").read_text()
    finally:
        if player.poll() is None:
            player.kill()
            player.wait(10)
        stray = kill_marked(marker)
    assert not stray, stray


STANDALONE = {
    ("source", "scripts/env.sh"): run_env,
    ("./scripts/launch.sh", "--help"): run_help,
    ("./scripts/animate.sh",): run_animate,
    ("python", "-m", "contibot_bag.bag_cli", "recover"): run_recover,
    ("python", "-m", "contibot_bag.bag_cli", "info"): run_bag_info,
    ("python", "-m", "contibot_bringup.params_doc", "--check"): run_params_doc,
    ("ros2_ws/install/contibot_bag/lib/contibot_bag/player",): run_player,
}

# Scripts the README shows whose --help is not run here, and why.
NO_HELP = {
    "test.sh": "its arguments go to pytest (test.sh --help would set up and run pytest --help)",
    "build.sh": "its arguments go to colcon build (and force a build)",
}

# -- class 2: covered by a graph test ---------------------------------------------------

LAUNCH = "./scripts/launch.sh"
ROS_CLI = ("python", "-m", "contibot_common.ros_cli")
COVERED = {
    (LAUNCH, "--controller"): "tests/test_launch_graph.py::test_readme_realtime_launch_switch_and_trigger",
    (LAUNCH, "--mode", "lockstep"):
        "tests/test_custom_data_graph.py::test_launch_records_custom_data_and_compare_reads_it",
    (LAUNCH, "--robots"): "tests/test_launch_graph.py::test_launch_sh_robots_records_every_robot",
    (LAUNCH, "--composed"):
        "tests/test_determinism.py::test_composed_robot_gives_the_same_run_as_separate_processes",
    (LAUNCH, "--composed", "--controllers"):
        "tests/test_determinism.py::test_composed_robot_with_only_its_controller_gives_the_same_run",
    (*ROS_CLI, "--at-sim-time"): "tests/test_launch_graph.py::test_switch_at_a_robot_time_in_a_fast_lockstep_run",
    (LAUNCH, "--foxglove"): "tests/test_bridge_graph.py::test_launch_sh_foxglove_serves_the_graph_and_the_panel",
    ("./scripts/switch_controller.sh",):
        "tests/test_launch_graph.py::test_readme_realtime_launch_switch_and_trigger",
    ("./scripts/compare.sh",): "tests/test_custom_data_graph.py::test_launch_records_custom_data_and_compare_reads_it",
    (*ROS_CLI, "param-set"): "tests/test_params_graph.py::test_ros_cli_types_what_the_user_typed",
    (*ROS_CLI, "param-set", "/controller_manager", "scheduled_time"):
        "tests/test_control_graph.py::test_scheduled_switch_lands_on_the_state_of_its_time",
    (*ROS_CLI, "param-set", "/controller_manager", "scheduled_controller"):
        "tests/test_control_graph.py::test_scheduled_switch_lands_on_the_state_of_its_time",
    (*ROS_CLI, "param-get"): "tests/test_params_graph.py::test_ros_cli_types_what_the_user_typed",
    (*ROS_CLI, "trigger"): "tests/test_launch_graph.py::test_readme_realtime_launch_switch_and_trigger",
    (*ROS_CLI, "topic", "list"): "tests/test_ros_cli_graph.py::test_lists_name_what_the_graph_has",
    (*ROS_CLI, "node", "list"): "tests/test_ros_cli_graph.py::test_lists_name_what_the_graph_has",
    (*ROS_CLI, "service", "list"): "tests/test_ros_cli_graph.py::test_lists_name_what_the_graph_has",
    (*ROS_CLI, "param", "list"): "tests/test_ros_cli_graph.py::test_lists_name_what_the_graph_has",
    (*ROS_CLI, "topic", "echo"): "tests/test_ros_cli_graph.py::test_topic_echo_once_prints_a_joint_state",
    (*ROS_CLI, "topic", "hz"): "tests/test_ros_cli_graph.py::test_topic_hz_reports_the_publish_rate_and_ends_by_itself",
    ("./scripts/faults.sh",): "tests/test_faults.py::test_quick_campaign_passes_and_leaves_no_process",
    ("python", "-m", "contibot_analysis.frontier"):
        "ros2_ws/src/contibot_analysis/test/test_frontier.py::test_json_output_and_an_unwritable_file",
}

# -- class 3: the main job, the suite, long runs ----------------------------------------

MAIN_JOBS = {
    ("./scripts/run.sh",): (
        "the paper's experiment (minutes of CPU): started mid-run and stopped by the first, its "
        "arguments and --help by the second; the lockstep runs it is made of by the launch tests",
        ["tests/test_launch_graph.py::test_sigterm_to_run_sh_leaves_no_process",
         "tests/test_launch_graph.py::test_launch_sh_and_run_sh_check_their_arguments_first"]),
    ("./scripts/test.sh",): ("the suite itself: CI runs it on a clean clone", [".ci/run"]),
    ("./scripts/build.sh",): ("run before every test.sh (CI), run.sh, bench.sh, sweep.sh and calibrate.sh "
                              "through prepare.sh", ["scripts/prepare.sh", ".ci/run"]),
    ("./scripts/calibrate.sh",): (
        "about a minute of CPU: the test recomputes the calibration and compares it with the "
        "committed file (what --check does)",
        ["ros2_ws/src/contibot_analysis/test/test_calibrate.py::test_calibration_reproduces_the_committed_file"]),
    ("./scripts/calibrate.sh", "--rate"): (
        "a calibration for another loop (half a minute of CPU): the test runs the same calibration "
        "for the idealised loop (500 Hz without delay), and the script's refusals of a bad loop",
        ["ros2_ws/src/contibot_analysis/test/test_calibrate.py::"
         "test_calibration_for_the_idealised_loop_keeps_the_stiffness_with_its_margins",
         "ros2_ws/src/contibot_analysis/test/test_calibrate.py::"
         "test_calibrate_sh_refuses_a_bad_loop_before_it_sets_up"]),
    ("./scripts/bench.sh",): ("speed figures are measured by the bench, by hand, not by timed tests; "
                              "a quick section of it runs in the suite",
                              ["bench/bench.py",
                               "tests/test_bench_runs.py::test_a_quick_section_writes_its_figures_targets_and_machine"]),
    ("./scripts/sweep.sh",): (
        "200 plants x 3 controllers: the sweep's chunks are tested against single runs, and run.sh's "
        "study runs a sweep",
        ["ros2_ws/src/contibot_analysis/test/test_sweep.py::test_sweep_chunk_equals_single_runs"]),
    ("./scripts/soak.sh",): ("--minutes 20 is a long run: the tests run one minute of it and a SIGTERM mid-soak",
                             ["tests/test_soak.py::test_one_minute_soak_figures_are_sane_and_nothing_is_left",
                              "tests/test_soak.py::test_sigterm_mid_soak_stops_everything_and_closes_the_bag"]),
}


def source_of(ref: str) -> str:
    """The source of a ``file::test`` reference: the test and the module's code that is not
    another test (its helpers and constants); of a whole file without ``::test``. Fails
    when either is missing."""
    path, _, name = ref.partition("::")
    assert (ROOT / path).is_file(), f"{ref}: no such file"
    source = (ROOT / path).read_text()
    if not name:
        return source
    tree = ast.parse(source)
    defined = {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
    assert name in defined, f"{ref}: no such test in {path}"
    lines = source.splitlines()

    def text(node) -> str:      # with its decorators (a parametrize list names words too)
        first = min([node.lineno] + [d.lineno for d in getattr(node, "decorator_list", [])])
        return "\n".join(lines[first - 1:node.end_lineno])
    return "\n".join(text(node) for node in tree.body
                     if not (isinstance(node, ast.FunctionDef) and node.name.startswith("test_")
                             and node.name != name))


def required_words(tokens: list[str]) -> list[str]:
    """What a covering test must name: the program, its options, -p names (or, without
    options, every word that is not a placeholder)."""
    program = tokens[2] if tokens[:2] == ["python", "-m"] else Path(tokens[0]).name
    rest = tokens[3:] if tokens[:2] == ["python", "-m"] else tokens[1:]
    options = [t for t in rest if t.startswith("-") and not re.fullmatch(r"-?\d+(\.\d*)?", t)]
    names = [b.split(":=")[0] for a, b in zip(rest, rest[1:]) if a in ("-p", "-r")]
    if options:
        return [program, *[o for o in options if o not in ("-p", "-r")], *names]
    return [program, *[t for t in rest if not PLACEHOLDER.search(t)]]


# -- the tests --------------------------------------------------------------------------

def test_every_code_block_is_fenced_and_says_what_it_is():
    text = README.read_text()
    assert not unfenced_code(text), f"README.md lines {unfenced_code(text)}: fence them as ```sh or ```text"
    langs = {(n, lang) for n, lang, _ in code_blocks(text) if lang not in ("sh", "text")}
    assert not langs, f"README.md code blocks that are neither sh nor text: {sorted(langs)}"
    assert len(readme_commands()) >= 20


def test_every_readme_command_is_classified():
    unclassified = [f"README.md:{n}: {text}" for n, text, tokens in readme_commands() if not classes_of(tokens)]
    assert not unclassified, "commands in no class (put each in STANDALONE, COVERED or MAIN_JOBS):\n" + \
        "\n".join(unclassified)
    ambiguous = [(n, text, classes_of(tokens)) for n, text, tokens in readme_commands()
                 if len(classes_of(tokens)) > 1]
    assert not ambiguous, ambiguous


def test_every_covering_test_exists_and_runs_the_command():
    for n, text, tokens in readme_commands():
        if classes_of(tokens) != ["covered"]:
            continue
        ref = entry(COVERED, tokens)
        source = source_of(ref)
        missing = [w for w in required_words(tokens) if w not in source]
        assert not missing, f"README.md:{n}: {text}\n{ref} does not name {missing}"


def test_every_main_job_names_what_covers_it():
    for n, text, tokens in readme_commands():
        if classes_of(tokens) == ["main job"]:
            why, refs = entry(MAIN_JOBS, tokens)
            assert why and refs, text
            for ref in refs:
                source_of(ref)


def standalone_commands() -> list:
    return [pytest.param(tokens, id=f"line{n}") for n, _, tokens in readme_commands()
            if classes_of(tokens) == ["standalone"]]


@pytest.mark.parametrize("tokens", standalone_commands())
def test_standalone_command_works_as_written(tokens, tmp_path, probe):
    entry(STANDALONE, tokens)(tokens, tmp_path, probe)


def scripts_shown() -> list[str]:
    names = {Path(tokens[0]).name for _, _, tokens in readme_commands() if tokens[0].startswith("./scripts/")}
    return sorted(names - set(NO_HELP))


@pytest.mark.parametrize("script", scripts_shown())
def test_every_script_shown_answers_help(script, tmp_path):
    run_help([f"./scripts/{script}", "--help"], tmp_path, None)


def modules_shown() -> list[str]:
    return sorted({tokens[2] for _, _, tokens in readme_commands() if tokens[:2] == ["python", "-m"]})


@pytest.mark.parametrize("module", modules_shown())
def test_every_module_shown_answers_help(module, tmp_path):
    run_help(["python", "-m", module, "--help"], tmp_path, None)
