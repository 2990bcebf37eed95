"""arm_markers against a running plant and reference over DDS; animate on a recorded run."""
import math
import re
import subprocess
import time

import numpy as np
import pytest
from PIL import Image
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import Marker, MarkerArray

from contibot_common.conversions import joint_state_msg, stamp_key
from contibot_msgs.msg import Reference
from contibot_viz.geometry import arm_shape
from contibot_viz.motion import load_motion
from contibot_viz.scene import module_frames
from graph import ROOT, call, set_parameters, wait_for

SWING = [0.01, 0.0, -0.01, 0.3, -0.2, 0.1]     # the arm starts away from rest and swings
PLANT = {"publish_rate": 100.0, "initial_offset": SWING}


def xyz(marker: Marker) -> np.ndarray:
    return np.array([(p.x, p.y, p.z) for p in marker.points])


def by_ns(array: MarkerArray) -> dict[str, Marker]:
    return {m.ns: m for m in array.markers}


def rate(box, since: float, until: float) -> float:
    return sum(since <= t < until for t, _ in box) / (until - since)


def start_graph(procs, namespace=None, markers=None):
    procs.start("contibot_sim", "plant", {**PLANT, "publish_clock": namespace is None}, namespace=namespace)
    procs.start("contibot_control", "reference", namespace=namespace)
    return procs.start("contibot_viz", "arm_markers", markers, namespace=namespace)


def test_the_module_frames_are_on_tf_and_the_mount_on_tf_static(procs, probe):
    """tf carries base -> module_1..3 of the joint state each array shows (the frames the
    Foxglove bridge draws), stamped as that state; tf_static carries world -> base for a
    listener that joins late (transient local)."""
    states = probe.collect(JointState, "joint_states", qos=1000)
    frames = probe.collect(TFMessage, "tf", qos=100)
    node = start_graph(procs)
    wait_for(lambda: len(frames) > 5, 30, "the module frames on tf")
    static: list = []
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    probe.node.create_subscription(TFMessage, "tf_static", lambda m: static.append(m), latched)
    wait_for(lambda: static, 30, "the latched mount on tf_static")
    (mount,) = static[0].transforms
    assert (mount.header.frame_id, mount.child_frame_id) == ("world", "base")
    assert (mount.transform.rotation.w, mount.transform.translation.z) == (1.0, 0.0)
    # The probe may match the plant after arm_markers does (a loaded machine): wait until
    # frames of states it saw have come, as many as asked below.

    def matching() -> int:
        seen = {stamp_key(m.header.stamp) for _, m in list(states)}
        return sum(stamp_key(msg.transforms[0].header.stamp) in seen for _, msg in list(frames))
    wait_for(lambda: matching() >= 3, 60, "3 frame messages of states the probe saw")
    by_key = {stamp_key(m.header.stamp): m for _, m in list(states)}
    matched = 0
    for _, msg in list(frames):
        assert [(t.header.frame_id, t.child_frame_id) for t in msg.transforms] == \
            [("base", "module_1"), ("base", "module_2"), ("base", "module_3")]
        state = by_key.get(stamp_key(msg.transforms[0].header.stamp))
        if state is None:       # the probe missed that state
            continue
        matched += 1
        for t, (_, origin, rotation) in zip(msg.transforms, module_frames(list(state.position))):
            got = t.transform
            np.testing.assert_allclose([got.translation.x, got.translation.y, got.translation.z], origin,
                                       rtol=0, atol=1e-12)
            np.testing.assert_allclose([got.rotation.x, got.rotation.y, got.rotation.z, got.rotation.w],
                                       rotation, rtol=0, atol=1e-12)
    assert matched >= 3, f"only {matched} of {len(frames)} frame messages matched a state the probe saw"
    assert node.poll() is None


def test_a_world_frame_that_is_not_a_frame_name_is_refused_at_start_up(procs):
    for bad in ("base", "1world", "my world"):
        node = procs.start("contibot_viz", "arm_markers", {"world_frame": bad})
        assert node.wait(30) == 2
        assert "world_frame must be a frame name" in procs.log(node) and repr(bad) in procs.log(node)


