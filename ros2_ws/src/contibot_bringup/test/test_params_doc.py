"""The parameters' one source: config files and README tables as the specs give them,
every node covered, run.sh's dump from the same specs."""
import re
from pathlib import Path

import pytest
import yaml

from contibot_bringup import params_doc
from contibot_common.params import constraints
from contibot_control import registry
from contibot_control.reference import Reference
from contibot_model.disturbance import DEFAULT_SIGMA, SIGMA_REFERENCE
from contibot_model.dynamics import ContinuumParams

ROOT = Path(__file__).resolve().parents[4]
SRC = ROOT / "ros2_ws" / "src"


def test_committed_config_files_and_readme_tables_are_what_the_specs_give():
    stale = [str(p.relative_to(ROOT)) for p in params_doc.stale(ROOT)]
    assert not stale, f"{stale} differ from the parameter specs: run `{params_doc.COMMAND}`"


def test_every_config_file_holds_every_default_of_its_node():
    for node, (package, specs) in params_doc.nodes().items():
        doc = yaml.safe_load((SRC / package / "config" / f"{node}.yaml").read_text())
        assert doc == {f"/**/{node}": {"ros__parameters": {s.name: s.default for s in specs}}}, node


def test_every_node_executable_is_covered():
    """Each executable of a ``*_node`` module (every setup.py's console_scripts) has its specs
    in the generator's table, and nothing else is there."""
    executables = set()
    for setup in SRC.glob("*/setup.py"):
        for name, module in re.findall(r'"(\w+) = ([\w.]+):\w+"', setup.read_text()):
            if module.endswith("_node"):
                executables.add(name)
    assert executables == set(params_doc.nodes()), executables ^ set(params_doc.nodes())
    assert {f"{law}_controller" for law in registry.LAW_NAMES} <= executables


def test_readme_table_rows_name_each_parameter_once():
    readme = (ROOT / "README.md").read_text()
    section = readme.split(params_doc.BEGIN)[1].split(params_doc.END)[0]
    for node, (_, specs) in params_doc.nodes().items():
        table = section.split(f"#### `{node}` ")[1].split("####")[0]
        for s in specs:
            row = next(line for line in table.splitlines() if line.startswith(f"| `{s.name}` |"))
            assert ("runtime" if s.runtime else "start-up only") in row, row
            assert (constraints(s) or "any").replace("|", "\\|") in row, row


def test_check_names_the_command_when_a_file_differs(tmp_path, capsys):
    (tmp_path / "ros2_ws" / "src").mkdir(parents=True)
    (tmp_path / "README.md").write_text(f"x\n{params_doc.BEGIN}\nstale table\n{params_doc.END}\ny\n")
    assert params_doc.main(["--check", "--root", str(tmp_path)]) == 1
    out = capsys.readouterr().out
    assert "README.md differs" in out and params_doc.COMMAND in out
    assert params_doc.main(["--write", "--root", str(tmp_path)]) == 0
    assert params_doc.main(["--check", "--root", str(tmp_path)]) == 0
    readme = (tmp_path / "README.md").read_text()
    assert readme.startswith("x\n") and readme.endswith(f"{params_doc.END}\ny\n") and "stale table" not in readme
    assert params_doc.main(["--check", "--root", str(tmp_path / "nowhere")]) == 2


def old_run_sh_dump(mode: str) -> dict:
    """What run.sh wrote before its dump came from the specs (literals and class defaults)."""
    ref = Reference()
    noise = (f"band-limited white noise added to each force, level x sigma, sigma = {list(DEFAULT_SIGMA)} N "
             f"({SIGMA_REFERENCE})" if mode == "additive" else "band-limited white noise, level x |u|")
    return {"plant": ContinuumParams().as_dict(), "mode": "lockstep", "publish_rate_hz": 500,
            "physics_dt_s": 0.001, "reference": {"kind": "sine", "frequency_hz": ref.frequency,
            "amplitude": ref.amplitude.tolist(), "phase_rad": ref.phase},
            "disturbance": {"mode": mode, "what": noise, "held_s": 0.01, "seed": 1},
            "calibration": "ros2_ws/src/contibot_control/config/calibrated.yaml (scripts/calibrate.sh)",
            "controllers": {n: registry.defaults(n) for n in ("pd", "smc", "pd_fsmc")}}


@pytest.mark.parametrize("mode", ["additive", "multiplicative"])
def test_run_sh_dump_is_unchanged_and_follows_the_parameters_file(mode):
    calibrated = yaml.safe_load((SRC / "contibot_control" / "config" / "calibrated.yaml").read_text())
    dump = params_doc.run_parameters(calibrated, mode, seed=1)
    assert dump == old_run_sh_dump(mode)
    assert list(dump) == list(old_run_sh_dump(mode))
    assert yaml.safe_load(yaml.safe_dump(dump, sort_keys=False)) == dump
    # The values come from what the run starts with, not from literals.
    changed = {"/**/plant": {"ros__parameters": {"publish_rate": 200.0, "disturbance_seed": 9}},
               "/**/reference": {"ros__parameters": {"frequency": 0.25}},
               "/**/pd_controller": {"ros__parameters": {"kp": [1.0] * 6}}}
    dump = params_doc.run_parameters(changed, mode, seed=3)
    assert dump["publish_rate_hz"] == 200.0 and dump["disturbance"]["seed"] == 3
    assert dump["reference"]["frequency_hz"] == 0.25 and dump["controllers"]["pd"]["kp"] == [1.0] * 6
