"""Figures of the live view: the Foxglove bridge and the browser panel over a real graph.

- latency from a joint state to a WebSocket client receiving the scene drawn from it
  (p50 / p99): the time a probe node in this process receives the state from the plant
  over DDS, to the time the client here receives the ``arm_scene`` frame stamped with it,
  so it counts the bridge (DDS hop, scene build, encoding, WebSocket) but not the plant's
  own hop to the probe (~0.3 ms);
- CPU of the bridge process (user + system, % of one core) with no client, with that
  client on the scene, and with the browser panel open, at the plant's rate (500 Hz
  realtime by default);
- the panel's frame rate in headless Chromium: animation frames and scene draws per
  second, counted by the page (``window.contibotPanel``) and read through the driver.

Runs by itself: ``source scripts/env.sh; ROS_DOMAIN_ID=... python bench/bench_viz.py``
(``--help``). Starts every process it needs and stops them all, bounded in time.
"""
from __future__ import annotations

import argparse
import asyncio
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from contibot_common import procfs
from contibot_control.registry import LAW_NAMES

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))   # the supervisor, its probe and the bridge client (shared with the tests)
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


def cpu_seconds(pid: int) -> float:
    seconds = procfs.cpu_seconds(pid)
    if seconds is None:
        raise RuntimeError(f"process {pid} is gone: no CPU time to measure")
    return seconds


def cpu_percent(pid: int, seconds: float) -> float:
    start, t0 = cpu_seconds(pid), time.monotonic()
    time.sleep(seconds)
    return 100.0 * (cpu_seconds(pid) - start) / (time.monotonic() - t0)


async def scene_client(url: str, seconds: float, pid: int) -> tuple[list, float]:
    from bridge_graph import Client
    client = Client()
    await client.connect(url, ("/arm_scene",))
    sub = await client.subscribe("/arm_scene")
    await client.until(lambda: len(client.messages.get(sub, [])) > 10, 20, "scenes")
    start, t0 = cpu_seconds(pid), time.monotonic()
    await asyncio.sleep(seconds)
    cpu = 100.0 * (cpu_seconds(pid) - start) / (time.monotonic() - t0)
    await client.close()
    return client.messages[sub], cpu


def panel_figures(url: str, seconds: float, pid: int, screenshot: Path | None) -> dict:
    from bridge_graph import open_browser, panel_stats
    from harness import wait_for
    driver = open_browser()
    try:
        driver.get(url)
        wait_for(lambda: panel_stats(driver).get("draws", 0) > 10, 30, "the panel to draw")
        before, t0, cpu0 = panel_stats(driver), time.monotonic(), cpu_seconds(pid)
        time.sleep(seconds)
        after, elapsed = panel_stats(driver), time.monotonic() - t0
        cpu = 100.0 * (cpu_seconds(pid) - cpu0) / elapsed
        if screenshot is not None:
            screenshot.parent.mkdir(parents=True, exist_ok=True)
            driver.save_screenshot(str(screenshot))
        return {"panel_animation_fps": (after["frames"] - before["frames"]) / elapsed,
                "panel_scene_draws_per_s": (after["draws"] - before["draws"]) / elapsed,
                "bridge_cpu_pct_panel": cpu}
    finally:
        driver.quit()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rate", type=float, default=500.0, help="plant publish rate [Hz] (500)")
    p.add_argument("--mode", choices=("realtime", "lockstep"), default="realtime")
    p.add_argument("--seconds", type=float, default=8.0, help="length of each measurement (8 s)")
    p.add_argument("--scene-rate", type=float, default=30.0, help="bridge scene_rate [Hz] (30)")
    p.add_argument("--laws", default="pd,smc", help="controllers to run, comma-separated, or 'none' "
                   "(the plant alone: its state at the same rate, the arm at rest; for a machine too "
                   "busy to close a realtime loop)")
    p.add_argument("--no-browser", action="store_true", help="skip the panel figures")
    p.add_argument("--screenshot", type=Path, help="save a panel screenshot (PNG) here")
    p.add_argument("--json", type=Path, help="write the figures here as JSON")
    args = p.parse_args(argv)
    if not (1.0 <= args.rate <= 2000.0 and 1.0 <= args.seconds <= 120.0):
        p.error("--rate must be 1..2000 Hz and --seconds 1..120")
    laws = () if args.laws == "none" else tuple(args.laws.split(","))
    if not set(laws) <= set(LAW_NAMES):
        p.error(f"--laws must name pd, smc, pd_fsmc or ctc (or be none), got {args.laws!r}")

    import rclpy
    from sensor_msgs.msg import JointState

    from bridge_graph import chromium_paths, start_graph
    from contibot_common.conversions import stamp_key
    from contibot_msgs.msg import PlantStatus
    from harness import Processes, wait_for
    from probe import Probe

    sys.setswitchinterval(1e-4)   # the probe's thread and the client's loop share this GIL
    rclpy.init()
    figures: dict = {"plant_rate_hz": args.rate, "mode": args.mode, "laws": args.laws}
    with tempfile.TemporaryDirectory(prefix="bench_viz_") as logs:
        procs = Processes(Path(logs))
        probe = Probe("bench_viz_probe")
        try:
            status = probe.collect(PlantStatus, "status")
            states = probe.collect(JointState, "joint_states", qos=1000)
            graph = start_graph(procs, args.rate, mode=args.mode, laws=laws, scene_rate=args.scene_rate)

            def check_plant() -> None:
                if status and status[-1][1].fault:
                    raise SystemExit(f"bench_viz: the plant faulted ({status[-1][1].fault[:80]}...): "
                                     "this machine is too busy to close the loop at this rate; "
                                     "try --laws none or --mode lockstep")
            pid = graph["bridge"].pid
            wait_for(lambda: status and status[-1][1].sim_time > 1.0, 60, "the plant to run")
            figures["bridge_cpu_pct_idle"] = cpu_percent(pid, args.seconds)
            check_plant()
            scenes, figures["bridge_cpu_pct_scene_client"] = asyncio.run(
                scene_client(graph["ws"], args.seconds, pid))
            seen = {stamp_key(m.header.stamp): t for t, m in list(states)}
            latency = np.array([t - seen[lt] for t, lt, _ in scenes if lt in seen]) * 1e3
            figures.update(scene_latency_ms_p50=float(np.percentile(latency, 50)),
                           scene_latency_ms_p99=float(np.percentile(latency, 99)),
                           scenes_matched=int(latency.size),
                           scene_rate_received_hz=len(scenes) / (scenes[-1][0] - scenes[0][0]))
            check_plant()
            if args.no_browser or None in chromium_paths():
                figures["panel"] = "skipped (no browser: ./scripts/setup.sh --with-browser)"
            else:
                figures.update(panel_figures(graph["panel"], args.seconds, pid, args.screenshot))
            last = status[-1][1]
            figures.update(plant_rate_achieved_hz=last.publish_rate_achieved,
                           plant_late_cycles=int(last.late_cycles), plant_fault=last.fault)
        finally:
            probe.close()
            procs.close()
            rclpy.try_shutdown()
    for key, value in figures.items():
        print(f"{key:32s} {value:10.2f}" if isinstance(value, float) else f"{key:32s} {value}")
    if args.json:
        args.json.write_text(json.dumps(figures, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
