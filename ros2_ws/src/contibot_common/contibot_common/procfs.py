"""What Linux's /proc says of a process: its state, CPU time and memory. None where the
process is gone (or the field is missing), never an exception."""

from __future__ import annotations

import os
from pathlib import Path


def stat_fields(pid: int) -> list[str] | None:
    """The fields of /proc/<pid>/stat after the command name (which may hold spaces and
    parentheses): [0] is the state, [11] utime and [12] stime in clock ticks."""
    try:      # bytes: a command name need not be UTF-8
        return Path(f"/proc/{pid}/stat").read_bytes().rsplit(b")", 1)[1].decode("ascii").split()
    except (OSError, IndexError, ValueError):
        return None


def state(pid: int) -> str | None:
    """The one-letter state (R, S, D, Z, ...)."""
    fields = stat_fields(pid)
    return fields[0] if fields else None


def cpu_ticks(pid: int) -> int | None:
    """utime + stime [clock ticks]."""
    fields = stat_fields(pid)
    try:
        return int(fields[11]) + int(fields[12]) if fields else None
    except (IndexError, ValueError):
        return None


def cpu_seconds(pid: int) -> float | None:
    """utime + stime [s]."""
    ticks = cpu_ticks(pid)
    return None if ticks is None else ticks / os.sysconf("SC_CLK_TCK")


def status_kib(pid: int, key: str) -> int | None:
    """A memory line of /proc/<pid>/status in KiB: ``VmRSS`` (resident now), ``VmHWM``
    (its peak)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith(f"{key}:"):
                return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        return None
    return None


def open_fds(pid: int) -> int | None:
    try:
        return len(os.listdir(f"/proc/{pid}/fd"))
    except OSError:
        return None
