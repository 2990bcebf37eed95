"""The workspace's architecture, checked: packages by role, declared dependencies that
form a tree, and core modules that import no ROS.

- Every import of another contibot package, in a package's modules and tests, is an
  ``exec_depend`` (or ``test_depend``) of that package's package.xml, and the declared
  dependencies between contibot packages have no cycle.
- Every core module (all but the ROS glue named in ``ROS_GLUE`` and the ``*_node``
  modules) imports in a fresh interpreter in which every ROS package is hidden: a
  finder refuses any module whose top-level name is a package of the ament index
  except contibot's own, and rclpy with it.
"""
from __future__ import annotations

import ast
import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "ros2_ws" / "src"
PACKAGES = sorted(p.name for p in SRC.iterdir() if (p / "package.xml").exists())
PYTHON_PACKAGES = [p for p in PACKAGES if (SRC / p / p / "__init__.py").exists()]
# Modules whose job is to talk to ROS; every other module is core and must not.
ROS_GLUE = {"contibot_common": {"ros_params", "ros_cli", "ros_cli_graph", "conversions", "node_util", "diagnostics"},
            "contibot_bringup": {"launcher", "robot"},
            "contibot_viz": {"bridge", "bridge_node"}}


def declared(pkg: str) -> tuple[set[str], set[str]]:
    root = ET.parse(SRC / pkg / "package.xml").getroot()
    run = {e.text.strip() for tag in ("depend", "exec_depend", "build_depend") for e in root.iter(tag)}
    test = {e.text.strip() for e in root.iter("test_depend")}
    return run, test


def imported_contibot(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), str(path))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return {n for n in names if n.startswith("contibot_")}


def test_the_workspace_has_a_package_per_role():
    assert set(PACKAGES) >= {"contibot_msgs", "contibot_common", "contibot_sim", "contibot_control",
                             "contibot_bag", "contibot_analysis", "contibot_bringup", "contibot_viz"}


@pytest.mark.parametrize("pkg", PYTHON_PACKAGES)
def test_every_import_of_another_contibot_package_is_declared(pkg):
    run, test = declared(pkg)
    missing = []
    for folder, allowed in ((SRC / pkg / pkg, run), (SRC / pkg / "test", run | test)):
        for path in sorted(folder.rglob("*.py")):
            for other in sorted(imported_contibot(path) - {pkg} - allowed):
                missing.append(f"{path.relative_to(SRC)} imports {other}")
    assert not missing, f"{pkg}/package.xml does not declare: " + "; ".join(missing)


def test_the_contibot_dependencies_form_a_tree_without_cycles():
    graph = {p: {d for d in declared(p)[0] if d in PACKAGES} for p in PACKAGES}
    state: dict[str, int] = {}

    def visit(p: str, path: list[str]) -> None:
        if state.get(p) == 2:
            return
        assert state.get(p) != 1, "dependency cycle: " + " -> ".join(path + [p])
        state[p] = 1
        for d in sorted(graph[p]):
            visit(d, path + [p])
        state[p] = 2

    for p in PACKAGES:
        visit(p, [])


def core_modules() -> list[str]:
    mods = []
    for pkg in PYTHON_PACKAGES:
        for path in sorted((SRC / pkg / pkg).glob("*.py")):
            name = path.stem
            if name == "__init__" or name.endswith("_node") or name in ROS_GLUE.get(pkg, set()):
                continue
            mods.append(f"{pkg}.{name}")
    return mods


HIDE_ROS = r"""
import importlib.abc, os, sys
from pathlib import Path
ros = set()
for prefix in filter(None, os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)):
    index = Path(prefix) / "share" / "ament_index" / "resource_index" / "packages"
    if index.is_dir():
        ros.update(p.name for p in index.iterdir())
ros = {r for r in ros if not r.startswith("contibot_") or r == "contibot_msgs"}
ros |= {"rclpy", "rpyutils", "rosidl_runtime_py", "rosidl_parser"}
class HideROS(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ros:
            raise ImportError(f"ROS module {name!r} imported by a core module")
        return None
sys.meta_path.insert(0, HideROS())
sys.path[:0] = sys.argv[2].split(os.pathsep)
import importlib
importlib.import_module(sys.argv[1])
leaked = sorted(m for m in sys.modules if m.split(".")[0] in ros)
assert not leaked, f"ROS modules loaded: {leaked}"
"""


@pytest.mark.parametrize("module", core_modules())
def test_core_module_imports_without_ros(module):
    sources = os.pathsep.join(str(SRC / p) for p in PYTHON_PACKAGES)
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)   # the install space's message modules stay out of reach
    proc = subprocess.run([sys.executable, "-c", HIDE_ROS, module, sources], env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, f"{module} needs ROS:\n{proc.stderr[-2000:]}"
