#!/usr/bin/env python3
"""Soak: the realtime graph with the recorder for N minutes, and what it cost.

Run through ``scripts/soak.sh --minutes N`` (``--help`` for the options). Starts, as real
processes in their own sessions, the recorder (every topic, into OUT/bag), the plant
(realtime at ``--rate``, held paused until the recorder listens to every topic, so the
bag starts at t = 0), the reference, the four controllers and the controller manager
(``--controller`` active, ``--fallback`` as fallback). It prints, at the start, every
minute and at the end (the start figures 10 s after the plant resumed): the plant's
periods, late cycles, command timeouts, refused and clamped commands, state-to-force
latency; the recorder's losses (its "lost before this one" warnings while it runs, a
lower bound as they are throttled; the exact count from
its recording.json at the end) and bag size; RSS and open file descriptors
(/proc/<pid>/fd) of every node; and at the end a summary table with the RSS growth per
node extrapolated to an hour. Every process it started is stopped (SIGINT, then SIGKILL)
however it ends. Exit code 0 when the run was clean; 1 when a node died, the arm
faulted, the recorder lost messages, a node did not exit with 0 at SIGINT or a process
was left; 2 for bad arguments; 128+N on signal N.
"""
from __future__ import annotations

import argparse
import os
import re
import sys
import tempfile
import time
from pathlib import Path

from contibot_bag.summary import read_summary
from contibot_bringup.robot_graph import loop_readers
from contibot_common.cli import number
from contibot_common.stamps import seconds as stamp_seconds
from contibot_control.registry import LAW_NAMES
from harness import (  # tools/ is on sys.path: the script's own folder
    Interrupted,
    Processes,
    WaitTimeout,
    close_all,
    cpu_seconds,
    dump_json,
    ignore_signals,
    install_signal_handlers,
    open_fds,
    rss_kib,
    table,
    wait_for,
)
from probe import Probe, decode

LAWS = LAW_NAMES
WARM_UP = 10.0   # s after the resume before the start figures


class ArgumentError(Exception):
    pass


class Parser(argparse.ArgumentParser):
    def error(self, message):
        raise ArgumentError(message)


def parse_args(argv: list[str]) -> argparse.Namespace:
    minutes = number(float, 0.0, 24 * 60, "a number of minutes > 0 and <= 1440", open_lo=True)

    def rate(text):
        if not text.isdigit() or not 50 <= int(text) <= 1000:
            raise argparse.ArgumentTypeError(f"must be a whole number of Hz from 50 to 1000, got {text!r}")
        return int(text)

    p = Parser(prog="soak.sh", description="Run the realtime graph with the recorder for N "
               "minutes; print late cycles, losses, RSS and open fds of every node at the start, "
               "every minute and at the end, then a summary. Exit 1 if a node died, the arm "
               "faulted or the recorder lost messages.")
    p.add_argument("--minutes", type=minutes, required=True, metavar="N", help="how long (> 0)")
    p.add_argument("--rate", type=rate, default=200, metavar="HZ", help="plant rate [Hz] (default 200)")
    p.add_argument("--out", metavar="DIR", help="bag, logs and summary go here (created; must be "
                   "empty if it exists; default: a new folder in /tmp)")
    p.add_argument("--controller", choices=LAWS, default="smc",
                   help="active controller (default smc: it holds with the one to two periods of "
                   "realtime delay at 200 Hz; PD+FSMC with the default gains does not)")
    p.add_argument("--fallback", choices=LAWS, default="ctc", help="fallback controller (default ctc)")
    known = {a for action in p._actions for a in action.option_strings}
    unknown = [a for a in argv if a.startswith("-") and a.split("=", 1)[0] not in known
               and not re.fullmatch(r"-?\d+(\.\d*)?", a)]
    if unknown:
        raise ArgumentError(f"unrecognized arguments: {' '.join(unknown)}")
    args = p.parse_args(argv)
    if args.out is not None:
        out = Path(args.out)
        if out.exists() and (not out.is_dir() or any(out.iterdir())):
            raise ArgumentError(f"--out {args.out!r} exists and is not an empty folder")
    return args


def recorder_warned_losses(text: str) -> int:
    return sum(int(n) for n in re.findall(r"(\d+) message\(s\) lost before this one", text))


