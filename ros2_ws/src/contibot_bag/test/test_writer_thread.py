"""The recorder's writer thread: everything queued is written, the queue is bounded, and a
failing write is reported and counted instead of lost silently (no DDS)."""
from __future__ import annotations

import threading

from contibot_bag.bag import BagWriter, iter_records
from contibot_bag.writer_thread import ThreadedBagWriter

QOS = "- history: keep_last\n  depth: 10\n"


def _bag(tmp_path, **kw) -> BagWriter:
    bag = BagWriter(tmp_path / "bag", chunk_size=kw.pop("chunk_size", 4096), **kw)
    bag.add_topic("/a", "std_msgs/msg/String", QOS)
    bag.add_topic("/b", "std_msgs/msg/String", QOS)
    return bag


def _payload(i: int) -> bytes:
    return b"\x00\x01\x00\x00" + (i % 251).to_bytes(1, "little") * 60


def test_every_queued_message_is_written_in_order_from_several_threads(tmp_path):
    writer = ThreadedBagWriter(_bag(tmp_path), max_queue_bytes=1 << 30)

    def feed(topic: str) -> None:
        for i in range(0, 3000, 10):
            writer.put_many([(topic, _payload(j), j, j) for j in range(i, i + 10)])

    threads = [threading.Thread(target=feed, args=(t,)) for t in ("/a", "/b")]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert writer.close(timeout=60)
    assert writer.dropped == {} and writer.error is None
    got: dict[str, list[int]] = {"/a": [], "/b": []}
    for _, channel, message in iter_records(tmp_path / "bag"):
        assert message.data == _payload(message.log_time)
        got[channel.topic].append(message.log_time)
    assert got == {"/a": list(range(3000)), "/b": list(range(3000))}


def test_what_does_not_fit_the_queue_is_dropped_and_counted(tmp_path):
    writer = ThreadedBagWriter(_bag(tmp_path), max_queue_bytes=32)   # smaller than one message
    writer.put_many([("/a", _payload(i), i, i) for i in range(5)] + [("/b", _payload(0), 9, 9)])
    assert writer.close()
    assert writer.dropped == {"/a": 5, "/b": 1}
    assert list(iter_records(tmp_path / "bag")) == []      # the bag is still complete and readable


def test_a_failing_write_is_reported_and_the_rest_counted(tmp_path):
    bag = _bag(tmp_path, chunk_size=1024)
    errors = []
    writer = ThreadedBagWriter(bag, max_queue_bytes=1 << 20, on_error=errors.append)
    bag._stream.close()                 # as a disk that fails: the next chunk cannot be written
    writer.put_many([("/a", _payload(i), i, i) for i in range(100)])
    assert writer.close()
    assert len(errors) == 1 and writer.error is errors[0]
    assert 0 < writer.dropped["/a"] <= 100
    assert bag.topics["/a"].written + writer.dropped["/a"] == 100


def test_bad_bound_is_refused(tmp_path):
    try:
        ThreadedBagWriter(_bag(tmp_path), max_queue_bytes=0)
    except ValueError as exc:
        assert "max_queue_bytes must be > 0" in str(exc)
    else:
        raise AssertionError("max_queue_bytes=0 was accepted")


def test_the_inline_baseline_writes_the_same_and_counts_a_failure(tmp_path):
    from contibot_bag.writer_thread import InlineBagWriter
    bag = _bag(tmp_path)
    writer = InlineBagWriter(bag)
    writer.put_many([("/a", _payload(i), i, i) for i in range(10)])
    assert writer.close() and writer.dropped == {}
    assert [m.log_time for _, _, m in iter_records(tmp_path / "bag")] == list(range(10))
    broken = _bag(tmp_path / "second", chunk_size=1024)
    errors = []
    writer = InlineBagWriter(broken, on_error=errors.append)
    broken._stream.close()
    writer.put_many([("/a", _payload(i), i, i) for i in range(100)])
    assert len(errors) == 1 and broken.topics["/a"].written + writer.dropped["/a"] == 100
