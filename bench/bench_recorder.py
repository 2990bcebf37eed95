"""Bench section ``recorder``: the recorder against its old self, in the same run.

``threaded`` is today's recorder (it wakes at most every ``take_interval`` and takes
everything every subscription holds; a writer thread serializes, compresses and writes
behind a bounded queue); ``inline`` is
the recorder as it was (one message per executor wake-up, written on the receiving
thread, history depth 1000), selected with the recorder's ``writer_thread:=false
take_batch:=1 depth:=1000 take_interval:=0``. Each run
offers JointState-sized messages from a separate process (bench/load.py) and counts what
reached the bag. Figures: the highest lossless offered rate of each, their CPU, peak RSS
and peak queue, and a 60 s run at 20000 msg/s over 4 topics with the threaded recorder.
"""
from __future__ import annotations

import json
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from contibot_common import procfs

HERE = Path(__file__).resolve().parent
VARIANTS = {"threaded": {"writer_thread": True, "take_batch": 1000, "depth": 10000},
            "inline": {"writer_thread": False, "take_batch": 1, "depth": 1000, "take_interval": 0.0}}
SEARCH = ((1, 5000), (1, 10000), (4, 20000), (8, 20000), (4, 40000))   # (topics, msg/s)
SEARCH_SECONDS = 5.0


def _cpu_seconds(pid: int) -> float:
    seconds = procfs.cpu_seconds(pid)
    if seconds is None:
        raise RuntimeError(f"recorder process {pid} is gone: no CPU time to measure")
    return seconds


def _peak_rss_mb(pid: int) -> float:
    kib = procfs.status_kib(pid, "VmHWM")
    if kib is None:
        raise RuntimeError(f"recorder process {pid} is gone: no peak memory to measure")
    return kib / 1024.0


def one_run(variant: str, topics: int, rate: int, seconds: float) -> dict:
    from contibot_bag.bag import iter_records
    from contibot_bringup.launcher import drained
    from harness import Processes
    work = Path(tempfile.mkdtemp(prefix=f"contibot-bench-rec-{variant}-"))
    procs = Processes(work)
    try:
        names = [f"/load_{i}" for i in range(topics)]
        rec = procs.start("contibot_bag", "recorder", {"output": str(work / "bag"), "topics": names,
                                                        **VARIANTS[variant]})
        time.sleep(1.0)
        load = subprocess.run([sys.executable, str(HERE / "load.py"), "--topics", str(topics),
                               "--rate", str(rate), "--duration", str(seconds)],
                              capture_output=True, text=True, timeout=seconds + 90)
        if load.returncode != 0:
            raise RuntimeError(f"load generator failed: {load.stderr.strip()[-300:]}")
        offered = json.loads(load.stdout.strip().splitlines()[-1])
        drained(rec.pid, timeout=60.0)
        cpu, rss = _cpu_seconds(rec.pid), _peak_rss_mb(rec.pid)
        procs.stop(rec, timeout=90.0)
        log = procs.log(rec)
        written: dict[str, int] = {}
        for _, channel, _ in iter_records(work / "bag"):
            written[channel.topic] = written.get(channel.topic, 0) + 1
        sent = sum(offered["sent"].values())
        got = sum(written.values())
        queue = re.search(r"writer queue peak (\d+) bytes", log)
        return {"variant": variant, "topics": topics, "offered_rate": rate,
                "achieved_rate": round(offered["achieved_rate"]), "seconds": seconds,
                "sent": sent, "written": got, "lost": sent - got, "lossless": got == sent,
                "cpu_cores": round(cpu / (seconds + 1.0), 3), "peak_rss_mb": round(rss, 1),
                "peak_queue_mb": round(int(queue.group(1)) / 2**20, 2) if queue else None}
    finally:
        procs.close()


def bench_recorder(out: dict, headline_seconds: float = 60.0) -> None:
    runs = []
    best = {v: 0 for v in VARIANTS}
    for variant in VARIANTS:
        for topics, rate in SEARCH:
            r = one_run(variant, topics, rate, SEARCH_SECONDS)
            runs.append(r)
            print(f"  recorder {variant:8s} {topics} topic(s) {rate:6d} msg/s offered "
                  f"({r['achieved_rate']} sent/s): lost {r['lost']} of {r['sent']}, "
                  f"{r['cpu_cores']} cores, RSS {r['peak_rss_mb']} MB", flush=True)
            if r["lossless"] and r["achieved_rate"] >= 0.95 * rate:
                best[variant] = max(best[variant], rate)
    head = one_run("threaded", 4, 20000, headline_seconds)
    print(f"  recorder threaded 4 topics 20000 msg/s for {headline_seconds:g} s: lost {head['lost']} "
          f"of {head['sent']}, {head['cpu_cores']} cores, RSS {head['peak_rss_mb']} MB, "
          f"queue peak {head['peak_queue_mb']} MB", flush=True)
    out["recorder_runs"] = {f"{r['variant']}_{r['topics']}x{r['offered_rate']}": r for r in runs}
    out["recorder_20k_60s"] = head
    out["recorder_max_lossless_rate"] = best["threaded"]
    out["recorder_max_lossless_rate_inline_baseline"] = best["inline"]
    out["recorder_20k_60s_lost"] = head["lost"]
