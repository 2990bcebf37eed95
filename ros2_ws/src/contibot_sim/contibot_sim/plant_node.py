"""ROS 2 node ``plant``: the continuum section over DDS.

Publishes ``joint_states`` (sensor_msgs/JointState) and ``/clock`` at ``publish_rate``,
``status`` (contibot_msgs/PlantStatus) at ``status_rate``; subscribes to
``actuator_forces`` (contibot_msgs/ActuatorForces); serves ``reset`` (std_srvs/Trigger).
The integration runs in its own thread so that the executor's callbacks never delay it;
when it steps (realtime deadlines, lockstep answers) is decided by ``pacing``.
"""
from __future__ import annotations

import os
import sys
import threading
import time

import numpy as np
import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from contibot_common.conversions import forces_from_msg, joint_state_msg, stamp_key, time_to_msg
from contibot_common.diagnostics import ERROR, OK, WARN, Diagnostics
from contibot_common.node_util import LOOP_READ_QOS, LOOP_WRITE_QOS, spin
from contibot_common.ros_params import ParameterSet, Spec
from contibot_msgs.msg import ActuatorForces, PlantStatus

from .command_gate import CommandGate
from .disturbance import DEFAULT_SIGMA, SIGMA_REFERENCE, BandLimitedNoise
from .dynamics import ContinuumParams, rest_state
from .pacing import Lockstep, Realtime
from .plant import Plant, PlantFault

DEFAULT = ContinuumParams()
PHYSICAL = ("mass", "inertia", "k1", "k2", "c1", "c2", "s0", "l", "g")
DISTURBANCE = ("disturbance_level", "disturbance_sample_time", "disturbance_seed", "disturbance_mode",
               "disturbance_sigma")

SPECS = [
    Spec("mode", "realtime", "realtime: paced by the wall clock; lockstep: one period per "
         "answered state", runtime=False, choices=("realtime", "lockstep")),
    Spec("publish_rate", 500.0, "joint_states and /clock rate [Hz]", 1.0, 2000.0, runtime=False),
    Spec("physics_dt", 0.001, "integration step [s]; the publish period is rounded to a whole "
         "number of steps", 1e-5, 0.01, runtime=False),
    Spec("integrator", "rk4", "fixed-step integrator", runtime=False,
         choices=("rk4", "semi_implicit_euler")),
    Spec("max_force", 200.0, "actuator force limit; larger commands are clamped and flagged [N]",
         0.0, 1e6, open_lo=True),
    Spec("command_timeout", 0.1, "no valid command for this long (sim time) zeroes the forces [s]",
         0.0, 60.0, open_lo=True),
    Spec("lockstep_timeout", 5.0, "lockstep: wall time to wait for the forces answering a "
         "state (re-sending it every lockstep_resend) before advancing with the last ones; "
         "counted in status.lockstep_timeouts. The first state waits for the graph to come "
         "up and is re-sent until answered [s]", 0.0, 600.0, open_lo=True),
    Spec("lockstep_resend", 0.05, "lockstep: wall time after which an unanswered state is "
         "sent again (the same stamp: answering it twice is harmless) [s]", 0.001, 10.0),
    Spec("end_time", 0.0, "sim time at which the plant stops and the node exits cleanly "
         "(0: never) [s]", 0.0, 1e9, runtime=False),
    Spec("realtime_priority", 50, "realtime mode: SCHED_FIFO priority of the loop thread "
         "(0: normal scheduling); falls back with a warning when not permitted", 0, 99,
         runtime=False),
    Spec("publish_clock", True, "publish /clock (off when several plants share a graph)",
         runtime=False),
    Spec("start_paused", False, "hold the initial state, publishing nothing, until ~/resume "
         "(set up the whole graph and its recorder first, then start time)", runtime=False),
    Spec("status_rate", 2.0, "status topic rate [Hz]", 0.1, 100.0, runtime=False),
    Spec("disturbance_level", 0.0, "band-limited white noise on the forces, relative to the "
         "input (0.4 = the paper's 40 %)", 0.0, 10.0),
    Spec("disturbance_mode", "additive", "additive: level x disturbance_sigma, one sequence for "
         "every controller; multiplicative: level x |force|", choices=("additive", "multiplicative")),
    Spec("disturbance_sigma", list(DEFAULT_SIGMA), "additive mode: noise standard deviation per "
         f"actuator at level 1 ({SIGMA_REFERENCE}) [N]", 0.0, 1e6, open_lo=True, length=6),
    Spec("disturbance_sample_time", 0.01, "noise sample hold time [s]", 0.0, 1.0, open_lo=True),
    Spec("disturbance_seed", 1, "noise seed", 0, 2**31 - 1),
    Spec("initial_offset", [0.0] * 6, "initial position relative to the gravity rest state "
         "[m, m, m, rad, rad, rad]; applies at start and reset", -1.0, 1.0, length=6),
    Spec("initial_velocity", [0.0] * 6, "initial velocity; applies at start and reset",
         -10.0, 10.0, length=6),
    Spec("mass", list(DEFAULT.m), "module masses [kg]", 0.0, 100.0, open_lo=True, length=3),
    Spec("inertia", list(DEFAULT.I), "rod inertias [kg m^2]", 0.0, 100.0, open_lo=True, length=3),
    Spec("k1", list(DEFAULT.k1), "actuator 1 springs [N/m]", 0.0, 1e6, length=3),
    Spec("k2", list(DEFAULT.k2), "actuator 2 springs [N/m]", 0.0, 1e6, length=3),
    Spec("c1", list(DEFAULT.c1), "actuator 1 dampers [N s/m]", 0.0, 1e5, length=3),
    Spec("c2", list(DEFAULT.c2), "actuator 2 dampers [N s/m]", 0.0, 1e5, length=3),
    Spec("s0", list(DEFAULT.s0), "module rest lengths [m]", 0.0, 10.0, open_lo=True, length=3),
    Spec("l", DEFAULT.l, "actuator spacing [m]", 0.0, 1.0, open_lo=True),
    Spec("g", DEFAULT.g, "gravity along +n2 [m/s^2]", -100.0, 100.0),
]


