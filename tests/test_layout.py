"""The workspace's architecture, checked: packages by role, declared dependencies that
form a tree, and core modules that import no ROS.

- Every import of another contibot package, in a package's modules and tests, is an
  ``exec_depend`` (or ``test_depend``) of that package's package.xml, and the declared
  dependencies between contibot packages have no cycle.
- Every core module (all but the ROS glue named in ``ROS_GLUE`` and the ``*_node``
  modules) imports in a fresh interpreter in which every ROS package is hidden: a
  finder refuses any module whose top-level name is a package of the ament index
  except contibot's own, and rclpy with it.
- The model package declares no ROS package at all (and no other contibot package).
- The modules' own imports, at module level, form no cycle; no module imports another
  module's private (``_``-prefixed) names or reads them off another module.
"""
from __future__ import annotations

import ast
import os
import re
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
    assert set(PACKAGES) >= {"contibot_model", "contibot_msgs", "contibot_common", "contibot_sim", "contibot_control",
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


def assert_acyclic(graph: dict[str, set[str]], what: str) -> None:
    """Depth-first: a node met again on the path it was reached by is a cycle (named)."""
    state: dict[str, int] = {}      # 1: on the path, 2: done

    def visit(node: str, path: list[str]) -> None:
        if state.get(node) == 2:
            return
        assert state.get(node) != 1, f"{what} cycle: " + " -> ".join(path + [node])
        state[node] = 1
        for d in sorted(graph[node]):
            visit(d, path + [node])
        state[node] = 2

    for node in graph:
        visit(node, [])


def test_the_contibot_dependencies_form_a_tree_without_cycles():
    assert_acyclic({p: {d for d in declared(p)[0] if d in PACKAGES} for p in PACKAGES}, "dependency")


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


def test_the_model_package_depends_on_no_ros_package():
    run, test = declared("contibot_model")
    assert all(d.startswith("python3-") for d in run | test), (
        f"contibot_model/package.xml declares {sorted(d for d in run | test if not d.startswith('python3-'))}: "
        "the model depends on Python packages only")


def module_name(path: Path) -> str:
    pkg = path.relative_to(SRC).parts[0]
    return f"{pkg}.{path.stem}"


def module_imports(path: Path) -> tuple[set[str], list[str]]:
    """(contibot modules imported at module level, private names taken from other modules)."""
    pkg, me = path.relative_to(SRC).parts[0], module_name(path)
    tree = ast.parse(path.read_text(), str(path))
    found: set[str] = set()
    private: list[str] = []
    aliases: dict[str, str] = {}

    def absolute(node: ast.ImportFrom) -> str:
        return f"{pkg}.{node.module}" if node.level else node.module

    for node in tree.body:                  # module level only: a lazy import is no cycle
        if isinstance(node, ast.ImportFrom) and (node.level or (node.module or "").startswith("contibot_")):
            base = f"{pkg}" if node.level and not node.module else absolute(node)
            for a in node.names:
                target = f"{base}.{a.name}" if base.count(".") == 0 else base
                found.add(target)
                aliases[a.asname or a.name] = target
                if a.name.startswith("_") and base.count(".") == 1:
                    private.append(f"{me} imports {a.name} from {base}")
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("contibot_") and a.name.count(".") == 1:
                    found.add(a.name)
                    aliases[a.asname or a.name] = a.name
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.attr.startswith("_")
                and not node.attr.startswith("__") and aliases.get(node.value.id, me) != me
                and aliases[node.value.id].count(".") == 1):
            private.append(f"{me} reads {node.value.id}.{node.attr} (line {node.lineno})")
    return {m for m in found if m.count(".") == 1}, private


def package_modules() -> dict[str, Path]:
    return {module_name(path): path for pkg in PYTHON_PACKAGES for path in sorted((SRC / pkg / pkg).glob("*.py"))
            if path.stem != "__init__"}


def test_the_modules_import_each_other_without_cycles():
    modules = package_modules()
    assert_acyclic({m: {d for d in module_imports(path)[0] if d in modules} for m, path in modules.items()},
                   "module import")


def test_no_module_takes_another_modules_private_names():
    private = [p for path in package_modules().values() for p in module_imports(path)[1]]
    assert not private, "private names used across modules: " + "; ".join(private)


ROBOT_START = re.compile(r'start\(\s*"contibot_(?:sim|control)",\s*f?"(plant|controller_manager)"')


def test_a_whole_robot_is_started_from_its_one_description():
    """The robot's nodes are written once (contibot_bringup.robot_graph, started through
    harness.Processes.start_robot or robot_graph.start_robot): a file that starts both the
    plant and the manager node by node writes the graph a second time."""
    files = [*ROOT.glob("tools/*.py"), *ROOT.glob("bench/*.py"), *ROOT.glob("tests/*.py"),
             *SRC.glob("*/*/*.py")]
    twice = [str(p.relative_to(ROOT)) for p in files
             for block in re.split(r"\n(?=def |class |    def )", p.read_text())   # a function each
             if {"plant", "controller_manager"} <= set(ROBOT_START.findall(block))]
    assert not twice, f"these start a robot node by node instead of from robot_graph: {twice}"
