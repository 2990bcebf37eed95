"""The compiled path (numba) against its reference, the numpy path, and the fallback."""
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from contibot_model import compiled
from contibot_model.batch import BatchPlant
from contibot_model.disturbance import BandLimitedNoise
from contibot_model.dynamics import ContinuumParams, forward_dynamics, rest_state
from contibot_model.plant import Plant, PlantFault

pytestmark = pytest.mark.skipif(compiled.kernels() is None, reason=f"numba unavailable: {compiled.unavailable}")

P = ContinuumParams()
TOL = {"rtol": 1e-12, "atol": 1e-12}


def both(fn):
    """fn() on the compiled path, then on the numpy path (restoring the choice)."""
    out = []
    for flag in (True, False):
        previous = compiled.use_compiled(flag)
        try:
            out.append(fn())
        finally:
            compiled.use_compiled(previous)
    return out


def random_params(rng):
    return ContinuumParams(m=rng.uniform(0.1, 1.0, 3), I=rng.uniform(1e-4, 1e-2, 3),
                           k1=rng.uniform(0, 900, 3), k2=rng.uniform(0, 900, 3),
                           c1=rng.uniform(0, 20, 3), c2=rng.uniform(0, 20, 3),
                           s0=rng.uniform(0.1, 0.4, 3), l=rng.uniform(0.05, 0.2), g=9.81)


def test_paths_switch():
    assert both(compiled.enabled) == [True, False]


def test_forward_dynamics_equals_numpy():
    rng = np.random.default_rng(21)
    for k in range(50):
        p = random_params(rng)
        q = rest_state(p) + rng.uniform([-0.05] * 3 + [-1.0] * 3, [0.05] * 3 + [1.0] * 3)
        q_dot, u = rng.uniform(-2, 2, 6), rng.normal(0, 5, 6)
        ext = rng.normal(0, 1, 6) if k % 2 else None
        inputs = (q, q_dot, u) if k % 3 else (q.tolist(), q_dot.tolist(), tuple(u))   # arrays, lists, tuples
        fast, ref = both(lambda inputs=inputs, p=p, ext=ext: forward_dynamics(*inputs, p, tau_ext=ext))
        assert isinstance(fast, np.ndarray) and fast.shape == (6,)
        np.testing.assert_allclose(fast, ref, **TOL)


def test_forward_dynamics_names_bad_input():
    with pytest.raises(ValueError, match="six numbers"):
        forward_dynamics([0.3] * 5, [0.0] * 6, [0.0] * 6, P)


def plant_run(integrator, seconds=2.0, tau_ext=None, disturbance=None):
    q0 = rest_state(P) + np.array([0.01, -0.01, 0.02, 0.3, -0.2, 0.1])
    plant = Plant(P, q0, [0.1] * 6, dt=1e-3, integrator=integrator, disturbance=disturbance)
    rows = []
    for k in range(int(seconds / 0.002)):
        u = [2.0 * np.sin(0.01 * k + j) for j in range(6)]
        plant.advance(u, 0.002, tau_ext=tau_ext)
        rows.append(plant.q + plant.q_dot)
    assert plant.steps == int(seconds / 0.002) * 2
    return np.array(rows)


@pytest.mark.parametrize("integrator", ["rk4", "semi_implicit_euler"])
def test_plant_trajectory_equals_numpy(integrator):
    fast, ref = both(lambda: plant_run(integrator))
    np.testing.assert_allclose(fast, ref, **TOL)


def test_plant_trajectory_with_external_forces_and_disturbance():
    ext = [0.5, -0.2, 0.1, 0.01, -0.02, 0.003]
    fast, ref = both(lambda: plant_run("rk4", 1.0, tau_ext=ext, disturbance=BandLimitedNoise(0.4, seed=3)))
    np.testing.assert_allclose(fast, ref, **TOL)


def test_fault_is_the_same_step_and_message():
    def run():
        plant = Plant(P, rest_state(P), [0.0] * 6, dt=1e-3)
        with pytest.raises(PlantFault) as info:
            plant.advance([-200.0] * 6, 5.0)    # pulls the modules together until s <= 0
        return plant.steps, plant.q, info.value.args[0]
    (steps, q, msg), (steps_ref, q_ref, msg_ref) = both(run)
    assert 0 < steps == steps_ref < 5000
    np.testing.assert_allclose(q, q_ref, **TOL)
    assert msg.split("q=")[0] == msg_ref.split("q=")[0]


