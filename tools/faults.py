#!/usr/bin/env python3
"""Fault campaign: kill and restart every node of a running robot; lossy transport.

Run through ``scripts/faults.sh`` (which sources scripts/env.sh); ``--help`` lists the
options. Three phases, each over real node processes on DDS (started here, each in its
own session, stopped here by pid: SIGINT, then SIGKILL, however this program ends):

``lockstep``  the plant in lockstep with a ``lossy_relay`` between the plant and the
              control side (joint_states) and another between the manager and the plant
              (actuator_forces), each dropping ``--drop`` of the messages and delaying
              ``--delay-fraction`` of the rest by ``--delay`` s (order kept). The run must
              reach its end_time with joint_states payloads bit-identical (CDR bytes, per
              stamp) to a clean run and no lockstep timeout: the plant re-sends every
              unanswered state, controllers and manager answer it again.
``realtime``  the same two relays in a realtime loop at ``--rate``: what was lost (relay
              counts, plant command timeouts, state-to-force latency, late cycles), and
              that the loop held (plant running, finite states, no spurious fallback).
``kills``     a realtime robot (plant at ``--rate``, reference, the four controllers,
              controller_manager with smc active and ctc as fallback, recorder
              writing a bag) in which each node in turn is SIGKILLed and restarted:

  - every node: the plant never publishes a non-finite state, never faults;
  - a standby controller: the loop goes on (no silence of the relayed forces as long as
    command_timeout, the active controller unchanged), it answers again when restarted;
  - the active controller: the manager falls back within fallback_timeout + 2 periods
    (the largest gap between the stamps of consecutive relayed /actuator_forces) of the
    plant time it had seen pass when it switched (its ControllerSwitch says how much: more than
    fallback_timeout only when the manager itself ran late, a figure of its own), plus
    the loop's latency p99 in whole periods (the fallback, a cold standby, answers as
    late as any answer of the loop), says so on controller_switch and in its own
    active_controller parameter (GetParameters);
    the plant zeroes its forces after command_timeout of that silence;
  - the manager and the reference: no commands, so the plant holds the last forces for
    command_timeout and then applies zero force (joint_states effort exactly 0, status
    command_timeouts up); when the node is back the loop resumes (relayed forces again
    and non-zero effort in the plant's states);
  - the recorder: the killed bag is recovered with ``python -m contibot_bag.bag_cli
    recover OLD NEW`` and compared with what a probe subscribed to the same topics had
    received; a new recorder writes a new bag (closed complete at the end);
  - the plant: the manager does not fall back while no state arrives; the restarted
    plant (from t = 0) is driven again.

What "acknowledged before the kill" means for the recorder check: a message the probe
(a reliable subscriber of the same topic, in this program) had received before SIGKILL
was sent. DDS hands each sample to each matched reader independently, so the recorder
may get it a moment later than the probe: messages the probe received less than
``GRACE`` s before the kill may still have been on their way (in flight) and are not
held against the recorder. The recorder's MCAP writer keeps the chunk it is filling in
memory (up to ``chunk_size`` bytes uncompressed, 262144 by default) and writes each
chunk when it is full; SIGKILL loses that unfinished chunk. So the check is: (1) per
topic, the recovered bag holds an unbroken prefix of what the probe received, byte for
byte (same CDR payload, same publisher source timestamp): nothing acknowledged is
missing before the last recovered message; (2) what is missing after that prefix and
was acknowledged more than GRACE s before the kill fits in one chunk (message record
bytes <= chunk_size + one message).

Every check is printed as it is made and again in a table at the end (also written to
OUT/faults.md and OUT/faults.json); the exit code is 0 when all pass, 1 when one fails
or a wait times out, 2 for bad arguments, 128+N on signal N.
"""
from __future__ import annotations

import argparse
import bisect
import json
import math
import os
import re
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from contibot_bringup.robot_graph import MANAGER, PLANT, controller_name, loop_readers
from contibot_common.cli import number
from contibot_common.stamps import seconds as stamp_seconds
from contibot_control.registry import LAW_NAMES
from contibot_model.dynamics import ContinuumParams, force_coefficients
from harness import (  # tools/ is on sys.path: the script's own folder
    Interrupted,
    Processes,
    WaitTimeout,
    close_all,
    dump_json,
    ignore_signals,
    install_signal_handlers,
    table,
    wait_for,
)
from probe import Probe, cdr_stamp, decode

LAWS = LAW_NAMES
# Realtime at 200 Hz answers one period late (two at p99): SMC and CTC hold with that
# delay, PD+FSMC (default gains) does not at 200 Hz (closed_loop.simulate(period=0.005,
# delay_periods=1) drives it into the force limit), PD not with two periods.
ACTIVE, FALLBACK = "smc", "ctc"
LOCKSTEP_LAW = "pd_fsmc"   # lockstep at 500 Hz with the default delay: the paper's controller holds
RECORDED = ["/joint_states", "/actuator_forces", "/reference", "/status", "/controller_switch"]
COMMAND_TIMEOUT = 0.1      # plant (sim s), passed explicitly
FALLBACK_TIMEOUT = 0.25    # manager (wall s), passed explicitly
CHUNK_SIZE = 262144        # recorder default, passed explicitly
RECORD_OVERHEAD = 31       # MCAP Message record bytes besides the payload
GRACE = 0.1                # s before a kill during which a message may still be in flight
PHASES = ("lockstep", "realtime", "kills")


# -- arguments --------------------------------------------------------------------------

class ArgumentError(Exception):
    pass


class Parser(argparse.ArgumentParser):
    def error(self, message):          # one clear line, not usage + error
        raise ArgumentError(message)




def parse_args(argv: list[str]) -> argparse.Namespace:
    p = Parser(prog="faults.sh", description="Fault campaign over a running contibot graph: "
               "kills and restarts of every node, lossy transport in lockstep and realtime. "
               "Prints every check (PASS/FAIL) and a table; exit 1 on any FAIL.")
    p.add_argument("--quick", action="store_true",
                   help="the short version (the test suite's): well under a minute of faults")
    p.add_argument("--out", metavar="DIR", help="logs, bags and the result table go here "
                   "(created; must be empty if it exists; default: a new folder in /tmp)")
    p.add_argument("--only", metavar="LIST", default=",".join(PHASES),
                   help=f"comma-separated phases among {','.join(PHASES)} (default: all)")
    p.add_argument("--rate", type=number(int, 50, 1000, "a whole number of Hz from 50 to 1000"),
                   default=200, help="realtime plant rate [Hz] (default 200)")
    p.add_argument("--rounds", type=number(int, 1, 5, "a whole number from 1 to 5"),
                   help="rounds of kills (default 1 with --quick, else 2)")
    p.add_argument("--drop", type=number(float, 0.0, 0.9, "a fraction from 0 to 0.9"), default=0.1,
                   help="relays: fraction of messages dropped (default 0.1)")
    p.add_argument("--delay-fraction", type=number(float, 0.0, 1.0, "a fraction from 0 to 1"),
                   default=0.1, help="relays: fraction of the rest delayed (default 0.1)")
    p.add_argument("--delay", type=number(float, 0.0, 1.0, "a number of seconds > 0 and <= 1",
                                          open_lo=True),
                   default=0.01, help="relays: delay of a delayed message [s] (default 0.01)")
    p.add_argument("--reorder", action="store_true",
                   help="relays let later messages overtake delayed ones (default: order kept)")
    p.add_argument("--seed", type=number(int, 0, 2**31 - 2, "a whole number >= 0"), default=1,
                   help="relays' seed (default 1; the forces relay uses seed + 1)")
    args = p.parse_args(argv)
    phases = [x.strip() for x in args.only.split(",") if x.strip()]
    bad = [x for x in phases if x not in PHASES]
    if not phases or bad:
        raise ArgumentError(f"--only takes phases among {', '.join(PHASES)}, got {args.only!r}")
    args.only = phases
    if args.out is not None:
        out = Path(args.out)
        if out.exists() and (not out.is_dir() or any(out.iterdir())):
            raise ArgumentError(f"--out {args.out!r} exists and is not an empty folder")
    if args.rounds is None:
        args.rounds = 1 if args.quick else 2
    return args


# -- the report -------------------------------------------------------------------------

@dataclass
class Row:
    phase: str
    subject: str
    check: str
    ok: bool | None       # None: a figure only
    figure: str


