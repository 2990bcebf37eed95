"""The runtime-switch run: trajectories with the switches marked, and what each did."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from contibot_bag.bag import BagError, bag_file, one_line, read_messages
from contibot_model.joints import JOINT_NAMES

from .figures import coordinate_axis, joint_figure


def switch_figure(path: Path, out: Path) -> tuple[str, list[str]]:
    """Trajectories of a run with runtime switches, the switches marked. (file, notes)"""
    states, refs, switches = [], {}, []
    bag_file(path)
    for topic, _, msg in read_messages(path):
        try:
            if topic.endswith("joint_states") and "_controller/" not in topic:
                if len(msg.position) != len(JOINT_NAMES):
                    raise ValueError(f"{len(msg.position)} positions")
                states.append((msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9,
                               [float(x) for x in msg.position]))
            elif topic.endswith("/reference"):
                if len(msg.position) != len(JOINT_NAMES):
                    raise ValueError(f"{len(msg.position)} positions")
                refs[(msg.header.stamp.sec, msg.header.stamp.nanosec)] = [float(x) for x in msg.position]
            elif topic.endswith("/controller_switch") and msg.previous:
                switches.append((msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9, msg))
        except (AttributeError, TypeError, ValueError, IndexError) as exc:
            raise BagError(f"{path}: {topic}: not the message the comparison reads ({one_line(exc)})") from None
    if not states or not refs or not switches:
        raise BagError(f"{path}: no joint_states, reference or controller switch in this bag")
    t = np.array([s[0] for s in states])
    q = np.array([s[1] for s in states])
    ref_t = sorted(refs)
    rt = np.array([a + b * 1e-9 for a, b in ref_t])
    rq = np.array([refs[k] for k in ref_t])

    def draw(j: int, ax) -> tuple[str, str]:
        ax.plot(rt, rq[:, j], "k--", lw=1.0, label="reference")
        ax.plot(t, q[:, j], lw=1.0, label="robot")
        for ts, _ in switches:
            ax.axvline(ts, color="r", lw=0.8)
        return coordinate_axis(j)

    joint_figure(out / "switch_demo.png", "Runtime switch: " + ", ".join(
        f"{m.previous} -> {m.active} at {ts:.2f} s" for ts, m in switches), draw)
    notes = [f"- {m.previous} -> {m.active} ({m.reason}) at t = {ts:.3f} s: the two outputs were "
             f"{m.force_gap:.3f} N apart; over the {m.blend_time:g} s blend the relayed forces moved by at "
             f"most {m.force_jump:.3f} N per period." for ts, m in switches]
    return "switch_demo.png", notes
