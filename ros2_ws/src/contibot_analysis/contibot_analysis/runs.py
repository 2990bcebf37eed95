"""Recorded runs read back from their bags, one per robot namespace (ROS-free).

A run is what one plant did: its joint states, the reference, the relayed forces (one
sample per state stamp: a state the lockstep plant sent twice is one sample), the plant's
last status, the controller in charge and what the run was started with: the bag's
``metadata.yaml`` ``custom_data`` (written by the recorder, ``ros2 bag record
--custom-data`` style), else a ``run.yaml`` beside the bag (scripts/run.sh writes both).
Topics are grouped by namespace: ``/robot1/joint_states`` and ``/robot2/joint_states`` are
two runs of one bag; a controller's own topics (``*_controller/...``) are not the robot's.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from contibot_bag.bag import BagError, bag_layout, one_line, read_messages
from contibot_model.joints import JOINT_NAMES

ROBOT_TOPICS = ("joint_states", "reference", "actuator_forces", "status", "controller_switch")
STATUS_FIELDS = ("mode", "running", "fault", "sim_time", "steps", "late_cycles", "refused_commands",
                 "clamped_commands", "command_timeouts", "lockstep_timeouts", "lockstep_resends",
                 "actuation_delay", "command_age_p99")


@dataclass
class Run:
    """One plant's recorded run, sampled at the plant's state stamps."""

    path: str
    namespace: str
    controller: str
    info: dict                      # custom_data / run.yaml: disturbance, mode, seed, ...
    t: np.ndarray                   # (K,) [s]
    q: np.ndarray                   # (K, 6) positions
    q_ref: np.ndarray               # (K, 6) reference positions
    q_ref_ddot: np.ndarray          # (K, 6) reference accelerations
    u: np.ndarray                   # (K, 6) relayed forces [N], F11 F21 F12 F22 F13 F23
    status: dict = field(default_factory=dict)   # the plant's last PlantStatus, as a dict
    complete: bool = True           # the bag was closed by its recorder (metadata.yaml)

    @property
    def label(self) -> str:
        return f"{Path(self.path).name}{' ' + self.namespace if self.namespace else ''}"

    @property
    def disturbance(self) -> float:
        return float(self.info.get("disturbance_level", self.info.get("disturbance", 0.0)))


def read_yaml(path: Path, what: str):
    """A YAML file given to the comparison (run.yaml, --params); BagError when unreadable."""
    try:
        return yaml.safe_load(Path(path).read_bytes().decode("utf-8"))
    except UnicodeDecodeError:
        raise BagError(f"{path}: {what} is not a text file") from None
    except (yaml.YAMLError, ValueError, TypeError, OverflowError, RecursionError) as exc:
        raise BagError(f"{path}: {what} is not valid YAML ({one_line(exc)})") from None


def _number(where: str, key: str, value) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise BagError(f"{where}: {key} must be a number, got {value!r}") from None
    if not np.isfinite(x) or x < 0:
        raise BagError(f"{where}: {key} must be finite and >= 0, got {x}")
    return x


def run_info(path: Path, custom: dict | None) -> dict:
    """What the run was started with: custom_data first, then run.yaml beside the bag."""
    meta_file = Path(path) / "run.yaml" if Path(path).is_dir() else Path(path).parent / "run.yaml"
    info: dict = {}
    if meta_file.exists():
        meta = read_yaml(meta_file, "run.yaml") or {}
        if not isinstance(meta, dict):
            raise BagError(f"{meta_file}: expected a mapping (controller:, disturbance:), "
                           f"got {type(meta).__name__}")
        info.update(meta)
        where = str(meta_file)
    if custom:
        info.update(custom)
        where = f"{path}: metadata.yaml custom_data"
    if not info:
        return {}
    if "controller" in info and not isinstance(info["controller"], str):
        raise BagError(f"{where}: controller must be a name, got {info['controller']!r}")
    for key in ("disturbance", "disturbance_level", "seed", "sim_duration"):
        if key in info:
            info[key] = _number(where, key, info[key])
    return info


def _namespace(topic: str, name: str) -> str | None:
    """The robot namespace of ``<ns>/<name>``, None when it is another topic."""
    if not topic.endswith("/" + name):
        return None
    ns = topic[: -len(name) - 1]
    return None if ns.rsplit("/", 1)[-1].endswith("_controller") else ns


def _stamp(msg) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def load_runs(path: Path | str) -> list[Run]:
    """Every robot's run in a bag (one per namespace with joint states). Raises BagError."""
    path = Path(path)
    layout = bag_layout(path)   # a clear error for a missing or empty bag
    custom = (layout.info or {}).get("custom_data") or None
    info = run_info(path, custom)
    robots: dict[str, dict] = {}
    for topic, _, msg in read_messages(path):
        for name in ROBOT_TOPICS:
            ns = _namespace(topic, name)
            if ns is not None:
                break
        else:
            continue
        box = robots.setdefault(ns, {"states": {}, "refs": {}, "forces": {}, "switches": [],
                                     "status": None, "names": None})
        try:
            if name == "joint_states":
                if len(msg.position) != len(JOINT_NAMES):
                    raise ValueError(f"{len(msg.position)} positions")
                box["states"].setdefault(_stamp(msg), [float(x) for x in msg.position])
                box["names"] = list(msg.name)
            elif name == "reference":
                box["refs"][_stamp(msg)] = ([float(x) for x in msg.position],
                                            [float(x) for x in msg.acceleration])
            elif name == "actuator_forces":
                box["forces"][_stamp(msg)] = [float(x) for x in (msg.f1[0], msg.f2[0], msg.f1[1],
                                                                 msg.f2[1], msg.f1[2], msg.f2[2])]
            elif name == "controller_switch":
                box["switches"].append(str(msg.active))
            else:
                box["status"] = {k: getattr(msg, k) for k in STATUS_FIELDS}
        except (AttributeError, TypeError, ValueError, IndexError) as exc:
            # a topic of the expected name with another type, or of the wrong size
            raise BagError(f"{path}: {topic}: not the message the comparison reads ({one_line(exc)})") from None
    runs = [_run(path, ns, box, info, layout.info is not None)
            for ns, box in sorted(robots.items()) if box["states"]]
    if not runs:
        raise BagError(f"{path}: bag has no joint_states messages (needed for the comparison)")
    return runs


def _run(path: Path, ns: str, box: dict, info: dict, complete: bool) -> Run:
    where = f"{path}{' ' + ns if ns else ''}"
    missing = [n for n in ("refs", "forces") if not box[n]]
    if missing:
        names = {"refs": "reference", "forces": "actuator_forces"}
        raise BagError(f"{where}: bag has no {', '.join(names[m] for m in missing)} messages "
                       "(needed for the comparison)")
    if box["names"] != list(JOINT_NAMES):
        raise BagError(f"{where}: joint_states names {box['names']}, expected {list(JOINT_NAMES)}")
    keys = sorted(k for k in box["states"] if k in box["refs"] and k in box["forces"])
    if len(keys) < 10:
        raise BagError(f"{where}: fewer than 10 joint states with their reference and forces")
    switches = box["switches"]
    controller = info.get("controller") or (switches[-1] if switches else "unknown")
    return Run(path=str(path), namespace=ns, controller=controller, info=dict(info),
               t=np.array(keys, dtype=float) * 1e-9,
               q=np.array([box["states"][k] for k in keys]),
               q_ref=np.array([box["refs"][k][0] for k in keys]),
               q_ref_ddot=np.array([box["refs"][k][1] for k in keys]),
               u=np.array([box["forces"][k] for k in keys]),
               status=box["status"] or {}, complete=complete)