def params_from(values: dict) -> ContinuumParams:
    return ContinuumParams(m=values["mass"], I=values["inertia"], k1=values["k1"], k2=values["k2"],
                           c1=values["c1"], c2=values["c2"], s0=values["s0"], l=values["l"],
                           g=values["g"])


class PlantNode(Node):
    def __init__(self) -> None:
        super().__init__("plant")
        self._lock = threading.Lock()
        self.params = ParameterSet(self, SPECS, self._on_change)
        v = self.params.values
        dt = v["physics_dt"]
        self.steps_per_period = max(1, round(1.0 / (v["publish_rate"] * dt)))
        self.period = self.steps_per_period * dt
        physical = params_from(v)
        self.plant = Plant(physical, self._initial_q(physical, v["initial_offset"]),
                           v["initial_velocity"], dt=dt, integrator=v["integrator"],
                           disturbance=self._disturbance(v))
        self.mode = v["mode"]
        # Lockstep: one command per state, the first answer wins (answers to a re-sent
        # state repeat it); realtime: the newest command wins.
        self.gate = CommandGate(v["max_force"], v["command_timeout"],
                                first_answer_wins=v["mode"] == "lockstep")
        self._last_msg: JointState | None = None
        drives = (self._publish, self._step, lambda: self.plant.running)
        if self.mode == "lockstep":
            self.pacer = Lockstep(self.period, *drives, resend=lambda: self.params["lockstep_resend"],
                                  timeout=lambda: self.params["lockstep_timeout"],
                                  warn=self.get_logger().warn, paused=v["start_paused"])
        else:
            self.pacer = Realtime(self.period, *drives, paused=v["start_paused"])
        self._rate_mark = (time.monotonic(), 0)
        self._achieved = 0.0

        self.pub_state = self.create_publisher(JointState, "joint_states", LOOP_WRITE_QOS)
        self._publish_clock = v["publish_clock"]
        self.pub_clock = self.create_publisher(Clock, "/clock", LOOP_WRITE_QOS) if self._publish_clock else None
        self.pub_status = self.create_publisher(PlantStatus, "status", LOOP_WRITE_QOS)
        self.create_subscription(ActuatorForces, "actuator_forces", self._on_forces, LOOP_READ_QOS)
        self.create_service(Trigger, "reset", self._on_reset)
        self.create_service(Trigger, "~/pause", self._on_pause)
        self.create_service(Trigger, "~/resume", self._on_resume)
        self.create_timer(1.0 / v["status_rate"], self._publish_status)
        self._diag_mark = (0, 0)     # (steps, late cycles) at the last diagnostics report
        Diagnostics(self, self._diagnose)
        self._reset_pending = threading.Event()
        self.finished = threading.Event()
        self.loop_failure = ""
        self._thread = threading.Thread(target=self._run, name="plant-loop", daemon=True)
        self.get_logger().info(
            f"plant: mode={self.mode} publish_rate={1.0 / self.period:.1f} Hz "
            f"physics_dt={dt} s ({self.steps_per_period} steps/period)")

    # -- parameters -------------------------------------------------------------------
    @staticmethod
    def _initial_q(p: ContinuumParams, offset) -> list[float]:
        return (rest_state(p) + np.asarray(offset, dtype=float)).tolist()

    @staticmethod
    def _disturbance(v: dict) -> BandLimitedNoise | None:
        if v["disturbance_level"] == 0.0:
            return None
        return BandLimitedNoise(v["disturbance_level"], v["disturbance_sample_time"],
                                v["disturbance_seed"], v["disturbance_mode"], v["disturbance_sigma"])

    def _on_change(self, changes: dict) -> str:
        merged = {**self.params.values, **changes}
        try:
            physical = params_from(merged)
            q0 = self._initial_q(physical, merged["initial_offset"])
        except ValueError as exc:
            return str(exc)
        if min(q0[:3]) <= 0.0:
            return f"initial_offset makes a module length <= 0: {q0[:3]}"
        with self._lock:
            self.gate.max_force = merged["max_force"]
            self.gate.command_timeout = merged["command_timeout"]
            self.plant.params = physical
            self.plant.q0, self.plant.q_dot0 = q0, list(merged["initial_velocity"])
            if any(k in changes for k in DISTURBANCE):
                self.plant.disturbance = self._disturbance(merged)
        return ""

    # -- inputs -----------------------------------------------------------------------
    def _on_forces(self, msg: ActuatorForces) -> None:
        now = time.monotonic()
        key = stamp_key(msg.header.stamp)
        with self._lock:
            result = self.gate.receive(key, forces_from_msg(msg), self.plant.t, now)
            if result.accepted:
                self.pacer.answered(key)
        if result.stale:
            return
        if not result.accepted:
            self.get_logger().warn(f"refused actuator_forces: {result.reason}",
                                   throttle_duration_sec=1.0)
            return
        if result.clamped:
            self.get_logger().warn(result.reason, throttle_duration_sec=1.0)
        if result.resumed:
            self.get_logger().info("actuator_forces back: commands applied again")

    def _on_reset(self, request, response):
        with self._lock:
            self.plant.reset()
            self.gate.reset()
            self._last_msg = None        # never re-send a state of the old time line
            self._reset_pending.set()    # the loop sends the t = 0 state before any step
            self.pacer.wake()            # a lockstep wait ends at once
        response.success = True
        response.message = "plant reset to the initial state at t = 0"
        self.get_logger().info(response.message)
        return response

    def _on_pause(self, request, response):
        self.pacer.pause()
        response.success, response.message = True, f"paused at t = {self.plant.t:.3f} s"
        return response

    def _on_resume(self, request, response):
        self.pacer.resume()
        response.success, response.message = True, f"running from t = {self.plant.t:.3f} s"
        return response

    # -- the loop ---------------------------------------------------------------------
    def _current_forces(self) -> list[float]:
        forces, just_timed_out = self.gate.forces(self.plant.t)
        if just_timed_out:
            self.get_logger().warn(
                f"no actuator_forces for {self.gate.command_timeout} s: forces set to zero")
        return forces

    def _publish(self, again: bool = False) -> int:
        """Send the current state (``again``: the same message once more, unless a reset
        came in between). Everything that names the awaited state changes under the lock,
        so that a reset or an answer in the executor sees either the old or the new."""
        with self._lock:
            if again and self._last_msg is not None:
                msg = self._last_msg
            else:
                msg = joint_state_msg(self.plant.t, self.plant.q, self.plant.q_dot,
                                      self.plant.generalized_forces())
                self._last_msg = msg
                self.pacer.awaiting(stamp_key(msg.header.stamp))
            key = stamp_key(msg.header.stamp)
            self.gate.state_sent(key, time.monotonic())
        self.pub_state.publish(msg)      # first: the controllers wait for it
        if self._publish_clock:
            self.pub_clock.publish(Clock(clock=msg.header.stamp))
        return key

    def _step(self) -> None:
        end = self.params["end_time"]
        if end > 0.0 and self.plant.t >= end - 1e-9:
            counts = self.pacer.counts
            self.get_logger().info(
                f"end_time {end} s reached: stopping; late cycles {counts['late']}, "
                f"lockstep timeouts {counts['lockstep_timeouts']}, lockstep resends "
                f"{counts['resent']}, refused {self.gate.counts['refused']}, clamped "
                f"{self.gate.counts['clamped']}, command timeouts {self.gate.counts['timeouts']}; "
                f"final q={list(self.plant.q)!r} q_dot={list(self.plant.q_dot)!r}")
            self.finished.set()      # main() sees it, leaves the spin loop and shuts down
            self.pacer.stop()
            return
        with self._lock:
            if self._reset_pending.is_set():
                self._reset_pending.clear()   # reset since the last state: send t = 0 first
                return
            if not self.plant.running:
                return
            try:
                self.plant.advance(self._current_forces(), self.period)
            except PlantFault as exc:
                self.get_logger().error(f"integration stopped until reset: {exc}")

    def _run(self) -> None:
        try:
            if self.mode == "realtime":
                self._realtime_priority()
            self.pacer.run()
        except Exception as exc:  # the loop must never die silently
            if rclpy.ok() and not self.pacer.stopping:
                self.get_logger().fatal(f"plant loop failed: {exc!r}")
                self.loop_failure = f"the plant loop failed: {exc!r}"
                self.finished.set()         # the process ends with code 1 (main)
            # else shutting down: the context went away under a last publish

    def _realtime_priority(self) -> None:
        """SCHED_FIFO for the loop thread, as ros2_control's realtime loop asks for."""
        prio = self.params["realtime_priority"]
        if prio == 0:
            return
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
            self.get_logger().info(f"loop thread runs SCHED_FIFO priority {prio}")
        except (PermissionError, OSError, AttributeError) as exc:
            self.get_logger().warn(
                f"cannot get SCHED_FIFO priority {prio} ({exc}); the loop runs at normal "
                "priority and late cycles rise when the cores are busy (grant CAP_SYS_NICE "
                "or an rtprio limit, or set realtime_priority 0 to silence this)")

    def _publish_status(self) -> None:
        now = time.monotonic()
        mark_t, mark_steps = self._rate_mark
        steps = self.plant.steps // self.steps_per_period
        if now > mark_t:
            self._achieved = (steps - mark_steps) / (now - mark_t)
        self._rate_mark = (now, steps)
        latencies = self.gate.latencies()
        lat = np.array(latencies) if latencies else np.zeros(1)
        msg = PlantStatus()
        msg.header.stamp = time_to_msg(self.plant.t)
        msg.mode = self.mode
        msg.running = self.plant.running
        msg.fault = self.plant.fault
        msg.sim_time = self.plant.t
        msg.steps = steps
        msg.publish_rate_target = 1.0 / self.period
        msg.publish_rate_achieved = self._achieved
        counts = self.pacer.counts
        msg.late_cycles = counts["late"]
        msg.refused_commands = self.gate.counts["refused"]
        msg.clamped_commands = self.gate.counts["clamped"]
        msg.command_timeouts = self.gate.counts["timeouts"]
        msg.lockstep_timeouts = counts["lockstep_timeouts"]
        msg.lockstep_resends = counts["resent"]
        msg.paused = self.pacer.paused
        msg.latency_p50 = float(np.percentile(lat, 50))
        msg.latency_p99 = float(np.percentile(lat, 99))
        self.pub_status.publish(msg)

    def _diagnose(self):
        """Level: ERROR on a fault, WARN when over 1 % of the last second's periods were
        late or a lockstep period advanced without an answer, else OK."""
        steps = self.plant.steps // self.steps_per_period
        counts = self.pacer.counts
        late = counts["late"]
        d_steps, d_late = steps - self._diag_mark[0], late - self._diag_mark[1]
        self._diag_mark = (steps, late)
        values = {"mode": self.mode, "sim_time": self.plant.t, "rate_target_hz": 1.0 / self.period,
                  "rate_achieved_hz": self._achieved, "late_cycles": late,
                  "refused_commands": self.gate.counts["refused"],
                  "clamped_commands": self.gate.counts["clamped"],
                  "command_timeouts": self.gate.counts["timeouts"],
                  "lockstep_timeouts": counts["lockstep_timeouts"], "fault": self.plant.fault,
                  "paused": self.pacer.paused}
        if self.plant.fault:
            return ERROR, f"stopped: {self.plant.fault}", values
        if self.mode == "realtime" and d_late > 0.01 * max(1, d_steps + d_late):
            return WARN, f"{d_late} late cycle(s) in the last second", values
        if counts["lockstep_timeouts"]:
            return WARN, f"{counts['lockstep_timeouts']} lockstep period(s) advanced without an answer", values
        return OK, "paused" if values["paused"] else "running", values

    def start(self) -> None:
        # The loop thread must get the GIL back as soon as its deadline comes, not after
        # the default 5 ms switch interval of a callback running in the executor thread.
        sys.setswitchinterval(1e-4)
        self._thread.start()

    def stop(self) -> None:
        self.pacer.stop()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        try:
            self._publish_status()      # the final figures, for the launcher's summary
            # What was published reaches every reliable reader (the recorder) before the
            # process goes: at most 1 s per publisher, as ros2 bag play --wait-for-all-acked.
            for pub in (self.pub_state, self.pub_clock, self.pub_status):
                if pub is not None:
                    pub.wait_for_all_acked(Duration(seconds=1.0))
        except Exception:  # noqa: BLE001 - the context may already be gone at SIGINT
            pass


def main(args=None) -> None:
    spin(PlantNode, "plant", args, start=PlantNode.start, stop=PlantNode.stop,
         finished=lambda node: node.finished.is_set(),
         failure=lambda node: node.loop_failure or None)


if __name__ == "__main__":
    main()
