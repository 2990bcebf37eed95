"""Arm geometry against hand-worked poses and the kinematics the dynamics uses."""
import math

import numpy as np
import pytest

from contibot_model.dynamics import ContinuumParams, positions, rest_state
from contibot_viz.geometry import arm_shape, side_view

L = ContinuumParams().l
H = L / 2
RNG = np.random.default_rng(11)


def test_straight_arm_hangs_along_minus_z():
    a = arm_shape([0.3, 0.25, 0.2, 0.0, 0.0, 0.0], L, samples=3)
    np.testing.assert_allclose(a.base, [0, 0, 0])
    np.testing.assert_allclose(a.module_ends, [[0, 0, -0.3], [0, 0, -0.55], [0, 0, -0.75]], atol=1e-15)
    np.testing.assert_allclose(a.backbone[:, 2], [0, -0.15, -0.3, -0.425, -0.55, -0.65, -0.75], atol=1e-15)
    np.testing.assert_allclose(a.backbone[:, :2], 0.0, atol=1e-15)
    # actuator 1 at x = -l/2, actuator 2 at x = +l/2, each as long as its module
    tops = [0.0, -0.3, -0.55]
    bottoms = [-0.3, -0.55, -0.75]
    for i in range(3):
        for j, x in enumerate((-H, H)):
            np.testing.assert_allclose(a.actuators[i, j], [[x, 0, tops[i]], [x, 0, bottoms[i]]], atol=1e-15)
    np.testing.assert_allclose(a.discs[:, :, 0], [[-H, H]] * 4, atol=1e-15)


def test_module_one_bent_by_90_degrees():
    s1, s2, s3 = 0.3, 0.25, 0.2
    a = arm_shape([s1, s2, s3, math.pi / 2, 0.0, 0.0], L)
    # module 1 hangs straight; modules 2 and 3 leave its end disc along +x (= n1)
    np.testing.assert_allclose(a.module_ends, [[0, 0, -s1], [s2, 0, -s1], [s2 + s3, 0, -s1]], atol=1e-15)
    np.testing.assert_allclose(a.backbone, [[0, 0, 0], [0, 0, -s1], [s2, 0, -s1], [s2 + s3, 0, -s1]],
                               atol=1e-15)
    # module 1: base disc along x, end disc along z; actuator 1 (outside of the bend) is longer
    np.testing.assert_allclose(a.actuators[0, 0], [[-H, 0, 0], [0, 0, -s1 - H]], atol=1e-15)
    np.testing.assert_allclose(a.actuators[0, 1], [[H, 0, 0], [0, 0, -s1 + H]], atol=1e-15)
    # module 2 is straight: its actuators run along x at z = -s1 -/+ l/2
    np.testing.assert_allclose(a.actuators[1, 0], [[0, 0, -s1 - H], [s2, 0, -s1 - H]], atol=1e-15)
    np.testing.assert_allclose(a.actuators[1, 1], [[0, 0, -s1 + H], [s2, 0, -s1 + H]], atol=1e-15)


def test_tip_bend_turns_only_the_tip_disc():
    straight = arm_shape([0.3, 0.25, 0.2, 0.0, 0.0, 0.0], L)
    bent = arm_shape([0.3, 0.25, 0.2, 0.0, 0.0, math.pi / 2], L)
    np.testing.assert_allclose(bent.module_ends, straight.module_ends, atol=1e-15)
    np.testing.assert_allclose(bent.discs[:3], straight.discs[:3], atol=1e-15)
    np.testing.assert_allclose(bent.discs[3], [[0, 0, -0.75 - H], [0, 0, -0.75 + H]], atol=1e-15)


def test_module_ends_equal_the_dynamics_kinematics():
    for _ in range(50):
        q = rest_state(ContinuumParams()) + RNG.uniform([-0.1] * 3 + [-2.0] * 3, [0.1] * 3 + [2.0] * 3)
        ends = arm_shape(q, L).module_ends
        p = positions(q)
        np.testing.assert_allclose(ends[:, 0], p[:, 0], atol=1e-14)
        np.testing.assert_allclose(ends[:, 1], 0.0)
        np.testing.assert_allclose(ends[:, 2], -p[:, 1], atol=1e-14)
        np.testing.assert_allclose(side_view(ends), p * [1, -1], atol=1e-14)


def test_actuator_lengths_are_the_models_spring_lengths_for_small_bends():
    q = np.array([0.3, 0.25, 0.2, 0.02, -0.03, 0.01])
    a = arm_shape(q, L)
    length = np.linalg.norm(a.actuators[:, :, -1] - a.actuators[:, :, 0], axis=-1)
    model = q[:3, None] + np.array([H, -H]) * q[3:, None]
    # the difference is third order: (l/2) (theta - sin theta) ~ (l/2) theta^3 / 6
    bound = H * np.abs(q[3:, None]) ** 3 / 6
    assert np.all(np.abs(length - model) <= 1.05 * bound + 1e-12)


def test_vectorized_equals_per_sample():
    qs = rest_state(ContinuumParams()) + RNG.uniform(-1.0, 1.0, (7, 5, 6)) * ([0.05] * 3 + [1.5] * 3)
    whole = arm_shape(qs, L, samples=4, actuator_samples=3)
    assert whole.backbone.shape == (7, 5, 10, 3) and whole.actuators.shape == (7, 5, 3, 2, 3, 3)
    assert whole.discs.shape == (7, 5, 4, 2, 3) and whole.module_ends.shape == (7, 5, 3, 3)
    for idx in np.ndindex(7, 5):
        one = arm_shape(qs[idx], L, samples=4, actuator_samples=3)
        for got, want in zip(whole, one):
            np.testing.assert_array_equal(got[idx], want)


def test_backbone_samples_lie_on_the_rods():
    q = [0.3, 0.25, 0.2, 0.4, -0.7, 0.2]
    coarse, fine = arm_shape(q, L), arm_shape(q, L, samples=5)
    np.testing.assert_allclose(fine.backbone[::4], coarse.backbone, atol=1e-15)
    np.testing.assert_allclose(fine.backbone[1:4], np.linspace(0, 1, 5)[1:4, None] * coarse.backbone[1],
                               atol=1e-15)


@pytest.mark.parametrize("q, kwargs, words", [
    ([0.3] * 5, {}, "shape (..., 6)"),
    (0.3, {}, "shape (..., 6)"),
    ([0.3, 0.25, float("nan"), 0, 0, 0], {}, "non-finite"),
    ([0.3] * 6, {"l": 0.0}, "l (actuator spacing)"),
    ([0.3] * 6, {"l": float("inf")}, "l (actuator spacing)"),
    ([0.3] * 6, {"samples": 1}, "samples must be an integer >= 2"),
    ([0.3] * 6, {"actuator_samples": 2.5}, "actuator_samples must be an integer >= 2"),
])
def test_bad_input_is_refused(q, kwargs, words):
    with pytest.raises(ValueError, match=words.replace("(", r"\(").replace(")", r"\)").replace(".", r"\.")):
        arm_shape(q, **{"l": L, **kwargs})