def test_markers_follow_the_joint_states_at_the_rate(procs, probe):
    states = probe.collect(JointState, "joint_states", qos=1000)
    refs = probe.collect(Reference, "reference", qos=1000)
    arrays = probe.collect(MarkerArray, "arm_markers", qos=100)
    node = start_graph(procs)
    wait_for(lambda: len(arrays) > 5, 30, "the first marker arrays")
    t0 = time.monotonic()
    wait_for(lambda: time.monotonic() > t0 + 3.0, 5, "3 s of marker arrays")
    achieved = rate(arrays, t0, t0 + 3.0)
    print(f"arm_markers at {achieved:.1f} Hz (publish_rate 30)")
    assert 0.7 * 30 <= achieved <= 1.1 * 30, achieved

    state_by_key = {stamp_key(m.header.stamp): m for _, m in states}
    ref_backbones = [arm_shape(list(m.position)).backbone for _, m in refs]
    matched, bodies, ghost_seen, ghosts_matched = 0, [], False, 0
    arm = {"backbone", "module_ends", "actuators", "discs"}
    ghost_ns = {"reference/backbone", "reference/module_ends", "reference/actuators"}
    for _, array in arrays:
        parts = by_ns(array)
        # the ghost appears with the first reference the node has, and stays
        assert set(parts) == arm | ghost_ns or (set(parts) == arm and not ghost_seen), set(parts)
        ghost_seen = ghost_seen or set(parts) == arm | ghost_ns
        assert all(m.header.frame_id == "base" for m in array.markers)
        assert parts["backbone"].type == Marker.LINE_STRIP and parts["module_ends"].type == Marker.SPHERE_LIST
        assert all(m.color.a < 1.0 for ns, m in parts.items() if ns.startswith("reference/"))
        state = state_by_key.get(stamp_key(array.markers[0].header.stamp))
        if state is None:       # the probe missed that state (best effort is not asked of it)
            continue
        matched += 1
        shape = arm_shape(list(state.position))
        np.testing.assert_allclose(xyz(parts["backbone"]), shape.backbone, rtol=0, atol=1e-12)
        np.testing.assert_allclose(xyz(parts["module_ends"])[1:], shape.module_ends, rtol=0, atol=1e-12)
        np.testing.assert_allclose(xyz(parts["actuators"]).reshape(3, 2, 2, 3), shape.actuators,
                                   rtol=0, atol=1e-12)
        if "reference/backbone" in parts:
            # (the probe may have missed the reference the ghost drew, as it misses states)
            ghost = xyz(parts["reference/backbone"])
            ghosts_matched += any(np.allclose(ghost, b, rtol=0, atol=1e-12) for b in ref_backbones)
        bodies.append(xyz(parts["backbone"]))
    assert matched >= 5, (matched, len(arrays))     # the probe may miss states on a busy machine
    assert ghost_seen and ghosts_matched >= 3, (ghost_seen, ghosts_matched, matched)
    assert np.ptp(np.array(bodies)[:, -1, 0]) > 0.01      # the tip moved sideways: the arm swings

    # a runtime change of the rate is taken; a bad one is refused with a reason naming it
    for bad in (0.0, -5.0, math.nan, math.inf):
        [result] = set_parameters(probe, "arm_markers", publish_rate=bad)
        assert not result.successful and "publish_rate" in result.reason, result.reason
    [result] = set_parameters(probe, "arm_markers", publish_rate=10.0)
    assert result.successful, result.reason
    t1 = time.monotonic() + 0.5
    wait_for(lambda: time.monotonic() > t1 + 2.0, 5, "2 s at 10 Hz")
    assert 6 <= rate(arrays, t1, t1 + 2.0) <= 11, rate(arrays, t1, t1 + 2.0)
    assert node.poll() is None


def test_a_namespaced_graph_draws_in_its_namespace(procs, probe):
    inside = probe.collect(MarkerArray, "/viz_ns/arm_markers")
    outside = probe.collect(MarkerArray, "/arm_markers")
    start_graph(procs, namespace="/viz_ns")
    wait_for(lambda: len(inside) >= 10, 30, "marker arrays on /viz_ns/arm_markers")
    assert not outside and probe.node.count_publishers("/arm_markers") == 0
    assert {m.header.frame_id for m in inside[-1][1].markers} == {"base"}
    assert "reference/backbone" in by_ns(inside[-1][1])


@pytest.mark.parametrize("value", ["0.0", "-1.0", ".nan", "5"])
def test_a_bad_start_up_rate_ends_the_node_with_one_line(procs, value):
    proc = procs.start("contibot_viz", "arm_markers", extra=["-p", f"publish_rate:={value}"])
    assert proc.wait(30) == 2, procs.log(proc)
    log = procs.log(proc).strip()
    assert len(log.splitlines()) == 1 and log.startswith("arm_markers: publish_rate"), log


