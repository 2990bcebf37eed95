"""A bag writer that runs on its own thread, behind a queue bounded in bytes (ROS-free).

The recorder's receiving thread only appends ``(topic, data, log_time_ns,
publish_time_ns)`` to the queue; serialization into MCAP records, chunking,
compression (zstd releases the GIL) and file splitting happen on the writer thread.
When the queued bytes would exceed ``max_queue_bytes``, the message is dropped and
counted per topic (``dropped``): memory stays bounded and the loss is reported, never
hidden. ``close`` writes everything still queued, then finishes the bag.
"""
from __future__ import annotations

import threading
from collections import deque
from typing import Callable

from .bag import BagWriter

Record = tuple[str, bytes, int, int]


class _Writing:
    """What both writers share: one record into the bag, a failure remembered and reported."""

    bag: BagWriter
    error: BaseException | None
    _on_error: Callable[[BaseException], None] | None

    def _write_one(self, record: Record) -> bool:
        """True when written; False after a failure (this one or an earlier one)."""
        if self.error is not None:
            return False
        try:
            self.bag.write(*record)
            return True
        except Exception as exc:   # noqa: BLE001 - reported through on_error and close
            self.error = exc
            if self._on_error is not None:
                self._on_error(exc)
            return False


class ThreadedBagWriter(_Writing):
    """``BagWriter`` fed through a bounded queue and written on a thread of its own.

    Parameters
    ----------
    bag : BagWriter
        The bag to write; only the writer thread touches it until ``close``.
    max_queue_bytes : int
        Bound on the payload bytes waiting to be written (> 0).
    on_error : callable, optional
        Called once with the exception if writing fails (disk full, ...); writing stops
        and every later message counts as dropped.
    """

    def __init__(self, bag: BagWriter, max_queue_bytes: int,
                 on_error: Callable[[BaseException], None] | None = None) -> None:
        if max_queue_bytes <= 0:
            raise ValueError(f"max_queue_bytes must be > 0, got {max_queue_bytes}")
        self.bag = bag
        self.max_queue_bytes = int(max_queue_bytes)
        self.dropped: dict[str, int] = {}
        self.peak_queue_bytes = 0
        self.error: BaseException | None = None
        self._on_error = on_error
        self._queue: deque[Record] = deque()
        self._queued_bytes = 0
        self._lock = threading.Lock()
        self._bag_lock = threading.Lock()     # the bag is not thread-safe: one user at a time
        self._ready = threading.Condition(self._lock)
        self._closing = False
        self._thread = threading.Thread(target=self._run, name="bag-writer", daemon=True)
        self._thread.start()

    @property
    def queued_bytes(self) -> int:
        return self._queued_bytes

    def add_topic(self, *args, **kwargs) -> None:
        """``BagWriter.add_topic``, between two batches of the writer thread."""
        with self._bag_lock:
            self.bag.add_topic(*args, **kwargs)

    def put_many(self, records: list[Record]) -> None:
        """Queue records (from the receiving thread); drops and counts what does not fit."""
        with self._lock:
            for record in records:
                size = len(record[1])
                if self.error is not None or self._closing or self._queued_bytes + size > self.max_queue_bytes:
                    self.dropped[record[0]] = self.dropped.get(record[0], 0) + 1
                    continue
                self._queue.append(record)
                self._queued_bytes += size
            if self._queued_bytes > self.peak_queue_bytes:
                self.peak_queue_bytes = self._queued_bytes
            self._ready.notify()

    def _run(self) -> None:
        while True:
            with self._lock:
                while not self._queue and not self._closing:
                    self._ready.wait(0.5)
                if not self._queue and self._closing:
                    return
                batch = list(self._queue)
                self._queue.clear()
            with self._bag_lock:
                for record in batch:
                    if not self._write_one(record):
                        with self._lock:
                            self.dropped[record[0]] = self.dropped.get(record[0], 0) + 1
            with self._lock:
                self._queued_bytes -= sum(len(r[1]) for r in batch)

    def close(self, timeout: float = 60.0) -> bool:
        """Write what is queued (at most ``timeout`` s), then finish the bag.

        Returns False when the queue could not be written in time: what was left is then
        counted in ``dropped`` and the file is left as written so far, for ``bag_cli
        recover`` (finishing it while a write is stuck on the thread is not safe).
        """
        with self._lock:
            self._closing = True
            self._ready.notify()
        self._thread.join(timeout)
        finished_in_time = not self._thread.is_alive()
        if not finished_in_time:
            with self._lock:   # the thread is stuck in a write: count what it never reached
                for topic, *_ in self._queue:
                    self.dropped[topic] = self.dropped.get(topic, 0) + 1
                self._queue.clear()
            return False
        if self.error is None:
            self.bag.close()
        return True


class InlineBagWriter(_Writing):
    """The baseline the bench compares against: writes on the receiving thread itself.

    Same interface as ``ThreadedBagWriter`` (``put_many``, ``close``, ``dropped``,
    ``peak_queue_bytes``); nothing is queued, so nothing is dropped by a bound, but every
    write (and every chunk's compression) holds up the taking of the next message.
    """

    def __init__(self, bag: BagWriter, on_error: Callable[[BaseException], None] | None = None) -> None:
        self.bag = bag
        self.dropped: dict[str, int] = {}
        self.peak_queue_bytes = 0
        self.error: BaseException | None = None
        self._on_error = on_error

    def add_topic(self, *args, **kwargs) -> None:
        self.bag.add_topic(*args, **kwargs)

    def put_many(self, records: list[Record]) -> None:
        for record in records:
            if not self._write_one(record):
                self.dropped[record[0]] = self.dropped.get(record[0], 0) + 1

    def close(self, timeout: float = 60.0) -> bool:
        if self.error is None:
            self.bag.close()
        return True
