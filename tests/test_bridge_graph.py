"""The Foxglove bridge over a real graph (lockstep plant, reference, pd and smc, manager),
seen by plain WebSocket clients of the protocol (subprotocol foxglove.sdk.v1)."""
import asyncio
import json
import os
import signal
import subprocess
import time

import numpy as np
import pytest
from rcl_interfaces.srv import GetParameters

from bridge_graph import Client, free_port, protobuf_fields, start_graph
from contibot_msgs.msg import PlantStatus
from contibot_viz.geometry import arm_shape
from graph import Probe, Processes, call, executable, wait_for

PLANT_RATE = 200.0
PERIOD_NS = 5_000_000
SCENE_RATE = 20.0
PARAM = "/controller_manager.active_controller"
TOPICS = ("/joint_states", "/arm_scene", "/tf", "/panel/scene", "/status", "/controller_switch",
          "/active_controller", "/reference", "/actuator_forces", "/pd_controller/state")


@pytest.fixture(scope="module")
def graph(tmp_path_factory, ros_context):
    procs = Processes(tmp_path_factory.mktemp("bridge_graph"))
    probe = Probe("bridge_probe")
    try:
        urls = start_graph(procs, PLANT_RATE, scene_rate=SCENE_RATE, topic_rate=0.0, panel=False)
        status = probe.collect(PlantStatus, "status")
        wait_for(lambda: status and status[-1][1].sim_time > 0.5, 60, "the plant to run")
        yield {**urls, "procs": procs, "probe": probe, "status": status}
    finally:
        probe.close()
        procs.close()


def manager_active(probe) -> str:
    """The manager's own parameter, over its ROS GetParameters service."""
    answer = call(probe, GetParameters, "controller_manager/get_parameters",
                  GetParameters.Request(names=["active_controller"]))
    return answer.values[0].string_value


def rate(messages, seconds: float) -> float:
    """Messages per second of wall time over the last ``seconds``."""
    end = messages[-1][0]
    return sum(1 for t, _, _ in messages if t > end - seconds) / seconds


