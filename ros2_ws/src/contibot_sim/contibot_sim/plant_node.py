"""ROS 2 node ``plant``: the continuum section over DDS.

Publishes ``joint_states`` (sensor_msgs/JointState) and ``/clock`` at ``publish_rate``,
``status`` (contibot_msgs/PlantStatus) at ``status_rate``; subscribes to
``actuator_forces`` (contibot_msgs/ActuatorForces); serves ``reset`` (std_srvs/Trigger).
With the actuator model on (any ``actuator_*`` parameter, ``contibot_model.actuators``)
it also publishes ``applied_forces`` (contibot_msgs/ActuatorForces): the forces the arm
got over each period, stamped with the state that period starts from.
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

from contibot_common.conversions import forces_from_msg, forces_msg, joint_state_msg, stamp_key, time_to_msg
from contibot_common.dds import fast_acks
from contibot_common.diagnostics import ERROR, OK, WARN, Diagnostics
from contibot_common.node_util import LOOP_READ_QOS, LOOP_WRITE_QOS, spin
from contibot_common.ros_params import ParameterSet
from contibot_model.actuation import ActuationDelay, CommandAge
from contibot_model.actuators import Actuators
from contibot_model.command_gate import CommandGate
from contibot_model.disturbance import BandLimitedNoise
from contibot_model.dynamics import ContinuumParams, rest_state
from contibot_model.plant import Plant, PlantFault
from contibot_msgs.msg import ActuatorForces, PlantStatus

from .pacing import Lockstep, Realtime
from .parameters import DISTURBANCE, PLANT, actuator_settings, params_from


class PlantNode(Node):
    def __init__(self) -> None:
        super().__init__("plant")
        self._lock = threading.Lock()
        self.params = ParameterSet(self, PLANT, self._validate, self._apply)
        v = self.params.values
        dt = v["physics_dt"]
        self.steps_per_period = max(1, round(1.0 / (v["publish_rate"] * dt)))
        self.period = self.steps_per_period * dt
        physical = params_from(v)
        self.plant = Plant(physical, self._initial_q(physical, v["initial_offset"]),
                           v["initial_velocity"], dt=dt, integrator=v["integrator"],
                           disturbance=self._disturbance(v))
        # The first step loads the compiled kernels (about 0.4 s); it is taken here, on a
        # copy, before the node answers, so that no realtime period pays for the loading.
        try:
            Plant(physical, self.plant.q, self.plant.q_dot, dt=dt, integrator=v["integrator"]).advance(
                [0.0] * 6, dt)
        except PlantFault:
            pass        # the real plant reports it when it runs
        self.mode = v["mode"]
        # Lockstep: one command per state, the first answer wins (answers to a re-sent
        # state repeat it); realtime: the newest command wins.
        self.gate = CommandGate(v["max_force"], v["command_timeout"],
                                first_answer_wins=v["mode"] == "lockstep")
        # What the gate holds reaches the plant actuation_delay periods later (lockstep), or
        # that many periods late at least (realtime, whose step starts at the state it
        # publishes: the answer to that state acts from the next period on at the earliest).
        self.delay = ActuationDelay(self._line_length(v))
        self.actuators = Actuators(actuator_settings(v), self.period)
        self.age = CommandAge(round(self.period * 1e9))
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
        self.pub_applied = None if self.actuators.settings.ideal else \
            self.create_publisher(ActuatorForces, "applied_forces", LOOP_WRITE_QOS)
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

    def _line_length(self, v: dict) -> int:
        return v["actuation_delay"] if self.mode == "lockstep" else max(0, v["actuation_delay"] - 1)

    @staticmethod
    def _disturbance(v: dict) -> BandLimitedNoise | None:
        if v["disturbance_level"] == 0.0:
            return None
        return BandLimitedNoise(v["disturbance_level"], v["disturbance_sample_time"],
                                v["disturbance_seed"], v["disturbance_mode"], v["disturbance_sigma"])

    def _validate(self, changes: dict) -> str:
        """On-set: the physical parameters and the initial state they make (nothing changes)."""
        merged = {**self.params.values, **changes}
        try:
            physical = params_from(merged)
            q0 = self._initial_q(physical, merged["initial_offset"])
        except ValueError as exc:
            return str(exc)
        if min(q0[:3]) <= 0.0:
            return f"initial_offset makes a module length <= 0: {q0[:3]}"
        return ""

    def _apply(self, changes: dict) -> None:
        """Post-set: the accepted values reach the gate and the plant."""
        v = self.params.values
        physical = params_from(v)
        q0 = self._initial_q(physical, v["initial_offset"])
        with self._lock:
            self.gate.max_force = v["max_force"]
            self.gate.command_timeout = v["command_timeout"]
            self.plant.params = physical
            self.plant.q0, self.plant.q_dot0 = q0, list(v["initial_velocity"])
            if any(k in changes for k in DISTURBANCE):
                self.plant.disturbance = self._disturbance(v)
            if "actuation_delay" in changes:
                self.delay.resize(self._line_length(v))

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
            self.delay.reset()
            self.actuators.reset()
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
        """The forces for the period that starts now: the gate's, through the delay line and
        the actuators."""
        key, forces, just_timed_out = self.gate.held(self.plant.t)
        if just_timed_out:
            self.get_logger().warn(
                f"no actuator_forces for {self.gate.command_timeout} s: forces set to zero")
        applied_key, delayed = self.delay.push(key, forces)
        stamp = time_to_msg(self.plant.t)
        self.age.applied(stamp_key(stamp), applied_key)
        applied = self.actuators.apply(delayed)
        if self.pub_applied is not None:
            self.pub_applied.publish(forces_msg(applied, stamp))
        return applied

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
        msg.actuation_delay = self.params["actuation_delay"]
        msg.command_age_p50, msg.command_age_p99, msg.command_age_max = self.age.summary()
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
                  "paused": self.pacer.paused, "actuation_delay": self.params["actuation_delay"],
                  **dict(zip(("command_age_p50", "command_age_p99", "command_age_max"),
                             self.age.summary()))}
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
            # process goes, as ros2 bag play --wait-for-all-acked: a recorder that fell behind
            # a fast lockstep run on a busy machine catches up meanwhile (with 1 s, busy runs
            # lost up to half of a bag's end). Bounded at 10 s. Fast DDS acknowledges the last
            # samples at the writer's next heartbeat: 0.2 s in the plant's process (main(),
            # contibot_common.dds), so an idle run waits at most about that, not the default 3 s.
            # The other nodes of a composed robot are destroyed before the plant, their
            # writers' data repaired meanwhile too. The status: 0.2 s.
            for pub, bound in ((self.pub_state, 10.0), (self.pub_clock, 10.0), (self.pub_status, 0.2)):
                if pub is not None:
                    pub.wait_for_all_acked(Duration(seconds=bound))
        except Exception:  # noqa: BLE001 - the context may already be gone at SIGINT
            pass


def main(args=None) -> None:
    with fast_acks("plant", heartbeat=0.2):     # the end-of-run wait for acknowledgements
        spin(PlantNode, "plant", args, start=PlantNode.start, stop=PlantNode.stop,
             finished=lambda node: node.finished.is_set(),
             failure=lambda node: node.loop_failure or None)


if __name__ == "__main__":
    main()
