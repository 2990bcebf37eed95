"""What a bag holds, printed as ``ros2 bag info`` prints it (rosbag2_py's
format_bag_meta_data, Jazzy), with metadata.yaml's custom_data as a last field.

The bag is checked as summarize() checks it (a damaged bag is a BagError, not a summary);
topics and custom_data come from metadata.yaml when there is one (in its order, topics
without messages too), from the files' summaries otherwise (a killed recorder's bag).
Start and End are in local time, as rosbag2 prints them.
"""
from __future__ import annotations

import time
from pathlib import Path

from .layout import bag_layout
from .reading import summarize

INDENT = 19                 # rosbag2's widest label ("Topic information: ") and a space
UNITS = ("B", "KiB", "MiB", "GiB", "TiB")


def file_size(n: int) -> str:
    """``16.3 KiB``: rosbag2's rounding (whole bytes, else one decimal)."""
    size, unit = float(n), 0
    while size >= 1024 and unit < len(UNITS) - 1:
        size, unit = size / 1024, unit + 1
    return f"{size:.{0 if unit == 0 else 1}f} {UNITS[unit]}"


def seconds(ns: int) -> str:
    """``12.000500000``: seconds with all nine digits."""
    return f"{ns // 1_000_000_000}.{ns % 1_000_000_000:09d}"


def time_point(ns: int) -> str:
    """``Jan  1 1970 00:00:01.000000000 (1.000000000)``, local time."""
    local = time.strftime("%b %e %Y %H:%M:%S", time.localtime(ns // 1_000_000_000))
    return f"{local}.{ns % 1_000_000_000:09d} ({seconds(ns)})"


def is_service_event(name: str, type_name: str) -> bool:
    return name.endswith("/_service_event") and "/srv/" in type_name and type_name.endswith("_Event")


def _listed(label: str, rows: list[str], indent: int = INDENT) -> list[str]:
    """``label`` and the first row on one line, the others under it (an empty field: the label)."""
    return [label + (rows[0] if rows else "")] + [" " * indent + row for row in rows[1:]]


def bag_info(path: Path | str) -> str:
    """The text ``ros2 bag info`` prints for the bag at ``path`` (a folder or one .mcap file).
    Raises BagError."""
    layout = bag_layout(path)
    summary = summarize(path)
    info = layout.info or {}
    if layout.info is not None:
        topics = [(t["topic_metadata"]["name"], t["topic_metadata"]["type"], t["message_count"],
                   t["topic_metadata"]["serialization_format"]) for t in info["topics_with_message_count"]]
    else:
        topics = [(name, t.type_name or "(no schema)", t.message_count, t.message_encoding)
                  for name, t in summary.topics.items()]
    services = [t for t in topics if is_service_event(t[0], t[1])]
    start = summary.start_ns or 0
    end = summary.end_ns or start
    custom = info.get("custom_data") or {}
    text = ["", *_listed("Files:             ", [f.name for f in layout.files]),
            f"Bag size:          {file_size(sum(f.stat().st_size for f in layout.files))}",
            "Storage id:        mcap",
            f"ROS Distro:        {info.get('ros_distro') or 'unknown'}",
            f"Duration:          {seconds(end - start)}s",
            f"Start:             {time_point(start)}",
            f"End:               {time_point(end)}",
            f"Messages:          {summary.message_count - sum(t[2] for t in services)}",
            *_listed("Topic information: ", [f"Topic: {name} | Type: {kind} | Count: {n} | Serialization Format: {fmt}"
                                             for name, kind, n, fmt in topics if (name, kind, n, fmt) not in services]),
            f"Service:           {len(services)}",
            *_listed("Service information: ", [
                f"Service: {name.removesuffix('/_service_event')} | Type: {kind.removesuffix('_Event')} | "
                f"Event Count: {n} | Serialization Format: {fmt}" for name, kind, n, fmt in services], INDENT + 2),
            *_listed("Custom data:       ", [f"{key}: {value}" for key, value in custom.items()])]
    return "\n".join(text)
