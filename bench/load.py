"""Load generator for the recorder bench: JointState-sized messages on K topics.

    python bench/load.py --topics 4 --rate 20000 --duration 60 --prefix /load

Publishes pre-serialized JointState messages (each stamped with its index, so that a
lost one can be named) round-robin over ``PREFIX_0 .. PREFIX_{K-1}``, paced to ``RATE``
messages per second in total, reliable, depth 1000. Waits (at most 30 s) until every
topic has a subscriber, then prints one JSON line: sent per topic and the achieved rate.
"""
from __future__ import annotations

import argparse
import json
import sys
import time


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--topics", type=int, default=1)
    ap.add_argument("--rate", type=float, default=1000.0, help="messages per second, all topics together")
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--prefix", default="/load")
    a = ap.parse_args(argv)
    if not (1 <= a.topics <= 64 and 0 < a.rate <= 1e6 and 0 < a.duration <= 3600):
        print("load.py: --topics 1..64, --rate in (0, 1e6], --duration in (0, 3600] s", file=sys.stderr)
        return 2
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    rclpy.init()
    node = rclpy.create_node("bench_load")
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    pubs = [node.create_publisher(JointState, f"{a.prefix}_{i}", qos) for i in range(a.topics)]
    try:
        end = time.monotonic() + 30
        while not all(p.get_subscription_count() for p in pubs):
            if time.monotonic() > end:
                print("load.py: no subscriber on every topic after 30 s", file=sys.stderr)
                return 1
            time.sleep(0.05)
        time.sleep(0.5)
        msg = JointState(name=["s1", "s2", "s3", "theta1", "theta2", "theta3"],
                         position=[0.3] * 6, velocity=[0.0] * 6, effort=[0.0] * 6)
        sent = [0] * a.topics
        total = 0
        t0 = time.perf_counter()
        while (elapsed := time.perf_counter() - t0) < a.duration:
            due = int(elapsed * a.rate)
            while total < due:
                k = total % a.topics
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(sent[k], 1_000_000_000)
                pubs[k].publish(serialize_message(msg))
                sent[k] += 1
                total += 1
            time.sleep(0.0002)
        wall = time.perf_counter() - t0
        print(json.dumps({"sent": {f"{a.prefix}_{i}": n for i, n in enumerate(sent)},
                          "achieved_rate": total / wall}), flush=True)
        time.sleep(1.0)       # let reliable delivery finish before the publishers go
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    raise SystemExit(main())
