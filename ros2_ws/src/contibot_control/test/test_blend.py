"""The bumpless transfer, as ros2_controllers test their limiters: every relayed force is
(1 - alpha) old + alpha new for its stamp (no DDS)."""
import math

from contibot_control.blend import Blend

OLD = [10.0, -10.0, 5.0, -5.0, 1.0, -1.0]
NEW = [20.0, -30.0, 5.0, 0.0, -1.0, 1.0]
DT = 0.002


def test_each_command_is_the_linear_mix_for_its_stamp_and_the_blend_ends_on_time():
    b = Blend("pd", "parameter")
    duration, t0 = 0.01, 1.0
    last, t_prev, outputs = OLD, t0 - DT, []
    for k in range(20):
        t = t0 + k * DT
        u, done = b.apply(t, NEW, OLD, duration, t_prev, last)
        alpha = min(1.0, (t - t0 + DT) / duration)       # one period's share at the first command
        want = [(1 - alpha) * y + alpha * x for x, y in zip(NEW, OLD)]
        assert all(math.isclose(a, w, rel_tol=0, abs_tol=1e-12) for a, w in zip(u, want)), (k, u, want)
        outputs.append(u)
        last, t_prev = u, t
        if done:
            break
    assert math.isclose(t - t0, duration) and u == NEW            # ends with the command at t0 + blend_time
    assert len(outputs) == 6 and outputs[0] != OLD
    assert b.start == t0 and b.gap == 20.0                         # |-30 - -10|: what a hard switch applies
    steps = [max(abs(x - y) for x, y in zip(a, c)) for a, c in zip([OLD] + outputs, outputs)]
    assert math.isclose(b.jump, max(steps)) and b.jump < b.gap     # bumpless: smaller steps than the gap


def test_zero_blend_time_is_a_hard_switch():
    b = Blend("pd", "parameter")
    u, done = b.apply(2.0, NEW, OLD, 0.0, 1.998, OLD)
    assert done and u == NEW and b.jump == b.gap == 20.0


def test_first_command_without_a_previous_one_starts_at_the_old_output():
    b = Blend("", "startup")
    u, done = b.apply(0.0, NEW, OLD, 0.05, None, None)
    assert u == OLD and not done and b.jump == 0.0
