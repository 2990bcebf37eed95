"""Control laws and the fuzzy engine, offline (no DDS)."""
import numpy as np
import pytest

from contibot_control.closed_loop import simulate
from contibot_control.ctc import CTCLaw
from contibot_control.fuzzy import FuzzyBank
from contibot_control.nominal import nominal_model
from contibot_control.pd import PDLaw
from contibot_control.pd_fsmc import PDFSMCLaw
from contibot_control.reference import Reference
from contibot_control.registry import build, defaults
from contibot_control.smc import SMCLaw, boundary_layer_ratio
from contibot_model.disturbance import BandLimitedNoise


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
    return np.sqrt(((trace.q_ref - trace.q)[m] ** 2).mean(0))


def test_ctc_with_exact_model_decays_exponentially():
    """A step of A from rest: with the exact model, e'' + kv e' + kp e = 0 (kp = 400,
    kv = 40: a double pole at -20/s), so e(t) = A (1 + 20 t) exp(-20 t). The forces are
    held over each 2 ms period, which the fastest coordinates (s3, theta3: springs on
    the smallest masses) feel: they follow the law less closely, but decay as well. The
    law's own property, so on the idealised loop (no actuation delay)."""
    amp = np.array([0.02] * 3 + [0.2] * 3)
    step = Reference(kind="step", amplitude=amp)
    tr = simulate(CTCLaw(), step, duration=0.6, delay_periods=0)
    e = tr.q_ref - tr.q
    slow = [0, 1, 3, 4]
    for t in (0.05, 0.1, 0.2):
        k = round(t / 0.002)
        np.testing.assert_allclose(e[k, slow], (amp * (1 + 20 * t) * np.exp(-20 * t))[slow], rtol=0.05)
    assert np.all(np.abs(e[round(0.5 / 0.002)]) < 0.02 * amp)
    # The error obeys the same equation for any reference (the sine starts at its peak too):
    # the arm itself must have settled at this step's target.
    target = step.sample(0.5)[0]
    assert np.all(np.abs(tr.q[round(0.5 / 0.002)] - target) < 0.02 * amp)


@pytest.mark.parametrize("disturbance", [0.0, 0.4])
@pytest.mark.parametrize("mass_error", [0.0, 0.2])
def test_pd_fsmc_tracks_better_than_pd(disturbance, mass_error):
    """On the default loop (one period of actuation delay), with the gains calibrated for
    it: PD+FSMC's RMS error was 0.49-0.52x PD's undisturbed and 0.67-0.68x at level 0.4
    (the same without delay; the gains calibrated for no delay had a far larger lead,
    lost with one period)."""
    model = nominal_model(mass_error=mass_error, spring_error=-mass_error)
    pd = simulate(PDLaw(), Reference(), duration=4.0, disturbance=disturbance)
    fsmc = simulate(PDFSMCLaw(model=model), Reference(), duration=4.0, disturbance=disturbance)
    assert rms(fsmc).mean() < 0.8 * rms(pd).mean()


@pytest.mark.parametrize("mass_error", [0.0, 0.2])
def test_smc_reaches_and_stays_in_its_boundary_layer(mass_error):
    values = {**defaults("smc"), "mass_error": mass_error}
    trace = simulate(build("smc", values), Reference(), duration=3.0)
    S = np.abs(trace.surface)
    phi = np.asarray(values["phi"])
    outside = S[0] > phi                              # S(0) = lambda A where the step is
    assert outside.sum() >= 3, (S[0], phi)
    # Reaching: |S|' <= -(K - model error), so |S| reaches phi by |S(0)| / K (with some
    # room for the model error) and stays inside the layer from then on.
    t_reach = 1.5 * np.max(S[0] / np.asarray(values["k"]))
    assert 0.05 < t_reach < 0.5
    reached = trace.t >= t_reach
    assert np.all(S[reached] < phi), S[reached].max(axis=0)


def test_boundary_layer_ratio_by_hand():
    ratio = boundary_layer_ratio([10.0, 100.0], [0.04, 0.1], 0.002)
    np.testing.assert_allclose(ratio, [0.5, 2.0])     # K T / phi
    smc = defaults("smc")
    assert np.all(boundary_layer_ratio(smc["k"], smc["phi"], 0.002) <= 1.0)


@pytest.mark.parametrize("name", ["pd", "smc", "pd_fsmc", "ctc"])
def test_batched_laws_match_single_laws(name):
    # N states at once through the same law code: each row equals the single-state update.
    rng = np.random.default_rng(4)
    n = 7
    ref_gen = Reference()
    single = [build(name, defaults(name)) for _ in range(n)]
    batched = build(name, defaults(name), batch=n)
    for step in range(5):   # a few steps, so that adaptive states are compared too
        t = 0.1 + 0.002 * step
        q = np.array([ref_gen.sample(t).q_ref for _ in range(n)]) + rng.normal(0, 0.02, (n, 6))
        q_dot = rng.normal(0, 0.3, (n, 6))
        ref = ref_gen.sample(t)
        out = batched.update(t, 0.002, q, q_dot, ref)
        for i, law in enumerate(single):
            one = law.update(t, 0.002, q[i], q_dot[i], ref)
            np.testing.assert_allclose(out.u[i], one.u, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(out.tau[i], one.tau, rtol=1e-12, atol=1e-12)


class Recording(BandLimitedNoise):
    """The plant's noise, keeping every disturbance force it adds."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.log = []

    def apply(self, t, u):
        out = super().apply(t, u)
        self.log.append(np.subtract(out, u))
        return out


@pytest.mark.parametrize("mode", ["additive", "multiplicative"])
def test_every_controller_gets_the_same_additive_disturbance(mode):
    """Additive: the same seed gives the same disturbance whatever the controller does;
    multiplicative: each controller gets its own."""
    logs = []
    for name in ("pd", "smc", "pd_fsmc"):
        noise = Recording(0.4, seed=3, mode=mode)
        simulate(build(name, defaults(name)), Reference(), duration=0.5, noise=noise)
        logs.append(np.array(noise.log))
    if mode == "additive":
        for other in logs[1:]:   # (u + d) - u: equal to d up to rounding of u's size
            np.testing.assert_allclose(logs[0], other, rtol=0, atol=1e-12)
    else:
        assert not np.allclose(logs[0], logs[2])


def test_fuzzy_firing_far_beyond_the_universe_fires_the_outer_rule():
    """exp(-d^2/2) underflows to 0 for every set 1e4 spans away: the outer rule fires, no 0/0."""
    bank = FuzzyBank(np.array([1e-3, 1e-3]), n_rules=5, shape="gaussian")
    zeta = bank.firing(np.array([50.0, -50.0]))
    np.testing.assert_allclose(zeta, [[0, 0, 0, 0, 1], [1, 0, 0, 0, 0]], atol=1e-300)
    near = bank.firing(np.array([2e-4, 0.0]))
    mu = np.exp(-0.5 * ((2e-4 - np.linspace(-1e-3, 1e-3, 5)) / 5e-4) ** 2)
    np.testing.assert_allclose(near[0], mu / mu.sum(), rtol=1e-12)
