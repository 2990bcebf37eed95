"""The actuator model against values worked out by hand."""
import math

import pytest

from contibot_model.actuators import Actuators, ActuatorSettings

T = 0.002


def run(settings: ActuatorSettings, commands, period: float = T) -> list[list[float]]:
    a = Actuators(settings, period)
    return [a.apply(c) for c in commands]


def test_all_off_passes_the_command_through_untouched():
    command = [1.5, -2.0, 0.0, 3.25, -0.5, 7.0]
    out = Actuators(ActuatorSettings(), T).apply(command)
    assert out == command and all(a is b for a, b in zip(out, command))


def test_the_lag_is_the_exact_step_response_at_each_period():
    tau = 0.02
    out = run(ActuatorSettings(time_constant=tau), [[10.0] * 6] * 25)
    for k, forces in enumerate(out, start=1):
        assert forces[0] == pytest.approx(10.0 * (1 - math.exp(-k * T / tau)), rel=1e-12)


def test_the_rate_limit_bounds_each_periods_change():
    out = run(ActuatorSettings(rate_limit=1000.0), [[10.0, -10.0, 1.0, 0.0, 0.0, 0.0]] * 6)
    assert [f[0] for f in out] == pytest.approx([2.0, 4.0, 6.0, 8.0, 10.0, 10.0])
    assert [f[1] for f in out] == pytest.approx([-2.0, -4.0, -6.0, -8.0, -10.0, -10.0])
    assert out[0][2] == 1.0       # within the limit: at once


def test_saturation_dead_band_and_a_tendon_that_only_pulls():
    s = ActuatorSettings(saturation=5.0, dead_band=0.5, unilateral=True)
    (out,) = run(s, [[8.0, -8.0, 0.4, -0.4, 0.6, -0.6]])
    assert out == [5.0, 0.0, 0.0, 0.0, 0.6, 0.0]


def test_a_slack_tendon_keeps_its_drive_and_pulls_again_from_there():
    """The drive lags below zero while the tendon is slack; its pull comes back as the
    drive's force rises through zero, not at once."""
    a = Actuators(ActuatorSettings(time_constant=0.01, unilateral=True), T)
    for _ in range(50):
        a.apply([-10.0] * 6)
    assert a.applied[0] == 0.0 and a.drive[0] < -9.9
    first = a.apply([10.0] * 6)[0]
    assert first == 0.0           # the drive is still below zero after one period
    assert a.drive[0] == pytest.approx(-10.0 + 20.0 * -math.expm1(-T / 0.01), abs=1e-3)


def test_reset_is_rest():
    a = Actuators(ActuatorSettings(time_constant=0.05), T)
    a.apply([3.0] * 6)
    a.reset()
    assert a.drive == [0.0] * 6 and a.applied == [0.0] * 6


@pytest.mark.parametrize("kwargs, words", [
    ({"time_constant": -0.1}, "actuator_time_constant must be a number >= 0"),
    ({"rate_limit": math.nan}, "actuator_rate_limit"),
    ({"saturation": 1e7}, "actuator_saturation must be a number >= 0 and <= 1e+06"),
    ({"dead_band": 5.0, "saturation": 5.0}, "actuator_dead_band (5 N) must be below actuator_saturation"),
    ({"unilateral": 1}, "actuator_unilateral must be true or false"),
])
def test_bad_settings_are_refused_naming_the_setting(kwargs, words):
    with pytest.raises(ValueError) as exc:
        ActuatorSettings(**kwargs)
    assert words in str(exc.value)


def test_a_period_that_is_not_positive_is_refused():
    with pytest.raises(ValueError, match="period must be > 0"):
        Actuators(ActuatorSettings(), 0.0)
