"""Helpers for the Foxglove bridge's graph tests and bench: the graph with its bridge, and a
plain WebSocket client of the Foxglove protocol (Python ``websockets``, subprotocol
``foxglove.sdk.v1``) that records everything it receives.
"""
from __future__ import annotations

import asyncio
import json
import shutil
import socket
import struct
import time
from collections.abc import Callable
from typing import Any

import websockets

from harness import Processes, wait_for

SUBPROTOCOL = "foxglove.sdk.v1"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def listening(url: str) -> bool:
    """True once something accepts TCP connections at the URL's host:port."""
    host, port = url.split("//")[1].rstrip("/").rsplit(":", 1)
    try:
        with socket.create_connection((host, int(port)), timeout=1.0):
            return True
    except OSError:
        return False


def start_graph(procs: Processes, plant_rate: float, mode: str = "lockstep", laws=("pd", "smc"),
                namespace: str | None = None, **bridge: Any) -> dict:
    """The plant, the reference, the controllers, the manager (pd active) and the bridge on
    free ports, listening, all in ``namespace`` if given. Returns {"ws": url, "panel": url,
    "bridge": process}.

    Tests run the plant in lockstep: on a busy machine a realtime loop of Python nodes can
    lag until the arm goes unstable, while lockstep is exact at any speed."""
    port, panel_port = free_port(), free_port()
    procs.start_robot(laws, {"plant": {"mode": mode, "publish_rate": plant_rate, "realtime_priority": 0},
                             "controller_manager": {"active_controller": "pd"}}, namespace=namespace)
    proc = procs.start("contibot_viz", "foxglove_bridge",
                       {"port": port, "panel_port": panel_port, **bridge}, namespace=namespace)
    ws = f"ws://127.0.0.1:{port}"
    wait_for(lambda: listening(ws) or proc.poll() is not None, 30, f"the bridge to listen at {ws}")
    assert proc.poll() is None, f"the bridge ended:\n{procs.log(proc)}"
    return {"ws": ws, "panel": f"http://127.0.0.1:{panel_port}/", "bridge": proc}


def protobuf_fields(data: bytes) -> list[tuple[int, Any]]:
    """Top-level fields of a protobuf message: (field number, int or bytes)."""
    def varint(i: int) -> tuple[int, int]:
        value, shift = 0, 0
        while True:
            b = data[i]
            value |= (b & 0x7F) << shift
            i, shift = i + 1, shift + 7
            if b < 0x80:
                return value, i
    fields, i = [], 0
    while i < len(data):
        key, i = varint(i)
        number, wire = key >> 3, key & 7
        if wire == 0:
            value, i = varint(i)
        elif wire == 1:
            value, i = data[i:i + 8], i + 8
        elif wire == 2:
            n, i = varint(i)
            value, i = data[i:i + n], i + n
        elif wire == 5:
            value, i = data[i:i + 4], i + 4
        else:
            raise ValueError(f"protobuf wire type {wire} not expected")
        fields.append((number, value))
    return fields


