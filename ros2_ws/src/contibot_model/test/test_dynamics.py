"""The dynamics core against answers worked out by hand and by the Lagrangian."""
import math

import numpy as np
import pytest

from contibot_model.dynamics import (
    ContinuumParams,
    accelerations,
    batch_coeffs,
    bias_forces,
    energy,
    force_coefficients,
    forward_dynamics,
    mass_matrix,
    positions,
    rest_state,
)
from contibot_model.plant import Plant

P = ContinuumParams()
RNG = np.random.default_rng(7)


@pytest.fixture(params=["compiled", "numpy"])
def path(request):
    """Run a test on the compiled path (numba) and on the numpy path."""
    from contibot_model import compiled
    if request.param == "compiled" and compiled.kernels() is None:
        pytest.skip(f"numba unavailable: {compiled.unavailable}")
    previous = compiled.use_compiled(request.param == "compiled")
    yield request.param
    compiled.use_compiled(previous)


def random_state(rng=RNG):
    q = rest_state(P) + rng.uniform([-0.05] * 3 + [-1.0] * 3, [0.05] * 3 + [1.0] * 3)
    q_dot = rng.uniform(-1.0, 1.0, 6)
    return q, q_dot


def test_defaults_match_model_md():
    assert P.m == (0.5, 0.35, 0.2)
    assert P.I == pytest.approx(tuple(m * 0.01 / 12 for m in P.m))
    assert P.k1 == P.k2 == (500.0,) * 3 and P.c1 == P.c2 == (10.0,) * 3
    assert P.s0 == (0.25,) * 3 and P.l == 0.1 and P.g == 9.81


@pytest.mark.parametrize("kwargs, field", [
    ({"m": (0.5, 0.0, 0.2)}, "m"), ({"m": (0.5, 0.2)}, "m"), ({"I": (1, -1, 1)}, "I"),
    ({"l": 0.0}, "l"), ({"k1": (1, -1, 1)}, "k1"), ({"c2": (1, 1, -0.1)}, "c2"),
    ({"s0": (0.25, float("nan"), 0.25)}, "s0"), ({"g": float("inf")}, "g"),
])
def test_invalid_params_name_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        ContinuumParams(**kwargs)


def test_printed_inertia_entries():
    q, _ = random_state()
    s1, s2, s3, t1, t2, t3 = q
    m1, m2, m3 = P.m
    I1, I2, I3 = P.I
    D = mass_matrix(q, P)
    assert D[3, 3] == pytest.approx((m2 + m3) * s2**2 + m3 * s3**2 + 2 * m3 * s2 * s3 * math.cos(t2) + I1 + I2 + I3)
    assert D[4, 5] == pytest.approx(I3)
    assert D[0, 0] == pytest.approx(m1 + m2 + m3)
    assert D[1, 2] == pytest.approx(m3 * math.cos(t2))
    assert D[4, 4] == pytest.approx(m3 * s3**2 + I2 + I3)
    np.testing.assert_allclose(D, D.T)
    assert np.linalg.eigvalsh(D).min() > 0


def jacobian_fd(q, i, h=1e-7):
    J = np.zeros((2, 6))
    for k in range(6):
        dq = np.zeros(6)
        dq[k] = h
        J[:, k] = (positions(q + dq)[i] - positions(q - dq)[i]) / (2 * h)
    return J


def test_mass_matrix_is_kinetic_energy_hessian_of_positions():
    q, _ = random_state()
    D = sum(m * jacobian_fd(q, i).T @ jacobian_fd(q, i) for i, m in enumerate(P.m))
    W = np.array([[0, 0, 0, 1, 0, 0], [0, 0, 0, 1, 1, 0], [0, 0, 0, 1, 1, 1]], float)
    D = D + sum(I * np.outer(W[k], W[k]) for k, I in enumerate(P.I))
    np.testing.assert_allclose(mass_matrix(q, P), D, atol=1e-7)


def test_static_bias_is_gradient_of_potential():
    q, _ = random_state()
    grad = np.zeros(6)
    for k in range(6):
        dq = np.zeros(6)
        dq[k] = 1e-6
        grad[k] = (energy(q + dq, np.zeros(6), P) - energy(q - dq, np.zeros(6), P)) / 2e-6
    np.testing.assert_allclose(bias_forces(q, np.zeros(6), P), grad, rtol=1e-6, atol=1e-6)