class Soak:
    def __init__(self, args, say) -> None:
        self.args, self.say = args, say
        self.procs = Processes(args.out / "logs", echo=say)
        self.nodes: dict = {}
        self.samples: list[dict] = []

    def start(self, probe: Probe) -> None:
        from contibot_msgs.msg import ControllerSwitch, PlantStatus
        a = self.args
        self.status = probe.stream(PlantStatus, "/status", depth=100)
        self.switches = probe.stream(ControllerSwitch, "/controller_switch", depth=100, latched=True)
        self.bag = a.out / "bag"
        self.nodes["recorder"] = self.procs.start("contibot_bag", "recorder", params=dict(output=str(self.bag)))
        self.nodes.update(self.procs.start_robot(LAWS, {
            "plant": dict(mode="realtime", publish_rate=float(a.rate), start_paused=True),
            "controller_manager": dict(active_controller=a.controller, fallback_controller=a.fallback)}))
        topics = ["/joint_states", "/clock", "/reference", "/actuator_forces", "/status",
                  "/controller_switch", "/active_controller"]
        topics += [f"/{law}_controller/{x}" for law in LAWS for x in ("actuator_forces", "state")]
        # Every node up (its subscriptions in the graph) and the recorder on every topic.
        wanted = loop_readers(LAWS)
        for t in topics:
            wanted.setdefault(t, []).append("recorder")

        def short():
            return {t: [n for n in ns if n not in probe.subscriber_nodes(t)] for t, ns in wanted.items()}
        try:
            wait_for(lambda: not any(short().values()), 90, "the graph")
        except WaitTimeout:
            raise WaitTimeout(f"timed out after 90 s waiting for subscriptions: "
                              f"{ {t: n for t, n in short().items() if n} }") from None
        for key, p in self.nodes.items():
            if not p.alive():
                raise WaitTimeout(f"{key} exited at start (code {p.returncode}); log {p.log}")
        if not probe.trigger("/plant/resume").success:
            raise WaitTimeout("/plant/resume refused")
        self.t_start = time.monotonic()
        wait_for(lambda: self.plant_status() is not None and self.plant_status().steps > 0, 30,
                 "the plant's first status after resuming")

    def plant_status(self):
        from contibot_msgs.msg import PlantStatus
        last = self.status.last()
        return decode(last[1], PlantStatus) if last else None

    def faults(self) -> list[str]:
        from contibot_msgs.msg import PlantStatus
        found = set()
        for _, data, _, _ in self.status.items:
            m = decode(data, PlantStatus)
            if m.fault or not m.running:
                found.add(m.fault or "not running")
        return sorted(found)

    def died(self) -> list[str]:
        return [f"{k} (exit {p.returncode})" for k, p in self.nodes.items() if not p.alive()]

    def bag_bytes(self) -> int:
        return sum(f.stat().st_size for f in self.bag.glob("*.mcap")) if self.bag.exists() else 0

    def sample(self, label: str) -> dict:
        st = self.plant_status()
        rec_log = self.procs.log(self.nodes["recorder"])
        s = dict(label=label, t=time.monotonic() - self.t_start,
                 nodes={k: dict(pid=p.pid, rss=rss_kib(p.pid), fds=open_fds(p.pid), cpu=cpu_seconds(p.pid))
                        for k, p in self.nodes.items()},
                 status=None if st is None else dict(
                     steps=st.steps, sim_time=st.sim_time, late=st.late_cycles, timeouts=st.command_timeouts,
                     refused=st.refused_commands, clamped=st.clamped_commands, p50=st.latency_p50,
                     p99=st.latency_p99, running=st.running, fault=st.fault,
                     rate=st.publish_rate_achieved),
                 recorder_warned=recorder_warned_losses(rec_log), bag_bytes=self.bag_bytes())
        self.samples.append(s)
        self.print_sample(s)
        return s

    def print_sample(self, s: dict) -> None:
        st = s["status"] or {}
        late_pct = 100.0 * st.get("late", 0) / max(1, st.get("steps", 0))
        self.say(f"{s['label']} (t = {s['t']:.0f} s): plant {st.get('steps', 0)} periods "
                 f"({st.get('rate', 0):.1f} Hz now), late cycles {st.get('late', 0)} ({late_pct:.2f} %), "
                 f"command timeouts {st.get('timeouts', 0)}, refused {st.get('refused', 0)}, clamped "
                 f"{st.get('clamped', 0)}, latency p50 {1e3 * st.get('p50', 0):.2f} / p99 "
                 f"{1e3 * st.get('p99', 0):.2f} ms, fault {st.get('fault') or 'none'}; recorder: "
                 f"{s['recorder_warned']} lost (warnings so far), bag {s['bag_bytes'] / 2**20:.1f} MiB")
        self.say("    RSS MiB / open fds: " + ", ".join(
            f"{k} {(n['rss'] or 0) / 1024:.1f}/{n['fds'] if n['fds'] is not None else '?'}"
            for k, n in s["nodes"].items()))

    def run(self) -> None:
        a = self.args
        end = self.t_start + a.minutes * 60.0
        # The start figures after a short warm-up: the first seconds of messages allocate
        # (queues, caches), which is not growth; the run's time counts from the resume.
        warm = min(WARM_UP, a.minutes * 60.0 / 6.0)
        self.say(f"plant resumed; start figures after a {warm:.0f} s warm-up")
        time.sleep(warm)
        self.sample("start")
        next_tick = self.t_start + 60.0
        while True:
            now = time.monotonic()
            if now >= end:
                break
            if self.died() or self.faults():
                self.say(f"stopping early: died {self.died() or 'none'}, faults {self.faults() or 'none'}")
                break
            if now >= next_tick:
                self.sample(f"minute {round((now - self.t_start) / 60)}")
                next_tick += 60.0
            time.sleep(min(1.0, max(0.0, min(end, next_tick) - time.monotonic())))
        self.final = self.sample("end")
        self.died_during = self.died()
        self.faulted = self.faults()

    def stop(self) -> dict:
        """The recorder first (its recording.json has the exact losses), then the rest."""
        rc = self.procs.stop(self.nodes["recorder"], timeout=20.0)
        try:
            closing = read_summary(self.bag)
        except ValueError as exc:
            self.say(f"soak: {exc}")
            closing = None
        left = self.procs.close()
        codes = {k: p.returncode for k, p in self.nodes.items()}
        return dict(recorder_rc=rc, closing=closing, left=left, codes=codes)