def coverage(messages, since: float = 0.0) -> float:
    """Share of the plant's states (one per period) between the first and the last stamp
    received after ``since`` that arrived."""
    stamps = {lt for t, lt, _ in messages if t > since}
    return len(stamps) / ((max(stamps) - min(stamps)) // PERIOD_NS + 1)


async def switch(client: Client, name: str, value: str, timeout: float = 15.0) -> None:
    """Set the parameter through the client until the manager takes it (a controller just
    started may not have answered a state yet: the manager refuses it until it has)."""
    deadline = time.monotonic() + timeout
    while (got := await client.set_parameter(name, value)) != [{"name": name, "value": value}]:
        if time.monotonic() > deadline:
            raise AssertionError(f"{name} stayed {got}: {client.statuses()[-1:]}")
        await asyncio.sleep(0.5)


def test_channels_scenes_parameters_and_plant_services(graph):
    async def scenario():
        c = Client()
        await c.connect(graph["ws"], TOPICS)
        info = next(t for t in c.texts if t["op"] == "serverInfo")
        assert {"parameters", "services", "time"} <= set(info["capabilities"])
        assert c.channels["/arm_scene"]["schemaName"] == "foxglove.SceneUpdate"
        assert c.channels["/arm_scene"]["encoding"] == "protobuf"
        assert c.channels["/tf"]["schemaName"] == "foxglove.FrameTransforms"
        assert c.channels["/joint_states"]["schemaName"] == "sensor_msgs/msg/JointState"
        assert json.loads(c.channels["/status"]["schema"])["properties"]["late_cycles"]["type"] == "integer"
        assert {"pause", "resume", "reset", "switch_controller"} <= set(c.services)

        states, scenes, panel = [await c.subscribe(t) for t in ("/joint_states", "/arm_scene", "/panel/scene")]
        await c.until(lambda: len(c.messages.get(scenes, [])) > 3 * SCENE_RATE, 30, "3 s of scenes")
        js, sc, ps = c.messages[states], c.messages[scenes], c.messages[panel]
        print(f"joint_states {rate(js, 2.0):.1f} Hz ({100 * coverage(js):.1f} % of the plant's "
              f"states), arm_scene {rate(sc, 2.0):.1f} Hz")
        assert coverage(js) > 0.8    # topic_rate 0: every state (best effort: a busy machine drops some)
        assert 0.7 * SCENE_RATE < rate(sc, 2.0) < 1.1 * SCENE_RATE
        # A typed scene: entities "arm" and "reference" in frame base, stamped with its state.
        _, log_time, payload = sc[-1]
        entities = [dict(protobuf_fields(v)) for k, v in protobuf_fields(payload) if k == 2]
        assert [e[3] for e in entities] == [b"arm", b"reference"]
        assert all(e[2] == b"base" for e in entities)
        assert dict(protobuf_fields(entities[0][1])) == {1: log_time // 10**9, 2: log_time % 10**9}
        # The panel's scene shows the joint state of its stamp, drawn by the geometry.
        by_stamp = {lt: json.loads(p)["position"] for _, lt, p in js}
        shown = [(lt, json.loads(p)) for _, lt, p in ps if lt in by_stamp]
        shown = [(lt, s) for lt, s in shown if s["reference"] is not None]   # none before the first
        assert len(shown) > 10
        for lt, s in shown:
            assert s["q"] == by_stamp[lt]
            ends = [sp["position"] for sp in s["entities"][0]["spheres"]]
            np.testing.assert_allclose(ends, arm_shape(s["q"]).module_ends, atol=1e-5)
            assert np.allclose(s["error"], np.subtract(s["reference"], s["q"]))

        # active_controller through the Parameters capability, checked over ROS.
        assert await c.get_parameters([]) == [{"name": PARAM, "value": "pd"}]
        switches = await c.subscribe("/controller_switch")
        await switch(c, PARAM, "smc")
        assert manager_active(graph["probe"]) == "smc"
        await c.until(lambda: any(json.loads(p)["active"] == "smc" for _, _, p in c.messages.get(switches, [])),
                      10, "the manager's switch message")
        kind, answer = await c.call_service("switch_controller", b'{"controller": "pd"}')
        assert kind == "ok" and answer["success"], answer
        assert manager_active(graph["probe"]) == "pd"

        # pause / resume: the plant's state stops, then runs on.
        kind, answer = await c.call_service("pause", b"")
        assert kind == "ok" and answer["success"], answer
        await asyncio.sleep(0.5)
        held = len(c.messages[states])
        await asyncio.sleep(1.0)
        assert len(c.messages[states]) <= held + 1
        wait_for(lambda: graph["status"][-1][1].paused, 5, "the plant to say it is paused")
        kind, answer = await c.call_service("resume", b"{}")
        assert kind == "ok" and answer["success"], answer
        await c.until(lambda: len(c.messages[states]) > held + 50, 10, "joint states after resume")
        await c.close()

    asyncio.run(scenario())


HOSTILE = ["not json{", json.dumps({"op": "nope"}), b"\xff\x00\x01",
           json.dumps({"op": "subscribe", "subscriptions": [{"id": 5, "channelId": 99999}]}),
           json.dumps({"op": "subscribe"}), "x" * 1_000_000,
           json.dumps({"op": "setParameters", "parameters": [{"name": PARAM, "value": None}], "id": "n"})]


def test_hostile_client_is_refused_and_others_keep_being_served(graph):
    before = manager_active(graph["probe"])

    async def scenario():
        good, bad = Client(), Client()
        await good.connect(graph["ws"], ("/joint_states",))
        await bad.connect(graph["ws"], ("/joint_states",))
        states = await good.subscribe("/joint_states")
        await good.until(lambda: len(good.messages.get(states, [])) > 50, 10, "joint states")
        start, marks = time.monotonic(), len(bad.texts)
        for frame in HOSTILE:
            await bad.send(frame)
        refused = {}
        for value in (42, "bogus", ["smc"], 1.5):
            refused[repr(value)] = await bad.set_parameter(PARAM, value)
        refused["unknown name"] = await bad.set_parameter("/plant.max_force", 1.0)
        refused["not running"] = await bad.set_parameter(PARAM, "ctc")
        calls = [await bad.call_service("switch_controller", b'{"controller": "pd"'),
                 await bad.call_service("switch_controller", b'{"controller": 3}'),
                 await bad.call_service("switch_controller", b'["smc"]'),
                 await bad.call_service("pause", b'{"now": true}'),
                 await bad.call_service("reset", b"\xff\xfe")]
        await bad.until(lambda: len(bad.statuses(marks)) >= len(HOSTILE) + 6 + len(calls), 10,
                        "a status line for every refusal")
        lines = bad.statuses(marks)
        print("\n".join(lines))
        for kind, message in calls:
            assert kind == "failure", message
        for what, answer in refused.items():
            assert answer in ([{"name": PARAM, "value": before}], []), (what, answer)
        assert any("must be a string" in line and "got int 42" in line for line in lines)
        assert any("'bogus'" in line for line in lines)
        assert any("unknown parameter '/plant.max_force'" in line for line in lines)
        assert any("refused 'ctc'" in line and "not running" in line for line in lines)
        assert any("not JSON" in line for line in lines)
        assert any("unknown field(s) ['now']" in line for line in lines)
        # The other client was served all along, at the plant's rate.
        elapsed = time.monotonic() - start
        received = [t for t, _, _ in good.messages[states] if t > start]
        share = coverage(good.messages[states], start)
        silence = np.diff([start, *received]).max()
        print(f"second client: {len(received) / elapsed:.0f} joint states/s ({100 * share:.1f} % of "
              f"the plant's states, longest silence {silence:.3f} s) while the first was refused")
        assert len(received) > 50 and share > 0.5 and silence < 1.0     # served all along
        count = len(good.messages[states])
        await good.until(lambda: len(good.messages[states]) > count + 50, 10, "more joint states")
        await good.close()
        await bad.close()

    asyncio.run(scenario())
    assert manager_active(graph["probe"]) == before
    assert not graph["status"][-1][1].paused
    assert graph["bridge"].poll() is None
    log = graph["procs"].log(graph["bridge"])
    assert "client request refused" in log and "Traceback" not in log


def test_a_client_without_the_subprotocol_is_turned_away(graph):
    import websockets

    async def scenario():
        with pytest.raises(websockets.InvalidStatus):
            async with websockets.connect(graph["ws"]):
                pass
    asyncio.run(scenario())


def test_a_namespaced_robot_is_served_under_its_namespace(procs, probe):
    """As launch.sh --robots starts robots: every node under /robot2, relative names."""
    urls = start_graph(procs, PLANT_RATE, namespace="/robot2", laws=("pd", "smc"), panel=False)
    name = "/robot2/controller_manager.active_controller"

    async def scenario():
        c = Client()
        await c.connect(urls["ws"], ("/robot2/panel/scene", "/robot2/joint_states", "/robot2/status"))
        assert not any(t.startswith("/joint_states") or t == "/panel/scene" for t in c.channels)
        scenes = await c.subscribe("/robot2/panel/scene")
        await c.until(lambda: len(c.messages.get(scenes, [])) > 10, 60, "scenes of robot2")
        assert await c.get_parameters([]) == [{"name": name, "value": "pd"}]
        await switch(c, name, "smc")
        kind, answer = await c.call_service("pause", b"")
        assert kind == "ok" and answer["success"], answer
        await c.close()

    asyncio.run(scenario())
    answer = call(probe, GetParameters, "/robot2/controller_manager/get_parameters",
                  GetParameters.Request(names=["active_controller"]))
    assert answer.values[0].string_value == "smc"


@pytest.mark.parametrize(("params", "words"), [
    (["host:=0.0.0.0"], "set allow_remote:=true"),
    (["port:={port}", "panel_port:={port}"], "choose another panel_port"),
    (["scene_rate:=0.0"], "scene_rate must be > 0.0"),
    (['host:=""'], "host is empty")])
def test_bad_start_up_parameters_are_one_line_and_exit_2(params, words):
    port = free_port()
    args = [a for p in params for a in ("-p", p.format(port=port))]
    done = subprocess.run([executable("contibot_viz", "foxglove_bridge"), "--ros-args", *args],
                          capture_output=True, text=True, timeout=30, check=False)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1 and words in lines[0], (done.returncode, lines)


def test_allow_remote_listens_with_a_warning(procs):
    port = free_port()
    proc = procs.start("contibot_viz", "foxglove_bridge",
                       {"host": "0.0.0.0", "allow_remote": True, "port": port, "panel": False})
    wait_for(lambda: "not loopback" in procs.log(proc) and "Foxglove WebSocket" in procs.log(proc), 30,
             "the warning and the server")
    assert procs.stop(proc) == 0


def test_launch_sh_foxglove_serves_the_graph_and_the_panel(tmp_path):
    """launch.sh --foxglove: the bridge and arm_markers with the graph, on the ports it prints."""
    import urllib.request

    from graph import ROOT
    ws_port, panel_port = free_port(), free_port()
    launch = subprocess.Popen([str(ROOT / "scripts" / "launch.sh"), "--foxglove", "--mode", "lockstep",
                               "--controller", "pd", "--duration", "60", "--logs", str(tmp_path / "logs"),
                               "--foxglove-port", str(ws_port), "--panel-port", str(panel_port)],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        lines = []
        deadline = time.monotonic() + 90
        while not any("Foxglove: connect to" in line for line in lines):
            assert time.monotonic() < deadline and launch.poll() is None, "".join(lines)
            lines.append(launch.stdout.readline())
        assert f"ws://127.0.0.1:{ws_port}" in lines[-1] and f"http://127.0.0.1:{panel_port}/" in lines[-1]
        assert "9 nodes answer" in "".join(lines)      # 7 of the robot, arm_markers, foxglove_bridge

        async def look() -> int:
            client = Client()
            # (bounded: the server listens once its node is up; a refused connection is
            # tried again for 10 s, then the error stands)
            for attempt in range(20):
                try:
                    await client.connect(f"ws://127.0.0.1:{ws_port}", topics=("/arm_scene", "/joint_states"))
                    break
                except ConnectionRefusedError:
                    if attempt == 19:
                        raise
                    await asyncio.sleep(0.5)
            sub = await client.subscribe("/arm_scene")
            await client.until(lambda: len(client.messages.get(sub, [])) >= 5, 20, "arm scenes")
            await client.close()
            return len(client.messages[sub])

        assert asyncio.run(look()) >= 5
        with urllib.request.urlopen(f"http://127.0.0.1:{panel_port}/", timeout=10) as page:
            assert page.status == 200 and b"<html" in page.read().lower()
    finally:
        launch.send_signal(signal.SIGINT)
        try:
            launch.wait(60)
        except subprocess.TimeoutExpired:
            os.killpg(launch.pid, signal.SIGKILL)
            launch.wait(10)
