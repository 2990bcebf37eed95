"""launch.sh's words about a run: advice that fits it, the pace of lockstep as a real-time
factor, the bumpless and clamping checks, the exit-code rule."""
import math

import pytest

from contibot_bringup import run_report
from contibot_bringup.launcher import parser
from contibot_control.registry import LAW_NAMES


def test_advice_offers_only_what_the_run_does_not_use_already():
    composed = run_report.rate_advice("realtime", 200.0, True, 2, ("smc",))
    assert "--composed" not in composed, composed
    assert composed == ["a lower --rate", "fewer --robots", "--mode lockstep (exact at any speed)"]
    # The README's defaults: processes, all four controllers, one robot.
    default = run_report.rate_advice("realtime", 200.0, False, 0, LAW_NAMES)
    assert "--composed" in default and "fewer --robots" not in default
    assert any("--controllers" in x for x in default)
    # At the --rate floor, composed, one robot, one controller, lockstep: nothing left.
    assert run_report.rate_advice("lockstep", run_report.RATE_MIN, True, 1, ("pd",)) == []
    assert run_report.advice_sentence([]) == ""
    assert run_report.advice_sentence(["a", "b", "c"]) == "Try a, b, or c."
    assert run_report.advice_sentence(["a"]) == "Try a."


def test_the_rate_floor_of_the_advice_is_the_floor_of_the_option():
    p = parser()
    assert p.parse_args([]).rate is None       # resolved per mode by main()
    assert run_report.DEFAULT_RATE == {"realtime": 200.0, "lockstep": 500.0}
    assert p.parse_args(["--rate", str(run_report.RATE_MIN)]).rate == run_report.RATE_MIN
    with pytest.raises(SystemExit):
        p.parse_args(["--rate", str(run_report.RATE_MIN * 0.99)])


def test_lockstep_pace_is_a_real_time_factor_realtime_a_rate():
    # 3000 periods of 2 ms, 6 s of robot time in 4.2 s of wall time
    text = run_report.pace("lockstep", 6.0, 3000, 4.2, 0.0, 500.0)
    assert text == "robot time 6.000 s in 4.20 s wall: 1.43x real time, 714 steps/s (lockstep)", text
    assert "Hz" not in text
    assert run_report.pace("realtime", 6.0, 1200, 6.1, 199.84, 200.0) == "rate 199.8/200.0 Hz"
    assert "not measured" in run_report.pace("lockstep", 6.0, 3000, None, 0.0, 500.0)


def test_status_line_says_pace_late_latency_and_controller():
    line = run_report.status_line("plant", "realtime", 12.3456, 2.0, 400, 2.0, 199.5, 200.0, 3, 0, 7,
                                  0.0012, 0.0045, "smc")
    assert line == ("launch.sh: status plant: t=12.346 s, 199.5/200.0 Hz, late cycles 3, clamped 7, "
                    "latency p50/p99 1.20/4.50 ms, controller smc"), line
    line = run_report.status_line("robot1/plant", "lockstep", 3.0, 3.0, 1500, 2.0, 0.0, 500.0, 0, 0, 0,
                                  0.001, 0.002, "pd")
    assert "1.50x real time (750 steps/s)" in line and "Hz" not in line, line
    line = run_report.status_line("plant", "realtime", 2.5, 0.0, 0, 2.0, 0.0, 200.0, 20, 0, 134,
                                  0.006, 0.047, "pd", "stopped by a fault")
    assert line.startswith("launch.sh: status plant: t=2.500 s (stopped by a fault), 0.0/200.0 Hz"), line


def test_a_switch_is_bumpless_up_to_the_stated_step():
    # Figures of ControllerSwitch messages (force_gap, force_jump [N]).
    # Lockstep pd -> pd_fsmc at 500 Hz, blended over 25 commands: the gap spread out.
    assert run_report.switch_warning("", 3.288, "pd", "pd_fsmc", 0.05, 93.691, 7.249) == ""
    # Realtime pd -> pd_fsmc at 500 Hz, whose new output jumped with the delay.
    bad = run_report.switch_warning("", 10.0, "pd", "pd_fsmc", 0.05, 22.767, 102.415)
    assert "not bumpless" in bad and "102.4 N > 20 N" in bad and "blended over 0.05 s" in bad, bad
    # Realtime smc -> ctc at 200 Hz on a machine that did not carry the rate: a step larger
    # than the gap a hard switch would have applied.
    assert "not bumpless" in run_report.switch_warning("", 6.505, "smc", "ctc", 0.05, 22.875, 39.109)
    # Hard switches (blend_time 0) in lockstep: the step is the gap; bounded, not by kind.
    hard = run_report.switch_warning("robot1: ", 0.3, "pd", "smc", 0.0, 36.869, 36.869)
    assert hard.startswith("robot1: switch t=0.300 s pd -> smc") and "hard switch" in hard, hard
    assert run_report.switch_warning("", 0.3, "pd", "ctc", 0.0, 17.461, 17.461) == ""
    assert run_report.switch_warning("", 0.0, "", "pd", 0.0, math.nan, math.nan) == ""   # startup


def test_clamping_warns_above_the_stated_share_of_periods():
    assert run_report.clamp_warning("plant", 44, 2718) == ""            # 1.6 %
    assert run_report.clamp_warning("plant", 0, 0) == ""
    text = run_report.clamp_warning("plant", 21743, 30000)
    assert "clamped 21743 of 30000" in text and "72.5 % > 5 %" in text, text


def test_exit_code_rule():
    assert run_report.exit_code(False, 0, None) == 0
    assert run_report.exit_code(True, 0, None) == 1
    assert run_report.exit_code(True, 2, None) == 1          # a failure outweighs warnings
    assert run_report.exit_code(False, 1, None) == 3         # a bad switch: not "ok"
    assert run_report.exit_code(False, 1, 2) == 130          # Ctrl-C before the end
    assert run_report.result_line([], 0) == "ok"
    assert run_report.result_line([], 2).startswith("finished with 2 warning(s)")
    assert run_report.result_line(["plant fault at t=1 s: x\nmore"], 1) == "FAILED: plant fault at t=1 s: x"
