"""Control laws and the fuzzy engine, offline (no DDS)."""
import numpy as np
import pytest

from contibot_control.closed_loop import simulate
from contibot_control.laws import build, defaults
from contibot_control.ctc import CTCLaw
from contibot_control.fuzzy import FuzzyBank
from contibot_control.nominal import nominal_model
from contibot_control.pd import PDLaw
from contibot_control.pd_fsmc import PDFSMCLaw
from contibot_control.reference import Reference
from contibot_control.smc import SMCLaw
from contibot_sim.dynamics import ContinuumParams


def test_fuzzy_firing_by_hand():
    bank = FuzzyBank(np.array([1.0]), n_rules=3, shape="triangular", gamma=2.0)
    np.testing.assert_allclose(bank.firing(np.array([0.5])), [[0.0, 0.5, 0.5]])
    np.testing.assert_allclose(bank.firing(np.array([-3.0])), [[1.0, 0.0, 0.0]])
    g = FuzzyBank(np.array([1.0]), n_rules=3, shape="gaussian")
    mu = np.exp(-0.5 * np.array([1.0, 0.0, 1.0]))     # x = 0: centres -1, 0, 1, spacing 1
    np.testing.assert_allclose(g.firing(np.array([0.0])), [mu / mu.sum()])
    zeta = bank.firing(np.array([0.5]))
    bank.adapt(np.array([0.5]), zeta, dt=0.1)           # theta' = gamma S zeta
    np.testing.assert_allclose(bank.theta, [[0.0, 0.05, 0.05]])
    f, _ = bank.output(np.array([0.5]))
    assert f[0] == pytest.approx(0.05)


def test_invalid_gains_are_refused():
    with pytest.raises(ValueError, match="kp"):
        PDLaw(kp=[-1.0] * 6)
    with pytest.raises(ValueError, match="phi"):
        SMCLaw(phi=0.0)


def rms(trace):
    m = trace.t >= 2.0
    return np.sqrt(((trace.ref - trace.q)[m] ** 2).mean(0))


def test_ctc_with_exact_model_decays_exponentially():
    ref = Reference(kind="constant")
    ctc = CTCLaw()
    tr = simulate(ctc, Reference(), duration=3.0)
    assert np.all(rms(tr) < np.array([0.02] * 3 + [0.2] * 3) * 0.1)


@pytest.mark.parametrize("disturbance", [0.0, 0.4])
@pytest.mark.parametrize("mass_error", [0.0, 0.2])
def test_pd_fsmc_tracks_better_than_pd(disturbance, mass_error):
    model = nominal_model(mass_error=mass_error, spring_error=-mass_error)
    pd = simulate(PDLaw(), Reference(), duration=4.0, disturbance=disturbance)
    fsmc = simulate(PDFSMCLaw(model=model), Reference(), duration=4.0, disturbance=disturbance)
    assert rms(fsmc).mean() < 0.6 * rms(pd).mean()


@pytest.mark.parametrize("mass_error", [0.0, 0.2])
def test_smc_reaches_and_stays_in_its_boundary_layer(mass_error):
    values = {**defaults("smc"), "mass_error": mass_error}
    trace = simulate(build("smc", values), Reference(phase=0.0), duration=3.0)
    S = np.abs(trace.surface)
    phi = np.asarray(values["phi"])
    assert np.all(S[0] > phi)                        # starts outside the layer
    reached = trace.t >= 0.1
    # Within 0.1 s every coordinate is inside the boundary layer |S| < phi, and stays.
    assert np.all(S[reached] < phi), S[reached].max(axis=0)


@pytest.mark.parametrize("name", ["pd", "smc", "pd_fsmc", "ctc"])
def test_batched_laws_match_single_laws(name):
    # N states at once through the same law code: each row equals the single-state update.
    rng = np.random.default_rng(4)
    n = 7
    ref_gen = Reference()
    single = [build(name, defaults(name)) for _ in range(n)]
    batched = build(name, defaults(name), batch=n)
    base = ContinuumParams()
    for step in range(5):   # a few steps, so that adaptive states are compared too
        t = 0.1 + 0.002 * step
        q = np.array([ref_gen.sample(t).q for _ in range(n)]) + rng.normal(0, 0.02, (n, 6))
        qd = rng.normal(0, 0.3, (n, 6))
        ref = ref_gen.sample(t)
        out = batched.update(t, 0.002, q, qd, ref)
        for i, law in enumerate(single):
            one = law.update(t, 0.002, q[i], qd[i], ref)
            np.testing.assert_allclose(out.u[i], one.u, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(out.tau[i], one.tau, rtol=1e-12, atol=1e-12)
    assert base.l == 0.1