def batch_run(params, integrator, steps):
    rng = np.random.default_rng(4)
    q0 = np.array([rest_state(p) for p in params]) + rng.uniform(-0.02, 0.02, (len(params), 6))
    plant = BatchPlant(params, q0, rng.uniform(-0.5, 0.5, (len(params), 6)), integrator=integrator)
    u = rng.uniform(-3, 3, (len(params), 6))
    plant.advance(u, steps * plant.dt)
    return np.concatenate(plant.state(), axis=1)


@pytest.mark.parametrize("integrator", ["rk4", "semi_implicit_euler"])
@pytest.mark.parametrize("n", [7, 2100])     # both branches of the numpy path
def test_batch_equals_numpy(integrator, n):
    rng = np.random.default_rng(n)
    params = [random_params(rng) for _ in range(n)]
    fast, ref = both(lambda: batch_run(params, integrator, 50))
    np.testing.assert_allclose(fast, ref, **TOL)


def test_batch_plant_is_its_single_plant_run():
    rng = np.random.default_rng(8)
    params = [random_params(rng) for _ in range(5)]
    q0 = np.array([rest_state(p) for p in params])
    batch = BatchPlant(params, q0, np.zeros(6))
    u = rng.uniform(-3, 3, (5, 6))
    batch.advance(u, 0.3)
    for i, p in enumerate(params):
        single = Plant(p, q0[i], [0.0] * 6)
        single.advance(u[i], 0.3)
        assert batch.state()[0][i].tolist() == single.q      # bit for bit


def test_batch_refuses_wrong_force_shape():
    plant = BatchPlant([P, P], rest_state(P), np.zeros(6))
    with pytest.raises(ValueError, match=r"\(2, 6\)"):
        plant.advance(np.zeros((3, 6)), 0.01)


def test_cache_key_covers_every_source():
    names = {path.name for path in compiled.SOURCES}
    assert {"equations.py", "integrators.py", "compiled.py"} <= names
    locator = compiled.kernels()._advance._cache._impl.locator
    assert locator.get_source_stamp()[1] == compiled._sources_digest()


RUN = textwrap.dedent("""
    import sys
    {prelude}
    from contibot_model import compiled
    from contibot_model.dynamics import ContinuumParams, rest_state
    from contibot_model.plant import Plant
    p = ContinuumParams()
    plant = Plant(p, rest_state(p) + [0, 0, 0, 0.3, -0.2, 0.1], [0.0] * 6)
    plant.advance([1.0, 2.0, 0.5, 0.2, 0.1, 0.0], 0.5)
    print(compiled.enabled(), repr(plant.q))
""")


def run_child(prelude="", env=None):
    done = subprocess.run([sys.executable, "-c", RUN.format(prelude=prelude)], capture_output=True,
                          text=True, timeout=120, env={**os.environ, **(env or {})}, check=False)
    assert done.returncode == 0, done.stderr
    flag, q = done.stdout.split(" ", 1)
    return flag == "True", eval(q), done.stderr


def test_fallback_without_numba_gives_the_same_plant():
    fast, q_fast, _ = run_child()
    off, q_off, _ = run_child(env={compiled.ENV_DISABLE: "1"})
    # numba not installed: its import fails, the numpy path runs and says so once
    missing, q_missing, err = run_child(prelude="sys.modules['numba'] = None")
    assert (fast, off, missing) == (True, False, False)
    assert "numba not importable" in err and err.count("contibot:") == 1
    np.testing.assert_allclose(q_fast, q_off, **TOL)
    assert q_off == q_missing


def test_second_process_loads_the_compilation_from_the_cache(tmp_path):
    code = ("from contibot_model import compiled; import numpy as np\n"
            "from contibot_model.dynamics import ContinuumParams, forward_dynamics, rest_state\n"
            "p = ContinuumParams(); forward_dynamics(rest_state(p), [0.0] * 6, [0.0] * 6, p)\n"
            "print(sum(compiled.kernels()._fd.stats.cache_hits.values()))")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    hits = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                           env=env, check=True).stdout.strip() for _ in range(2)]
    assert hits == ["0", "1"]
