"""Graph-test fixtures. Sets the DDS environment before rclpy is imported anywhere."""
import os
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
# Own domain for this test run (scripts/test.sh picks one; a bare pytest gets one here).
os.environ.setdefault("ROS_DOMAIN_ID", str(100 + os.getpid() % 100))

import pytest  # noqa: E402
import rclpy  # noqa: E402

from graph import Probe, Processes  # noqa: E402


@pytest.fixture(scope="session", autouse=True)
def ros_context():
    rclpy.init()
    yield
    rclpy.try_shutdown()


@pytest.fixture
def procs(tmp_path: Path):
    p = Processes(tmp_path)
    yield p
    left = p.close()
    assert not left, f"left behind: {[str(x) for x in left]}"


@pytest.fixture
def probe():
    p = Probe()
    yield p
    p.close()
