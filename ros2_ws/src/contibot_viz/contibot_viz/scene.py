"""The arm as a 3-D scene: entities built once, written as Foxglove messages or JSON.

ROS-free. ``arm_entities`` turns a joint configuration (and the reference, drawn as a
translucent ghost) into plain entities of lines and spheres in the ``base`` frame, from
``geometry.arm_shape`` (docs/model.md section 1); ``scene_update`` writes them as a typed
``foxglove.SceneUpdate`` for the Foxglove app, ``scene_json`` as the JSON the browser panel
draws, so both show the same thing. ``frame_transforms`` gives a frame at the end of each
module.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from foxglove.messages import (
    Color,
    FrameTransform,
    FrameTransforms,
    LinePrimitive,
    LinePrimitiveLineType,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    SpherePrimitive,
    Timestamp,
    Vector3,
)

from .geometry import arm_shape

FRAME = "base"
RGBA = tuple[float, float, float, float]
BACKBONE: RGBA = (0.25, 0.27, 0.30, 1.0)
DISC: RGBA = (0.10, 0.10, 0.12, 1.0)
ACTUATOR_1: RGBA = (0.12, 0.47, 0.71, 1.0)
ACTUATOR_2: RGBA = (1.00, 0.50, 0.05, 1.0)
MASS: RGBA = (0.84, 0.15, 0.16, 1.0)
GHOST: RGBA = (0.17, 0.63, 0.17, 0.35)


@dataclass(frozen=True)
class Line:
    """A polyline (``segments`` False) or separate segments (point pairs) [m]."""

    points: np.ndarray          # (N, 3)
    color: RGBA
    thickness: float            # [m]
    segments: bool = False


@dataclass(frozen=True)
class Sphere:
    position: np.ndarray        # (3,) [m]
    diameter: float             # [m]
    color: RGBA


@dataclass(frozen=True)
class Entity:
    id: str
    lines: list[Line] = field(default_factory=list)
    spheres: list[Sphere] = field(default_factory=list)


def arm_entities(q: Sequence[float], reference: Sequence[float] | None = None,
                 l: float = 0.1) -> list[Entity]:
    """The arm at ``q`` and, if given, the reference pose as a ghost.

    Parameters
    ----------
    q, reference : (6,) [m, m, m, rad, rad, rad]
        ``[s1, s2, s3, theta1, theta2, theta3]``.
    l : float
        Actuator spacing [m].

    Returns
    -------
    list of Entity
        ``arm`` (backbone, discs, the six actuators, the three masses) and, with a
        reference, ``reference`` (its backbone and discs, translucent).
    """
    shape = arm_shape(q, l)
    discs = shape.discs.reshape(-1, 3)                                   # 4 discs x 2 ends
    arm = Entity("arm", lines=[
        Line(shape.backbone, BACKBONE, 0.010),
        Line(discs, DISC, 0.006, segments=True),
        Line(_segments(shape.actuators[:, 0]), ACTUATOR_1, 0.004, segments=True),
        Line(_segments(shape.actuators[:, 1]), ACTUATOR_2, 0.004, segments=True),
    ], spheres=[Sphere(p, 0.025, MASS) for p in shape.module_ends])
    entities = [arm]
    if reference is not None:
        ghost = arm_shape(reference, l)
        # wider than the arm, so that it shows as a halo around an arm that tracks it
        entities.append(Entity("reference", lines=[
            Line(ghost.backbone, GHOST, 0.024),
            Line(ghost.discs.reshape(-1, 3), GHOST, 0.012, segments=True),
        ], spheres=[Sphere(p, 0.040, GHOST) for p in ghost.module_ends]))
    return entities


def _segments(polylines: np.ndarray) -> np.ndarray:
    """(M, K, 3) polylines -> (M * 2 (K - 1), 3) point pairs of a line list."""
    starts, ends = polylines[:, :-1], polylines[:, 1:]
    return np.stack([starts, ends], axis=2).reshape(-1, 3)


# -- Foxglove ---------------------------------------------------------------------------
def timestamp(stamp_ns: int) -> Timestamp:
    return Timestamp(sec=stamp_ns // 1_000_000_000, nsec=stamp_ns % 1_000_000_000)


def _color(c: RGBA) -> Color:
    return Color(r=c[0], g=c[1], b=c[2], a=c[3])


def _line(line: Line) -> LinePrimitive:
    kind = LinePrimitiveLineType.LineList if line.segments else LinePrimitiveLineType.LineStrip
    return LinePrimitive(type=kind, thickness=line.thickness, color=_color(line.color),
                         points=[Point3(x=float(x), y=float(y), z=float(z)) for x, y, z in line.points])


def _sphere(s: Sphere) -> SpherePrimitive:
    x, y, z = (float(v) for v in s.position)
    return SpherePrimitive(pose=Pose(position=Vector3(x=x, y=y, z=z),
                                     orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)),
                           size=Vector3(x=s.diameter, y=s.diameter, z=s.diameter),
                           color=_color(s.color))


def scene_update(entities: list[Entity], stamp_ns: int, frame_id: str = FRAME) -> SceneUpdate:
    """Typed ``foxglove.SceneUpdate``; each entity replaces the one of the same id."""
    ts = timestamp(stamp_ns)
    return SceneUpdate(entities=[
        SceneEntity(timestamp=ts, frame_id=frame_id, id=e.id,
                    lines=[_line(x) for x in e.lines], spheres=[_sphere(s) for s in e.spheres])
        for e in entities])


def module_frames(q: Sequence[float], l: float = 0.1) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """Frames ``module_1..3`` at the module ends: (name, origin (3,) [m], quaternion (x, y,
    z, w)). Each is the base frame turned about y by the bend so far, so that its -z axis
    runs along the backbone leaving that end (the straight arm hangs along -z)."""
    shape = arm_shape(q, l)
    phi = np.cumsum(np.asarray(q, dtype=float)[3:])
    # base frame (x, z) = (n1, -n2): a turn by phi from n2 is a turn by -phi about y
    return [(f"module_{i}", end, np.array([0.0, math.sin(-0.5 * a), 0.0, math.cos(-0.5 * a)]))
            for i, (end, a) in enumerate(zip(shape.module_ends, phi), start=1)]


def frame_transforms(q: Sequence[float], stamp_ns: int, l: float = 0.1,
                     parent: str = FRAME) -> FrameTransforms:
    """``module_frames`` as ``foxglove.FrameTransforms`` from ``parent``."""
    ts = timestamp(stamp_ns)
    return FrameTransforms(transforms=[
        FrameTransform(timestamp=ts, parent_frame_id=parent, child_frame_id=name,
                       translation=Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                       rotation=Quaternion(x=float(r[0]), y=float(r[1]), z=float(r[2]), w=float(r[3])))
        for name, p, r in module_frames(q, l)])


# -- JSON for the browser panel ----------------------------------------------------------
def _points(p: np.ndarray) -> list:
    return np.round(p, 5).tolist()


POINTS = {"type": "array", "items": {"type": "array", "items": {"type": "number"}}}
RGBA_SCHEMA = {"type": "array", "items": {"type": "number"}}
PANEL_SCHEMA = {"type": "object", "title": "contibot/PanelScene", "properties": {
    "stamp": {"type": "number", "description": "sim time of the joint state shown [s]"},
    "frame_id": {"type": "string"},
    "entities": {"type": "array", "items": {"type": "object", "properties": {
        "id": {"type": "string"},
        "lines": {"type": "array", "items": {"type": "object", "properties": {
            "points": POINTS, "color": RGBA_SCHEMA, "thickness": {"type": "number"},
            "segments": {"type": "boolean"}}}},
        "spheres": {"type": "array", "items": {"type": "object", "properties": {
            "position": {"type": "array", "items": {"type": "number"}}, "diameter": {"type": "number"},
            "color": RGBA_SCHEMA}}}}}},
    "q": {"type": "array", "items": {"type": "number"}},
    "reference": {"type": ["array", "null"], "items": {"type": "number"}},
    "error": {"type": ["array", "null"], "items": {"type": "number"},
              "description": "reference - q [m, m, m, rad, rad, rad]"}}}


def scene_json(entities: list[Entity], stamp_ns: int) -> dict:
    """The entities as plain JSON data: points [m] in the base frame, colors RGBA 0..1."""
    return {"stamp": stamp_ns * 1e-9, "frame_id": FRAME, "entities": [
        {"id": e.id,
         "lines": [{"points": _points(x.points), "color": list(x.color), "thickness": x.thickness,
                    "segments": x.segments} for x in e.lines],
         "spheres": [{"position": _points(s.position), "diameter": s.diameter,
                      "color": list(s.color)} for s in e.spheres]}
        for e in entities]}
