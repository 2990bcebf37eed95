"""A ROS service request that is sent again until it is answered.

A Fast DDS service server answers only a client whose reply reader its reply writer has
matched; it waits 100 ms for that match and then drops the answer ("failed to send
response (timeout): client will not receive response"). On a busy machine discovery
takes longer than that, so one request sent as soon as ``service_is_ready()`` can go
unanswered for ever (a CI run waited 60 s for one node's parameter service that way).
So a request is sent again every ``resend`` seconds until one of its copies is answered;
an answer to an earlier copy counts as well. That is for requests that may be served
twice (reads, setting a value, pause or resume): the lost answer is one the server has
already acted on. A request that must not be served twice (a reset, a step) is sent once
(``resend=None``); if its answer is lost, the wait ends at its bound.
"""
from __future__ import annotations

import time
from typing import Any, Callable

RESEND_S = 0.5


class PendingCall:
    """One request on one client, polled: ``poll()`` sends (and re-sends) it when due and
    says whether it has been answered. ``cancel()`` forgets the copies still pending."""

    def __init__(self, client, request, resend: float | None = RESEND_S) -> None:
        self.client = client
        self.request = request
        self.resend = resend
        self.futures: list = []
        self.copies = 0                     # requests sent so far
        self.sent = -float("inf")
        self.answer: Any = None

    def poll(self) -> bool:
        if self.answer is not None:
            return True
        for future in self.futures:
            if future.done():
                self.answer = future.result()
                self.cancel()
                return True
        now = time.monotonic()
        due = not self.copies if self.resend is None else now - self.sent >= self.resend
        if due and self.client.service_is_ready():
            self.futures.append(self.client.call_async(self.request))
            self.copies += 1
            self.sent = now
        return False

    def cancel(self) -> None:
        for future in self.futures:
            if not future.done():
                self.client.remove_pending_request(future)
        self.futures = []


# Trigger services that may be served twice: asked again until they answer. Any other
# Trigger (a reset, play_next, toggle_paused) is sent once.
IDEMPOTENT_TRIGGERS = ("/pause", "/resume")


def trigger_resend(service: str) -> float | None:
    """The ``resend`` for a std_srvs/Trigger service of this name: RESEND_S when it may be
    served twice (``.../pause``, ``.../resume``), else None (sent once)."""
    return RESEND_S if service.endswith(IDEMPOTENT_TRIGGERS) else None


def call(client, request, timeout: float, wait: Callable[[float], None],
         resend: float | None = RESEND_S):
    """The answer to request, or None if none came within timeout [s]. ``wait(seconds)``
    lets the caller's node take messages meanwhile (spin it, or sleep where another
    thread spins it)."""
    pending = PendingCall(client, request, resend)
    deadline = time.monotonic() + timeout
    while not pending.poll():
        left = deadline - time.monotonic()
        if left <= 0:
            pending.cancel()
            return None
        wait(min(0.02, left))
    return pending.answer
