"""Messages <-> arrays: the one place where the joint and force orders are written.

Joint order ``s1 s2 s3 theta1 theta2 theta3``; force order ``F11 F21 F12 F22 F13 F23``
(ActuatorForces carries ``f1 = [F11, F12, F13]`` and ``f2 = [F21, F22, F23]``).
"""
from __future__ import annotations

import math
from typing import Sequence

from builtin_interfaces.msg import Time
from sensor_msgs.msg import JointState

from contibot_common.stamps import seconds, stamp_key  # noqa: F401 (stamp_key re-exported)
from contibot_model.joints import JOINT_NAMES
from contibot_msgs.msg import ActuatorForces, Reference

JOINT_NAME_LIST = list(JOINT_NAMES)


def time_to_msg(t: float) -> Time:
    """Seconds -> builtin_interfaces/Time (exact for the nanosecond grid)."""
    ns = int(round(t * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


time_from_msg = seconds       # the stamp in seconds (contibot_common.stamps)


def joint_state_msg(t: float, q: Sequence[float], q_dot: Sequence[float],
                    effort: Sequence[float], frame_id: str = "") -> JointState:
    msg = JointState()
    msg.header.stamp = time_to_msg(t)
    msg.header.frame_id = frame_id
    msg.name = JOINT_NAME_LIST
    msg.position = [float(x) for x in q]
    msg.velocity = [float(x) for x in q_dot]
    msg.effort = [float(x) for x in effort]
    return msg


def joint_state_arrays(msg: JointState) -> tuple[list[float], list[float]]:
    """(q, q_dot) in the canonical order, whatever order the message names.

    Raises ValueError when a joint is missing, lengths disagree or a value is not finite.
    """
    names = list(msg.name)
    if names == JOINT_NAME_LIST:
        q, q_dot = list(msg.position), list(msg.velocity)
    else:
        try:
            idx = [names.index(n) for n in JOINT_NAMES]
        except ValueError:
            raise ValueError(f"joint_states must name {JOINT_NAME_LIST}, got {names}") from None
        q = [msg.position[i] for i in idx] if len(msg.position) == len(names) else []
        q_dot = [msg.velocity[i] for i in idx] if len(msg.velocity) == len(names) else []
    if len(q) != 6 or len(q_dot) != 6:
        raise ValueError(f"joint_states needs 6 positions and 6 velocities, got "
                         f"{len(msg.position)} and {len(msg.velocity)}")
    if not all(math.isfinite(x) for x in q + q_dot):
        raise ValueError("joint_states holds a non-finite position or velocity")
    return q, q_dot


def _six(what: str, values: Sequence[float]) -> None:
    # The messages' fixed arrays (float64[6], float64[3]) are not checked on assignment
    # unless ROS_PYTHON_CHECK_FIELDS=1: a short list would go out padded with whatever
    # lies past it in memory.
    if len(values) != 6:
        raise ValueError(f"{what} needs 6 values, got {len(values)}")


def forces_msg(u: Sequence[float], stamp: Time) -> ActuatorForces:
    """u = [F11, F21, F12, F22, F13, F23] -> ActuatorForces stamped with the state's stamp."""
    _six("forces", u)
    msg = ActuatorForces()
    msg.header.stamp = stamp
    msg.f1 = [float(u[0]), float(u[2]), float(u[4])]
    msg.f2 = [float(u[1]), float(u[3]), float(u[5])]
    return msg


def forces_from_msg(msg: ActuatorForces) -> list[float]:
    """ActuatorForces -> u = [F11, F21, F12, F22, F13, F23] (unchecked values)."""
    f1, f2 = msg.f1, msg.f2
    return [float(f1[0]), float(f2[0]), float(f1[1]), float(f2[1]), float(f1[2]), float(f2[2])]


def reference_msg(t: float, q_ref: Sequence[float], q_ref_dot: Sequence[float],
                  q_ref_ddot: Sequence[float]) -> Reference:
    for what, values in (("position", q_ref), ("velocity", q_ref_dot), ("acceleration", q_ref_ddot)):
        _six(f"reference {what}", values)
    msg = Reference()
    msg.header.stamp = time_to_msg(t)
    msg.position = [float(x) for x in q_ref]
    msg.velocity = [float(x) for x in q_ref_dot]
    msg.acceleration = [float(x) for x in q_ref_ddot]
    return msg


def reference_arrays(msg: Reference) -> tuple[list[float], list[float], list[float]]:
    return list(msg.position), list(msg.velocity), list(msg.acceleration)
