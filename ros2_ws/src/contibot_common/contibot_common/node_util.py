"""The Jazzy spin idiom shared by every contibot node's main().

Nodes spin on rclpy's EventsExecutor (callbacks dispatched from C++, several times less
CPU per message than the SingleThreadedExecutor, which matters with seven Python nodes
on two cores at 1 kHz). ``CONTIBOT_EXECUTOR=single`` selects the SingleThreadedExecutor.

SIGINT and SIGTERM belong to the process's main(), not to rclpy (:class:`StopSignals`):
they ask the spin loop to end, and nothing else. rclpy's own handlers would shut the
context down from a thread of theirs while main() is shutting it down too (``RCLError:
failed to shutdown``), and raise KeyboardInterrupt in whatever Python runs at that moment,
a callback called from the EventsExecutor's C++ included (``std::terminate``, SIGABRT).
"""
from __future__ import annotations

import os
import signal
import sys
from dataclasses import dataclass
from typing import Callable, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

# Readers in the loop keep only the newest sample (no queue, no added latency); writers
# keep a deep history so that a reliable reader that falls behind for a moment (the
# recorder on a busy machine) still gets every sample instead of losing overwritten ones.
LOOP_READ_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
# The reference node sends up to two samples per state, back to back (the state's own when
# it was not foreseen, and the next state's): a controller keeps a few, paired by stamp.
REFERENCE_READ_QOS = QoSProfile(depth=4, reliability=ReliabilityPolicy.RELIABLE)
LOOP_WRITE_QOS = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)

EXECUTORS = ("events", "single")
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
SPIN_WAIT = 0.1     # s: the longest a waiting spin loop takes to see a stop or ``finished``


def make_executor(default: str = "events"):
    choice = os.environ.get("CONTIBOT_EXECUTOR", default)
    if choice not in EXECUTORS:
        raise ValueError(f"CONTIBOT_EXECUTOR must be one of {', '.join(EXECUTORS)}, got {choice!r}")
    if choice == "events":
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    return SingleThreadedExecutor()


class StopSignals:
    """Within it, SIGINT and SIGTERM only set :attr:`signum` (the first one); leaving it,
    they are ignored for the rest of the process.

    A signal never raises: not in a callback, not in a node's construction or its ``stop``,
    not in rclpy.init, however many come. (Before it, while the process imports its
    modules, a signal has Python's default effect.) Python runs the handler between
    bytecodes of the main thread, so a loop waiting in the executor sees the request when
    its wait ends (:data:`SPIN_WAIT`); neither executor's ``wake()`` ends a wait, and the
    EventsExecutor has no guard conditions to trigger. Ignored at the end because the
    interpreter's teardown puts SIG_DFL back under Python-level handlers: a signal then
    would kill the process (exit -2 / -15) after its clean shutdown.
    """

    def __init__(self) -> None:
        self.signum: int | None = None

    @property
    def requested(self) -> bool:
        return self.signum is not None

    def __enter__(self) -> "StopSignals":
        for sig in STOP_SIGNALS:
            signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc) -> None:
        for sig in STOP_SIGNALS:
            signal.signal(sig, signal.SIG_IGN)

    def _handler(self, signum: int, frame) -> None:
        if self.signum is None:
            self.signum = signum


@dataclass
class Part:
    """One node of a process: how to make it and, optionally, what to run around it."""

    make: Callable[[], Node]
    start: Callable[[Node], None] | None = None
    stop: Callable[[Node], None] | None = None


def spin(make: Callable[[], Node], label: str, args=None,
         start: Callable[[Node], None] | None = None,
         stop: Callable[[Node], None] | None = None,
         errors: tuple[type[Exception], ...] = (ValueError,), executor: str = "events",
         finished: Callable[[Node], bool] | None = None,
         failure: Callable[[Node], str | None] | None = None) -> None:
    """Create the node, spin until SIGINT/SIGTERM, and shut down cleanly.

    ``start``/``stop`` run after creation and before destruction (threads, files).
    An invalid start-up parameter (``errors``, ValueError by default) ends the process with
    one line and code 2. ``executor`` is the default kind for this node ("single" for
    nodes with raw subscriptions, which the Jazzy EventsExecutor cannot dispatch).
    ``finished(node)`` True ends the spin loop and shuts down cleanly, as at SIGINT (a
    node whose work is done; it never sends itself a signal).
    ``failure(node)``, asked once the loop has ended (finished or signalled): a one-line
    reason when the node's work failed; the process then ends with that line on stderr
    (``label: reason``) and code 1, after the same clean shutdown.
    """
    spin_nodes([Part(make, start, stop)], label, args, errors=errors, executor=executor,
               finished=(lambda nodes: finished(nodes[0])) if finished is not None else None,
               failure=(lambda nodes: failure(nodes[0])) if failure is not None else None)


def spin_nodes(parts: Sequence[Part], label: str, args=None,
               errors: tuple[type[Exception], ...] = (ValueError,), executor: str = "events",
               finished: Callable[[list[Node]], bool] | None = None,
               failure: Callable[[list[Node]], str | None] | None = None) -> None:
    """Several nodes in one process and one executor, as a component container runs them.

    Same contract as ``spin``; ``finished`` and ``failure`` get the list of nodes (and
    ``failure`` is not asked when a stop signal came before every node was made). Nodes
    are stopped and destroyed in reverse order of creation.
    """
    with StopSignals() as stop:
        failed = _spin_nodes(parts, label, args, errors, executor, finished, failure, stop)
    if failed:
        print(f"{label}: {failed}", file=sys.stderr, flush=True)
        raise SystemExit(1)


def _spin_nodes(parts: Sequence[Part], label: str, args, errors: tuple[type[Exception], ...],
                executor: str, finished: Callable[[list[Node]], bool] | None,
                failure: Callable[[list[Node]], str | None] | None, stop: StopSignals) -> str | None:
    """spin_nodes within its StopSignals; the reason the nodes' work failed, if it did."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    nodes: list[Node] = []
    failed = None
    try:
        runner = make_executor(executor)
        for part in parts:
            if stop.requested:
                break               # stopped during start-up: make no more nodes
            node = part.make()
            nodes.append(node)
            if part.start is not None:
                part.start(node)
            runner.add_node(node)
        # spin_once in a loop, not spin(): the Jazzy EventsExecutor's spin() neither
        # fires timers nor returns on SIGINT here.
        while not stop.requested and rclpy.ok() and not (finished is not None and finished(nodes)):
            try:
                runner.spin_once(timeout_sec=SPIN_WAIT)
            except Exception:   # noqa: BLE001
                if rclpy.ok():
                    raise
                break           # a callback cut short by a shutdown of the context: not an error
        if failure is not None and len(nodes) == len(parts):
            failed = failure(nodes)
    except ExternalShutdownException:
        pass
    except errors as exc:
        print(f"{label}: {exc}", file=sys.stderr, flush=True)
        raise SystemExit(2)
    finally:
        if stop.requested:
            # As at rclpy's own SIGINT: the context goes first (loop threads and publishers
            # see it shut down), then the nodes. Only this thread ever shuts it down.
            rclpy.try_shutdown()
        for part, node in reversed(list(zip(parts, nodes))):
            if part.stop is not None:
                part.stop(node)
            node.destroy_node()
        rclpy.try_shutdown()
    return failed
