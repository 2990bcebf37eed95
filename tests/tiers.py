"""Test tiers, as pytest markers (loaded by pytest.ini's ``-p tiers``).

``unit``   no graph: the packages' own tests (``ros2_ws/src/*/test``: at most a node in
           the test's process or a helper subprocess) and the workspace layout.
``graph``  real nodes over DDS, started by the test itself (tests/graph.py's Processes).
``e2e``    the user's commands end to end: launch.sh, run.sh, compare.sh, the fault
           campaign, the soak, the bench, the README's commands, the browser.

``./scripts/test.sh`` runs every tier (as CI does); ``./scripts/test.sh --quick`` the
unit and graph tiers (``-m "unit or graph"``); any ``-m`` expression selects others.
"""
from __future__ import annotations

from pathlib import Path

import pytest

TIERS = {
    "unit": "no graph: a package's own test (at most an in-process node or a helper process)",
    "graph": "real nodes over DDS, started by the test",
    "e2e": "the user's commands end to end (launch.sh, run.sh, tools, browser)",
}
UNIT_FILES = {"test_layout.py"}
E2E_FILES = {"test_launch_graph.py", "test_determinism.py", "test_faults.py", "test_soak.py",
             "test_readme_commands.py", "test_bench_runs.py", "test_compare_cli.py",
             "test_custom_data_graph.py", "test_launch_ux_graph.py", "test_clean_exit_graph.py",
             "test_panel_browser.py", "test_bag_fuzz.py"}


def tier(path: Path) -> str:
    """The tier of a test file."""
    if path.parent.name == "test" and "ros2_ws" in path.parts or path.name in UNIT_FILES:
        return "unit"
    return "e2e" if path.name in E2E_FILES else "graph"


def pytest_configure(config) -> None:
    for name, text in TIERS.items():
        config.addinivalue_line("markers", f"{name}: {text}")


def pytest_collection_modifyitems(config, items) -> None:
    for item in items:
        item.add_marker(getattr(pytest.mark, tier(Path(str(item.path)))))