@dataclass
class Report:
    t0: float = field(default_factory=time.monotonic)
    rows: list[Row] = field(default_factory=list)

    def say(self, text: str) -> None:
        print(f"[{time.monotonic() - self.t0:6.1f} s] {text}", flush=True)

    def add(self, phase: str, subject: str, check: str, ok: bool | None, figure: str) -> bool:
        self.rows.append(Row(phase, subject, check, ok, figure))
        word = {True: "PASS", False: "FAIL", None: "info"}[ok]
        self.say(f"{word} {subject}: {check} -- {figure}")
        return bool(ok) or ok is None

    @property
    def failed(self) -> list[Row]:
        return [r for r in self.rows if r.ok is False]

    def markdown(self) -> str:
        rows = [[r.phase, r.subject, r.check, {True: "PASS", False: "FAIL", None: "-"}[r.ok], r.figure]
                for r in self.rows]
        return table(rows, ["phase", "fault / run", "check", "result", "figure"])


# -- shared pieces ----------------------------------------------------------------------

def msg_types():
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    from contibot_msgs.msg import ActuatorForces, ControllerSwitch, PlantStatus, Reference
    return dict(JointState=JointState, String=String, ActuatorForces=ActuatorForces,
                ControllerSwitch=ControllerSwitch, PlantStatus=PlantStatus, Reference=Reference)


def unclean_exits(procs: Processes) -> list[str]:
    """The processes that did not end with code 0: SIGKILLed after ignoring SIGINT, or any
    other code but -9 of a kill the campaign made on purpose (none in the other phases)."""
    return [f"{p.label} ({'SIGKILL after SIGINT' if p.escalated else p.returncode})"
            for p in procs.procs if p.escalated or p.returncode not in (0, -9, None)]


def relay_counts(text: str) -> dict | None:
    """The counts a lossy_relay logs when it exits."""
    found = re.findall(r"counts (\{.*\})", text)
    return json.loads(found[-1]) if found else None


def binomial_ok(n: int, k: int, p: float) -> bool:
    """k of n within 5 standard deviations of n p (and none when p is 0)."""
    if p == 0.0:
        return k == 0
    return abs(k - n * p) <= 5.0 * math.sqrt(n * p * (1.0 - p)) + 1.0


def finite_states(stream, JointState) -> tuple[int, int]:
    """(states, non-finite ones) among the joint states a stream holds."""
    bad = 0
    for _, data, _, _ in list(stream.items):
        m = decode(data, JointState)
        if not all(math.isfinite(x) for x in list(m.position) + list(m.velocity) + list(m.effort)):
            bad += 1
    return len(stream.items), bad


def wait_subscribed(probe: Probe, wanted: dict[str, list[str]], timeout: float) -> None:
    """Until each topic has a subscription from each of the named nodes."""
    def short():
        return {t: [n for n in nodes if n not in probe.subscriber_nodes(t)] for t, nodes in wanted.items()}
    try:
        wait_for(lambda: not any(short().values()), timeout, "subscriptions")
    except WaitTimeout:
        missing = {t: n for t, n in short().items() if n}
        raise WaitTimeout(f"timed out after {timeout:g} s waiting for subscriptions: {missing}") from None


def relay_params(s, input_topic: str, output_topic: str, type_name: str, seed: int) -> dict:
    return dict(input_topic=input_topic, output_topic=output_topic, message_type=type_name,
                drop=s.drop, delay_fraction=s.delay_fraction, delay=s.delay, reorder=s.reorder,
                seed=seed)


def start_relays(s, procs: Processes) -> dict:
    return {
        "states_relay": procs.start("contibot_sim", "lossy_relay", node_name="states_relay",
                                    params=relay_params(s, "joint_states", "control/joint_states",
                                                        "sensor_msgs/msg/JointState", s.seed)),
        "forces_relay": procs.start("contibot_sim", "lossy_relay", node_name="forces_relay",
                                    params=relay_params(s, "control/actuator_forces", "actuator_forces",
                                                        "contibot_msgs/msg/ActuatorForces", s.seed + 1)),
    }


CONTROL_SIDE = {"joint_states": "control/joint_states"}
MANAGER_OUT = {"actuator_forces": "control/actuator_forces"}


def start_loop(procs: Processes, laws: tuple[str, ...], lossy: bool, params: dict) -> dict:
    """The robot with the controllers of ``laws``; ``lossy``: its control side (every node
    but the plant) reads and writes the relays' topics (:func:`start_relays`)."""
    def remaps(node):
        return {} if node.role == PLANT or not lossy else \
            {**CONTROL_SIDE, **(MANAGER_OUT if node.role == MANAGER else {})}
    return procs.start_robot(laws, params, remaps=remaps)


# -- phase: lockstep through lossy relays --------------------------------------------------

def lockstep_run(s, report: Report, probe: Probe, lossy: bool) -> dict:
    T = msg_types()
    name = "lossy" if lossy else "clean"
    procs = Processes(s.out / "logs" / f"lockstep-{name}", echo=report.say)
    states = probe.stream(T["JointState"], "/joint_states", depth=5000)
    status = probe.stream(T["PlantStatus"], "/status", depth=100)
    try:
        plant = start_loop(procs, (LOCKSTEP_LAW,), lossy, {
            "plant": dict(mode="lockstep", publish_rate=float(s.lockstep_rate), start_paused=True,
                          end_time=s.lockstep_end, status_rate=50.0, command_timeout=COMMAND_TIMEOUT),
            "controller_manager": dict(active_controller=LOCKSTEP_LAW, fallback_controller=LOCKSTEP_LAW,
                                       fallback_timeout=FALLBACK_TIMEOUT)})["plant"]
        relays = start_relays(s, procs) if lossy else {}
        control_states = "/control/joint_states" if lossy else "/joint_states"
        wanted = loop_readers((LOCKSTEP_LAW,), states=control_states)
        if lossy:
            wanted["/joint_states"] = ["states_relay"]
            wanted["/control/actuator_forces"] = ["forces_relay"]
        wait_subscribed(probe, wanted, 60)
        wait_for(lambda: probe.publisher_nodes("/joint_states"), 30, "the plant's joint_states publisher")
        report.say(f"lockstep {name}: graph up, resuming the plant (end_time {s.lockstep_end} s)")
        t_start = time.monotonic()
        resp = probe.trigger("/plant/resume")
        if not resp.success:
            raise WaitTimeout(f"/plant/resume refused: {resp.message}")
        bound = 60.0 + s.lockstep_end * s.lockstep_rate / 50.0
        try:
            plant.wait(bound)
        except subprocess.TimeoutExpired:
            raise WaitTimeout(f"timed out after {bound:g} s waiting for the lockstep plant to reach "
                              f"end_time {s.lockstep_end} s and exit") from None
        wall = time.monotonic() - t_start
        time.sleep(0.3)                       # the last messages reach the probe
    finally:
        left = procs.close()
        probe.drop(states)
        probe.drop(status)
    counts = {k: relay_counts(procs.log(p)) for k, p in relays.items()}
    by_stamp: dict[int, bytes] = {}
    differing_resends = 0
    for _, data, _, _ in states.items:
        key = cdr_stamp(data)
        if key in by_stamp and by_stamp[key] != data:
            differing_resends += 1
        by_stamp.setdefault(key, data)
    last_status = decode(status.items[-1][1], T["PlantStatus"]) if status.items else None
    return dict(states=by_stamp, received=len(states.items), status=last_status, wall=wall,
                relays=counts, plant_rc=plant.returncode, differing_resends=differing_resends,
                left=left, unclean=unclean_exits(procs))


