"""Bad bags, tried systematically: 200 seeded corruptions of one real split bag.

The bag is written by the recorder's writer (BagWriter: real MCAP, zstd chunks, split
into several files, metadata.yaml). Each corruption is fed to the comparison, the
player's start-up (its bag opening) and ``bag_cli recover``:

- compare and player: one line on stderr and a non-zero exit, never a traceback or a hang;
- recover: succeeds whenever something is recoverable, and then keeps every message of
  every intact chunk (and nothing that was not in the bag); else one line and exit 1.

The 200 cases go through one subprocess per tool that calls the tool's main(argv) in
process, case after case, under a per-case alarm, with fds 1 and 2 captured (the run
of this file as a script, below). A few cases also go through the real command lines,
the real player executable included.
"""
from __future__ import annotations

import faulthandler
import hashlib
import io
import json
import os
import random
import signal
import subprocess
import sys
import time
import traceback
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk
from mcap.stream_reader import breakup_chunk

ROOT = Path(__file__).resolve().parents[1]
PLAYER = ROOT / "ros2_ws" / "install" / "contibot_bag" / "lib" / "contibot_bag" / "player"
CASE_TIMEOUT = 20            # s, one case of one tool (in process)
STEPS, DT, PERIOD = 600, 0.002, 0.4


# -- the bag ------------------------------------------------------------------------------
def build_bag(folder: Path) -> None:
    """A run as the recorder writes it: states, references, forces, a switch; 4 files."""
    from rclpy.serialization import serialize_message

    from contibot_bag.bag import BagWriter
    from contibot_common.conversions import forces_msg, joint_state_msg, reference_msg, time_to_msg
    from contibot_model.dynamics import ContinuumParams, rest_state
    from contibot_msgs.msg import ControllerSwitch
    writer = BagWriter(folder, chunk_size=8192, max_bag_size=40000)
    for topic, kind in (("/joint_states", "sensor_msgs/msg/JointState"), ("/reference", "contibot_msgs/msg/Reference"),
                        ("/actuator_forces", "contibot_msgs/msg/ActuatorForces"),
                        ("/controller_switch", "contibot_msgs/msg/ControllerSwitch")):
        writer.add_topic(topic, kind, "")
    writer.write("/controller_switch", serialize_message(ControllerSwitch(active="pd", previous="", reason="startup")),
                 1, 1)
    rng = np.random.default_rng(7)
    center, amp = rest_state(ContinuumParams()), np.array([0.02] * 3 + [0.2] * 3)
    for k in range(STEPS):
        t = k * DT
        r = center + amp * np.sin(2 * np.pi * t / PERIOD)
        q = r + 0.05 * amp * rng.standard_normal(6)
        ns = int(round(t * 1e9)) + 10
        writer.write("/joint_states", serialize_message(joint_state_msg(t, q, [0.0] * 6, [0.0] * 6)), ns, ns)
        writer.write("/reference", serialize_message(reference_msg(t, r, [0.0] * 6, [0.0] * 6)), ns, ns)
        writer.write("/actuator_forces", serialize_message(forces_msg(list(rng.standard_normal(6)), time_to_msg(t))),
                     ns, ns)
    writer.close()


def message_id(topic: str, log_time: int, data: bytes) -> tuple:
    return topic, log_time, hashlib.sha1(bytes(data)).hexdigest()


