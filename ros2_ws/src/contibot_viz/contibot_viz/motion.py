"""The arm's motion as a bag recorded it: joint states, references, controller switches.

Pure bag I/O (no rclpy): ``load_motion(path)`` reads the ``joint_states`` topic of a bag
(the only one, or the one under ``namespace``), the ``reference``, ``controller_switch`` and
``active_controller`` topics beside it, and gives arrays on the sim-time axis of the
messages' stamps. A sample the plant sent twice (lockstep re-send, same stamp) is one
sample; joint states with other names or sizes or a non-finite value, and references with
a non-finite value, are skipped and counted.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from contibot_bag.bag import BagError, bag_file, bag_layout, iter_records, one_line, read_messages
from contibot_common.stamps import seconds as stamp_seconds
from contibot_model.joints import JOINT_NAMES

__all__ = ["Motion", "load_motion"]


@dataclass
class Motion:
    """What one bag's panel shows; times in seconds of sim time (the messages' stamps)."""

    label: str                      # the bag's name
    t: np.ndarray                   # (T,) joint state stamps, increasing
    q: np.ndarray                   # (T, 6)
    ref_t: np.ndarray               # (R,) reference stamps, increasing (R may be 0)
    q_ref: np.ndarray               # (R, 6)
    switches: list[tuple[float, str, str]]   # (time, previous, active), in time order
    skipped: int = 0                # joint states and references refused (names, sizes, values)

    def controller_at(self, t: float) -> str:
        """The controller in charge at sim time t ("" when the bag does not say)."""
        active = ""
        for when, previous, name in self.switches:
            if when > t:
                return active or previous or name
            active = name
        return active

    @property
    def title(self) -> str:
        names: list[str] = []
        for _, _, name in self.switches:
            if not names or names[-1] != name:
                names.append(name)
        if not names:
            return "controller unknown"
        if len(names) <= 4:
            return " -> ".join(names)
        return f"{names[0]} -> ... -> {names[-1]} ({len(names) - 1} switches)"


def _topics(path: Path) -> set[str]:
    layout = bag_layout(path)
    if layout.info is not None:
        return {t["topic_metadata"]["name"] for t in layout.info["topics_with_message_count"]}
    return {channel.topic for _, channel, _ in iter_records(path)}


def _stamp(msg) -> float:
    return stamp_seconds(msg.header.stamp)


def _positions(msg) -> list[float] | None:
    """A joint state's q in the canonical order, or None when it is not usable."""
    names = list(msg.name)
    if sorted(names) != sorted(JOINT_NAMES) or len(msg.position) != len(names):
        return None
    q = [float(msg.position[names.index(n)]) for n in JOINT_NAMES]
    return q if all(math.isfinite(x) for x in q) else None


def load_motion(path: Path | str, namespace: str | None = None) -> Motion:
    """Joint states, references and controller switches of one bag. Raises BagError."""
    path = Path(path)
    bag_file(path)      # a clear line for a missing bag or an empty file
    topics = _topics(path)
    if namespace is not None:
        ns = "/" + namespace.strip("/") + "/" if namespace.strip("/") else "/"
        candidates = [ns + "joint_states"] if ns + "joint_states" in topics else []
    else:
        candidates = sorted(t for t in topics if t.rsplit("/", 1)[-1] == "joint_states")
    if not candidates:
        where = f" under namespace {namespace!r}" if namespace is not None else ""
        listed = ", ".join(sorted(topics)) or "none"
        raise BagError(f"{path}: no joint_states topic{where} in this bag (topics: {listed})")
    if len(candidates) > 1:
        raise BagError(f"{path}: several joint_states topics ({', '.join(candidates)}); choose one with --namespace")
    ns = candidates[0][: -len("joint_states")]
    wanted = {ns + name: name for name in ("joint_states", "reference", "controller_switch", "active_controller")}
    states, refs, switches, strings = {}, {}, [], []
    skipped = 0
    for topic, log_time, msg in read_messages(path, set(wanted) & topics):
        kind = wanted[topic]
        try:
            if kind == "joint_states":
                q = _positions(msg)
                if q is None:
                    skipped += 1
                else:
                    states.setdefault(_stamp(msg), q)    # a lockstep re-send is one sample
            elif kind == "reference":
                q = [float(x) for x in msg.position]
                if len(q) == 6 and all(math.isfinite(x) for x in q):
                    refs.setdefault(_stamp(msg), q)
                else:
                    skipped += 1
            elif kind == "controller_switch":
                switches.append((_stamp(msg), str(msg.previous), str(msg.active)))
            else:
                strings.append((log_time * 1e-9, "", str(msg.data)))
        except (AttributeError, TypeError, ValueError) as exc:
            raise BagError(f"{path}: {topic}: not the message animate reads ({one_line(exc)})") from None
    if not states:
        raise BagError(f"{path}: no usable joint states on {ns}joint_states"
                       + (f" ({skipped} refused: names, sizes or non-finite values)" if skipped else ""))
    t = np.array(sorted(states))
    rt = np.array(sorted(refs))
    return Motion(label=path.name or str(path), t=t, q=np.array([states[k] for k in t]).reshape(-1, 6),
                  ref_t=rt, q_ref=np.array([refs[k] for k in rt]).reshape(-1, 6),
                  switches=sorted(switches or strings), skipped=skipped)