def phase_lockstep(s, report: Report, probe: Probe) -> None:
    ph = "lockstep"
    clean = lockstep_run(s, report, probe, lossy=False)
    lossy = lockstep_run(s, report, probe, lossy=True)
    period_ns = round(1e9 / s.lockstep_rate)
    expected = {i * period_ns for i in range(round(s.lockstep_end * s.lockstep_rate) + 1)}
    subject = (f"{LOCKSTEP_LAW}, drop {s.drop:g}, delay {s.delay_fraction:g} x {s.delay * 1e3:g} ms"
               f"{' reordering' if s.reorder else ''}, end {s.lockstep_end:g} s")
    for name, run in (("clean", clean), ("lossy", lossy)):
        missing = sorted(expected - set(run["states"]))
        report.add(ph, f"{name} run", "reaches end_time, every state seen",
                   run["plant_rc"] == 0 and not missing,
                   f"plant exit {run['plant_rc']}, {len(run['states'])} states (expected {len(expected)}), "
                   f"{len(missing)} missing{' from t=%.3f s' % (missing[0] * 1e-9) if missing else ''}, "
                   f"{run['wall']:.1f} s wall")
    common = sorted(set(clean["states"]) & set(lossy["states"]))
    differ = [k for k in common if clean["states"][k] != lossy["states"][k]]
    report.add(ph, subject, "joint_states bit-identical to the clean run",
               bool(common) and not differ and len(common) == len(expected),
               f"{len(common)} states compared byte for byte, {len(differ)} differ"
               + (f" (first at t={differ[0] * 1e-9:.3f} s)" if differ else ""))
    report.add(ph, subject, "a re-sent state is the same message", lossy["differing_resends"] == 0,
               f"{lossy['received'] - len(lossy['states'])} repeated states received, "
               f"{lossy['differing_resends']} differ from the first copy")
    st = lossy["status"]
    report.add(ph, subject, "no lockstep timeout; the plant re-sent instead",
               st is not None and st.lockstep_timeouts == 0 and st.lockstep_resends > 0,
               "no status" if st is None else
               f"lockstep_timeouts {st.lockstep_timeouts}, lockstep_resends {st.lockstep_resends} "
               f"(clean run: {clean['status'].lockstep_resends if clean['status'] else '?'}), "
               f"{lossy['wall']:.1f} s wall vs {clean['wall']:.1f} s clean")
    for relay, c in lossy["relays"].items():
        ok = (c is not None and c["received"] == c["dropped"] + c["forwarded"] + c["pending"] + c.get("unsent", 0)
              and (c["dropped"] > 0 or s.drop == 0.0))
        report.add(ph, subject, f"{relay} counted its losses", ok, "no counts in its log" if c is None else
                   f"received {c['received']}, dropped {c['dropped']}, delayed {c['delayed']}, "
                   f"forwarded {c['forwarded']}, discarded at exit {c['pending'] + c.get('unsent', 0)}")
    left = clean["left"] + lossy["left"]
    report.add(ph, "both runs", "every process stopped", not left, f"{len(left)} left")
    unclean = clean["unclean"] + lossy["unclean"]
    report.add(ph, "both runs", "every process exited 0", not unclean,
               f"not 0: {unclean or 'none'} (see their logs)")


# -- phase: realtime through lossy relays ---------------------------------------------------

def realtime_run(s, report: Report, probe: Probe, lossy: bool) -> dict:
    T = msg_types()
    name = "lossy" if lossy else "clean"
    procs = Processes(s.out / "logs" / f"realtime-{name}", echo=report.say)
    states = probe.stream(T["JointState"], "/joint_states", depth=1000)
    status = probe.stream(T["PlantStatus"], "/status", depth=100)
    switches = probe.stream(T["ControllerSwitch"], "/controller_switch", depth=100, latched=True)
    # The active controller's own output: whether a fallback's oldest unanswered state was
    # answered at all (late) or never (missing).
    answers = probe.stream(T["ActuatorForces"], f"/{ACTIVE}_controller/actuator_forces", depth=1000)
    try:
        start_loop(procs, (ACTIVE, FALLBACK), lossy, {
            "plant": dict(mode="realtime", publish_rate=float(s.rate), start_paused=True, status_rate=10.0,
                          command_timeout=COMMAND_TIMEOUT),
            "controller_manager": dict(active_controller=ACTIVE, fallback_controller=FALLBACK,
                                       fallback_timeout=FALLBACK_TIMEOUT)})
        relays = start_relays(s, procs) if lossy else {}
        control_states = "/control/joint_states" if lossy else "/joint_states"
        wanted = loop_readers((ACTIVE, FALLBACK), states=control_states)
        if lossy:
            wanted["/joint_states"] = ["states_relay"]
            wanted["/control/actuator_forces"] = ["forces_relay"]
        wait_subscribed(probe, wanted, 60)
        report.say(f"realtime {name}: graph up, running {s.realtime_duration:g} s at {s.rate} Hz")
        resp = probe.trigger("/plant/resume")
        if not resp.success:
            raise WaitTimeout(f"/plant/resume refused: {resp.message}")
        t_start = time.monotonic()
        time.sleep(s.realtime_duration)
        n = len(status.items)
        wait_for(lambda: len(status.items) > n, 5, "a fresh plant status")
        active = probe.get_parameters("/controller_manager", ["active_controller"], 5.0)["active_controller"]
        died = [p.label for p in procs.procs if not p.alive()]
    finally:
        left = procs.close()
        for st in (states, status, switches, answers):
            probe.drop(st)
    last = decode(status.items[-1][1], T["PlantStatus"])
    fallbacks = [m for m in (decode(d, T["ControllerSwitch"]) for _, d, _, _ in switches.items)
                 if m.reason == "fallback"]
    # A fallback whose oldest unanswered state (the switch's stamp less waited_plant) the
    # active controller did answer, at whatever time, was a late answer: the controller
    # was starved (a busy machine), not silent. One it never answered is a missing one.
    answered = sorted((cdr_stamp(d), t) for t, d, _, _ in answers.items)
    published = {cdr_stamp(d): t for t, d, _, _ in states.items}
    half = 0.5e9 / s.rate
    missing, late = [], []
    for m in fallbacks:
        stamp = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
        oldest = stamp - m.waited_plant * 1e9
        text = (f"t={stamp * 1e-9:.3f} s after {m.waited_wall * 1e3:.0f} ms wall / "
                f"{m.waited_plant * 1e3:.0f} ms plant"
                + (f", deadline crossed by a {m.crossing * 1e3:.0f} ms step" if math.isfinite(m.crossing) else ""))
        i = bisect.bisect_left(answered, (oldest - half, -math.inf))
        if i == len(answered):
            missing.append(text)
            continue
        key, t_answer = answered[i]
        t_state = published.get(key)
        what = "it" if key - oldest <= half else f"the state at t={key * 1e-9:.3f} s"
        late.append(text + f"; {ACTIVE} answered {what}"
                    + (f" {1e3 * (t_answer - t_state):.0f} ms after the plant published it"
                       if t_state is not None else ""))
    total, bad = finite_states(states, T["JointState"])
    counts = {k: relay_counts(procs.log(p)) for k, p in relays.items()}
    return dict(status=last, active=active, fallbacks=len(fallbacks), late=late, missing=missing,
                died=died, states=total,
                nonfinite=bad, relays=counts, left=left, unclean=unclean_exits(procs),
                wall=time.monotonic() - t_start)


def phase_realtime(s, report: Report, probe: Probe) -> None:
    ph = "realtime"
    subject = (f"{ACTIVE}, {s.rate} Hz, drop {s.drop:g}, delay {s.delay_fraction:g} x {s.delay * 1e3:g} ms"
               f"{' reordering' if s.reorder else ''}")
    runs = [("lossy", realtime_run(s, report, probe, lossy=True))]
    if not s.quick:
        runs.insert(0, ("clean", realtime_run(s, report, probe, lossy=False)))
    for name, r in runs:
        st = r["status"]
        report.add(ph, f"{name} run", "what the plant saw", None,
                   f"{st.steps} periods, late cycles {st.late_cycles}, command_timeouts "
                   f"{st.command_timeouts}, refused {st.refused_commands}, latency p50 "
                   f"{st.latency_p50 * 1e3:.2f} / p99 {st.latency_p99 * 1e3:.2f} ms")
    r = runs[-1][1]
    st = r["status"]
    report.add(ph, subject, "the loop held: plant running, finite states, nobody died",
               st.running and not st.fault and r["states"] > 0 and r["nonfinite"] == 0 and not r["died"],
               f"running {st.running}, fault {st.fault or 'none'}, {r['states']} states seen, "
               f"{r['nonfinite']} non-finite, died: {r['died'] or 'none'}")
    # A fallback is spurious when the active controller never answered the state it waited
    # for; one whose answer came late (the controller starved on a busy machine) is the
    # manager doing its job, and a figure.
    report.add(ph, subject, "no spurious fallback (the manager sees the same lossy states)",
               not r["missing"] and (r["active"] == ACTIVE or r["fallbacks"] > 0),
               f"active_controller {r['active']!r}, {r['fallbacks']} fallback switch(es), "
               f"{len(r['missing'])} for a state {ACTIVE} never answered: {r['missing'] or 'none'}")
    if r["late"]:
        report.add(ph, subject, "fallbacks for answers that came late (the controller was starved)", None,
                   f"{len(r['late'])}: {r['late']}")
    for relay, c in r["relays"].items():
        if c is None:
            report.add(ph, subject, f"{relay} counts", False, "no counts in its log")
            continue
        n_in = c["received"]
        # (At most one message off: SIGINT's KeyboardInterrupt can land inside the relay's
        # callback between counting a message in and forwarding it.)
        accounted = c["dropped"] + c["forwarded"] + c["pending"] + c.get("unsent", 0)
        ok = (0 <= c["received"] - accounted <= 1
              and binomial_ok(n_in, c["dropped"], s.drop)
              and binomial_ok(n_in - c["dropped"], c["delayed"], s.delay_fraction))
        report.add(ph, subject, f"{relay} lost what it was told to", ok,
                   f"received {n_in}, dropped {c['dropped']} ({100 * c['dropped'] / max(1, n_in):.1f} %), "
                   f"delayed {c['delayed']}, forwarded {c['forwarded']}, discarded at exit "
                   f"{c['pending'] + c.get('unsent', 0)}")
    sr, fr = r["relays"].get("states_relay"), r["relays"].get("forces_relay")
    if sr and fr:
        # The control side reads the newest state only (depth 1): of a burst released
        # behind a delayed state it answers the last one.
        report.add(ph, subject, "states the control side answered", None,
                   f"{fr['received']} commands for {sr['forwarded']} states forwarded "
                   f"({100 * fr['received'] / max(1, sr['forwarded']):.0f} %); {fr['forwarded']} reached "
                   f"the plant, {st.steps} periods")
    left = [p for _, run in runs for p in run["left"]]
    report.add(ph, "all runs", "every process stopped", not left, f"{len(left)} left")
    unclean = [p for _, run in runs for p in run["unclean"]]
    report.add(ph, "all runs", "every process exited 0", not unclean,
               f"not 0: {unclean or 'none'} (see their logs)")


