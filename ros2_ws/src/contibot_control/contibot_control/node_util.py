"""The Jazzy spin idiom shared by every contibot node's main()."""
from __future__ import annotations

import sys
from typing import Callable

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node


def spin(make: Callable[[], Node], label: str, args=None) -> None:
    """Create the node, spin until SIGINT/SIGTERM, and shut down cleanly.

    An invalid start-up parameter (ValueError) ends the process with one line and code 2.
    """
    rclpy.init(args=args)
    node = None
    try:
        node = make()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as exc:
        print(f"{label}: {exc}", file=sys.stderr, flush=True)
        raise SystemExit(2)
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
