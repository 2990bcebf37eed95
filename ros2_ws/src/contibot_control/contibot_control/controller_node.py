"""Controller nodes: one process per law (pd, smc, pd_fsmc, ctc).

Subscribes ``joint_states`` and ``reference``; for each joint state whose reference
(same stamp) has arrived, computes the law and publishes ``~/actuator_forces``
(stamped with that joint state) and ``~/state`` (contibot_msgs/ControllerState).
Uses only the joint states, the reference and its own parameters.

Bad input is refused on arrival, with a throttled warning, and counted in
``ControllerState.refused_inputs``: joint states with wrong names or lengths or a
non-finite position or velocity, references with a non-finite value (their arrays are
fixed at six by the message type), and joint states older than the newest one seen.
Time going back is a restart of the plant's time (a reset), not a fault, when the state
is stamped 0 or when the older stamps keep coming (STALE_RUN in a row, none older than
the one before: a reset whose state at 0 was not seen): the law is reset and follows
the new time. A state with the stamp of the newest answered one is a re-send and gets
the same answer again. Nothing non-finite is published: a law output that is not finite
is refused (and the law reset, its internal state being no longer trustworthy).

While the manager relays another controller (the latched ``activation`` topic,
std_msgs/Header: ``frame_id`` the active controller, ``stamp`` the state it takes over
at), a controller with ``standby`` cold does no work: it keeps the newest state and
reference it received, computes nothing and publishes nothing. Activated, it starts as
ros2_control's on_activate does: the law reset, and an answer to the newest state it
holds stamped at or after the activation's stamp, or to the next one (so that a lockstep
switch answers exactly the state it lands on; the manager blends from the forces it last
relayed, so the forces stay continuous). ``standby`` hot keeps today's tracking standby for tools that compare the
outputs of several controllers: every state answered, adaptation frozen.
"""
from __future__ import annotations

import time
from collections import OrderedDict

import numpy as np
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from contibot_common.conversions import forces_msg, joint_state_arrays, reference_arrays, stamp_key, time_from_msg
from contibot_common.node_util import LOOP_READ_QOS, LOOP_WRITE_QOS, REFERENCE_READ_QOS, spin
from contibot_common.ros_params import ParameterSet
from contibot_model.dynamics import ContinuumParams, rest_state
from contibot_msgs.msg import ActuatorForces, ControllerState, Reference

from . import registry
from .law_base import ReferenceSample
from .parameters import CONTROLLERS
from .smc import boundary_layer_ratio

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
KEEP = 50   # unmatched messages kept while waiting for their partner
STALE_RUN = 3   # older stamps in a row, none older than the one before: time restarted


