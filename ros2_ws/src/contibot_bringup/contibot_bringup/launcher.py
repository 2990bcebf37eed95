"""Starts and supervises the contibot graph (what ``ros2 launch`` does, without launch_ros).

``./scripts/launch.sh`` runs this module. It checks every argument before anything
starts, starts the nodes as processes of their own (each its own process group, asked to
die with the launcher), waits until every node answers (bounded), resumes the plants once
the recorder listens, prints ``launch.sh: ready`` and then watches the run: a node that
exits, a plant fault, or a plant whose time stops advancing is reported when it happens
with the piece that is stuck and what it waited for. At the end (``--sim-duration``
reached, ``--duration`` over, Ctrl-C, SIGTERM, SIGHUP, or a failure) it stops every
process it started (SIGINT to each process group, SIGKILL after a grace period), prints
a summary (sim time, late cycles, refused/clamped commands, timeouts, faults, switches,
recorder counts and loss, where the logs are) and exits with the code of
:func:`contibot_bringup.run_report.exit_code` (0 ok, 1 failed, 3 finished with warnings).
While the graph runs it prints a status line per plant every ``--status-interval`` s.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import sys
import tempfile
import time
from pathlib import Path

import yaml

from contibot_bag.summary import SUMMARY_FILE, read_summary
from contibot_bringup import run_report
from contibot_bringup.dds_supervisor import Supervisor
from contibot_bringup.launch_args import check_args, parser, record_time
from contibot_bringup.processes import GRACE, PACKAGES, Graph, die_with_parent, package_prefix, tail
from contibot_bringup.robot_graph import PLANT, node_names, start_robot


class Launch:
    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.failures: list[str] = []
        self.warnings: list[str] = []      # said in the summary, not failures
        self.stop_reason = ""
        self._signal: int | None = None
        self.prefixes = {pkg: package_prefix(pkg) for pkg in PACKAGES}
        if args.robots >= 1:
            self.namespaces = [f"{args.namespace}/robot{r}" if args.namespace else f"robot{r}"
                               for r in range(1, args.robots + 1)]
        else:
            self.namespaces = [args.namespace]
        # Logs nobody asked for (no --logs) go to a temporary folder, made when the run
        # starts, removed when the result is ok and kept (and named) otherwise.
        self.temporary_logs = args.logs is None
        self.logs: Path | None = args.logs

    def fail(self, line: str) -> None:
        print(f"launch.sh: {line}", file=sys.stderr, flush=True)
        self.failures.append(line)

    def _on_signal(self, signum, frame) -> None:
        self._signal = signum

    def run(self) -> int:
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            signal.signal(sig, self._on_signal)
        if self.args.exit_with_parent:
            die_with_parent(signal.SIGTERM)
            if os.getppid() == 1:
                return 1
        missing = [pkg for pkg, prefix in self.prefixes.items() if prefix is None]
        if missing:
            print(f"launch.sh: package(s) {', '.join(missing)} not found: build with "
                  "./scripts/build.sh and source scripts/env.sh", file=sys.stderr)
            return 1
        if self.temporary_logs:
            self.logs = Path(tempfile.mkdtemp(prefix="contibot-logs."))
        self.logs.mkdir(parents=True, exist_ok=True)
        self.graph = Graph(self.args, self.prefixes, self.logs)
        self.sup = None
        self._ready = False
        try:
            self._spawn()           # before rclpy starts its threads in this process
            self.sup = Supervisor(self.namespaces)
            self._start()
            if not self.failures and self._signal is None:
                self._supervise()
            if self._signal is not None and not self.stop_reason:
                self.stop_reason = f"stopped by {signal.Signals(self._signal).name}"
        except OSError as exc:      # an executable missing or not runnable: one line, not a traceback
            self.failures.append(f"cannot start a node: {exc}")
        finally:
            interrupted = self._signal
            # A node that needed SIGKILL is reported (stderr and summary), not a failed run:
            # its work was done, and nothing of it is left.
            if self.sup is not None:
                self._check_children()      # what ended by itself is not the stop's doing
            self.killed = self.graph.stop(drain_first=self.sup is not None and self._plants_done(),
                                          interrupted=lambda: self._signal is not None)
            self._check_stopped()
            if self.sup is not None:
                self.sup.settle(0.5)    # the plants' final status, late switch messages
            self._check_lockstep()
            self._summary()
            if self.sup is not None:
                self.sup.close()
        if self.temporary_logs and not self.failures and not self.warnings:
            shutil.rmtree(self.logs, ignore_errors=True)
        ended = self.stop_reason.startswith("every plant")
        return run_report.exit_code(bool(self.failures), len(self.warnings),
                                    None if ended else interrupted)

    # -- start ------------------------------------------------------------------------
    def _spawn(self) -> None:
        a = self.args
        # Every plant starts paused; time starts when the whole graph is up (below): no arm
        # runs before the nodes that control it answer.
        if a.record is not None:
            rec_params = {"output": str(a.record)}
            if a.namespace:
                rec_params["namespace"] = f"/{a.namespace}"
            if record_time(a) == "sim":
                rec_params["use_sim_time"] = "true"
            if a.custom_data:
                # JSON inside a YAML double-quoted scalar: the -p value stays one string.
                rec_params["custom_data"] = json.dumps(json.dumps(dict(a.custom_data)))
            self.graph.start("contibot_bag", "recorder", "", "recorder", rec_params)
        clock = "false" if len(self.namespaces) > 1 else "true"
        end = f"{a.sim_duration:.6f}" if a.sim_duration else "0.0"
        for ns in self.namespaces:
            params = {
                "plant": {"start_paused": "true", "publish_clock": clock,
                          "mode": a.mode, "publish_rate": f"{a.rate:.6f}", "end_time": end,
                          "disturbance_level": f"{a.disturbance:.6f}", "disturbance_seed": str(a.seed)},
                "controller_manager": {"active_controller": a.controller, "fallback_controller": a.controller}}
            if a.composed:
                self._spawn_composed(ns, params)
                continue
            start_robot(lambda node, values, ns=ns: self.graph.start(
                node.package, node.executable, ns, "plant" if node.role == PLANT else "node",
                values), a.controllers, params)
        if a.foxglove:
            for k, ns in enumerate(self.namespaces):
                self.graph.start("contibot_viz", "arm_markers", ns, "node", {})
                self.graph.start("contibot_viz", "foxglove_bridge", ns, "node", {
                    "port": str(a.foxglove_port + k), "panel_port": str(a.panel_port + k)})
        with open(self.logs / "nodes.tsv", "w") as f:
            for c in self.graph.children:
                f.write(f"{c.name}\t{c.proc.pid}\t{c.log}\n")
        print(f"launch.sh: starting {sum(len(c.node_names) for c in self.graph.children)} nodes "
              f"in {len(self.graph.children)} process(es) for {len(self.namespaces)} "
              f"robot(s) (ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}, logs in {self.logs})",
              flush=True)

    def _spawn_composed(self, ns: str, params: dict[str, dict[str, str]]) -> None:
        """One process for the robot's nodes; its parameters keyed by node, in a file."""
        prefix = f"/{ns}" if ns else ""
        doc = {f"{prefix}/{node}": {"ros__parameters": {k: yaml.safe_load(v) for k, v in values.items()}}
               for node, values in params.items()}
        path = self.logs / f"{ns.replace('/', '-') + '-' if ns else ''}robot-params.yaml"
        path.write_text(yaml.safe_dump(doc, sort_keys=False))
        names = node_names(self.args.controllers)
        nodes = tuple(f"{ns}/{n}" if ns else n for n in names)
        self.graph.start("contibot_bringup", "robot", ns, "plant", {}, params_file=path, nodes=nodes,
                         argv=["--controllers", ",".join(self.args.controllers)])

    def _start(self) -> None:
        a = self.args
        recording = a.record is not None
        clock = "false" if len(self.namespaces) > 1 else "true"
        deadline = time.monotonic() + a.ready_timeout
        # 1. every node answers its parameter service
        waiting = self.sup.parameter_services(["/" + name for c in self.graph.children for name in c.node_names])
        try:
            while waiting:
                if self._stopping():
                    return
                for path, pending in list(waiting.items()):
                    if pending.poll():
                        self.sup.forget(waiting.pop(path))
                if waiting and time.monotonic() > deadline:
                    return self.fail(f"not ready after {a.ready_timeout:.0f} s: "
                                     f"{', '.join(sorted(p[1:] for p in waiting))} did not answer its "
                                     "parameter service")
                self.sup.spin(0.05)
        finally:
            for pending in waiting.values():
                self.sup.forget(pending)
        # 2. the recorder (if any) listens to every topic of the graph, then time starts
        if recording:
            topics = ["/clock"] if clock == "true" else []
            for ns in self.namespaces:
                p = f"/{ns}" if ns else ""
                topics += [f"{p}/{t}" for t in ("joint_states", "reference", "actuator_forces",
                                                   "status", "controller_switch", "active_controller")]
                topics += [f"{p}/{law}_controller/{t}" for law in a.controllers
                           for t in ("actuator_forces", "state")]
            while True:
                if self._stopping():
                    return
                missing = [t for t in topics if not self.sup.subscribed_by(t, "recorder")]
                if not missing:
                    break
                if time.monotonic() > deadline:
                    return self.fail(f"not ready after {a.ready_timeout:.0f} s: the recorder has not "
                                     f"subscribed to {', '.join(missing[:6])}"
                                     + (" ..." if len(missing) > 6 else ""))
                self.sup.spin(0.1)
            # The recorder's subscriptions are in the graph; each node's writers still have to
            # match them, which this process cannot see (a fast lockstep robot's first 0.4 s of
            # /actuator_forces were lost once). A bounded grace; the bag check below finds
            # what would still slip through.
            self.sup.spin(0.5)
        # 3. time starts; the active controller answers a state (the others, up since 1,
        # are cold standbys that answer nothing until activated; a switch is accepted from
        # then on). What this process subscribes to for that is subscribed before time starts:
        # discovery costs every process of the graph some CPU, and in realtime that delay
        # at the start was enough for arms to leave the range.
        from contibot_msgs.msg import ControllerState
        topics = {f"/{ns}/{law}_controller/state" if ns else f"/{law}_controller/state": ControllerState
                  for ns in self.namespaces for law in [a.controller]}   # standbys: cold
        seen, subs = self.sup.watch(topics)
        try:
            reason = self.sup.trigger([f"/{ns}/plant/resume" if ns else "/plant/resume"
                                       for ns in self.namespaces], 10.0)
            if reason:
                return self.fail(f"could not start time: {reason}")
            for w in self.sup.plants.values():
                w.started_wall = time.monotonic()
            self.sup.wait_seen(seen, max(0.0, deadline - time.monotonic()),
                               until=lambda: self._stopping() or self._plants_done())
        finally:
            self.sup.unwatch(subs)
        if self._signal is not None or self.failures or self._plants_done():
            return
        pending = sorted(t for t, v in seen.items() if v is None)
        if pending:
            return self.fail(f"not ready after {a.ready_timeout:.0f} s: no answer to the "
                             f"plant's states from {', '.join(pending)}")
        self._ready = True
        print(f"launch.sh: ready: {sum(len(c.node_names) for c in self.graph.children)} nodes answer, time runs "
              f"(mode {a.mode}, {a.rate:g} Hz, controller {a.controller})", flush=True)
        if a.foxglove:
            for k, ns in enumerate(self.namespaces):
                robot = f" ({ns})" if ns else ""
                print(f"launch.sh: Foxglove{robot}: connect to ws://127.0.0.1:{a.foxglove_port + k}; "
                      f"panel: http://127.0.0.1:{a.panel_port + k}/", flush=True)

    def _stopping(self) -> bool:
        return self._signal is not None or self._check_children()

    def _plants_done(self) -> bool:
        plants = [c for c in self.graph.children if c.kind == "plant"]
        return bool(self.args.sim_duration) and all(
            c.reached_end() for c in plants)

    def _check_lockstep(self) -> None:
        """A lockstep run with timeouts is not exact: a failure, not a footnote."""
        if self.args.mode != "lockstep":
            return
        for ns, w in (self.sup.plants.items() if self.sup is not None else ()):
            if w.status is not None and w.status.lockstep_timeouts:
                name = f"{ns}/plant" if ns else "plant"
                self.failures.append(f"{name} advanced {w.status.lockstep_timeouts} period(s) "
                                     "without an answer (lockstep timeouts): the run is not exact")

    def _check_stopped(self) -> None:
        """Every node stopped by SIGINT exits 0: a non-zero code (a crash on the way out)
        fails the run, naming the node and the end of its log. (One killed after GRACE is
        reported as such, and a node that ended while the graph ran already was.)"""
        if not self._ready:
            return        # stopped while starting: a node still importing ends as signalled
        for c in self.graph.children:
            if c.ended or c.name in self.killed or c.proc.returncode in (0, None):
                continue
            c.ended = True
            self.fail(f"node {c.name} exited with code {c.proc.returncode} when stopped; "
                      f"the end of its log ({c.log}):\n{tail(c.log)}")

    def _check_children(self) -> bool:
        """Report a node that ended; True when the run must stop."""
        stop = False
        for c in self.graph.children:
            if c.ended or c.proc.poll() is None:
                continue
            c.ended = True
            code = c.proc.returncode
            if c.kind == "plant" and self.args.sim_duration and c.reached_end():
                continue     # reached its end_time
            self.fail(f"node {c.name} exited with code {code} while the graph ran; "
                      f"the end of its log ({c.log}):\n{tail(c.log)}")
            stop = True
        return stop

    # -- supervise --------------------------------------------------------------------
    def _supervise(self) -> None:
        a = self.args
        start = time.monotonic()
        for w in self.sup.plants.values():
            w.progress_wall = w.last_status_wall = time.monotonic()
        while True:
            self.sup.spin(0.2)
            if self._signal is not None:
                self.stop_reason = f"stopped by {signal.Signals(self._signal).name}"
                return
            if self._check_children():
                return
            if self._plants_done():
                self.stop_reason = f"every plant reached its end time {a.sim_duration:g} s"
                return
            if a.duration is not None and time.monotonic() - start >= a.duration:
                self.stop_reason = f"--duration {a.duration:g} s over"
                return
            if self._check_plants():
                return
            if a.mode == "realtime":
                self._check_rate()
            if a.status_interval > 0:
                self._print_status()

    def _print_status(self) -> None:
        """A line per running plant every --status-interval s: its figures, the pace since
        the previous line, and the active controller (from the manager's switches)."""
        a = self.args
        for ns, w in self.sup.plants.items():
            s = w.status
            if s is None or w.started_wall is None:
                continue
            if w.shown is None:
                w.shown = (w.started_wall, 0.0, 0)
            wall, sim, steps = w.shown
            if w.last_status_wall - wall < a.status_interval:
                continue
            w.shown = (w.last_status_wall, s.sim_time, s.steps)
            print(run_report.status_line(
                f"{ns}/plant" if ns else "plant", s.mode, s.sim_time, s.sim_time - sim, s.steps - steps,
                w.last_status_wall - wall, s.publish_rate_achieved, s.publish_rate_target, s.late_cycles,
                s.lockstep_timeouts, s.clamped_commands, s.latency_p50, s.latency_p99,
                self.sup.active.get(ns, a.controller),
                "stopped by a fault" if s.fault else "paused" if s.paused else ""), flush=True)

    def _check_rate(self) -> None:
        """Realtime: say once, early, when this machine does not carry the rate, from what
        the plant measured over its first seconds (late cycles, state-to-force latency),
        instead of leaving the user to find out from a diverging arm."""
        period = 1.0 / self.args.rate
        for ns, w in self.sup.plants.items():
            s = w.status
            if w.rate_checked or s is None or not s.running or s.paused:
                continue
            if w.first_status is None:
                w.first_status = s
                continue
            cycles = s.steps - w.first_status.steps + s.late_cycles - w.first_status.late_cycles
            if s.sim_time - w.first_status.sim_time < 2.0 or cycles <= 0:
                continue
            w.rate_checked = True
            late = 100.0 * (s.late_cycles - w.first_status.late_cycles) / cycles
            if late >= 1.0 or s.latency_p99 > period:
                name = f"{ns}/plant" if ns else "plant"
                a = self.args
                advice = run_report.advice_sentence(run_report.rate_advice(
                    a.mode, a.rate, a.composed, a.robots, a.controllers))
                print(f"launch.sh: warning: this machine does not carry {a.rate:g} Hz for "
                      f"{name}: {late:.1f} % late cycles, state-to-force latency p99 "
                      f"{s.latency_p99 * 1e3:.1f} ms against a {period * 1e3:.1f} ms period; the "
                      "controllers act on older states than they assume and an arm may diverge."
                      + (f" {advice}" if advice else ""), file=sys.stderr, flush=True)

    def _check_plants(self) -> bool:
        now = time.monotonic()
        stall = self.args.stall_timeout
        for ns, w in self.sup.plants.items():
            name = f"{ns}/plant" if ns else "plant"
            plant = next(c for c in self.graph.children if c.kind == "plant" and c.ns == ns)
            if plant.ended:
                continue
            s = w.status
            if s is not None and s.fault and s.fault != w.fault_reported:
                w.fault_reported = s.fault
                self.fail(f"{name} fault at t={s.sim_time:.3f} s: {s.fault}")
                if self.args.sim_duration:
                    return True       # its time cannot reach the end any more
            if now - w.last_status_wall > stall:
                self.fail(f"{name} has published no status for {now - w.last_status_wall:.0f} s "
                          f"(hung?); the end of its log ({plant.log}):\n{tail(plant.log)}")
                return True
            if s is not None and not s.paused and not s.fault and now - w.progress_wall > stall:
                self.fail(self._diagnose_stall(ns, s, now - w.progress_wall))
                return True
        return False

    def _diagnose_stall(self, ns: str, s, waited: float) -> str:
        from sensor_msgs.msg import JointState

        from contibot_msgs.msg import ActuatorForces, Reference
        p = f"/{ns}" if ns else ""
        topics = {f"{p}/joint_states": JointState, f"{p}/reference": Reference,
                  f"{p}/actuator_forces": ActuatorForces}
        laws = self.args.controllers
        topics.update({f"{p}/{law}_controller/actuator_forces": ActuatorForces for law in laws})
        seen, subs = self.sup.watch(topics)
        try:
            self.sup.wait_seen(seen, 1.5)
        finally:
            self.sup.unwatch(subs)

        def said(topic: str) -> str:
            t = seen[topic]
            return "none" if t is None else f"t={t:.3f} s"
        answering = ", ".join(f"{law} {said(f'{p}/{law}_controller/actuator_forces')}" for law in laws)
        name = f"{ns}/plant" if ns else "plant"
        what = ("forces answering its state" if s.mode == "lockstep" else "its loop to advance")
        return (f"stalled: {name} at t={s.sim_time:.3f} s has waited {waited:.0f} s for {what} "
                f"(re-sent {s.lockstep_resends} times); in the last 1.5 s: joint_states "
                f"{said(f'{p}/joint_states')}, reference {said(f'{p}/reference')}, controllers "
                f"{answering}; controller_manager relayed {said(f'{p}/actuator_forces')}. "
                f"Logs in {self.logs}")

    def _check_bag_complete(self, counts: dict[str, int], plants: dict) -> None:
        """Every state a plant published is in the bag (the plant's own count, +1 for its
        t = 0 state): a recorder that fell behind and lost the end shows no sequence gap.
        ``counts``: the recorder's messages per topic (its recording.json)."""
        if self.args.mode != "lockstep" or not self._plants_done():
            return      # only a plant that ended by itself sends its final count (stop())
        for ns, w in plants.items():
            if w.status is None:
                continue
            p = f"/{ns}" if ns else ""
            # Every state the plant published (its periods + the t = 0 state) and a relayed
            # command for each period. (Standby controllers skip states when they are slow:
            # their readers keep the newest only; they are not counted.)
            want = {f"{p}/joint_states": w.status.steps + 1, f"{p}/actuator_forces": w.status.steps}
            short = [f"{t} {counts[t]} of {n}" for t, n in want.items() if t in counts and counts[t] < n]
            if short:    # said in the summary (a warning, not a failed run)
                self.warnings.append(f"the bag misses messages of the loop of {p or '/'} ({', '.join(short)}): "
                                     "the recorder did not get them all")

    # -- summary ----------------------------------------------------------------------
    def _summary(self) -> None:
        lines = [f"launch.sh: summary ({self.stop_reason or 'stopped after a failure'})"]
        plants = self.sup.plants if self.sup is not None else {}   # None: it failed to start
        for ns, w in plants.items():
            s = w.status
            name = f"{ns}/plant" if ns else "plant"
            if s is None:
                lines.append(f"  {name}: no status received")
                continue
            wall = (w.sim_wall - w.started_wall
                    if w.sim_wall is not None and w.started_wall is not None else None)
            pace = run_report.pace(s.mode, s.sim_time, s.steps, wall, s.publish_rate_achieved,
                                   s.publish_rate_target)
            if s.mode != "lockstep":
                pace = f"realtime, sim time {s.sim_time:.3f} s, {pace}"
            clamped = run_report.clamp_warning(name, s.clamped_commands, s.steps)
            if clamped:
                self.warnings.append(clamped)
            lines.append(
                f"  {name}: {pace}, {s.steps} periods, late cycles "
                f"{s.late_cycles}, refused {s.refused_commands}, clamped {s.clamped_commands}, "
                f"command timeouts {s.command_timeouts}, lockstep timeouts {s.lockstep_timeouts}, "
                f"re-sent {s.lockstep_resends}, latency p50/p99 {s.latency_p50 * 1e3:.2f}/"
                f"{s.latency_p99 * 1e3:.2f} ms, fault {s.fault or 'none'}")
        for name in getattr(self, "killed", []):
            lines.append(f"  {name}: did not stop within {GRACE:.0f} s of SIGINT, killed")
        for sw in (self.sup.switches if self.sup is not None else ()):
            lines.append(f"  switch {sw}")
            bump = run_report.switch_warning(f"{sw.ns}: " if sw.ns else "", sw.t, sw.previous, sw.active,
                                             sw.blend_time, sw.force_gap, sw.force_jump)
            if bump:
                self.warnings.append(bump)
        for c in self.graph.children:
            if c.kind == "recorder":
                try:
                    closed = read_summary(self.args.record)
                except ValueError as exc:
                    closed, why = None, str(exc)
                else:
                    why = f"did not close its bag (no {SUMMARY_FILE}; see {c.log})"
                lines.append("  recorder: " + (
                    f"{closed['messages']} messages in {closed['files']} file(s), per topic "
                    f"{closed['per_topic']}; lost {closed['lost'] or 'none'}" if closed else why))
                if not closed:
                    self.failures.append(f"recorder {why}")
                elif closed["lost"]:
                    self.failures.append("the recorder lost messages")
                else:
                    self._check_bag_complete(closed["per_topic"], plants)
        for w in self.warnings:
            lines.append(f"  warning: {w}")
        if self.temporary_logs and not self.failures and not self.warnings:
            lines.append("  logs: removed (the run ended ok; --logs DIR keeps them)")
        else:
            lines.append(f"  logs: {self.logs}")
        lines.append(f"  result: {run_report.result_line(self.failures, len(self.warnings))}")
        print("\n".join(lines), flush=True)


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    check_args(args)
    if args.rate is None:
        args.rate = run_report.DEFAULT_RATE[args.mode]
    return Launch(args).run()


if __name__ == "__main__":
    sys.exit(main())
