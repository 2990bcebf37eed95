"""The arm's shape in the base frame, from q (ROS-free, numpy; docs/model.md section 1).

Public API
----------
``arm_shape(q, l=0.1, samples=2, actuator_samples=2) -> ArmShape``

    q : (..., 6) [m, m, m, rad, rad, rad], ``[s1, s2, s3, theta1, theta2, theta3]``;
        any leading shape, e.g. (6,) for one state or (T, 6) for a bag's T samples.
    l : actuator spacing [m] (``ContinuumParams.l``), finite and > 0.

    ArmShape fields (all float arrays in the base frame [m], leading shape ``...`` of q):

    - ``base``        (..., 3)          the base point, always (0, 0, 0)
    - ``module_ends`` (..., 3, 3)       ends of modules 1..3 (rows), = the masses' positions
      of ``contibot_model.dynamics.positions(q)``
    - ``backbone``    (..., M, 3)       one polyline base -> end 1 -> end 2 -> end 3,
      ``M = 3 (samples - 1) + 1``; module i's points are ``backbone[..., i*(samples-1) :
      (i+1)*(samples-1) + 1, :]``
    - ``discs``       (..., 4, 2, 3)    the base disc and the end disc of each module
      (rows 0..3), each as its two actuator attachment points (actuator 1, actuator 2)
    - ``actuators``   (..., 3, 2, K, 3) module i, actuator j (0 = actuator 1, 1 = actuator
      2), K = ``actuator_samples`` points along it

``side_view(points) -> (..., 2)`` gives the in-plane coordinates (x, z) of base-frame points,
for 2-D drawings (matplotlib).

Frame. The arm is planar: it lies in the x-z plane of the base frame (y = 0), with
``x = n1`` and ``z = -n2``. Gravity acts along +n2 in the model, so it points along -z here,
and the straight arm hangs from the base along -z (z up, as RViz and Foxglove expect).

Shape. The model's kinematics is a chain of straight rods: module i is the segment from the
end of module i-1 to ``p_i``, of length ``s_i``, turned by ``phi_(i-1) = theta_1 + ... +
theta_(i-1)`` from n2; its bending ``theta_i`` turns the disc at its end, so the next
module leaves that disc along ``phi_i``. The backbone is drawn as exactly those rods (an arc
of length ``s_i`` would not end at the masses' positions). Actuator j of module i joins the
module's base disc, perpendicular to ``phi_(i-1)``, to its end disc, perpendicular to
``phi_i``, at offsets ``-l/2`` (actuator 1) and ``+l/2`` (actuator 2) along the disc's
in-plane normal ``(cos phi, -sin phi)`` in (n1, n2). Its length is then ``s_i + l/2 theta_i``
(actuator 1) and ``s_i - l/2 theta_i`` (actuator 2) up to third order in ``theta_i``, the
spring lengths of the model's potential energy: a positive bend shortens actuator 2, which
lies on the inside of it.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["ArmShape", "arm_shape", "side_view"]


class ArmShape(NamedTuple):
    """The arm's points in the base frame [m]; shapes in the module docstring."""

    base: np.ndarray
    module_ends: np.ndarray
    backbone: np.ndarray
    discs: np.ndarray
    actuators: np.ndarray


def _base_frame(n1: np.ndarray, n2: np.ndarray) -> np.ndarray:
    """Model frame N coordinates (n1, n2) -> base frame (x, y, z) = (n1, 0, -n2)."""
    return np.stack([n1, np.zeros_like(n1), -n2], axis=-1)


def _along(start: np.ndarray, end: np.ndarray, samples: int) -> np.ndarray:
    """``samples`` points from start to end (..., 3) -> (..., samples, 3), ends included."""
    w = np.linspace(0.0, 1.0, samples)[:, None]
    return start[..., None, :] * (1.0 - w) + end[..., None, :] * w


def arm_shape(q: ArrayLike, l: float = 0.1, samples: int = 2, actuator_samples: int = 2) -> ArmShape:
    """The arm's shape for configuration(s) q.

    Parameters
    ----------
    q : (..., 6) [m, m, m, rad, rad, rad]
        ``[s1, s2, s3, theta1, theta2, theta3]``, finite.
    l : float
        Actuator spacing [m], finite and > 0.
    samples : int
        Points per module on the backbone, ends included (>= 2).
    actuator_samples : int
        Points along each actuator, ends included (>= 2).

    Returns
    -------
    ArmShape
        Base-frame points; see the module docstring for the frame and the shapes.

    Raises
    ------
    ValueError
        q's last axis is not 6 long or holds a non-finite value; l or a sample count is
        out of range.
    """
    q = np.asarray(q, dtype=float)
    if q.ndim == 0 or q.shape[-1] != 6:
        raise ValueError(f"q must have shape (..., 6) [s1 s2 s3 theta1 theta2 theta3], got {q.shape}")
    if not np.isfinite(q).all():
        raise ValueError("q holds a non-finite value")
    if not (np.isfinite(l) and l > 0.0):
        raise ValueError(f"l (actuator spacing) must be finite and > 0 m, got {l}")
    for name, n in (("samples", samples), ("actuator_samples", actuator_samples)):
        if int(n) != n or n < 2:
            raise ValueError(f"{name} must be an integer >= 2, got {n}")
    lead = q.shape[:-1]
    s, theta = q[..., :3], q[..., 3:]
    # phi[..., k]: direction of disc k (0 = base, 1..3 = end of module k) from n2
    phi = np.concatenate([np.zeros(lead + (1,)), np.cumsum(theta, axis=-1)], axis=-1)
    # module i runs along the direction of its base disc, phi[i]
    steps_n1 = s * np.sin(phi[..., :3])
    steps_n2 = s * np.cos(phi[..., :3])
    zero = np.zeros(lead + (1,))
    centres = _base_frame(np.concatenate([zero, np.cumsum(steps_n1, axis=-1)], axis=-1),
                          np.concatenate([zero, np.cumsum(steps_n2, axis=-1)], axis=-1))  # (..., 4, 3)
    normals = _base_frame(np.cos(phi), -np.sin(phi))                                      # (..., 4, 3)
    offsets = np.array([-0.5 * l, 0.5 * l])                    # actuator 1, actuator 2
    discs = centres[..., :, None, :] + offsets[:, None] * normals[..., :, None, :]       # (..., 4, 2, 3)
    backbone_modules = _along(centres[..., :3, :], centres[..., 1:, :], int(samples))    # (..., 3, S, 3)
    backbone = np.concatenate([backbone_modules[..., :, :-1, :].reshape(lead + (-1, 3)),
                               centres[..., 3:, :]], axis=-2)
    actuators = _along(discs[..., :3, :, :], discs[..., 1:, :, :], int(actuator_samples))
    return ArmShape(base=centres[..., 0, :], module_ends=centres[..., 1:, :], backbone=backbone,
                    discs=discs, actuators=actuators)


def side_view(points: ArrayLike) -> np.ndarray:
    """Base-frame points (..., 3) -> their in-plane coordinates (x, z), (..., 2) [m]."""
    p = np.asarray(points, dtype=float)
    return p[..., [0, 2]]