class ControllerNode(Node):
    def __init__(self, law_name: str) -> None:
        super().__init__(f"{law_name}_controller")
        self.law_name = law_name
        self.params = ParameterSet(self, CONTROLLERS[law_name], self._validate, self._apply)
        self.law = registry.build(law_name, self.params.values)
        self._warm_up()
        # stamp key -> (state message, q, q_dot) / (reference message, [q_ref, q_ref_dot, q_ref_ddot])
        self._states: OrderedDict[int, tuple] = OrderedDict()
        self._refs: OrderedDict[int, tuple] = OrderedDict()
        self._last_t: float | None = None
        self._newest: int | None = None       # newest state accepted (stamp key)
        self._stale: list[int] = []           # older stamps refused in a row
        self.refused = 0                      # inputs refused (ControllerState.refused_inputs)
        # The answer to the newest state, sent again unchanged when that state comes
        # again (the plant re-sends a state nobody answered): answering twice is harmless.
        self._last_answer: tuple[int, ActuatorForces, ControllerState] | None = None
        self.pub_forces = self.create_publisher(ActuatorForces, "~/actuator_forces", LOOP_WRITE_QOS)
        self.pub_state = self.create_publisher(ControllerState, "~/state", LOOP_WRITE_QOS)
        self.create_subscription(JointState, "joint_states", self._on_state, LOOP_READ_QOS)
        self.create_subscription(Reference, "reference", self._on_reference, REFERENCE_READ_QOS)
        # Which controller the manager relays, and from which state (latched). A cold standby
        # computes nothing; a hot one keeps computing from every state but freezes its
        # adaptation (anti-windup, see pd_fsmc). With no manager in the graph a controller
        # counts as active.
        self.active = True
        self._from_key = -1       # answer no state older than this (stamp key, activation)
        self._first_active_msg = True
        self._period = 0.0        # the control period seen (dt between states) [s]
        self._newest_pair: tuple[tuple, tuple] | None = None    # cold: the newest state and reference
        self.create_subscription(Header, "activation", self._on_active, LATCHED)
        self.get_logger().info(f"{law_name} controller ready")

    def _warm_up(self) -> None:
        """One update of a copy of the law at the rest state, before the node answers: it
        loads the compiled kernels (tens of ms), which would otherwise delay the first
        answer of a cold standby when it is activated."""
        q = rest_state(ContinuumParams())
        zero = np.zeros(6)
        try:
            registry.build(self.law_name, self.params.values).update(
                0.0, 0.0, q, zero, ReferenceSample(q, zero, zero))
        except (ArithmeticError, ValueError, np.linalg.LinAlgError):
            pass        # the real law reports it when it runs

    @property
    def _cold(self) -> bool:
        return not self.active and self.params["standby"] == "cold"

    def _on_active(self, msg: Header) -> None:
        active = msg.frame_id == self.law_name
        if self._first_active_msg and not active:
            # What it adapted before it heard from the manager came from another law's
            # errors (or from none): start the standby clean.
            self.law.reset()
        self._first_active_msg = False
        if active != self.active:
            cold = self.params["standby"] == "cold"
            self.get_logger().info("active: forces reach the plant" if active else
                                   "standby (cold): computing nothing" if cold else
                                   "standby (hot): tracking, adaptation frozen")
            if active and cold:
                self._activate(stamp_key(msg.stamp))
        self.active = active
        self.law.adaptation_enabled = active
        pair, self._newest_pair = self._newest_pair, None
        if active and pair is not None and stamp_key(pair[0][0].header.stamp) >= self._from_key:
            self._compute(*pair)

    def _activate(self, from_key: int = -1) -> None:
        """From cold standby: a reset law whose first update has no previous state, and
        that answers no state older than ``from_key`` [ns]."""
        self.law.reset()
        self._last_t = None
        self._last_answer = None
        self._from_key = from_key

    def _validate(self, changes: dict) -> str:
        """On-set: would these values make a law? (Nothing changes.)"""
        try:
            registry.build(self.law_name, {**self.params.values, **changes})
        except ValueError as exc:
            return str(exc)
        return ""

    def _apply(self, changes: dict) -> None:
        """Post-set: the law with the new values, keeping what it adapted."""
        new = registry.build(self.law_name, self.params.values)
        registry.carry_state(self.law, new)
        new.adaptation_enabled = self.active
        self.law = new
        if "standby" in changes and not self.active:
            self._activate()       # hot from now on, or cold: from a clean law either way
            self._newest_pair = None
        self._check_layer()

    def _check_layer(self) -> None:
        """Warn when a boundary layer is thinner than one control period's switching step
        (K T / phi > 1: the sampled layer chatters by itself; docs/model.md section 2)."""
        k, phi = getattr(self.law, "k", None), getattr(self.law, "phi", None)
        if k is None or phi is None or self._period <= 0.0:
            return
        ratio = boundary_layer_ratio(k, phi, self._period)
        if np.max(ratio) > 1.0:
            worst = int(np.argmax(ratio))
            self.get_logger().warn(
                f"K T / phi = {ratio[worst]:.3g} > 1 on coordinate {worst} (k {float(k[worst]):g}, phi "
                f"{float(phi[worst]):g}, control period T = {self._period:g} s): the boundary layer is "
                f"thinner than one period's switching step and chatters; set phi >= k T")

    @staticmethod
    def _remember(box: OrderedDict, key: int, msg) -> None:
        box[key] = msg
        while len(box) > KEEP:
            box.popitem(last=False)

    def _refuse(self, what: str, reason: str) -> None:
        self.refused += 1
        self.get_logger().warn(f"refused {what}: {reason} ({self.refused} inputs refused so far)",
                               throttle_duration_sec=1.0)

    def _restart(self, key: int) -> None:
        """The plant's time started again (a reset): forget the old time line."""
        self.get_logger().info(f"time went back to t={key * 1e-9:.3f} s (plant reset): law reset")
        self.law.reset()
        self._last_t = None
        self._last_answer = None
        self._newest_pair = None
        self._from_key = -1
        self._stale.clear()
        for box in (self._states, self._refs):
            for old in [k for k in box if k > key]:
                del box[old]

    def _on_state(self, msg: JointState) -> None:
        try:
            q, q_dot = joint_state_arrays(msg)
        except ValueError as exc:
            self._refuse("joint_states", str(exc))
            return
        key = stamp_key(msg.header.stamp)
        if self._last_answer is not None and key == self._last_answer[0] and not self._cold:
            self.pub_forces.publish(self._last_answer[1])
            self.pub_state.publish(self._last_answer[2])
            return
        if self._newest is not None and key < self._newest:
            if self._stale and key < self._stale[-1]:
                self._stale.clear()
            self._stale.append(key)
            if key == 0 or len(self._stale) >= STALE_RUN:
                self._restart(key)
            else:
                self._refuse("joint_states", f"stamp {key * 1e-9:.9f} s is older than the newest "
                             f"state, {self._newest * 1e-9:.9f} s")
                return
        self._stale.clear()
        self._newest = key
        ref = self._refs.pop(key, None)
        if ref is None:
            self._remember(self._states, key, (msg, q, q_dot))
        else:
            self._answer((msg, q, q_dot), ref)

    def _on_reference(self, msg: Reference) -> None:
        r = list(np.array(reference_arrays(msg)))   # float64[6] each: the type fixes lengths
        if not np.isfinite(r).all():
            self._refuse("reference", "a position, velocity or acceleration is not finite")
            return
        key = stamp_key(msg.header.stamp)
        state = self._states.pop(key, None)
        if state is None:
            self._remember(self._refs, key, (msg, r))
        else:
            self._answer(state, (msg, r))

    def _answer(self, state_item: tuple, ref_item: tuple) -> None:
        """A state and its reference are both here: compute, or (cold) keep them only."""
        key = stamp_key(state_item[0].header.stamp)
        if self._cold:
            self._newest_pair = (state_item, ref_item)
            for box in (self._states, self._refs):
                for old in [k for k in box if k <= key]:
                    del box[old]
            return
        if key < self._from_key:
            return                 # older than the state this activation takes over at
        self._compute(state_item, ref_item)

    def _compute(self, state_item: tuple, ref_item: tuple) -> None:
        state, q, q_dot = state_item
        r = ref_item[1]
        key = stamp_key(state.header.stamp)
        # States still waiting for a reference are older than this one: too late now.
        for box in (self._states, self._refs):
            for old in [k for k in box if k < key]:
                del box[old]
        t = time_from_msg(state.header.stamp)
        dt = 0.0 if self._last_t is None else t - self._last_t
        self._last_t = t
        if dt > 0.0 and abs(dt - self._period) > 1e-9:
            self._period = dt        # a new control period: check the layer once for it
            self._check_layer()
        start = time.perf_counter()
        try:
            # (overflow in the law shows as a non-finite output, checked below)
            with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                out = self.law.update(t, dt, np.array(q), np.array(q_dot), ReferenceSample(*r))
            parts = (out.u, out.error, out.error_rate, out.surface, out.tau, out.tau_pd,
                     out.tau_model, out.tau_fuzzy, out.tau_sliding)
            failure = "" if np.isfinite(parts).all() else "is not finite"     # nine (6,) arrays
        except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:   # math.sin(inf)
            failure = f"failed ({exc})"
        elapsed = time.perf_counter() - start
        if failure:
            self.law.reset()
            self._last_t = None
            self._refuse("joint_states", f"the law's output for t={t:.6f} s {failure}: the state "
                         "is out of any sensible range; not published, law reset")
            return
        forces = forces_msg(out.u, state.header.stamp)
        self.pub_forces.publish(forces)
        msg = ControllerState()
        msg.header.stamp = state.header.stamp
        msg.controller = self.law_name
        msg.error, msg.error_rate, msg.sliding_surface = out.error, out.error_rate, out.surface
        msg.tau, msg.tau_pd, msg.tau_model = out.tau, out.tau_pd, out.tau_model
        msg.tau_fuzzy, msg.tau_sliding = out.tau_fuzzy, out.tau_sliding
        msg.compute_time = elapsed
        msg.refused_inputs = self.refused
        self.pub_state.publish(msg)
        self._last_answer = (stamp_key(state.header.stamp), forces, msg)


def main_pd(args=None) -> None:
    spin(lambda: ControllerNode("pd"), "pd_controller", args)


def main_smc(args=None) -> None:
    spin(lambda: ControllerNode("smc"), "smc_controller", args)


def main_pd_fsmc(args=None) -> None:
    spin(lambda: ControllerNode("pd_fsmc"), "pd_fsmc_controller", args)


def main_ctc(args=None) -> None:
    spin(lambda: ControllerNode("ctc"), "ctc_controller", args)
