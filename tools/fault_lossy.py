"""The fault campaign's lossy phases: lockstep and realtime loops through lossy relays
(see tools/faults.py for what each checks)."""
from __future__ import annotations

import bisect
import math
import subprocess
import time

from contibot_bringup.robot_graph import loop_readers
from fault_common import (
    ACTIVE,
    COMMAND_TIMEOUT,
    FALLBACK,
    FALLBACK_TIMEOUT,
    LOCKSTEP_LAW,
    Report,
    binomial_ok,
    finite_states,
    msg_types,
    relay_counts,
    start_loop,
    start_relays,
    unclean_exits,
    wait_subscribed,
)
from harness import (  # tools/ is on sys.path: the script's own folder
    Processes,
    WaitTimeout,
    wait_for,
)
from probe import Probe, cdr_stamp, decode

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