class Client:
    """One WebSocket client; ``run`` records every frame until ``close``."""

    def __init__(self) -> None:
        self.channels: dict[str, dict] = {}     # topic -> advertised channel
        self.services: dict[str, dict] = {}     # name -> advertised service
        self.texts: list[dict] = []             # every JSON op received
        self.messages: dict[int, list] = {}     # subscription id -> [(recv time, log time, payload)]
        self.responses: dict[int, bytes] = {}   # call id -> service response payload
        self._next = 1

    async def connect(self, url: str, topics: tuple[str, ...] = ()) -> None:
        """Connect and wait (bounded) until ``topics`` are advertised."""
        self.ws = await websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None)
        self._task = asyncio.ensure_future(self._run())
        await self.until(lambda: all(t in self.channels for t in topics) and self.services, 15,
                         f"the bridge to advertise {topics} and its services")

    async def _run(self) -> None:
        async for frame in self.ws:
            now = time.monotonic()
            if isinstance(frame, str):
                op = json.loads(frame)
                self.texts.append(op)
                if op["op"] == "advertise":
                    self.channels.update({c["topic"]: c for c in op["channels"]})
                elif op["op"] == "advertiseServices":
                    self.services.update({s["name"]: s for s in op["services"]})
            elif frame[0] == 1:
                sub, log_time = struct.unpack_from("<IQ", frame, 1)
                self.messages.setdefault(sub, []).append((now, log_time, frame[13:]))
            elif frame[0] == 3:
                call_id, n = struct.unpack_from("<II", frame, 5)
                self.responses[call_id] = frame[13 + n:]

    async def until(self, predicate: Callable[[], bool], timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out after {timeout} s waiting for {what}")
            await asyncio.sleep(0.02)

    def new_id(self) -> int:
        self._next += 1
        return self._next

    async def subscribe(self, topic: str) -> int:
        sub = self.new_id()
        await self.send({"op": "subscribe",
                         "subscriptions": [{"id": sub, "channelId": self.channels[topic]["id"]}]})
        return sub

    async def send(self, op: dict | str | bytes) -> None:
        await self.ws.send(json.dumps(op) if isinstance(op, dict) else op)

    async def set_parameter(self, name: str, value: Any) -> list:
        """setParameters and the answer to it (parameterValues with its id)."""
        request = f"set-{self.new_id()}"
        await self.send({"op": "setParameters", "parameters": [{"name": name, "value": value}],
                         "id": request})
        return (await self.answer(request))["parameters"]

    async def get_parameters(self, names: list[str]) -> list:
        request = f"get-{self.new_id()}"
        await self.send({"op": "getParameters", "parameterNames": names, "id": request})
        return (await self.answer(request))["parameters"]

    def first(self, op: str, key: str, value: Any) -> dict | None:
        """The first JSON op ``op`` received whose ``key`` is ``value``."""
        return next((t for t in self.texts if t.get("op") == op and t.get(key) == value), None)

    async def answer(self, request: str, timeout: float = 10.0) -> dict:
        await self.until(lambda: self.first("parameterValues", "id", request) is not None,
                         timeout, f"the answer to {request}")
        return self.first("parameterValues", "id", request)

    async def call_service(self, name: str, payload: bytes, timeout: float = 10.0) -> tuple[str, Any]:
        """("ok", response JSON) or ("failure", message)."""
        call_id = self.new_id()
        service_id = self.services[name]["id"] if name in self.services else 9999
        await self.send(struct.pack("<BIII", 2, service_id, call_id, 4) + b"json" + payload)
        await self.until(lambda: call_id in self.responses or
                         self.first("serviceCallFailure", "callId", call_id) is not None, timeout,
                         f"the answer to the call of {name}")
        if call_id in self.responses:
            return "ok", json.loads(self.responses[call_id])
        return "failure", self.first("serviceCallFailure", "callId", call_id)["message"]

    def statuses(self, since: int = 0) -> list[str]:
        return [t["message"] for t in self.texts[since:] if t.get("op") == "status"]

    async def close(self) -> None:
        await self.ws.close()
        self._task.cancel()


def chromium_paths() -> tuple[str | None, str | None]:
    """Debian's Chromium and its WebDriver (scripts/setup.sh --with-browser installs both)."""
    return shutil.which("chromium"), shutil.which("chromedriver")


def open_browser(width: int = 1280, height: int = 800):
    """Headless Chromium driven by Selenium through the system chromedriver (nothing is
    downloaded). The caller quits it."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    browser, driver = chromium_paths()
    options = webdriver.ChromeOptions()
    options.binary_location = browser
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                f"--window-size={width},{height}", "--hide-scrollbars"):
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(driver), options=options)


def panel_stats(driver) -> dict:
    return driver.execute_script("return window.contibotPanel || {}")