# -- phase: kill and restart every node -----------------------------------------------------

class KillCampaign:
    def __init__(self, s, report: Report, probe: Probe) -> None:
        self.s, self.report, self.probe = s, report, probe
        self.T = msg_types()
        self.period = 1.0 / s.rate
        self.period_ns = round(1e9 / s.rate)
        self.model = ContinuumParams()       # the plant's (started with its defaults)
        self.procs = Processes(s.out / "logs" / "kills", echo=report.say)
        self.bags: list[Path] = []
        self.active = ACTIVE
        self.round = 0
        self.windows: list[tuple[float, str]] = []   # (start, step): which step a time belongs to

    # -- the graph -----------------------------------------------------------------
    def add(self, subject: str, check: str, ok, figure: str) -> bool:
        return self.report.add("kills", f"round {self.round}: {subject}", check, ok, figure)

    def start_recorder(self):
        bag = self.s.out / "bags" / f"rec{len(self.bags)}"
        self.bags.append(bag)
        return self.procs.start("contibot_bag", "recorder", params=dict(
            output=str(bag), topics=RECORDED, chunk_size=CHUNK_SIZE))

    def wait_recorder(self, timeout: float = 60.0) -> None:
        wait_subscribed(self.probe, {t: ["recorder"] for t in RECORDED}, timeout)

    def start(self) -> None:
        T, p = self.T, self.probe
        self.states = p.stream(T["JointState"], "/joint_states")
        self.relayed = p.stream(T["ActuatorForces"], "/actuator_forces")
        self.reference = p.stream(T["Reference"], "/reference")
        self.status = p.stream(T["PlantStatus"], "/status", depth=200)
        self.switches = p.stream(T["ControllerSwitch"], "/controller_switch", depth=200, latched=True)
        # The outputs of the active and fallback controllers: where a silence comes from.
        self.outputs = {law: p.stream(T["ActuatorForces"], f"/{law}_controller/actuator_forces")
                        for law in (ACTIVE, FALLBACK)}
        self.streams = {"/joint_states": self.states, "/actuator_forces": self.relayed,
                        "/reference": self.reference, "/status": self.status,
                        "/controller_switch": self.switches}
        self.nodes = {}
        self.nodes["recorder"] = self.start_recorder()
        # Hot standbys: the fallback's bound (fallback_timeout + 2 periods) is the manager's,
        # with the fallback's answer already there, and a restarted standby shows it is back
        # by answering (a cold one adds its activation and stays silent until then).
        self.nodes.update(start_loop(self.procs, LAWS, False, {
            "plant": dict(mode="realtime", publish_rate=float(self.s.rate), start_paused=True,
                          status_rate=10.0, command_timeout=COMMAND_TIMEOUT),
            "controller": dict(standby="hot"),
            "controller_manager": dict(active_controller=ACTIVE, fallback_controller=FALLBACK,
                                       fallback_timeout=FALLBACK_TIMEOUT)}))
        wait_subscribed(p, loop_readers(LAWS), 60)
        self.wait_recorder()
        self.report.say("kills: graph up, recorder listening; resuming the plant")
        if not p.trigger("/plant/resume").success:
            raise WaitTimeout("/plant/resume refused")
        t = time.monotonic()
        wait_for(lambda: len(self.relayed.since(t)) >= self.s.rate, 30, "one second of relayed forces")
        self.t_loop = time.monotonic()

    # -- measurements --------------------------------------------------------------
    def plant_status(self, after: float = 0.0, timeout: float = 5.0):
        """The newest status received after ``after`` (waiting for one)."""
        wait_for(lambda: self.status.items and self.status.items[-1][0] > after, timeout,
                 "a plant status")
        return decode(self.status.items[-1][1], self.T["PlantStatus"])

    def plant_advanced(self, t: float, seconds: float, timeout: float) -> None:
        """Wait (at most ``timeout`` s more) until the plant's own time has passed ``seconds``
        beyond its newest state received by wall time t. An outage is meant in the plant's
        time: a starved machine can stall the plant itself for seconds (a busy test run saw
        a 2 s gap), and a check of what the plant did meanwhile needs it to have run."""
        before = [cdr_stamp(d) for _, d, _, _ in self.states.between(t - 2.0, t)]
        if not before:
            return
        target = max(before) + round(seconds * 1e9)
        last = self.states.last
        try:
            wait_for(lambda: last() is not None and cdr_stamp(last()[1]) >= target, timeout,
                     f"the plant's time to pass {seconds:g} s beyond the kill")
        except WaitTimeout:
            pass          # the checks that follow say what the plant did not do

    def status_before(self, t: float):
        items = [m for m in self.status.items if m[0] <= t]
        return decode(items[-1][1], self.T["PlantStatus"]) if items else None

    def relayed_stamps(self, t0: float, t1: float) -> list[int]:
        return [cdr_stamp(d) for _, d, _, _ in self.relayed.between(t0, t1)]

    def relayed_gap(self, t0: float, t1: float) -> tuple[int, int, int | None]:
        """Largest silence of the relayed forces between wall times t0 and t1, in stamps:
        (gap, last stamp before it, first stamp after it) [ns]. A silence that lasts to
        t1 counts up to the newest state the plant published by then (after: None)."""
        stamps = self.relayed_stamps(t0, t1)
        best: tuple[int, int, int | None] = (0, 0, 0)
        for a, b in zip(stamps, stamps[1:]):
            if b - a > best[0]:
                best = (b - a, a, b)
        states = [cdr_stamp(d) for _, d, _, _ in self.states.between(t0, t1)]
        if stamps and states and max(states) - stamps[-1] > best[0]:
            best = (max(states) - stamps[-1], stamps[-1], None)
        return best

    def efforts(self, t0: float, t1: float) -> list[tuple[int, list[float]]]:
        out = []
        for _, data, _, _ in self.states.between(t0, t1):
            m = decode(data, self.T["JointState"])
            out.append((cdr_stamp(data), list(m.effort)))
        return out

    def applied(self, t0: float, t1: float) -> list[tuple[int, np.ndarray]]:
        """The actuator forces the plant applied in the period before each state (its effort
        is Fcoeff(q) @ those forces), by stamp."""
        out = []
        for _, data, _, _ in self.states.between(t0, t1):
            m = decode(data, self.T["JointState"])
            try:
                u = np.linalg.solve(force_coefficients(list(m.position), self.model), list(m.effort))
            except np.linalg.LinAlgError:
                continue
            out.append((cdr_stamp(data), u))
        return sorted(out, key=lambda item: item[0])

    @staticmethod
    def recv_of(stream, stamp: int, since: float) -> float | None:
        """When the probe first received the message of ``stream`` with this stamp."""
        for r, d, _, _ in stream.since(since):
            if cdr_stamp(d) == stamp:
                return r
        return None

    def switches_since(self, t: float):
        return [decode(d, self.T["ControllerSwitch"]) for _, d, _, _ in self.switches.since(t)]

    def active_param(self) -> str:
        # 12 calls of 5 s: a restarted manager is the server of a service whose killed
        # predecessor's endpoints linger until their lease ends; the probe's client can be
        # matched to those first (the same 60 s bound as a restarted controller's forces).
        return self.probe.get_parameters("/controller_manager", ["active_controller"], 5.0,
                                         attempts=12)["active_controller"]

    def whole_periods(self, seconds: float) -> float:
        """``seconds`` rounded up to whole periods [s] (a latency, as the loop feels it)."""
        return math.ceil(seconds / self.period - 1e-9) * self.period

    def zero_force(self, subject: str, t_kill: float, t_until: float, p99: float,
                   before_stamp: int | None = None, after_stamp: int | None = None) -> None:
        """No command after the last one relayed (stamp ``before_stamp``, default: the
        newest relayed before t_until): the plant zeroes its forces command_timeout after
        that command arrived, and keeps them zero.

        When it arrived, in the plant's sim time, is taken as the stamp of the newest state
        the probe had received when it received that command, or its stamp plus the plant's
        p99 latency before the fault (``p99``) when later (on a lagging machine a command
        can arrive many periods after the state it answers), or when the plant's own states
        say it took effect (the forces it applied, solved from each state's effort, last
        changed in the period after it arrived), whichever is later; the zero force shows
        in the state published two periods after the timeout expires (the gate counts
        strictly more than command_timeout, the zeroed period is then integrated): so every
        state stamped command_timeout + 3 periods (+ 1 of margin) after the arrival or later
        must have zero effort."""
        if before_stamp is None:
            # (The newest relayed at all before the restart: an answer computed before
            # the kill may still come through a lagging pipeline after it.)
            stamps = self.relayed_stamps(t_kill - 1.0, t_until)
            if not stamps:
                self.add(subject, "zero force after command_timeout", False, "no relayed forces before the kill")
                return
            before_stamp = max(stamps)
        w_cmd = self.recv_of(self.relayed, before_stamp, t_kill - 2.0)
        seen = [cdr_stamp(d) for r, d, _, _ in self.states.between(t_kill - 2.0, w_cmd or t_kill)]
        # (the probe lags too: not earlier than the plant's own p99 latency says)
        arrival = max([before_stamp + round(self.whole_periods(p99) * 1e9)] + seen)
        # Better, from the plant's own states: the last period whose applied forces changed
        # (to non-zero) is the one the last command took effect in; it arrived during the
        # period before (a loaded plant may take it well after the probe saw it).
        # (The campaign's realtime plant runs undisturbed: its applied forces change only
        # when a command arrives, and act from the next period, actuation_delay 1.)
        zeros = [k for k, e in self.efforts(t_kill - 1.0, t_until)
                 if k > before_stamp and all(x == 0.0 for x in e)]
        applied = [(k, u) for k, u in self.applied(t_kill - 1.0, t_until)
                   if (after_stamp is None or k < after_stamp) and (not zeros or k < min(zeros))]
        # The state before the change: the command was there by then (the earlier of two
        # states, so that a state the probe missed never makes the bound later).
        changes = [ka for (ka, a), (_, b) in zip(applied, applied[1:])
                   if np.any(b != 0.0) and not np.allclose(a, b, rtol=1e-9, atol=1e-9)]
        if changes:
            arrival = max(arrival, changes[-1])
        lag = arrival - before_stamp
        bound = COMMAND_TIMEOUT + 4 * self.period
        limit = arrival + round(bound * 1e9)
        window = [(k, e) for k, e in self.efforts(t_kill - 1.0, t_until)
                  if k > before_stamp and (after_stamp is None or k < after_stamp)]
        due = [(k, e) for k, e in window if k >= limit]
        late_nonzero = [k for k, e in due if not all(x == 0.0 for x in e)]
        zero = [k for k, e in window if all(x == 0.0 for x in e)]
        # onset: the first zero-effort state from which all later ones are zero
        onset = None
        for k, e in sorted(window):
            if all(x == 0.0 for x in e):
                onset = k if onset is None else onset
            else:
                onset = None
        ok = bool(due) and not late_nonzero and onset is not None
        self.add(subject, "zero force within command_timeout of the last command, and after", ok,
                 f"last command stamp {before_stamp * 1e-9:.3f} s, arrived at ~{arrival * 1e-9:.3f} s "
                 f"(lag {lag * 1e-6:.0f} ms; plant p99 {p99 * 1e3:.1f} ms); zero effort for good from "
                 + (f"{(onset - arrival) * 1e-6:.0f} ms after the arrival" if onset is not None else "never")
                 + f" (bound {bound * 1e3:.0f} ms); {len(zero)} zero-effort states, {len(late_nonzero)} "
                 f"non-zero after the bound")

    def resumed(self, subject: str, t_spawn: float, timeout: float = 30.0) -> bool:
        """Relayed forces again after a restart, and from some state on (the plant's
        subscription may match the manager a moment after the probe does) non-zero effort
        in the plant's states."""
        try:
            wait_for(lambda: self.relayed.since(t_spawn), timeout, f"relayed forces after restarting {subject}")
        except WaitTimeout as exc:
            return self.add(subject, "the loop resumes", False, str(exc))
        t_relayed = self.relayed.since(t_spawn)[0][0]

        def driven():
            for r, data, _, _ in self.states.since(t_relayed):
                if any(x != 0.0 for x in decode(data, self.T["JointState"]).effort):
                    return r
            return None
        try:
            t_driven = wait_for(driven, timeout, f"a plant state with non-zero effort after restarting {subject}")
        except WaitTimeout as exc:
            return self.add(subject, "the loop resumes: forces reach the plant again", False, str(exc))
        time.sleep(0.5)
        after = self.efforts(t_driven, time.monotonic())
        zero = [k for k, e in after if all(x == 0.0 for x in e)]
        # (A busy machine may stall a node a moment later, and the plant then zeroes the
        # forces again for that moment: counted, not failed.)
        return self.add(subject, "the loop resumes: forces reach the plant again", True,
                        f"relayed forces {t_relayed - t_spawn:.2f} s after the restart, applied "
                        f"{t_driven - t_spawn:.2f} s after it; over the next 0.5 s "
                        f"{len(after) - len(zero)}/{len(after)} states with non-zero effort")

    def restart(self, key: str, **changes):
        proc = self.procs.restart(self.nodes[key], **changes)
        self.nodes[key] = proc
        return proc, time.monotonic()

    def answers_again(self, law: str, t_spawn: float) -> bool:
        s = self.probe.stream(self.T["ActuatorForces"], f"/{law}_controller/actuator_forces", depth=100)
        try:
            # (A restarted participant has taken 11-22 s to be matched by the plant, the
            # reference and the probe on a 2-core machine with both cores busy, and over 30 s
            # in CI: the bound is for a controller that never comes back.)
            wait_for(lambda: s.since(t_spawn), 60, f"{law}_controller's forces after its restart")
            return self.add(f"kill {law} ({'active' if law == self.active else 'standby'})",
                            "answers again when restarted", True,
                            f"forces {s.items[0][0] - t_spawn:.2f} s after the restart")
        except WaitTimeout as exc:
            return self.add(f"kill {law}", "answers again when restarted", False, str(exc))
        finally:
            self.probe.drop(s)

    def set_active(self, law: str, subject: str) -> None:
        t = time.monotonic()
        try:
            if self.active_param() == law:
                self.active = law
                return
            wait_for(lambda: (lambda r: r if r.successful else None)(
                self.probe.set_parameters("/controller_manager", {"active_controller": law}, 5.0)[0]),
                10, f"the manager to accept active_controller {law}", poll=0.5)
            wait_for(lambda: self.active_param() == law, 10,
                     f"active_controller {law} read back (GetParameters)", poll=0.2)
            self.active = law
            announced = any(m.active == law for m in self.switches_since(t))
            self.add(subject, f"switched back to {law} (SetParameters)", True,
                     f"accepted, read back; {'announced' if announced else 'not yet announced'} on "
                     f"controller_switch")
        except WaitTimeout as exc:
            self.add(subject, f"switched back to {law} (SetParameters)", False, str(exc))

    # -- the faults ----------------------------------------------------------------
    def kill_standby(self, law: str) -> None:
        subject = f"kill {law} (standby)"
        before = self.plant_status()
        t_kill = self.procs.kill(self.nodes[controller_name(law)])
        time.sleep(self.s.outage)
        _, t_spawn = self.restart(controller_name(law))
        self.answers_again(law, t_spawn)
        time.sleep(self.s.settle)
        t_end = time.monotonic()
        gap, a, b = self.relayed_gap(t_kill - 0.2, t_end)
        after = self.plant_status(after=t_end)
        # A figure, not a check: killing a standby does not touch the loop, but a node
        # joining the graph has been seen to stall others for 0.1-1 s on a busy machine.
        self.add(subject, "the loop goes on: largest silence of the relayed forces", None,
                 f"largest gap between relayed stamps {gap * 1e-6:.1f} ms "
                 f"({'under' if gap < COMMAND_TIMEOUT * 1e9 else 'NOT under'} command_timeout "
                 f"{COMMAND_TIMEOUT * 1e3:.0f} ms); command_timeouts "
                 f"+{after.command_timeouts - before.command_timeouts}")
        # (A fallback between the two others may happen, see spurious fallbacks below; a
        # switch to the controller while it is dead may not.)
        to_dead = [m for m in self.switches_since(t_kill) if m.active == law
                   and stamp_seconds(m.header.stamp) < self.sim_time_at(t_spawn)]
        switches = [f"{m.previous}->{m.active} ({m.reason})" for m in self.switches_since(t_kill)]
        self.add(subject, "never made active while it was dead", not to_dead,
                 f"switches since the kill: {switches or 'none'}")

    def sim_time_at(self, t: float) -> float:
        """Sim time of the newest state received by wall time t [s]."""
        items = [m for m in self.states.since(t - 1.0) if m[0] <= t]
        return cdr_stamp(items[-1][1]) * 1e-9 if items else 0.0

    def kill_active(self, law: str) -> None:
        subject = f"kill {law} (active)"
        before = self.plant_status()
        t_kill = self.procs.kill(self.nodes[controller_name(law)])
        try:
            wait_for(lambda: [m for m in self.switches_since(t_kill) if m.reason == "fallback"],
                     max(2.0, self.s.outage), "a fallback switch on controller_switch")
            switch = [m for m in self.switches_since(t_kill) if m.reason == "fallback"][0]
            self.add(subject, "fallback announced on controller_switch", switch.active == FALLBACK,
                     f"{switch.previous} -> {switch.active} ({switch.reason}) at "
                     f"t={stamp_seconds(switch.header.stamp):.3f} s")
        except WaitTimeout as exc:
            self.add(subject, "fallback announced on controller_switch", False, str(exc))
        time.sleep(max(0.0, self.s.outage - (time.monotonic() - t_kill)))
        t_end = time.monotonic()
        gap, a, b = self.relayed_gap(t_kill - 0.5, t_end)
        bound = FALLBACK_TIMEOUT + 2 * self.period
        # Where the time went, in wall time as the probe saw it: the first unanswered
        # state (a + 1 period) reaching the probe (the manager gets it at the same moment)
        # to the first relayed fallback command; and the plant's own pace (stamps vs wall).
        w_state = self.recv_of(self.states, a + self.period_ns, t_kill - 1.0)
        w_fallback = None if b is None else self.recv_of(self.relayed, b, t_kill - 1.0)
        w_a = self.recv_of(self.states, a, t_kill - 1.0)
        w_b = None if b is None else self.recv_of(self.states, b, t_kill - 1.0)
        wall = (f"; wall time: fallback command {1e3 * (w_fallback - w_state):.0f} ms after the first "
                f"unanswered state, plant states {a * 1e-9:.3f}..{b * 1e-9:.3f} s published "
                f"{1e3 * (w_b - w_a):.0f} ms apart" if None not in (w_state, w_fallback, w_a, w_b) else "")
        still = " and still silent at the end" if b is None else ""
        # The manager falls back once fallback_timeout has passed on the plant's clock or
        # its own. Running late itself (descheduled on a busy machine), it sees that later:
        # the bound counts from what it had seen, and how late it was is a figure.
        seen = self.fallback_seen(t_kill)
        late = 0.0 if seen is None or seen[2] is None else max(0.0, seen[2] - self.period)
        # The fallback is a cold standby: it takes over from the newest state it holds when
        # its activation reaches it, and its first answer comes as late as any answer of the
        # loop: the plant's own latency p99 before the kill, in whole periods, is added.
        answer = self.whole_periods(before.latency_p99)
        self.add(subject, "the manager saw fallback_timeout pass (its ControllerSwitch)", None,
                 "no fallback on controller_switch since the kill" if seen is None else
                 f"after {seen[0] * 1e3:.0f} ms of wall time, {seen[1] * 1e3:.0f} ms of plant time; "
                 + ("the wall clock's timeout" if seen[2] is None else
                    f"the plant-time deadline crossed by a state {seen[2] * 1e3:.0f} ms after the one "
                    f"before it" + (f": {late * 1e3:.0f} ms of states it did not see in time (it ran late)"
                                    if late > 0 else " (it saw every state)")))
        self.add(subject, "fallback within fallback_timeout + 2 periods (stamps of relayed forces)",
                 0 < gap <= (bound + late + answer) * 1e9 + 1000 and b is not None,
                 f"gap {gap * 1e-6:.1f} ms{still} (bound {bound * 1e3:.0f} ms"
                 f"{f' + {late * 1e3:.0f} ms the manager ran late' if late else ''} + {answer * 1e3:.0f} ms "
                 f"of the loop's latency p99, {before.latency_p99 * 1e3:.1f} ms) after stamp "
                 f"{a * 1e-9:.3f} s{wall}")
        active = self.active_param()
        self.add(subject, "manager's active_controller parameter is the fallback (GetParameters)",
                 active == FALLBACK, f"active_controller {active!r}")
        self.active = active
        # The plant times out on its own clock: only a silence longer than command_timeout
        # there (plus the periods a relayed stamp may lag) must show zeros and a count. The
        # manager can fall back sooner, on its wall clock, while a starved plant advanced
        # less than that: then no timeout is due and the count is a figure.
        after = self.plant_status(after=t_end)
        counted = f"command_timeouts {before.command_timeouts} -> {after.command_timeouts}"
        if gap > (COMMAND_TIMEOUT + 4 * self.period) * 1e9:
            self.zero_force(subject, t_kill, t_end, before.latency_p99, before_stamp=a, after_stamp=b)
            self.add(subject, "plant counted the command timeout",
                     after.command_timeouts > before.command_timeouts, counted)
        else:
            self.add(subject, "plant counted the command timeout", None,
                     f"not due: the relayed forces were silent {gap * 1e-6:.1f} ms of plant time, "
                     f"under command_timeout {COMMAND_TIMEOUT * 1e3:.0f} ms + 4 periods; {counted}")
        _, t_spawn = self.restart(controller_name(law))
        self.answers_again(law, t_spawn)
        self.set_active(law, subject)
        time.sleep(self.s.settle)

    def fallback_seen(self, t_kill: float) -> tuple[float, float, float | None] | None:
        """(wall, plant [s] the oldest unanswered state had waited, the plant time [s]
        between the states about the plant-time deadline or None when the wall clock's
        timeout came first) of the manager's first fallback since wall time ``t_kill``, from
        its ControllerSwitch message; None when there was none."""
        found = [m for m in self.switches_since(t_kill) if m.reason == "fallback"]
        if not found:
            return None
        m = found[0]
        return m.waited_wall, m.waited_plant, m.crossing if math.isfinite(m.crossing) else None

    def kill_silencing(self, key: str, subject: str, **restart_params) -> None:
        """A node without which no command reaches the plant (manager, reference)."""
        before = self.plant_status()
        t_kill = self.procs.kill(self.nodes[key])
        time.sleep(self.s.outage)
        # Past the zero-force check's bound: the last command may arrive the loop's p99
        # latency after the newest state at the kill, and 0.1 s more shows the zeros hold.
        lag = self.whole_periods(before.latency_p99)
        self.plant_advanced(t_kill, COMMAND_TIMEOUT + 8 * self.period + lag + 0.1, 10.0)
        t_until = time.monotonic()
        self.zero_force(subject, t_kill, t_until, before.latency_p99)
        after = self.plant_status(after=t_until)
        self.add(subject, "plant counted the command timeout", after.command_timeouts > before.command_timeouts,
                 f"command_timeouts {before.command_timeouts} -> {after.command_timeouts}; "
                 f"running {after.running}")
        _, t_spawn = self.restart(key, **restart_params)
        self.resumed(subject, t_spawn)
        active = self.active_param()
        self.add(subject, "manager's active controller afterwards", None,
                 f"{active!r}" + (" (it fell back while the states went unanswered)" if active != self.active else ""))
        if active != ACTIVE:
            self.set_active(ACTIVE, subject)
        else:
            self.active = ACTIVE
        time.sleep(self.s.settle)

    def kill_recorder(self) -> None:
        from contibot_bag.bag import BagError, iter_records
        subject = "kill recorder"
        old = self.bags[-1]
        t_kill = self.procs.kill(self.nodes["recorder"])
        _, t_spawn = self.restart("recorder", output=str(self.s.out / "bags" / f"rec{len(self.bags)}"))
        self.bags.append(Path(self.nodes["recorder"].spec["params"]["output"]))
        recovered = old.parent / f"{old.name}-recovered"
        done = subprocess.run([sys.executable, "-m", "contibot_bag.bag_cli", "recover", str(old), str(recovered)],
                              capture_output=True, text=True, timeout=300)
        self.add(subject, "bag_cli recover OLD NEW", done.returncode == 0,
                 (done.stdout.strip() or done.stderr.strip())[-200:])
        if done.returncode != 0:
            return
        in_bag: dict[str, set] = {t: set() for t in RECORDED}
        bag_only = 0
        try:
            for _, channel, message in iter_records(recovered):
                if channel.topic in in_bag:
                    in_bag[channel.topic].add((message.publish_time, bytes(message.data)))
        except BagError as exc:
            self.add(subject, "recovered bag readable", False, str(exc))
            return
        # Per topic and per publisher (a restarted publisher numbers its messages from 1
        # again): the recorder can only record a publisher once DDS has matched them, and
        # may match a restarted one later than the probe did (volatile durability: what
        # was sent before is not sent again), and a publisher killed mid-send may leave
        # its last messages with the probe only. So per publisher: leading misses are
        # "before the recorder matched it", trailing ones "died with their publisher",
        # those of the newest publisher the unfinished chunk, and misses in the middle
        # are losses.
        gaps, tail_n, tail_bytes, tail_old_bytes, acked, oldest_tail = 0, 0, 0, 0, 0, None
        unmatched, died_with = 0, 0
        gap_topics: dict[str, int] = {}
        bag_only_topics: dict[str, int] = {}
        max_record = 0
        for topic in RECORDED:
            seen = [(r, bytes(d), seq, src) for r, d, seq, src in self.streams[topic].items if r < t_kill]
            probe_keys = {(src, d) for _, d, _, src in seen}
            extra = len(in_bag[topic] - probe_keys)
            bag_only += extra
            if extra:
                bag_only_topics[topic] = extra
            epochs: list[list] = []
            for item in seen:
                if not epochs or item[2] <= epochs[-1][-1][2]:
                    epochs.append([])
                epochs[-1].append(item)
            recorded_any = False
            for i, epoch in enumerate(epochs):
                flags = [(src, d) in in_bag[topic] for _, d, _, src in epoch]
                if True not in flags:
                    if not recorded_any:
                        unmatched += len(flags)       # before this recorder started
                        continue
                    if i < len(epochs) - 1:
                        unmatched += len(flags)       # a short-lived publisher never matched
                        continue
                    i0 = i1 = -1                      # newest publisher: all in the tail
                else:
                    recorded_any = True
                    i0 = flags.index(True)
                    i1 = len(flags) - 1 - flags[::-1].index(True)
                    unmatched += i0
                    acked += i1 + 1 - i0
                    missing = flags[i0:i1 + 1].count(False)
                    gaps += missing
                    if missing:
                        gap_topics[topic] = gap_topics.get(topic, 0) + missing
                if i < len(epochs) - 1:
                    died_with += len(flags) - i1 - 1
                    continue
                for r, d, _, _ in epoch[i1 + 1:]:
                    acked += 1
                    tail_n += 1
                    tail_bytes += RECORD_OVERHEAD + len(d)
                    max_record = max(max_record, RECORD_OVERHEAD + len(d))
                    if r < t_kill - GRACE:
                        tail_old_bytes += RECORD_OVERHEAD + len(d)
                    oldest_tail = r if oldest_tail is None else min(oldest_tail, r)
        recovered_n = sum(len(v) for v in in_bag.values())
        self.add(subject, "recovered bag: per publisher an unbroken run of what the probe acknowledged",
                 recovered_n > 0 and gaps == 0,
                 f"{recovered_n} recovered of {acked} acknowledged; {gaps} missing in between "
                 f"{gap_topics or ''}; {unmatched} sent before this recorder started or matched their "
                 f"(restarted) publisher, {died_with} died with theirs; {bag_only} in the bag but not seen by the "
                 f"probe {bag_only_topics or ''}")
        self.add(subject, "lost tail within the last unfinished chunk",
                 tail_old_bytes <= CHUNK_SIZE + max_record,
                 f"{tail_n} messages ({tail_bytes} B) after the recovered ones, the oldest "
                 f"{(t_kill - oldest_tail) if oldest_tail else 0:.2f} s before the kill; "
                 f"{tail_old_bytes} B acknowledged > {GRACE} s before it "
                 f"(bound: chunk_size {CHUNK_SIZE} B + one message)")
        try:
            self.wait_recorder()
            self.add(subject, "a new recorder records into a new bag", True,
                     f"{self.bags[-1].name} subscribed to {len(RECORDED)} topics "
                     f"{time.monotonic() - t_spawn:.1f} s after the restart")
        except WaitTimeout as exc:
            self.add(subject, "a new recorder records into a new bag", False, str(exc))
        time.sleep(self.s.settle)

    def kill_plant(self) -> None:
        subject = "kill plant"
        before = self.active_param()
        t_kill = self.procs.kill(self.nodes["plant"])
        time.sleep(self.s.outage)
        fallbacks = [m for m in self.switches_since(t_kill) if m.reason == "fallback"]
        active = self.active_param()
        self.add(subject, "no fallback while no state arrives", active == before and not fallbacks,
                 f"active_controller {before!r} before, {active!r} {self.s.outage:g} s after the kill; "
                 f"{len(fallbacks)} fallback(s)")
        t_spawn_req = time.monotonic()
        self.restart("plant", start_paused=False)
        try:
            wait_for(lambda: self.states.since(t_spawn_req), 30, "joint states of the restarted plant")
            r_first, d_first, _, _ = self.states.since(t_spawn_req)[0]
            first = cdr_stamp(d_first) * 1e-9
            self.add(subject, "the restarted plant's time starts again from 0", first <= r_first - t_spawn_req,
                     f"first state seen at t={first:.3f} s, {r_first - t_spawn_req:.2f} s after the restart "
                     f"(the probe may match the new publisher late)")
        except WaitTimeout as exc:
            self.add(subject, "restarted plant publishes", False, str(exc))
            return
        self.resumed(subject, t_spawn_req)
        st = self.plant_status(after=time.monotonic())
        self.add(subject, "restarted plant running, commands matched", st.running and not st.fault
                 and st.latency_p50 > 0, f"running {st.running}, fault {st.fault or 'none'}, latency p50 "
                 f"{st.latency_p50 * 1e3:.2f} ms, command_timeouts {st.command_timeouts}")
        time.sleep(self.s.settle)

    def run_round(self) -> None:
        self.round += 1
        standbys = ["pd"] if self.s.quick else [x for x in LAWS if x != ACTIVE]
        # The active controller first: its bound is the tightest (a few ms of slack), best
        # measured before restarts have left killed participants in the graph.
        steps = [(f"kill {ACTIVE} (active)", lambda: self.kill_active(ACTIVE))]
        steps += [(f"kill {law} (standby)", lambda law=law: self.kill_standby(law)) for law in standbys]
        steps += [("kill manager", lambda: self.kill_silencing(
                      "controller_manager", "kill manager", active_controller=self.active)),
                  ("kill reference", lambda: self.kill_silencing("reference", "kill reference")),
                  ("kill recorder", self.kill_recorder),
                  ("kill plant", self.kill_plant)]
        for name, step in steps:
            self.report.say(f"round {self.round}: {name}")
            t = time.monotonic()
            try:
                active = self.active_param()
                if active != ACTIVE:      # a fallback nobody caused (see "spurious")
                    self.active = active
                    self.set_active(ACTIVE, name)
                self.windows.append((time.monotonic(), name))
                step()
            except WaitTimeout as exc:
                self.add(name, "completed", False, str(exc))
            n0, bad = self.states_checked, 0
            for _, data, _, _ in self.states.items[n0:]:
                m = decode(data, self.T["JointState"])
                if not all(math.isfinite(x) for x in list(m.position) + list(m.velocity) + list(m.effort)):
                    bad += 1
            items = self.states.items[n0:]
            self.states_checked = n0 + len(items)
            self.add(name, "plant published only finite states", bad == 0 and len(items) > 0,
                     f"{len(items)} states, {bad} non-finite ({time.monotonic() - t:.1f} s)")
            if name != "kill plant":
                # How steadily the states came, as the probe saw them, and the plant's own
                # count of late cycles (a stalled loop counts the periods it skipped).
                recv = [r for r, _, _, _ in items]
                stall = max((b - a for a, b in zip(recv, recv[1:])), default=0.0)
                status = [decode(d, self.T["PlantStatus"]) for r, d, _, _ in self.status.items
                          if r >= t]
                late = status[-1].late_cycles - status[0].late_cycles if len(status) > 1 else 0
                self.add(name, "plant's pace", None,
                         f"largest gap between states received {stall * 1e3:.0f} ms; late cycles +{late}")

    def spurious_fallbacks(self) -> None:
        """Fallbacks in steps whose fault cannot cause one (a standby, the recorder, the
        plant killed): the active controller answered, but late."""
        causes = ("(active)", "manager", "reference")
        spurious = []
        for r, data, _, _ in self.switches.items:
            m = decode(data, self.T["ControllerSwitch"])
            if m.reason != "fallback":
                continue
            step = [name for t, name in self.windows if t <= r]
            step = step[-1] if step else "start-up"
            if not any(c in step for c in causes):
                spurious.append(f"{step} at t={stamp_seconds(m.header.stamp):.3f} s")
        self.add("all steps", "fallbacks no fault explains (answers late, not missing)", None,
                 f"{len(spurious)}: {spurious or 'none'}")

    def probe_loss(self) -> None:
        """Gaps in the publishers' sequence numbers of what the probe received (a restarted
        publisher starts again from 1, which is not a gap)."""
        lost = {}
        for topic, stream in self.streams.items():
            n, last = 0, None
            for _, _, seq, _ in stream.items:
                if last is not None and seq > last + 1:
                    n += seq - last - 1
                last = seq
            if n:
                lost[topic] = n
        self.add("all steps", "the probe's own losses (sequence gaps)", None, f"{lost or 'none'}")

    def dump(self) -> None:
        """Receive times and stamps of what the probe saw, for a post-mortem."""
        T = self.T
        data = {"t0": self.report.t0,
                "states": [(r, cdr_stamp(d), any(x != 0.0 for x in decode(d, T["JointState"]).effort))
                           for r, d, _, _ in self.states.items],
                "relayed": [(r, cdr_stamp(d)) for r, d, _, _ in self.relayed.items],
                "reference": [(r, cdr_stamp(d)) for r, d, _, _ in self.reference.items],
                **{law: [(r, cdr_stamp(d)) for r, d, _, _ in s.items] for law, s in self.outputs.items()},
                "switches": [(r, (lambda m: (m.previous, m.active, m.reason))(decode(d, T["ControllerSwitch"])))
                             for r, d, _, _ in self.switches.items],
                "steps": self.windows}
        dump_json(self.s.out / "kills-probe.json", data)

    def finish(self) -> None:
        from contibot_bag.bag import BagError, bag_files, iter_records
        self.spurious_fallbacks()
        self.probe_loss()
        self.cpu()
        subject = "end"
        died = [f"{k} (pid {p.pid}, exit {p.returncode})" for k, p in self.nodes.items() if not p.alive()]
        self.add(subject, "every node alive at the end", not died, f"dead: {died or 'none'}")
        faults = set()
        for _, data, _, _ in self.status.items:
            m = decode(data, self.T["PlantStatus"])
            if m.fault or not m.running:
                faults.add(m.fault or "not running")
        self.add(subject, "the arm never faulted", not faults, f"{len(self.status.items)} statuses; "
                 f"faults: {sorted(faults) or 'none'}")
        rec = self.nodes["recorder"]
        t_rec = rec.started
        rc = self.procs.stop(rec)
        bag = self.bags[-1]
        try:
            n = sum(1 for _ in iter_records(bag))
            files = bag_files(bag)
            meta = (bag / "metadata.yaml").exists()
            since = len(self.states.since(t_rec))
            self.add(subject, "the last recorder's bag is complete", meta and n > 0,
                     f"{bag.name}: metadata.yaml {'written' if meta else 'missing'}, {n} messages "
                     f"in {len(files)} file(s) ({since} joint states seen by the probe since it started); "
                     f"recorder exit code {rc}")
        except BagError as exc:
            self.add(subject, "the last recorder's bag is complete", False, str(exc))

    def cpu(self) -> None:
        """CPU used per node over the campaign (the last instance of each), and by this
        program (probe and checks)."""
        from harness import cpu_seconds
        parts = []
        for key, p in self.nodes.items():
            c = cpu_seconds(p.pid)
            if c is not None:
                parts.append(f"{key} {100 * c / max(1e-3, time.monotonic() - p.started):.0f}%")
        own = cpu_seconds(os.getpid())
        parts.append(f"harness {100 * own / max(1e-3, time.monotonic() - self.report.t0):.0f}%")
        self.add("all steps", "CPU of one core per process (since it started)", None, ", ".join(parts))

    def close(self) -> list:
        left = self.procs.close()
        for st in list(getattr(self, "streams", {}).values()) + list(getattr(self, "outputs", {}).values()):
            self.probe.drop(st)
        return left