def test_printed_gravity_entries_by_hand():
    """G at theta = 0 with springs at rest: only gravity, along +n2."""
    free = ContinuumParams(k1=(0, 0, 0), k2=(0, 0, 0))
    q = np.array([0.3, 0.2, 0.1, 0.4, -0.3, 0.2])
    G = bias_forces(q, np.zeros(6), free)
    m1, m2, m3 = free.m
    g = 9.81
    assert G[0] == pytest.approx(-(m1 + m2 + m3) * g)
    assert G[1] == pytest.approx(-(m2 + m3) * g * math.cos(0.4))
    assert G[2] == pytest.approx(-m3 * g * math.cos(0.1))
    assert G[3] == pytest.approx((m2 + m3) * g * 0.2 * math.sin(0.4) + m3 * g * 0.1 * math.sin(0.1))
    assert G[4] == pytest.approx(m3 * g * 0.1 * math.sin(0.1))
    assert G[5] == pytest.approx(0.0)


def test_coriolis_matches_lagrange_equations_numerically():
    """d/dt(dT/dq_dot) - dT/dq from finite differences of T equals the kinetic part of bias."""
    undamped = ContinuumParams(c1=(0, 0, 0), c2=(0, 0, 0), k1=(0, 0, 0), k2=(0, 0, 0), g=0.0)
    q, q_dot = random_state()

    def T(q_, q_dot_):
        return 0.5 * q_dot_ @ mass_matrix(q_, undamped) @ q_dot_

    h = 1e-6
    dTdq = np.array([(T(q + h * e, q_dot) - T(q - h * e, q_dot)) / (2 * h) for e in np.eye(6)])
    # d/dt (D q_dot) at q_ddot = 0 is (dD/dq . q_dot) q_dot
    dDdt = (mass_matrix(q + h * q_dot, undamped) - mass_matrix(q - h * q_dot, undamped)) / (2 * h)
    expected = dDdt @ q_dot - dTdq
    np.testing.assert_allclose(bias_forces(q, q_dot, undamped), expected, rtol=1e-5, atol=1e-7)


def test_force_coefficients_printed_and_invertible():
    q, _ = random_state()
    F = force_coefficients(q, P)
    h = P.l / 2
    assert F[0, 4] == pytest.approx(math.cos(q[3] + q[4]))
    assert F[3, 4] == pytest.approx(h + q[1] * math.sin(q[4]))
    assert F[5].tolist() == [0, 0, 0, 0, h, -h]
    assert abs(np.linalg.det(F)) == pytest.approx((2 * h) ** 3 * 1.0)  # |det| of the 2x2 blocks
    tau = RNG.normal(size=6)
    np.testing.assert_allclose(F @ np.linalg.solve(F, tau), tau)


def test_forward_dynamics_satisfies_equation_of_motion(path):
    q, q_dot = random_state()
    u, ext = RNG.normal(size=6), RNG.normal(size=6)
    q_ddot = forward_dynamics(q, q_dot, u, P, tau_ext=ext)
    lhs = mass_matrix(q, P) @ q_ddot + bias_forces(q, q_dot, P)
    np.testing.assert_allclose(lhs, force_coefficients(q, P) @ u + ext, atol=1e-9)


def simulate_energy(params, seconds=10.0, dt=1e-3):
    """T + P every 0.1 s of an RK4 plant with no input (the path chosen by ``path``)."""
    q, q_dot = random_state(np.random.default_rng(3))
    plant = Plant(params, q, 0.3 * q_dot, dt=dt)
    energies = [energy(plant.q, plant.q_dot, params)]
    for _ in range(round(seconds / 0.1)):
        plant.advance([0.0] * 6, 0.1)
        energies.append(energy(plant.q, plant.q_dot, params))
    return np.array(energies)


