"""The fault campaign's kill phase: a realtime robot with a recorder in which every
node in turn is SIGKILLed and restarted (see tools/faults.py for what each kill checks)."""
from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from contibot_bringup.robot_graph import controller_name, loop_readers
from contibot_common.stamps import seconds as stamp_seconds
from contibot_model.dynamics import ContinuumParams, force_coefficients
from fault_common import (
    ACTIVE,
    CHUNK_SIZE,
    COMMAND_TIMEOUT,
    FALLBACK,
    FALLBACK_TIMEOUT,
    GRACE,
    LAWS,
    RECORD_OVERHEAD,
    RECORDED,
    Report,
    msg_types,
    start_loop,
    unclean_exits,
    wait_subscribed,
)
from harness import (  # tools/ is on sys.path: the script's own folder
    Processes,
    WaitTimeout,
    dump_json,
    wait_for,
)
from probe import Probe, cdr_stamp, decode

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
            # The bound is for a controller that never comes back, not for a slow match: a
            # restarted participant's discovery takes tens of seconds on a loaded machine.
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