def summary(soak: Soak, stopped: dict) -> tuple[str, list[str]]:
    first, last = soak.samples[0], soak.samples[-1]
    hours = max(1e-9, (last["t"] - first["t"]) / 3600.0)
    rows = []
    for key in soak.nodes:
        a, b = first["nodes"][key], last["nodes"][key]
        ra, rb = (a["rss"] or 0) / 1024, (b["rss"] or 0) / 1024
        cpu = ((b["cpu"] or 0) - (a["cpu"] or 0)) / max(1e-9, last["t"] - first["t"]) * 100
        rows.append([key, str(a["pid"]), f"{ra:.1f}", f"{rb:.1f}", f"{(rb - ra) / hours:+.1f}",
                     str(a["fds"]), str(b["fds"]), f"{cpu:.0f}", str(stopped["codes"][key])])
    text = table(rows, ["node", "pid", "RSS start MiB", "RSS end MiB", "growth MiB/h (extrapolated)",
                        "fds start", "fds end", "CPU % of a core", "exit code"])
    st = last["status"] or {}
    closing = stopped["closing"]
    # The recorder's closing "lost" merges two counts: gaps in the publishers' sequence
    # numbers while it ran (each also logged as a "lost before this one" warning, the
    # first of a burst always) and messages it received but did not write. A SIGINT
    # raises KeyboardInterrupt wherever its main thread is, which can be inside
    # BagWriter.write between counting a message received and writing it: one message
    # "lost" at the stop, not during the run. So: warnings = losses during the run.
    warned = recorder_warned_losses(soak.procs.log(soak.nodes["recorder"]))
    closing_lost = sum(closing["lost"].values()) if closing else 0
    at_stop = closing_lost if not warned else 0
    if closing is None:
        rec_text = "no recording.json (the recorder did not close the bag)"
    else:
        rec_text = (f"{closing['messages']} messages in {closing['files']} file(s), "
                    f"{last['bag_bytes'] / 2**20:.1f} MiB; lost during the run {warned}"
                    + (f"; {at_stop} received at the stop and not written {closing['lost']}" if at_stop else "")
                    + ("" if not warned else f" (closing count {closing['lost']})"))
    fallbacks = []
    from contibot_msgs.msg import ControllerSwitch
    for _, d, _, _ in soak.switches.items:
        m = decode(d, ControllerSwitch)
        if m.reason == "fallback":
            t = stamp_seconds(m.header.stamp)
            fallbacks.append(f"{m.previous}->{m.active} at t={t:.1f} s")
    loop = table([
        ["wall time", f"{last['t']:.0f} s"],
        ["plant periods", f"{st.get('steps', 0)} (expected ~{round(last['t'] * soak.args.rate)})"],
        ["late cycles", f"{st.get('late', 0)} ({100.0 * st.get('late', 0) / max(1, st.get('steps', 0)):.3f} %)"],
        ["command timeouts / refused / clamped",
         f"{st.get('timeouts', 0)} / {st.get('refused', 0)} / {st.get('clamped', 0)}"],
        ["state-to-force latency p50 / p99", f"{1e3 * st.get('p50', 0):.2f} / {1e3 * st.get('p99', 0):.2f} ms"],
        ["arm faults", ", ".join(soak.faulted) or "none"],
        ["fallbacks", ", ".join(fallbacks) or "none"],
        ["recorder", rec_text],
        ["nodes died during the run", ", ".join(soak.died_during) or "none"],
        ["processes left after the stop", ", ".join(f"{p.label} (pid {p.pid})" for p in stopped["left"]) or "none"],
    ], ["figure", "value"])
    problems = []
    if soak.died_during:
        problems.append(f"node(s) died: {soak.died_during}")
    if soak.faulted:
        problems.append(f"the arm faulted: {soak.faulted}")
    if closing is None:
        problems.append("the recorder did not report its losses at close (no readable recording.json)")
    elif warned:
        problems.append(f"the recorder lost messages during the run: {closing['lost']}")
    elif at_stop > 1:
        problems.append(f"the recorder did not write {at_stop} messages it received: {closing['lost']}")
    if at_stop == 1:
        text += ("\n\nnote: the recorder counted 1 message received but not written as it was "
                 "stopped (SIGINT's KeyboardInterrupt inside BagWriter.write), not a loss during the run")
    if stopped["recorder_rc"] != 0:
        problems.append(f"the recorder exited with {stopped['recorder_rc']}")
    if stopped["left"] or soak.procs.left_behind():
        problems.append("processes left after the stop")
    # Every node ends with 0 at SIGINT; any other code (a traceback at shutdown, a SIGKILL
    # after ignoring SIGINT) is a failure. The recorder's own code is reported above, and
    # so is a node that died during the run.
    dead = {d.rsplit(" (exit", 1)[0] for d in soak.died_during}
    unclean = [f"{k} ({'SIGKILL after SIGINT' if soak.nodes[k].escalated else c})"
               for k, c in stopped["codes"].items() if c != 0 and k != "recorder" and k not in dead]
    if unclean:
        problems.append(f"not a clean exit on SIGINT: {', '.join(unclean)} (see their logs)")
    return text + "\n\n" + loop, problems