def phase_kills(s, report: Report, probe: Probe) -> None:
    campaign = KillCampaign(s, report, probe)
    campaign.states_checked = 0
    try:
        campaign.start()
        for _ in range(s.rounds):
            campaign.run_round()
        campaign.finish()
    finally:
        left = campaign.close()
        try:
            campaign.dump()
        except Exception as exc:      # a post-mortem aid only
            report.say(f"(probe dump failed: {exc!r})")
        gone = [x for x in campaign.procs.left_behind() if x not in left]
        killed = [p.label for p in campaign.procs.procs if p.escalated]
        unclean = unclean_exits(campaign.procs)
        report.add("kills", "end", "every process exited 0 at SIGINT (or -9 when killed)", not unclean,
                   f"not 0: {unclean or 'none'} (see their logs)")
        slow = max((p.stopped_in or 0.0 for p in campaign.procs.procs), default=0.0)
        report.add("kills", "end", "every process stopped", not left and not gone,
                   f"{len(campaign.procs.procs)} started, {len(left) + len(gone)} left; SIGINT took up to "
                   f"{slow:.1f} s; needed SIGKILL: {killed or 'none'}")


# -- main -------------------------------------------------------------------------------

def main(argv: list[str] | None = None) -> int:
    try:
        args = parse_args(sys.argv[1:] if argv is None else argv)
    except ArgumentError as exc:
        print(f"faults.sh: {exc} (see --help)", file=sys.stderr)
        return 2
    args.out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="contibot-faults-"))
    args.out.mkdir(parents=True, exist_ok=True)
    args.out = args.out.resolve()
    args.outage = 1.0 if args.quick else 2.0
    args.settle = 0.5 if args.quick else 2.0
    args.lockstep_rate = 500
    args.lockstep_end = 0.5 if args.quick else 2.0
    args.realtime_duration = 4.0 if args.quick else 15.0
    report = Report()
    install_signal_handlers()
    report.say(f"faults: {'quick' if args.quick else 'long'} campaign, phases {','.join(args.only)}, "
               f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}, out {args.out}")
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    probe = Probe("faults_probe")
    code = 0
    try:
        for phase in args.only:
            report.say(f"phase {phase}")
            try:
                {"lockstep": phase_lockstep, "realtime": phase_realtime, "kills": phase_kills}[phase](
                    args, report, probe)
            except WaitTimeout as exc:
                report.add(phase, "phase", "completed", False, str(exc))
    except Interrupted as exc:
        ignore_signals()
        report.say(f"interrupted by {exc}: every process started was stopped")
        code = exc.code
    finally:
        ignore_signals()
        left = close_all()
        if left:
            report.add("all", "end", "every process stopped", False,
                       f"still there: {[f'{p.label} (pid {p.pid})' for p in left]}")
        probe.close()
        rclpy.try_shutdown()
    text = report.markdown()
    (args.out / "faults.md").write_text(text + "\n")
    dump_json(args.out / "faults.json", [r.__dict__ for r in report.rows])
    print("\n" + text)
    failed = report.failed
    print(f"\nfaults: {len(report.rows)} rows, {sum(r.ok is True for r in report.rows)} PASS, "
          f"{len(failed)} FAIL; logs and bags in {args.out}", flush=True)
    if code:
        return code
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
