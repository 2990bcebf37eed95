"""The Jazzy spin idiom shared by every contibot node's main().

Nodes spin on rclpy's EventsExecutor (callbacks dispatched from C++, several times less
CPU per message than the SingleThreadedExecutor, which matters with seven Python nodes
on two cores at 1 kHz). ``CONTIBOT_EXECUTOR=single`` selects the SingleThreadedExecutor.
"""
from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from typing import Callable, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

# Readers in the loop keep only the newest sample (no queue, no added latency); writers
# keep a deep history so that a reliable reader that falls behind for a moment (the
# recorder on a busy machine) still gets every sample instead of losing overwritten ones.
LOOP_READ_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
LOOP_WRITE_QOS = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)

EXECUTORS = ("events", "single")


def make_executor(default: str = "events"):
    choice = os.environ.get("CONTIBOT_EXECUTOR", default)
    if choice not in EXECUTORS:
        raise ValueError(f"CONTIBOT_EXECUTOR must be one of {', '.join(EXECUTORS)}, got {choice!r}")
    if choice == "events":
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    return SingleThreadedExecutor()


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

    Same contract as ``spin``; ``finished`` and ``failure`` get the list of nodes. Nodes
    are stopped and destroyed in reverse order of creation.
    """
    rclpy.init(args=args)
    nodes: list[Node] = []
    failed = None
    try:
        runner = make_executor(executor)
        for part in parts:
            node = part.make()
            nodes.append(node)
            if part.start is not None:
                part.start(node)
            runner.add_node(node)
        # spin_once in a loop, not spin(): the Jazzy EventsExecutor's spin() neither
        # fires timers nor returns on SIGINT here.
        while rclpy.ok() and not (finished is not None and finished(nodes)):
            try:
                runner.spin_once(timeout_sec=0.2)
            except Exception:   # noqa: BLE001
                if rclpy.ok():
                    raise
                break           # a callback cut short by SIGINT's shutdown: not an error
        if failure is not None:
            failed = failure(nodes)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except errors as exc:
        print(f"{label}: {exc}", file=sys.stderr, flush=True)
        raise SystemExit(2)
    finally:
        for part, node in reversed(list(zip(parts, nodes))):
            if part.stop is not None:
                part.stop(node)
            node.destroy_node()
        rclpy.try_shutdown()
    if failed:
        print(f"{label}: {failed}", file=sys.stderr, flush=True)
        raise SystemExit(1)
