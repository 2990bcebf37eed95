"""The PD frontier: the paper's overshoot against margins, on the loop a robot runs."""
import json
import subprocess
import sys

import numpy as np
import pytest

from contibot_analysis.frontier import ideal_kv, main, point, table, verdict
from contibot_control.pd import DEFAULT_KV


def test_the_default_loop_finds_the_calibrated_pd_again_short_of_gain_margin_2():
    """500 Hz with one period of delay is the loop the shipped gains are calibrated on:
    the search finds the paper's 7.8 % on every coordinate again with the calibrated
    damping, stable with one more period, at gain margin 1.89 (short of 2: the
    frontier's answer for the paper's stiffness, said rather than bent)."""
    p = point(1.0, 0.002, 1)
    assert p.reached and p.stable and not p.meets, p
    np.testing.assert_allclose(p.overshoot_pct, 7.8, atol=0.5)
    np.testing.assert_allclose(p.kv, DEFAULT_KV, rtol=0.05)
    assert 1.5 < p.gain_margin < 2.0 and p.phase_margin_deg >= 30.0 and p.extra_periods >= 1, p
    assert "the best that keeps the overshoot (kp x1) has 1.89" in verdict([p], 500, 1, 7.8)


def test_the_idealised_loop_keeps_the_papers_pd_with_margins():
    """Without delay the same stiffness keeps 7.8 % with less damping (the idealised loop's
    calibration) and a gain margin above 2."""
    p = point(1.0, 0.002, 0)
    assert p.reached and p.stable and p.meets, p
    np.testing.assert_allclose(p.overshoot_pct, 7.8, atol=0.5)
    np.testing.assert_allclose(p.kv, ideal_kv(), rtol=0.05)
    assert np.all(np.array(p.kv) < np.array(DEFAULT_KV))
    assert p.gain_margin > 2.0 and p.extra_periods >= 1, p
    assert "kp x1 keeps the paper's 7.8 %" in verdict([p], 500, 0, 7.8)


def test_one_period_at_200_hz_loses_the_papers_stiffness():
    """The calibrated stiffness on a 200 Hz loop with one period of delay: no damping in
    range makes it stable (the realtime failure the issue measured), and the report says
    so rather than bending the baseline."""
    p = point(1.0, 0.005, 1)
    assert not p.stable and not p.meets and not p.reached, p
    assert "no PD keeps the paper's 7.8 %" in verdict([p], 200, 1, 7.8)
    assert "| x1 |" in table([p], 7.8) and "unstable" in table([p], 7.8)


@pytest.mark.parametrize("args, says", [
    (["--rate", "300"], "--rate must be a rate from 50 to 1000 Hz whose period is a whole number"),
    (["--rate", "20"], "--rate must be"),
    (["--rate", "1e3"], "--rate must be"),
    (["--rate", "abc"], "--rate must be"),
    (["--rate", "0"], "--rate must be"),
    (["--rate", "2000"], "--rate must be"),
    (["--delay", "-1"], "--delay must be a whole number of periods from 0 to 50"),
    (["--delay", "1.5"], "--delay must be"),
    (["--delay", "51"], "--delay must be"),
    (["--scales", "1,0"], "--scales must be comma-separated stiffness scales"),
    (["--scales", "x"], "--scales must be"),
])
def test_bad_arguments_get_one_line_and_exit_2(args, says):
    done = subprocess.run([sys.executable, "-m", "contibot_analysis.frontier", *args],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and says in done.stderr, done.stderr
    assert "Traceback" not in done.stderr


def test_json_output_and_an_unwritable_file(tmp_path, capsys):
    out = tmp_path / "frontier.json"
    assert main(["--rate", "500", "--delay", "0", "--scales", "1", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["rate"] == 500 and data["delay"] == 0 and len(data["points"]) == 1
    assert data["points"][0]["reached"] is True
    with pytest.raises(SystemExit) as stop:          # checked before the runs
        main(["--rate", "500", "--delay", "0", "--scales", "1", "--json", str(tmp_path / "no" / "f.json")])
    assert stop.value.code == 2 and "does not exist" in capsys.readouterr().err
    (tmp_path / "dir.json").mkdir()
    assert main(["--rate", "500", "--delay", "0", "--scales", "1", "--json", str(tmp_path / "dir.json")]) == 1
    assert "cannot write" in capsys.readouterr().err
    # a diverged point: null, not Infinity (strict JSON)
    assert main(["--rate", "200", "--delay", "2", "--scales", "1", "--json", str(out)]) == 0
    text = out.read_text()
    assert "Infinity" not in text and json.loads(text)["points"][0]["rms_error_pct"] is None
