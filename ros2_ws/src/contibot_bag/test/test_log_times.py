"""The recorder's log times: /clock read from its serialized bytes, and the timeline that
gives each message the newest /clock received before it."""
from builtin_interfaces.msg import Time
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock

from contibot_bag.recorder_node import ClockTimeline, clock_ns


def test_clock_ns_reads_a_serialized_clock():
    for sec, nanosec in ((0, 0), (1, 5_000_000), (1_797_000_000, 999_999_999)):
        data = serialize_message(Clock(clock=Time(sec=sec, nanosec=nanosec)))
        assert clock_ns(data) == sec * 1_000_000_000 + nanosec
    assert clock_ns(b"\x00\x01\x00\x00") is None


def test_timeline_gives_the_newest_clock_received_before():
    line = ClockTimeline()
    assert line.at(100) == 0                      # before the first /clock: 0
    line.add(1000, 0)
    line.add(2000, 5_000_000)
    line.add(3000, 0)                             # a plant reset: time goes back with it
    assert [line.at(t) for t in (999, 1000, 1999, 2000, 2500, 3000, 10**9)] == \
        [0, 0, 0, 5_000_000, 5_000_000, 0, 0]
    line.add(2500, 7)                             # received out of order: counts from the newest
    assert line.at(3000) == 7


def test_timeline_stays_bounded():
    line = ClockTimeline()
    for k in range(3 * ClockTimeline.KEEP):
        line.add(k, k * 10)
    assert len(line.received) <= ClockTimeline.KEEP
    assert line.at(0) == line.sim[0]              # older than what is kept: the oldest kept
    assert line.at(3 * ClockTimeline.KEEP) == (3 * ClockTimeline.KEEP - 1) * 10