def test_bad_input_is_refused_and_the_node_keeps_running(procs, probe):
    node = procs.start("contibot_viz", "arm_markers", {"publish_rate": 50.0})
    arrays = probe.collect(MarkerArray, "arm_markers")
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    pub_state = probe.node.create_publisher(JointState, "joint_states", qos)
    pub_ref = probe.node.create_publisher(Reference, "reference", qos)
    wait_for(lambda: pub_state.get_subscription_count() and pub_ref.get_subscription_count()
             and probe.node.count_publishers("arm_markers"), 30, "arm_markers to be discovered")
    good_q = [0.3, 0.25, 0.2, 0.1, 0.2, 0.3]
    wrong_names = joint_state_msg(1.0, good_q, [0.0] * 6, [])
    wrong_names.name = ["a", "b", "c", "d", "e", "f"]
    short = joint_state_msg(1.0, good_q[:5], [0.0] * 5, [])
    not_finite = joint_state_msg(1.0, [0.3, math.nan, 0.2, 0.1, 0.2, 0.3], [0.0] * 6, [])
    bad_ref = Reference()
    bad_ref.position = [0.3, 0.25, math.inf, 0.0, 0.0, 0.0]
    cases = [(pub_state, wrong_names, "refused joint_states: joint_states must name"),
             (pub_state, short, "refused joint_states: joint_states needs 6 positions"),
             (pub_state, not_finite, "refused joint_states: joint_states holds a non-finite"),
             (pub_ref, bad_ref, "refused reference: position must be 6 finite values")]
    for k, (pub, msg, line) in enumerate(cases, start=1):
        time.sleep(1.05)    # past the warning's 1 s throttle: each refusal gets its line
        pub.publish(msg)
        wait_for(lambda line=line, k=k: line in procs.log(node) and f"({k} inputs refused so far)" in
                 procs.log(node), 10, f"the refusal {line!r}")
    time.sleep(0.2)
    assert not arrays, "a refused message was drawn"
    pub_state.publish(joint_state_msg(2.0, good_q, [0.0] * 6, []))
    wait_for(lambda: arrays, 10, "the good joint state's markers")
    parts = by_ns(arrays[-1][1])
    assert set(parts) == {"backbone", "module_ends", "actuators", "discs"}   # no reference yet
    np.testing.assert_allclose(xyz(parts["backbone"]), arm_shape(good_q).backbone, rtol=0, atol=1e-12)
    assert stamp_key(parts["backbone"].header.stamp) == 2_000_000_000
    assert node.poll() is None


def test_animate_a_recorded_run(procs, probe, tmp_path):
    """A lockstep run recorded by the recorder, animated through scripts/animate.sh."""
    bag = tmp_path / "pd_run"
    rec = procs.start("contibot_bag", "recorder", {"output": str(bag)})
    plant = procs.start_robot(("pd",), {
        "plant": {"mode": "lockstep", "end_time": 1.0, "start_paused": True, "initial_offset": SWING},
        "controller_manager": {"active_controller": "pd"}})["plant"]
    wanted = {"/joint_states": 3, "/reference": 2, "/actuator_forces": 2, "/controller_switch": 1}
    wait_for(lambda: all(probe.node.count_subscribers(t) >= n for t, n in wanted.items()), 60,
             "the graph's nodes to subscribe")
    probe.wait_recording(wanted)
    assert call(probe, Trigger, "plant/resume", Trigger.Request()).success
    assert plant.wait(90) == 0, procs.log(plant)
    time.sleep(0.5)
    assert procs.stop(rec) == 0, procs.log(rec)

    motion = load_motion(bag)
    assert motion.title == "pd" and motion.controller_at(0.5) == "pd"
    assert len(motion.t) >= 490 and len(motion.ref_t) >= 490
    out = tmp_path / "pd_run.gif"
    proc = subprocess.run([str(ROOT / "scripts" / "animate.sh"), str(bag), "--out", str(out), "--fps", "20",
                           "--stats"], check=False, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    print(proc.stdout.strip())
    frames = int(re.search(r"(\d+) frames", proc.stdout).group(1))
    assert frames == int((motion.t[-1] - motion.t[0]) * 20 + 1e-9) + 1
    with Image.open(out) as im:
        assert im.n_frames == frames and im.size == (288, 384)
