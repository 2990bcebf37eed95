"""Every node's parameters, from their specs: config files, README tables, run.sh's dump.

The specs (``contibot_common.params.Spec``) in each package's ``parameters`` module are
the one source of a node's parameters; from them come the declarations
(``ParameterSet``), and from this module:

- ``ros2_ws/src/<package>/config/<node>.yaml``: a ROS parameters file with the default of
  every parameter of the node, each with its description and what is allowed;
- the README's parameter tables (between ``<!-- parameters:begin -->`` and
  ``<!-- parameters:end -->``), one per node: name, default, allowed values, runtime or
  start-up only, description;
- ``run_parameters``: what run.sh writes into ``parameters.yaml`` (the values its runs
  start with: the defaults, overridden by its parameters file).

::

    python -m contibot_bringup.params_doc --write    # from the repository root
    python -m contibot_bringup.params_doc --check    # exit 1 when a file differs

ROS-free: it imports the specs only, never a node.
"""
from __future__ import annotations

import argparse
import sys
import textwrap
from pathlib import Path
from typing import Any

import yaml

from contibot_bag import parameters as bag_parameters
from contibot_common.params import Spec, constraints, defaults, file_values
from contibot_control import parameters as control_parameters
from contibot_control.registry import SPECS as LAW_SPECS
from contibot_model.disturbance import SIGMA_REFERENCE
from contibot_sim import parameters as sim_parameters
from contibot_viz import parameters as viz_parameters

COMMAND = "python -m contibot_bringup.params_doc --write"
BEGIN = "<!-- parameters:begin -->"
END = "<!-- parameters:end -->"
# package -> (module holding the specs, node name -> specs), in the README's order
PACKAGES: dict[str, tuple[str, dict[str, list[Spec]]]] = {
    "contibot_sim": ("contibot_sim.parameters", sim_parameters.NODES),
    "contibot_control": ("contibot_control.parameters", control_parameters.NODES),
    "contibot_bag": ("contibot_bag.parameters", bag_parameters.NODES),
    "contibot_viz": ("contibot_viz.parameters", viz_parameters.NODES),
}


def nodes() -> dict[str, tuple[str, list[Spec]]]:
    """node name -> (package, specs), every node of the workspace."""
    return {node: (package, specs) for package, (_, table) in PACKAGES.items() for node, specs in table.items()}


def flow(value: Any) -> str:
    """A value as YAML writes it on one line (``[1.0, 2.0]``, ``realtime``, ``''``)."""
    return yaml.safe_dump(value, default_flow_style=True, width=10_000).strip().removesuffix("\n...").strip()


def when(spec: Spec) -> str:
    return "runtime" if spec.runtime else "start-up only"


def config_text(node: str, package: str, specs: list[Spec]) -> str:
    """``config/<node>.yaml``: every parameter at its default, described."""
    module = PACKAGES[package][0]
    lines = [f"# Defaults of every parameter of the {node} node ({package}), with what each means and",
             "# allows. Written from the parameter specs in " + module + " by",
             f"# `{COMMAND}`: do not edit by hand.",
             f"#   ros2 run {package} {node} --ros-args --params-file {node}.yaml",
             f"/**/{node}:", "  ros__parameters:"]
    for spec in specs:
        allowed = constraints(spec)
        note = f"{spec.description} ({allowed + '; ' if allowed else ''}{when(spec)})"
        lines += textwrap.wrap(note, 96, initial_indent="    # ", subsequent_indent="    #   ")
        lines.append(f"    {spec.name}: {flow(spec.default)}")
    return "\n".join(lines) + "\n"


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def readme_tables() -> str:
    """The README's parameter section between the markers (markers excluded)."""
    out = []
    for node, (package, specs) in nodes().items():
        out += ["", f"#### `{node}` ({package}, `config/{node}.yaml`)", "",
                "| parameter | default | allowed | set | description |", "|---|---|---|---|---|"]
        out += [f"| `{s.name}` | `{_cell(flow(s.default))}` | {_cell(constraints(s)) or 'any'} | {when(s)} "
                f"| {_cell(s.description)} |" for s in specs]
    return "\n".join(out) + "\n\n"