def chunk_map(file: Path) -> tuple[list[tuple[int, int, set]], int, int]:
    """Per chunk (start, end, message ids), the data-end offset and the size, read with
    the mcap library (independent of contibot's reader)."""
    data = file.read_bytes()
    with open(file, "rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
    topics = {c.id: c.topic for c in summary.channels.values()}
    chunks = []
    for index in sorted(summary.chunk_indexes, key=lambda ci: ci.chunk_start_offset):
        start = index.chunk_start_offset
        end = start + index.chunk_length
        chunk = Chunk.read(ReadDataStream(io.BytesIO(data[start + 9:end])))
        ids = {message_id(topics[r.channel_id], r.log_time, r.data)
               for r in breakup_chunk(chunk, validate_crc=True) if hasattr(r, "log_time")}
        chunks.append((start, end, ids))
    footer = len(data) - 8 - 29                  # the footer record: opcode, length, summary start
    summary_start = int.from_bytes(data[footer + 9:footer + 17], "little")
    return chunks, summary_start - 13, len(data)


# -- corruptions ----------------------------------------------------------------------------
REQUIRED = ["version", "storage_identifier", "duration", "duration.nanoseconds", "starting_time",
            "starting_time.nanoseconds_since_epoch", "message_count", "topics_with_message_count",
            "relative_file_paths", "topics_with_message_count.*.topic_metadata",
            "topics_with_message_count.*.topic_metadata.name", "topics_with_message_count.*.topic_metadata.type",
            "topics_with_message_count.*.topic_metadata.serialization_format",
            "topics_with_message_count.*.message_count", "files.*.path", "files.*.starting_time",
            "files.*.duration", "files.*.message_count", "files.*.duration.nanoseconds"]
WRONG = {int: ["12x", 1.5, [1], {"a": 1}, None, True], str: [7, 1.5, ["a"], {"a": "b"}, None],
         list: ["text", 5, {"a": 1}], dict: [[1], "text", 3], type(None): [5, "x", [1]]}


def leaves(node, path=()):
    """Every (path, value) of a YAML document, lists and mappings included."""
    yield path, node
    if isinstance(node, dict):
        for k, v in node.items():
            yield from leaves(v, path + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from leaves(v, path + (i,))


def parent_of(doc, path):
    node = doc
    for key in path[:-1]:
        node = node[key]
    return node


def make_cases(bag: Path, root: Path, chunks: dict, ends: dict) -> list[dict]:
    """200 seeded corruptions, each a copy of the bag; with what recover must keep."""
    import shutil
    rng = random.Random(20261214)
    files = sorted(p.name for p in bag.glob("*.mcap"))
    meta_text = (bag / "metadata.yaml").read_text()
    everything = set().union(*(ids for name in files for _, _, ids in chunks[name]))
    per_file = {name: set().union(*(ids for _, _, ids in chunks[name])) for name in files}
    cases = []

    def new_case(kind, what, keep):
        folder = root / f"case{len(cases):03d}" / "bag"
        shutil.copytree(bag, folder)
        cases.append({"id": len(cases), "kind": kind, "what": what, "bag": str(folder),
                      "out": str(folder.parent / "out"), "dst": str(folder.parent / "recovered"),
                      "keep": sorted(map(list, keep))})
        return folder

    def others(name):
        return everything - per_file[name]

    def flip(path: Path, lo: int, hi: int, n: int) -> list[int]:
        data = bytearray(path.read_bytes())
        where = sorted(rng.randrange(lo, hi) for _ in range(n))
        for pos in where:
            data[pos] ^= rng.randrange(1, 256)
        path.write_bytes(bytes(data))
        return where

    for _ in range(50):                        # truncation at a random offset of one file
        name = rng.choice(files)
        size = ends[name][1]
        cut = rng.randrange(0, size)
        keep = others(name) | set().union(*(ids for s, e, ids in chunks[name] if e <= cut))
        folder = new_case("truncate", f"{name} cut at byte {cut} of {size}", keep)
        with open(folder / name, "r+b") as f:
            f.truncate(cut)
    for i in range(50):                        # bytes flipped inside one chunk
        name = rng.choice(files)
        also_cut = i % 5 == 4                  # and the summary gone: recover must resync by scanning
        k = rng.randrange(1 if also_cut else 0, len(chunks[name]))
        start, end, _ = chunks[name][k]
        keep = others(name) | set().union(*(ids for j, (_, _, ids) in enumerate(chunks[name]) if j != k))
        folder = new_case("chunk", "", keep)
        where = flip(folder / name, start, end, rng.randint(1, 3))
        cases[-1]["what"] = f"{name} chunk {k} ({start}-{end}) flipped at {where}"
        if also_cut:
            with open(folder / name, "r+b") as f:
                f.truncate(ends[name][0])
            cases[-1]["what"] += ", summary cut off"
    for _ in range(30):                        # bytes flipped in data end, summary or footer
        name = rng.choice(files)
        data_end, size = ends[name]
        folder = new_case("summary", "", everything)
        where = flip(folder / name, data_end, size, rng.randint(1, 3))
        cases[-1]["what"] = f"{name} summary/footer ({data_end}-{size}) flipped at {where}"
    doc = yaml.safe_load(meta_text)
    info = doc["rosbag2_bagfile_information"]
    garbage = [lambda: rng.randbytes(rng.randint(1, 2000)),
               lambda: "".join(rng.choice("ab: -[]{}\n\t'\"#&*!|>%@`") for _ in range(rng.randint(1, 300))).encode(),
               lambda: b"- 1\n- 2\n", lambda: b"just a string\n", lambda: b"42\n",
               lambda: b"rosbag2_bagfile_information: 3\n", lambda: b"other_key: {a: 1}\n",
               lambda: meta_text[:rng.randrange(1, meta_text.index("relative_file_paths"))].encode(),
               lambda: b"rosbag2_bagfile_information:\n  version: 2001-13-45\n", lambda: b"\xff\xfe\x00bad"]
    for i in range(10):                        # metadata.yaml: garbage
        folder = new_case("metadata", f"garbage #{i}", everything)
        (folder / "metadata.yaml").write_bytes(garbage[i]())
    typed = [(p, v) for p, v in leaves(info) if p and type(v) in WRONG]
    for _ in range(10):                        # metadata.yaml: a value of the wrong type
        path, value = rng.choice(typed)
        wrong = [w for w in WRONG[type(value)]
                 if not (path[-1] == "offered_qos_profiles" and isinstance(w, list))
                 and not (path[-1] == "custom_data" and w is None)]
        bad = rng.choice(wrong)
        changed = yaml.safe_load(meta_text)
        parent_of(changed["rosbag2_bagfile_information"], path)[path[-1]] = bad
        folder = new_case("metadata", f"{'.'.join(map(str, path))} = {bad!r}", everything)
        (folder / "metadata.yaml").write_text(yaml.safe_dump(changed, sort_keys=False))
    values = [("message_count", lambda i: i["message_count"] + 1),
              ("topics_with_message_count.0.message_count",
               lambda i: i["topics_with_message_count"][0]["message_count"] - 1),
              ("starting_time.nanoseconds_since_epoch", lambda i: i["starting_time"]["nanoseconds_since_epoch"] + 1),
              ("files.1.message_count", lambda i: i["files"][1]["message_count"] + 2),
              ("relative_file_paths", lambda i: list(reversed(i["relative_file_paths"])))]
    for text, change in values:                # metadata.yaml: a value that disagrees with the files
        changed = yaml.safe_load(meta_text)
        inner = changed["rosbag2_bagfile_information"]
        path = tuple(int(p) if p.isdigit() else p for p in text.split("."))
        parent_of(inner, path)[path[-1]] = change(inner)
        folder = new_case("metadata", f"{text} changed", everything)
        (folder / "metadata.yaml").write_text(yaml.safe_dump(changed, sort_keys=False))
    deletable = [p for p, _ in leaves(info) if p and
                 ".".join("*" if isinstance(x, int) else x for x in p) in REQUIRED]
    for _ in range(15):                        # metadata.yaml: a required key missing
        path = rng.choice(deletable)
        changed = yaml.safe_load(meta_text)
        del parent_of(changed["rosbag2_bagfile_information"], path)[path[-1]]
        folder = new_case("metadata", f"{'.'.join(map(str, path))} deleted", everything)
        (folder / "metadata.yaml").write_text(yaml.safe_dump(changed, sort_keys=False))
    for i in range(10):                        # a file of the split bag missing
        name = files[i % len(files)]
        folder = new_case("missing", f"{name} deleted", others(name))
        (folder / name).unlink()
    for i in range(20):                        # empty files
        if i < 12:
            name = files[i % len(files)]
            folder = new_case("empty", f"{name} empty", others(name))
            (folder / name).write_bytes(b"")
        elif i < 16:
            folder = new_case("empty", "metadata.yaml empty", everything)
            (folder / "metadata.yaml").write_bytes(b"")
        else:
            folder = new_case("empty", "every file empty", set())
            for name in files + ["metadata.yaml"]:
                (folder / name).write_bytes(b"")
    assert len(cases) == 200, len(cases)
    return cases


# -- running the tools ----------------------------------------------------------------------
def run_harness(tool: str, cases: list[dict], work: Path, timeout: float) -> dict:
    spec = work / f"{tool}-cases.json"
    spec.write_text(json.dumps([{k: c[k] for k in ("id", "bag", "out", "dst")} for c in cases]))
    results = work / f"{tool}-results.json"
    done = subprocess.run([sys.executable, __file__, tool, str(spec), str(results)],
                          capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, f"{tool} harness: {done.stderr[-3000:]}"
    return {r["id"]: r for r in json.loads(results.read_text())}


def lines(text: str) -> list[str]:
    return [ln for ln in text.splitlines() if ln.strip()]


def check_failure(tool: str, result: dict, case: dict) -> None:
    where = f"{tool} on case {case['id']} ({case['kind']}: {case['what']})"
    assert not result.get("traceback"), f"{where}: {result['traceback']}"
    assert result["code"] not in (0, None), f"{where}: exit 0 on a damaged bag; {result['stderr']!r}"
    err = lines(result["stderr"])
    assert len(err) == 1 and err[0].startswith(f"{tool}: ") and "Traceback" not in result["stderr"], \
        f"{where}: stderr {result['stderr']!r}"


def check_recover(result: dict, case: dict) -> None:
    from contibot_bag.bag import iter_records
    where = f"recover on case {case['id']} ({case['kind']}: {case['what']})"
    assert not result.get("traceback"), f"{where}: {result['traceback']}"
    keep = {tuple(x) for x in case["keep"]}
    if result["code"] != 0:
        assert not keep, f"{where}: failed although {len(keep)} messages are intact: {result['stderr']!r}"
        err = lines(result["stderr"])
        assert result["code"] == 1 and len(err) == 1 and err[0].startswith("bag_cli: "), \
            f"{where}: {result['stderr']!r}"
        return
    out = lines(result["stdout"])
    assert len(out) == 1 and out[0].startswith("bag_cli: recovered "), f"{where}: {result['stdout']!r}"
    got = {message_id(c.topic, m.log_time, m.data) for _, c, m in iter_records(case["dst"])}
    assert f"recovered {len(got)} messages" in out[0], f"{where}: {out[0]}"
    missing = keep - got
    assert not missing, f"{where}: {len(missing)} messages of intact chunks lost, e.g. {sorted(missing)[:3]}"
    assert got <= ALL[0], f"{where}: {len(got - ALL[0])} recovered messages were never in the bag"


ALL: list[set] = []


@pytest.mark.timeout(2400)     # its own bounds: 3 x 150 s and 10 x 3 x 60 s
def test_two_hundred_corruptions(tmp_path):
    t0 = time.monotonic()
    bag = tmp_path / "bag"
    build_bag(bag)
    files = sorted(p.name for p in bag.glob("*.mcap"))
    assert len(files) >= 3, files
    chunks, ends = {}, {}
    for name in files:
        chunks[name], data_end, size = chunk_map(bag / name)
        ends[name] = (data_end, size)
        assert len(chunks[name]) >= 3, (name, len(chunks[name]))
    ALL[:] = [set().union(*(ids for name in files for _, _, ids in chunks[name]))]
    assert len(ALL[0]) == 3 * STEPS + 1
    cases = make_cases(bag, tmp_path / "cases", chunks, ends)
    # The intact bag first: each tool succeeds on it (so that a failure below is the damage's).
    intact = {"id": -1, "kind": "intact", "what": "", "bag": str(bag), "out": str(tmp_path / "intact-out"),
              "dst": str(tmp_path / "intact-recovered"), "keep": sorted(map(list, ALL[0]))}
    results = {}
    for tool, bound in (("compare", 150), ("player", 150), ("bag_cli", 150)):
        start = time.monotonic()
        results[tool] = run_harness(tool, [intact] + cases, tmp_path, bound)
        slowest = max(results[tool].values(), key=lambda r: r["seconds"])
        print(f"{tool}: {len(cases) + 1} cases in {time.monotonic() - start:.1f} s "
              f"(slowest {slowest['seconds']:.2f} s, case {slowest['id']})")
    for tool in ("compare", "player", "bag_cli"):
        r = results[tool][-1]
        assert r["code"] in (0, None) and not r.get("traceback"), f"{tool} on the intact bag: {r}"
    assert "recovered 1801 messages" in results["bag_cli"][-1]["stdout"]
    kinds = {}
    for case in cases:
        check_failure("compare", results["compare"][case["id"]], case)
        check_failure("player", results["player"][case["id"]], case)
        check_recover(results["bag_cli"][case["id"]], case)
        ok = results["bag_cli"][case["id"]]["code"] == 0
        kinds.setdefault(case["kind"], [0, 0])[0 if ok else 1] += 1
    print("recover succeeded/failed by kind:", kinds)
    assert kinds["empty"][1] == 4                  # only "every file empty" has nothing to recover

    # The real command lines on a few cases, the player executable included.
    chosen = random.Random(5).sample(cases, 10)
    env = dict(os.environ)
    for case in chosen:
        for tool, cmd in (("compare", [sys.executable, "-m", "contibot_analysis.compare", "--out",
                                       case["out"] + "-cli", "--period", str(PERIOD), case["bag"]]),
                          ("player", [str(PLAYER), "--ros-args", "-p", f"bag:={case['bag']}"])):
            done = subprocess.run(cmd, capture_output=True, text=True, timeout=60, env=env)
            check_failure(tool, {"code": done.returncode, "stderr": done.stderr}, case)
            assert done.returncode == (1 if tool == "compare" else 2)
        dst = case["dst"] + "-cli"
        done = subprocess.run([sys.executable, "-m", "contibot_bag.bag_cli", "recover", case["bag"], dst],
                              capture_output=True, text=True, timeout=60, env=env)
        check_recover({"code": done.returncode, "stdout": done.stdout, "stderr": done.stderr},
                      {**case, "dst": dst})
    print(f"total {time.monotonic() - t0:.1f} s")


# -- the in-process harness (this file run as a script) -------------------------------------
class _Hang(Exception):
    pass


def _alarm(signum, frame):
    raise _Hang(f"no answer within {CASE_TIMEOUT} s")


def _captured(fn):
    """Run fn with fds 1 and 2 captured; (code, stdout, stderr, traceback)."""
    import tempfile
    saved = {fd: os.dup(fd) for fd in (1, 2)}
    tmp = {fd: tempfile.TemporaryFile() for fd in (1, 2)}
    code, tb = None, ""
    sys.stdout.flush()
    sys.stderr.flush()
    for fd in (1, 2):
        os.dup2(tmp[fd].fileno(), fd)
    signal.alarm(CASE_TIMEOUT)
    try:
        code = fn()
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) or exc.code is None else 1
    except BaseException:  # noqa: BLE001 - what the test reports
        tb = traceback.format_exc()
    finally:
        signal.alarm(0)
        sys.stdout.flush()
        sys.stderr.flush()
        for fd in (1, 2):
            os.dup2(saved[fd], fd)
            os.close(saved[fd])
    texts = []
    for fd in (1, 2):
        tmp[fd].seek(0)
        texts.append(tmp[fd].read().decode("utf-8", "replace"))
        tmp[fd].close()
    return code, texts[0], texts[1], tb


HARNESS_GUARD_S = 140.0     # under the test's bound for one harness (150 s)


def _harness(tool: str, spec: str, out: str) -> None:
    signal.signal(signal.SIGALRM, _alarm)
    # A case stuck where SIGALRM cannot reach it (inside a C call): every thread's stack
    # and the case's id on the harness's own stderr (the cases' fds are redirected), then
    # exit 1, before the test's bound kills it silently.
    err = os.fdopen(os.dup(2), "w", buffering=1)
    faulthandler.dump_traceback_later(HARNESS_GUARD_S, exit=True, file=err)
    if tool == "compare":
        from contibot_analysis.compare import main
        run = lambda c: main(["--out", c["out"], "--period", str(PERIOD), c["bag"]])  # noqa: E731
    elif tool == "bag_cli":
        from contibot_bag.bag_cli import main
        run = lambda c: main(["recover", c["bag"], c["dst"]])  # noqa: E731
    else:
        from contibot_bag.player_node import main
        run = lambda c: main(["player", "--ros-args", "-p", f"bag:={c['bag']}"])  # noqa: E731
    results = []
    for case in json.loads(Path(spec).read_text()):
        start = time.monotonic()
        err.write(f"{tool} harness: case {case['id']}\n")
        code, stdout, stderr, tb = _captured(lambda: run(case))
        results.append({"id": case["id"], "code": code, "stdout": stdout, "stderr": stderr,
                        "traceback": tb, "seconds": time.monotonic() - start})
    Path(out).write_text(json.dumps(results))


if __name__ == "__main__":
    _harness(*sys.argv[1:4])
