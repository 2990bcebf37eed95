"""Animations from real bags (written by the recorder's BagWriter with serialized messages)."""
import math
import subprocess
from pathlib import Path

import imageio_ffmpeg
import numpy as np
import pytest
from PIL import Image

from contibot_bag.bag import BagWriter
from contibot_model.dynamics import ContinuumParams, rest_state
from contibot_viz.animate import main, render_animation
from contibot_viz.motion import load_motion

ROOT = Path(__file__).resolve().parents[4]
REST = rest_state(ContinuumParams())
AMPLITUDE = np.array([0.02] * 3 + [0.4] * 3)
PERIOD = 0.01            # 100 Hz of states
DURATION = 2.0


def write_bag(folder: Path, moving: bool = True, switches=(("", "pd", "startup", 0.0),),
              joint_states: bool = True) -> Path:
    """A run as the recorder writes it: joint states, references, controller switches."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    from contibot_common.conversions import joint_state_msg, reference_msg, time_to_msg
    from contibot_msgs.msg import ControllerSwitch
    writer = BagWriter(folder)
    topics = [("/reference", "contibot_msgs/msg/Reference"),
              ("/controller_switch", "contibot_msgs/msg/ControllerSwitch"),
              ("/active_controller", "std_msgs/msg/String")]
    if joint_states:
        topics.append(("/joint_states", "sensor_msgs/msg/JointState"))
    for topic, kind in topics:
        writer.add_topic(topic, kind, "")
    for previous, active, reason, at in switches:
        ns = int(at * 1e9)
        msg = ControllerSwitch(previous=previous, active=active, reason=reason)
        msg.header.stamp = time_to_msg(at)
        writer.write("/controller_switch", serialize_message(msg), ns, ns)
        writer.write("/active_controller", serialize_message(String(data=active)), ns, ns)
    for k in range(int(DURATION / PERIOD) + 1):
        t = k * PERIOD
        wave = math.sin(2 * math.pi * 0.5 * t) if moving else 0.0
        q_ref = REST + AMPLITUDE * wave
        q = REST + AMPLITUDE * (math.sin(2 * math.pi * 0.5 * t - 0.3) if moving else 0.0)
        ns = round(t * 1e9)
        if joint_states:
            writer.write("/joint_states", serialize_message(joint_state_msg(t, q, [0.0] * 6, [0.0] * 6)), ns, ns)
        writer.write("/reference", serialize_message(reference_msg(t, q_ref, [0.0] * 6, [0.0] * 6)), ns, ns)
    writer.close()
    return folder


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    root = tmp_path_factory.mktemp("bags")
    return {"moving": write_bag(root / "pd_smc", switches=(("", "pd", "startup", 0.0),
                                                          ("pd", "smc", "parameter", 1.0))),
            "still": write_bag(root / "still", moving=False, switches=(("", "pd_fsmc", "startup", 0.0),))}


def gif_frames(path: Path) -> list[np.ndarray]:
    with Image.open(path) as im:
        frames = []
        for i in range(im.n_frames):
            im.seek(i)
            frames.append(np.asarray(im.convert("RGB")).astype(int))
    return frames


def test_a_bag_is_read_with_its_controllers(bags):
    m = load_motion(bags["moving"])
    assert m.q.shape == (201, 6) and m.q_ref.shape == (201, 6) and m.skipped == 0
    assert m.title == "pd -> smc"
    assert m.controller_at(0.5) == "pd" and m.controller_at(1.0) == "smc" and m.controller_at(1.9) == "smc"
    assert load_motion(bags["still"]).title == "pd_fsmc"


def test_gif_side_by_side_frames_differ_where_the_arm_moves(bags, tmp_path):
    out = tmp_path / "side.gif"
    stats = render_animation([bags["moving"], bags["still"]], out, rate=1.0, fps=10)
    assert stats.frames == 21 and stats.size == (2 * 288, 384)
    frames = gif_frames(out)
    assert len(frames) == 21 and frames[0].shape == (384, 576, 3)
    first, later = frames[0], frames[5]        # t = 0 and t = 0.5 s: the arm has swung
    # (GIF frames have their own palettes: a colour may shift a little where nothing moved)
    changed = np.abs(first - later).max(axis=2) > 60
    moving_panel, still_panel = changed[:, :288], changed[:, 288:]
    # the moving arm changes many pixels; the still one only its clock text
    assert moving_panel.sum() > 5 * still_panel.sum() > 0, (moving_panel.sum(), still_panel.sum())
    rows = np.nonzero(still_panel.any(axis=1))[0]
    assert rows.min() > 0.8 * 384, "in the still panel only the clock (bottom) changes"


def test_mp4_frame_count_and_size(bags, tmp_path):
    out = tmp_path / "side.mp4"
    stats = render_animation([bags["moving"]], out, rate=2.0, fps=25, start=0.2, end=1.8)
    assert stats.frames == 21                     # 1.6 s at 2x and 25 fps: 20 intervals
    frames, _ = imageio_ffmpeg.count_frames_and_secs(str(out))
    assert frames == 21
    reader = imageio_ffmpeg.read_frames(str(out))
    meta = next(reader)
    assert tuple(meta["size"]) == (288, 384) and meta["fps"] == 25
    images = [np.frombuffer(f, np.uint8).reshape(384, 288, 3).astype(int) for f in reader]
    assert len(images) == 21
    assert np.abs(images[0] - images[10]).max() > 100        # the arm moved
    assert not list(tmp_path.glob(".*partial*"))


def test_the_command_line_prints_the_render_time(bags, tmp_path):
    out = tmp_path / "cli.gif"
    proc = subprocess.run([str(ROOT / "scripts" / "animate.sh"), str(bags["moving"]), "--out", str(out),
                           "--fps", "5", "--stats"], check=False, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "s per second of robot time" in proc.stdout and "11 frames" in proc.stdout, proc.stdout
    assert len(gif_frames(out)) == 11


def bad_bags(root: Path) -> dict[str, Path]:
    empty_file = root / "empty" / "run_0.mcap"
    empty_file.parent.mkdir()
    empty_file.write_bytes(b"")
    return {"missing": root / "nope", "empty": empty_file.parent,
            "no_states": write_bag(root / "no_states", joint_states=False)}


@pytest.mark.parametrize("case, words", [
    ("missing", "no such bag"), ("empty", "empty file"), ("no_states", "no joint_states topic"),
])
def test_bad_bags_give_one_line_and_exit_1(bags, tmp_path, capsys, case, words):
    bag = bad_bags(tmp_path)[case]
    out = tmp_path / "x.gif"
    assert main([str(bags["moving"]), str(bag), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("animate: ") and words in err, err
    assert not out.exists()


@pytest.mark.parametrize("out, words", [
    ("x.avi", "the extension must be .gif or .mp4"), ("x", "the extension must be .gif or .mp4"),
    ("no/such/folder/x.gif", "does not exist"), ("folder.gif", "is a folder"),
])
def test_bad_output_paths_give_one_line_and_exit_1(bags, tmp_path, capsys, out, words):
    (tmp_path / "folder.gif").mkdir()
    assert main([str(bags["moving"]), "--out", str(tmp_path / out)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and words in err, err


@pytest.mark.parametrize("extra, words", [
    (["--fps", "30"], "fps for a GIF must divide 100"), (["--fps", "0"], "fps must be an integer from 1 to 60"),
    (["--start", "1.5", "--end", "1.0"], "empty time window"), (["--start", "5", "--end", "6"], "no joint state"),
    (["--dpi", "1000"], "dpi must be"), (["--rate", "0.1", "--fps", "50", "--dpi", "200"], "is held in memory"),
    (["--namespace", "/other"], "no joint_states topic under namespace"),
])
def test_bad_values_give_one_line_and_exit_1(bags, tmp_path, capsys, extra, words):
    assert main([str(bags["moving"]), "--out", str(tmp_path / "x.gif"), *extra]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and words in err, err


@pytest.mark.parametrize("args", [["--rate", "0"], ["--rate", "nan"], ["--rate", "fast"], ["--fps", "2.5"], []])
def test_bad_arguments_exit_2(bags, tmp_path, capsys, args):
    out = [] if not args else ["--out", str(tmp_path / "x.gif")]
    with pytest.raises(SystemExit) as exc:
        main([str(bags["moving"]), *out, *args])
    assert exc.value.code == 2
    assert "animate: error:" in capsys.readouterr().err