def with_tables(readme: str) -> str:
    """The README text with its parameter tables as the specs give them."""
    head, begin, rest = readme.partition(BEGIN)
    _, end, tail = rest.partition(END)
    if not begin or not end:
        raise ValueError(f"README.md has no {BEGIN} ... {END} section")
    return head + BEGIN + "\n" + readme_tables() + END + tail


def outputs(root: Path) -> dict[Path, str]:
    """Every generated file (path -> text it must have)."""
    files = {root / "ros2_ws" / "src" / package / "config" / f"{node}.yaml": config_text(node, package, specs)
             for node, (package, specs) in nodes().items()}
    readme = root / "README.md"
    files[readme] = with_tables(readme.read_text())
    return files


def stale(root: Path) -> list[Path]:
    """The generated files that differ from what the specs give (or are missing)."""
    return [path for path, text in outputs(root).items()
            if not path.exists() or path.read_text() != text]


def node_values(params: dict, node: str, specs: list[Spec]) -> dict[str, Any]:
    """What ``node`` starts with: its defaults, overridden by its entries in a ROS
    parameters file (``contibot_common.params.file_values``)."""
    return {**defaults(specs), **file_values(params, node)}


def run_parameters(params: dict, disturbance_mode: str, seed: int, mode: str = "lockstep") -> dict[str, Any]:
    """run.sh's ``parameters.yaml``: what every run starts with (``params``: its ROS
    parameters file, the calibrated one), shown in the report."""
    plant = node_values(params, "plant", sim_parameters.PLANT)
    ref = node_values(params, "reference", control_parameters.REFERENCE)
    noise = (f"band-limited white noise added to each force, level x sigma, sigma = "
             f"{list(plant['disturbance_sigma'])} N ({SIGMA_REFERENCE})" if disturbance_mode == "additive"
             else "band-limited white noise, level x |u|")
    return {"plant": sim_parameters.params_from(plant).as_dict(), "mode": mode,
            "publish_rate_hz": plant["publish_rate"], "physics_dt_s": plant["physics_dt"],
            "reference": {"kind": ref["kind"], "frequency_hz": ref["frequency"],
                          "amplitude": list(ref["amplitude"]), "phase_rad": ref["phase"]},
            "disturbance": {"mode": disturbance_mode, "what": noise,
                            "held_s": plant["disturbance_sample_time"], "seed": seed},
            "calibration": "ros2_ws/src/contibot_control/config/calibrated.yaml (scripts/calibrate.sh)",
            "controllers": {law: node_values(params, f"{law}_controller", LAW_SPECS[law])
                            for law in ("pd", "smc", "pd_fsmc")}}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="params_doc", description=__doc__.split("\n\n")[0])
    what = ap.add_mutually_exclusive_group(required=True)
    what.add_argument("--write", action="store_true", help="write every config/<node>.yaml and the README tables")
    what.add_argument("--check", action="store_true", help="exit 1 when a generated file differs")
    ap.add_argument("--root", type=Path, default=Path.cwd(), help="repository root (default: here)")
    args = ap.parse_args(argv)
    if not (args.root / "README.md").is_file() or not (args.root / "ros2_ws" / "src").is_dir():
        print(f"params_doc: {args.root} is not the repository root (README.md and ros2_ws/src); "
              "run from there or give --root", file=sys.stderr)
        return 2
    if args.check:
        paths = stale(args.root)
        for path in paths:
            print(f"params_doc: {path.relative_to(args.root)} differs from the specs; run `{COMMAND}`")
        return 1 if paths else 0
    for path, text in outputs(args.root).items():
        if not path.exists() or path.read_text() != text:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
            print(f"params_doc: wrote {path.relative_to(args.root)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