def test_energy_conserved_without_damping_or_input(path):
    """No damping, no input: T + P is conserved up to RK4's truncation error.

    The theta3 mode (stiffness (l/2)^2 (k13 + k23) on inertia I3 alone) rings at
    omega = 122 rad/s, so at 1 ms steps omega*dt = 0.12 and RK4 loses about
    (omega dt)^6 / 72 of that mode's energy per step: a drift near 1e-4 over 10 s that no
    model fix removes. The test checks the physics instead: the drift vanishes at RK4's
    order (dt / 2 -> drift / 32) and is below 1e-6 at 0.25 ms.
    """
    undamped = ContinuumParams(c1=(0, 0, 0), c2=(0, 0, 0))
    drift = {}
    for dt in (1e-3, 5e-4, 2.5e-4):
        e = simulate_energy(undamped, dt=dt)
        drift[dt] = np.abs(e - e[0]).max() / abs(e[0])
    assert drift[1e-3] < 1e-3
    assert 20 < drift[1e-3] / drift[5e-4] < 45, drift
    assert drift[2.5e-4] < 1e-6, drift


def test_energy_never_rises_with_damping(path):
    e = simulate_energy(P, seconds=3.0)
    assert np.all(np.diff(e) <= 1e-9 * abs(e[0]))
    assert e[-1] < e[0]


def test_rest_state_is_equilibrium(path):
    np.testing.assert_allclose(forward_dynamics(rest_state(P), np.zeros(6), np.zeros(6), P), 0, atol=1e-9)


def test_batched_accelerations_match_single():
    params = [P.scaled(mass=f, spring=2 - f) for f in np.linspace(0.8, 1.2, 5)]
    states = [random_state() for _ in params]
    us = RNG.normal(size=(5, 6))
    Q = [np.array([s[0][k] for s in states]) for k in range(6)]
    Q_DOT = [np.array([s[1][k] for s in states]) for k in range(6)]
    U = [us[:, k] for k in range(6)]
    batched = np.array(accelerations(Q, Q_DOT, U, batch_coeffs(params))).T
    for i, (pi, (q, q_dot)) in enumerate(zip(params, states)):
        np.testing.assert_allclose(batched[i], forward_dynamics(q, q_dot, us[i], pi), rtol=1e-12, atol=1e-12)


def test_agrees_with_sympy_derivation_of_the_lagrangian(path):
    # Independent derivation: sympy applies Lagrange's equations to T, P and R alone.
    from contibot_model.symbolic import SymbolicDynamics
    rng = np.random.default_rng(11)
    for _ in range(4):
        p = ContinuumParams(m=rng.uniform(0.1, 1.0, 3), I=rng.uniform(1e-4, 1e-2, 3),
                            k1=rng.uniform(0, 900, 3), k2=rng.uniform(0, 900, 3),
                            c1=rng.uniform(0, 20, 3), c2=rng.uniform(0, 20, 3),
                            s0=rng.uniform(0.1, 0.4, 3), l=rng.uniform(0.05, 0.2), g=9.81)
        sym = SymbolicDynamics(p)
        q, q_dot = random_state(rng)
        u = rng.normal(0.0, 5.0, 6)
        expected = sym.forward_dynamics(q, q_dot, u)
        np.testing.assert_allclose(mass_matrix(q, p), sym.mass_matrix(q), rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(forward_dynamics(q, q_dot, u, p), expected,
                                   rtol=1e-9, atol=1e-9 * np.abs(expected).max())


def test_model_terms_and_actuator_forces_match_the_matrices():
    from contibot_model.dynamics import ModelTerms, actuator_forces
    rng = np.random.default_rng(9)
    Q = np.array([random_state(rng)[0] for _ in range(5)])
    Q_DOT = rng.uniform(-1, 1, (5, 6))
    A = rng.normal(0, 1, (5, 6))
    batch = ModelTerms(Q, Q_DOT, P)
    U = actuator_forces(Q, A, P.l)
    for i in range(5):
        one = ModelTerms(Q[i], Q_DOT[i], P)
        np.testing.assert_allclose(batch.times(A)[i], mass_matrix(Q[i], P) @ A[i], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(one.times(A[i]), batch.times(A)[i], rtol=0, atol=1e-14)
        np.testing.assert_allclose(batch.bias[i], bias_forces(Q[i], Q_DOT[i], P), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(U[i], np.linalg.solve(force_coefficients(Q[i], P), A[i]), rtol=1e-10, atol=1e-10)