def main(argv: list[str] | None = None) -> int:
    try:
        args = parse_args(sys.argv[1:] if argv is None else argv)
    except ArgumentError as exc:
        print(f"soak.sh: {exc} (see --help)", file=sys.stderr)
        return 2
    args.out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="contibot-soak-"))
    args.out.mkdir(parents=True, exist_ok=True)
    args.out = args.out.resolve()
    t0 = time.monotonic()

    def say(text: str) -> None:
        print(f"[{time.monotonic() - t0:7.1f} s] {text}", flush=True)

    install_signal_handlers()
    say(f"soak: {args.minutes:g} min at {args.rate} Hz, {args.controller} active ({args.fallback} "
        f"fallback), ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}, out {args.out}")
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    probe = Probe("soak_probe")
    soak = Soak(args, say)
    code, problems, text = 0, [], ""
    try:
        soak.start(probe)
        soak.run()
        stopped = soak.stop()
        text, problems = summary(soak, stopped)
    except Interrupted as exc:
        say(f"interrupted by {exc}: stopping every process started")
        code = exc.code
    except WaitTimeout as exc:
        say(f"FAIL: {exc}")
        problems = [str(exc)]
    finally:
        ignore_signals()
        left = close_all()
        probe.close()
        rclpy.try_shutdown()
    if left:
        problems.append(f"processes left: {[(p.label, p.pid) for p in left]}")
    if text:
        print("\nsummary\n\n" + text, flush=True)
        (args.out / "summary.md").write_text(text + "\n")
    dump_json(args.out / "soak.json", dict(samples=soak.samples, problems=problems,
                                           pids=soak.procs.pids()))
    print(f"\nsoak: {'FAIL: ' + '; '.join(problems) if problems else 'clean'}"
          f"{' (interrupted)' if code else ''}; logs and bag in {args.out}", flush=True)
    if code:
        return code
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
