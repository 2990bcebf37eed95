"""The recorder's closing figures as data: ``recording.json`` beside the bag's files.

Written when the recorder closes the bag (messages written, per topic, files, messages
lost, the writer queue's peak); read by the tools that supervise a recording (launch.sh,
soak.sh) instead of the recorder's log line, which stays for people. rosbag2 reads only
``metadata.yaml`` and the files it lists, so the extra file does not disturb it. ROS-free.
"""
from __future__ import annotations

import json
from pathlib import Path

SUMMARY_FILE = "recording.json"


def write_summary(folder: Path, summary: dict) -> None:
    """Atomically (a reader sees the whole file or none)."""
    path = Path(folder) / SUMMARY_FILE
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(summary, indent=1) + "\n")
    tmp.replace(path)


def read_summary(folder: Path) -> dict | None:
    """The closing figures of the recording in ``folder``; None when the recorder did not
    close it (no file) or the file is not the recorder's (ValueError names what is wrong)."""
    path = Path(folder) / SUMMARY_FILE
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        return None
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: not a recorder summary ({exc})") from None
    counts = data.get("per_topic") if isinstance(data, dict) else None
    lost = data.get("lost") if isinstance(data, dict) else None
    if not (isinstance(counts, dict) and isinstance(lost, dict) and isinstance(data.get("messages"), int)
            and isinstance(data.get("files"), int)
            and all(isinstance(v, int) for v in list(counts.values()) + list(lost.values()))):
        raise ValueError(f"{path}: not a recorder summary (messages, files, per_topic, lost expected)")
    return data
