"""The bridge's ROS-free parts: input checks, rate gate, JSON of messages, scene, panel server."""
import json
import math
import re
import urllib.error
import urllib.request

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from sensor_msgs.msg import JointState

from contibot_msgs.msg import ControllerSwitch
from contibot_viz import msg_json, scene
from contibot_viz.bridge_protocol import RateGate, RequestError, check_bind, check_controller, parse_request
from contibot_viz.geometry import arm_shape
from contibot_viz.panel_server import WEB_DIR, PanelServer

LAWS = ("pd", "smc", "pd_fsmc", "ctc")


def test_only_loopback_without_allow_remote():
    for host in ("127.0.0.1", "127.0.0.53", "::1", "localhost"):
        assert check_bind(host, False) == ""
    with pytest.raises(ValueError, match="allow_remote"):
        check_bind("0.0.0.0", False)
    assert "not loopback" in check_bind("0.0.0.0", True)
    with pytest.raises(ValueError, match="empty"):
        check_bind("", True)


def test_controller_values():
    assert check_controller("smc", LAWS) == ""
    assert "got int 3" in check_controller(3, LAWS)
    assert "got 'SMC'" in check_controller("SMC", LAWS)


@pytest.mark.parametrize(("payload", "error"), [
    (b'{"controller": "pd"', "not JSON"), (b"\xff\xfe\x00", "not JSON"), (b'["pd"]', "JSON object"),
    (b'{"controller": "pd", "now": 1}', r"unknown field\(s\) \['now'\]"), (b"{}", "'controller' missing"),
    (b'{"controller": 1}', "must be str, got int")])
def test_bad_requests_are_refused_with_a_reason(payload, error):
    with pytest.raises(RequestError, match=error):
        parse_request("switch_controller", payload, {"controller": str})


def test_good_requests():
    assert parse_request("pause", b"", {}) == {}
    assert parse_request("pause", b" {} ", {}) == {}
    assert parse_request("switch", b'{"controller": "smc"}', {"controller": str}) == {"controller": "smc"}


def test_rate_gate_keeps_the_rate_under_jitter():
    rng = np.random.default_rng(1)
    times = np.arange(0.0, 10.0, 1 / 500) + rng.uniform(-0.001, 0.001, 5000)
    gate = RateGate(30.0)
    passed = [t for t in times if gate.due(t)]
    assert 295 <= len(passed) <= 301
    assert np.diff(passed).min() > 1 / 30 - 0.003
    every = RateGate(0.0)
    assert all(every.due(t) for t in times)
    gate = RateGate(10.0)
    assert gate.due(0.0) and not gate.due(0.05) and gate.due(0.1)
    assert gate.due(5.0) and not gate.due(5.05)          # after a silence: from now on
    with pytest.raises(ValueError):
        RateGate(math.nan)


def strict(data: bytes):
    return json.loads(data, parse_constant=lambda c: pytest.fail(f"{c} in JSON"))


def test_messages_as_strict_json_with_schema():
    msg = ControllerSwitch(previous="", active="pd", reason="startup", force_gap=math.nan)
    msg.header.stamp.sec, msg.header.stamp.nanosec = 3, 500
    data = strict(msg_json.to_json(msg))
    assert data["force_gap"] is None and data["header"]["stamp"] == {"sec": 3, "nsec": 500}
    schema = msg_json.json_schema(ControllerSwitch)
    assert schema["title"] == "contibot_msgs/msg/ControllerSwitch"
    assert schema["properties"]["force_gap"]["type"] == ["number", "null"]
    assert schema["properties"]["header"]["properties"]["stamp"] == msg_json.TIME_SCHEMA
    js = strict(msg_json.to_json(JointState(name=["s1"], position=[0.25], velocity=[math.inf])))
    assert js["position"] == [0.25] and js["velocity"] == [None]
    diag = DiagnosticArray(status=[DiagnosticStatus(level=b"\x01", name="plant",
                                                    values=[KeyValue(key="rate", value="500")])])
    d = strict(msg_json.to_json(diag))
    assert d["status"][0]["level"] == 1 and d["status"][0]["values"] == [{"key": "rate", "value": "500"}]
    items = msg_json.json_schema(DiagnosticArray)["properties"]["status"]["items"]
    assert items["properties"]["level"] == {"type": "integer"}


Q = [0.25, 0.24, 0.23, 0.3, -0.2, 0.4]


def test_scene_draws_the_geometry():
    entities = scene.arm_entities(Q, [0.26] * 3 + [0.0] * 3, 0.1)
    assert [e.id for e in entities] == ["arm", "reference"]
    shape = arm_shape(Q, 0.1)
    np.testing.assert_allclose([s.position for s in entities[0].spheres], shape.module_ends)
    np.testing.assert_allclose(entities[0].lines[0].points, shape.backbone)
    assert len(entities[0].lines[2].points) == 6          # actuator 1 of three modules, point pairs
    data = json.loads(json.dumps(scene.scene_json(entities, 1_500_000_000)))
    assert data["stamp"] == 1.5 and data["entities"][1]["spheres"][0]["color"][3] < 1.0
    np.testing.assert_allclose(data["entities"][0]["spheres"][2]["position"], shape.module_ends[2], atol=1e-5)
    encoded = scene.scene_update(entities, 1_500_000_000).encode()
    assert b"arm" in encoded and b"reference" in encoded and b"base" in encoded


def test_module_frames_point_along_the_backbone():
    shape = arm_shape(Q, 0.1)
    frames = scene.module_frames(Q, 0.1)
    assert [name for name, _, _ in frames] == ["module_1", "module_2", "module_3"]
    for i in (0, 1):                       # the next module leaves module i's end along -z
        _, origin, (x, y, z, w) = frames[i]
        down = -np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])
        along = shape.module_ends[i + 1] - origin
        np.testing.assert_allclose(down, along / np.linalg.norm(along), atol=1e-12)
    assert b"module_3" in scene.frame_transforms(Q, 0, 0.1).encode()


def get(url: str, method: str = "GET"):
    try:
        with urllib.request.urlopen(urllib.request.Request(url, method=method), timeout=5) as r:
            return r.status, r.headers, r.read()
    except urllib.error.HTTPError as exc:
        return exc.code, exc.headers, b""


def test_panel_server_serves_the_panel_and_nothing_else():
    server = PanelServer("127.0.0.1", 0, 8765)
    server.start()
    base = f"http://127.0.0.1:{server.port}"
    try:
        status, headers, body = get(base + "/")
        assert status == 200 and b"contibot" in body and "ws://*:8765" in headers["Content-Security-Policy"]
        assert get(base + "/config.json")[2] == b'{"ws_port": 8765}'
        assert get(base + "/panel.js")[1]["Content-Type"].startswith("text/javascript")
        for path in ("/../setup.py", "/%2e%2e/setup.py", "/nope.js", "/web/index.html"):
            assert get(base + path)[0] == 404, path
        assert get(base + "/", method="POST")[0] == 501
        # Every asset the page names is served from the package; none from elsewhere.
        html = body.decode()
        for asset in re.findall(r'(?:src|href)="([^"]+)"', html):
            if not asset.startswith("data:"):
                assert get(f"{base}/{asset}")[0] == 200, asset
        for path in WEB_DIR.iterdir():
            assert not re.search(r"https?://", path.read_text()), f"{path.name} names a remote URL"
    finally:
        server.stop()
