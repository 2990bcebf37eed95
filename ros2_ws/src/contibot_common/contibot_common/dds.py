"""Fast DDS settings a contibot process gives itself before its participant exists.

A reliable Fast DDS reader acknowledges samples when the writer's heartbeat asks for it,
every 3 s by default, so a writer that waits for its samples to be acknowledged before
its process ends (``wait_for_all_acked``: the plant at a run's end, the player after each
message) waits up to 3 s for samples that arrived long before. ``fast_acks()`` gives
the process's writers a short heartbeat (the player 5 ms, as it waits after each message;
the plant 0.2 s: a loop that publishes all the time pays for every heartbeat, and 50 ms
cost a lockstep run without a recorder 10-15 % of its speed; 0.2 s costs nothing measurable
and ends a recorded run within about 0.2 s instead of up to 3 s).
A profiles file of the user's own (FASTRTPS_DEFAULT_PROFILES_FILE or
FASTDDS_DEFAULT_PROFILES_FILE) takes its place, and other middlewares are left alone.
"""
from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from typing import Iterator

FAST_ACKS_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="contibot_fast_acks_writer" is_default_profile="true">
    <times><heartbeatPeriod><sec>0</sec><nanosec>{nanosec}</nanosec></heartbeatPeriod></times>
  </data_writer>
</profiles>
"""
PROFILE_VARS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


@contextmanager
def fast_acks(label: str, heartbeat: float) -> Iterator[str | None]:
    """Within it, participants made by this process use FAST_ACKS_PROFILE with a writer
    heartbeat of ``heartbeat`` seconds (under 1); yields the profile file's path (None: not
    Fast DDS, or the user has a profiles file). A writer whose samples are not all
    acknowledged sends a heartbeat every period, and each reader answers it, so a short
    one costs CPU in a loop that publishes all the time."""
    if not 0.0 < heartbeat < 1.0:
        raise ValueError(f"heartbeat must be in (0, 1) s, got {heartbeat}")
    if any(var in os.environ for var in PROFILE_VARS) or \
            not os.environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp").startswith("rmw_fastrtps"):
        yield None
        return
    fd, path = tempfile.mkstemp(prefix=f"contibot-{label}-", suffix=".xml")
    with os.fdopen(fd, "w") as f:
        f.write(FAST_ACKS_PROFILE.format(nanosec=round(heartbeat * 1e9)))
    os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = path
    try:
        yield path
    finally:
        os.environ.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
        os.unlink(path)
