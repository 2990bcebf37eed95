"""The graph verbs of ros_cli, named and printed as the ros2 CLI's own (ros2cli's
ros2topic, ros2node, ros2param and ros2service): ``topic list [-t]``, ``topic echo TOPIC
[--once]``, ``topic hz TOPIC [--window N] [--count N]``, ``node list``, ``param list
[NODE]``, ``service list [-t]``.

ros_cli's node is hidden for these verbs (``_contibot_ros_cli_<pid>``, as ros2cli's
``_ros2cli_<pid>``), so that it lists neither itself nor its services. A list is printed
once discovery has come in (:func:`settled`), or when ``--timeout`` is over. echo and hz
wait at most ``--timeout`` for the topic to have a publisher, and at most ``--timeout``
for each message; Ctrl-C ends them with exit 0.
"""
from __future__ import annotations

import argparse
import array
import collections
import importlib
import math
import os
import re
import sys
import time

import numpy
import rclpy
import yaml

from .node_util import StopSignals
from .service_call import RESEND_S, call

# Ctrl-C and SIGTERM set a flag that every wait of a command checks (pause below): a
# signal never raises inside rclpy, where a KeyboardInterrupt in the middle of a call
# turns into a RuntimeError (pybind11: "Unable to convert call argument").
STOP = StopSignals()


def wait_for_service(node, client, timeout: float) -> bool:
    """Whether the client's service is there within ``timeout`` [s], spinning meanwhile (a
    stop ends the wait at once: rclpy's own wait only ends when the context shuts down)."""
    deadline = time.monotonic() + timeout
    while not client.service_is_ready():
        if time.monotonic() > deadline:
            return False
        pause(node)
    return True


def pause(node, seconds: float = 0.05) -> None:
    """Spin ``node`` (None: sleep) for at most ``seconds`` (at most 0.05, so that a stop
    is seen at once), then end the command with KeyboardInterrupt if a stop was asked."""
    seconds = min(seconds, 0.05)
    if node is None:
        time.sleep(seconds)
    else:
        rclpy.spin_once(node, timeout_sec=seconds)
    if STOP.requested:
        raise KeyboardInterrupt

ANNOUNCE_S = 3.5               # every participant has announced itself by then [s] (3 s period)
SETTLE_S = 1.0                 # and the graph's answer has not changed for this long [s]
TRUNCATE = 128                 # ros2 topic echo's --truncate-length default
HZ_WINDOW = 10000              # ros2 topic hz's --window default [messages]


def add_verbs(sub) -> None:
    """The graph verbs, as subcommands of ros_cli's parser ``sub``."""
    def verb(parent, name: str, run, summary: str, **defaults):
        p = parent.add_parser(name, help=summary)
        # also after the verb, as ros2 topic echo takes it; unset, ros_cli's --timeout stands
        p.add_argument("--timeout", type=float, default=argparse.SUPPRESS,
                       help="seconds to wait (as ros_cli --timeout, default 10)")
        p.set_defaults(run=run, cli_node=f"_contibot_ros_cli_{os.getpid()}", **defaults)
        return p

    topic = sub.add_parser("topic", help="topic list | echo | hz, as ros2 topic prints them")
    verbs = topic.add_subparsers(dest="verb", required=True)
    tl = verb(verbs, "list", topic_list, "the graph's topics")
    tl.add_argument("-t", "--show-types", action="store_true", help="also each topic's type")
    te = verb(verbs, "echo", topic_echo, "each message as YAML, then ---", stream=True)
    te.add_argument("topic")
    te.add_argument("--once", action="store_true", help="print the first message and exit")
    th = verb(verbs, "hz", topic_hz, "the topic's average rate, about once a second", stream=True)
    th.add_argument("topic")
    th.add_argument("-w", "--window", type=int, default=HZ_WINDOW, metavar="N",
                    help=f"intervals averaged over [messages] (default {HZ_WINDOW})")
    th.add_argument("--count", type=int, metavar="N", help="exit 0 after N reports (default: at Ctrl-C)")
    node = sub.add_parser("node", help="node list, as ros2 node list")
    verb(node.add_subparsers(dest="verb", required=True), "list", node_list, "the graph's nodes")
    param = sub.add_parser("param", help="param list, as ros2 param list")
    pl = verb(param.add_subparsers(dest="verb", required=True), "list", param_list,
              "the parameter names of NODE (of every node without NODE)")
    pl.add_argument("node", nargs="?")
    service = sub.add_parser("service", help="service list, as ros2 service list")
    sl = verb(service.add_subparsers(dest="verb", required=True), "list", service_list, "the graph's services")
    sl.add_argument("-t", "--show-types", action="store_true", help="also each service's type")


# -- the graph's answers ------------------------------------------------------------------

def is_hidden(name: str) -> bool:
    """A hidden node, topic or service: one of its name's parts starts with '_' (ros2cli's rule)."""
    return any(part.startswith("_") for part in name.split("/"))


def settled(ask, timeout: float):
    """``ask()`` once discovery has come in, at most ``timeout``.

    A new participant learns of another when that one answers its first announcements
    (0.1 to 2.5 s measured here, each participant on its own) or, at the latest, with that
    one's next periodic announcement (Fast DDS's default period: 3 s). So the answer is
    taken once ANNOUNCE_S has passed and it has not changed for SETTLE_S.
    """
    start = time.monotonic()
    answer, since = ask(), start
    while (now := time.monotonic()) < start + timeout:
        if now - start >= ANNOUNCE_S and now - since >= SETTLE_S:
            break
        pause(None)
        again = ask()
        if again != answer:
            answer, since = again, time.monotonic()
    return answer


def node_names(node) -> list[str]:
    return sorted(ns.rstrip("/") + "/" + name for name, ns in node.get_node_names_and_namespaces()
                  if name and not is_hidden(name))


def absolute(name: str) -> str:
    return name if name.startswith("/") else "/" + name


def lines(rows: list[str]) -> str | None:
    return "\n".join(rows) if rows else None      # an empty list prints nothing, as ros2's


def names_and_types(entries, show_types: bool) -> str | None:
    return lines([name + (f" [{', '.join(types)}]" if show_types else "")
                  for name, types in sorted(entries) if not is_hidden(name)])


def topic_list(node, args):
    return lambda: names_and_types(settled(node.get_topic_names_and_types, args.timeout), args.show_types)


def service_list(node, args):
    return lambda: names_and_types(settled(node.get_service_names_and_types, args.timeout), args.show_types)


def node_list(node, args):
    def send() -> str | None:
        names = settled(lambda: node_names(node), args.timeout)
        if len(set(names)) != len(names):
            print("WARNING: Be aware that there are nodes in the graph that share an exact name, "
                  "which can have unintended side effects.", file=sys.stderr)
        return lines(names)
    return send


def _list_parameters(node, name: str, deadline: float) -> list[str] | None:
    """The sorted parameter names of node ``name``; None when its ListParameters service
    does not answer by ``deadline``."""
    from rcl_interfaces.srv import ListParameters
    client = node.create_client(ListParameters, f"{name}/list_parameters")
    try:
        if not wait_for_service(node, client, max(0.0, deadline - time.monotonic())):
            return None
        answer = call(client, ListParameters.Request(depth=ListParameters.Request.DEPTH_RECURSIVE),
                      max(0.1, deadline - time.monotonic()), lambda s: pause(node, s),
                      RESEND_S)
        return None if answer is None else sorted(answer.result.names)
    finally:
        node.destroy_client(client)


def param_list(node, args):
    """With NODE: its names, indented (``ros2 param list /node``); without: every node's,
    each under its ``/node:`` line."""
    def send() -> str | None:
        deadline = time.monotonic() + args.timeout
        if args.node is not None:
            name = absolute(args.node)
            names = _list_parameters(node, name, deadline)
            if names is None:
                raise RuntimeError(f"node {name} not found: no answer from {name}/list_parameters "
                                   f"within {args.timeout} s (ros_cli node list shows the nodes)")
            return lines([f"  {n}" for n in names])
        out = []
        for name in settled(lambda: node_names(node), args.timeout):
            names = _list_parameters(node, name, deadline)
            if names is None:
                out.append(f"Wait for service timed out waiting for parameter services for node {name}")
            elif names:
                out += [f"{name}:"] + [f"  {n}" for n in names]
        return lines(out)
    return send


# -- topic echo and hz --------------------------------------------------------------------

def topic_name(node, text: str) -> str:
    """The full name of a topic as typed (``joint_states`` is ``/joint_states``); ValueError if invalid."""
    from rclpy.exceptions import InvalidTopicNameException
    from rclpy.expand_topic_name import expand_topic_name
    from rclpy.validate_full_topic_name import validate_full_topic_name
    try:
        name = expand_topic_name(text, node.get_name(), node.get_namespace())
        validate_full_topic_name(name)
    except (InvalidTopicNameException, ValueError) as exc:
        reason = re.sub(r", at \S+:\d+$", "", " ".join(str(exc).split()))     # rcl's source line
        raise ValueError(f"{text!r} is not a topic name ({reason})") from None
    return name


def message_class(type_name: str):
    """The class of ``pkg/msg/Type``; RuntimeError when it is not installed here."""
    try:
        package, kind, name = type_name.split("/")
        return getattr(importlib.import_module(f"{package}.{kind}"), name)
    except (ValueError, ImportError, AttributeError):
        raise RuntimeError(f"message type {type_name} is not installed here") from None


def publishers_of(node, topic: str, timeout: float):
    """The publishers' endpoint infos of ``topic`` once it has one (at most ``timeout``);
    RuntimeError naming the topic, and what the graph has instead, if it never does."""
    deadline = time.monotonic() + timeout
    while not (infos := node.get_publishers_info_by_topic(topic)):
        if time.monotonic() > deadline:
            subscribers = node.count_subscribers(topic)
            if subscribers:
                raise RuntimeError(f"topic {topic} has {subscribers} subscriber(s) but no publisher "
                                   f"after {timeout} s")
            known = [n for n, _ in node.get_topic_names_and_types() if not is_hidden(n)]
            raise RuntimeError(f"topic {topic} did not appear within {timeout} s (topics: "
                               f"{', '.join(sorted(known)) or 'none'})")
        pause(None)
    return infos


def subscription_qos(infos):
    """sensor_data (best effort, depth 5), reliable and/or transient local when every publisher
    offers it: ros2 topic echo's choice, matching every publisher."""
    from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy
    reliable = all(i.qos_profile.reliability == QoSReliabilityPolicy.RELIABLE for i in infos)
    latched = all(i.qos_profile.durability == QoSDurabilityPolicy.TRANSIENT_LOCAL for i in infos)
    return QoSProfile(depth=5, reliability=QoSReliabilityPolicy.RELIABLE if reliable else
                      QoSReliabilityPolicy.BEST_EFFORT,
                      durability=QoSDurabilityPolicy.TRANSIENT_LOCAL if latched else QoSDurabilityPolicy.VOLATILE)


def subscribe(node, args, qos=None) -> tuple[str, list]:
    """Subscribes to the topic, its type found from its publishers; the list the messages
    land in, as (reception time [monotonic ns], message)."""
    topic = topic_name(node, args.topic)
    infos = publishers_of(node, topic, args.timeout)
    types = sorted({i.topic_type for i in infos})
    if len(types) > 1:
        raise RuntimeError(f"topic {topic} is published with more than one type: {', '.join(types)}")
    got: list = []
    node.create_subscription(message_class(types[0]), topic, lambda m: got.append((time.monotonic_ns(), m)),
                             qos or subscription_qos(infos))
    return topic, got


def next_message(node, topic: str, got: list, timeout: float) -> tuple[int, object]:
    """The oldest (reception time, message) not yet taken, spinning at most ``timeout`` for it."""
    deadline = time.monotonic() + timeout
    if STOP.requested:            # (a flood of messages never waits)
        raise KeyboardInterrupt
    while not got:
        if time.monotonic() > deadline:
            raise RuntimeError(f"no message on {topic} within {timeout} s")
        pause(node)
    return got.pop(0)


def plain(value, truncate: int = TRUNCATE):
    """A message field as plain data, as rosidl_runtime_py's message_to_ordereddict gives it
    (strings, bytes and arrays cut after ``truncate`` items with '...')."""
    if isinstance(value, bytes):
        return "".join(chr(c) for c in value[:truncate]) + ("..." if len(value) > truncate else "")
    if isinstance(value, str):
        return value[:truncate] + "..." if len(value) > truncate else value
    if isinstance(value, (list, tuple, array.array, numpy.ndarray)):
        items = [plain(v, truncate) for v in list(value)[:truncate]]
        return items + ["..."] if len(value) > truncate else items
    if isinstance(value, numpy.generic):
        return value.item()
    if isinstance(value, (bool, int, float)):
        return value
    return {name: plain(getattr(value, name), truncate) for name in value.get_fields_and_field_types()}


def message_to_yaml(msg) -> str:
    """A message as ros2 topic echo prints it (block style, fields in message order)."""
    return yaml.dump(plain(msg), allow_unicode=True, width=sys.maxsize, default_flow_style=False,
                     sort_keys=False)


def topic_echo(node, args):
    topic, got = subscribe(node, args)

    def send() -> None:
        while True:
            print(message_to_yaml(next_message(node, topic, got, args.timeout)[1]), end="---\n", flush=True)
            if args.once:
                return
    return send


class Rate:
    """ros2 topic hz's statistics: the intervals between receptions (the last ``window``),
    reported when a second has passed since the last report."""

    def __init__(self, window: int) -> None:
        self.intervals: collections.deque[int] = collections.deque(maxlen=window)
        self.last_ns: int | None = None
        self.reported_ns: int | None = None

    def received(self, now_ns: int) -> None:
        if self.last_ns is not None:
            self.intervals.append(now_ns - self.last_ns)
        self.last_ns = now_ns

    def report(self) -> str | None:
        """'average rate: ...' when a second has passed since the last report (since the
        first interval, for the first: ros2's rule); None otherwise."""
        if not self.intervals:
            return None
        if self.reported_ns is None:
            self.reported_ns = self.last_ns
        if self.last_ns < self.reported_ns + 1_000_000_000:
            return None
        self.reported_ns = self.last_ns
        n = len(self.intervals)
        mean = sum(self.intervals) / n
        std_dev = math.sqrt(sum((x - mean) ** 2 for x in self.intervals) / n)
        rate = 1e9 / mean if mean > 0 else 0.0
        return (f"average rate: {rate:.3f}\n\tmin: {min(self.intervals) * 1e-9:.3f}s "
                f"max: {max(self.intervals) * 1e-9:.3f}s std dev: {std_dev * 1e-9:.5f}s window: {n}")


def topic_hz(node, args):
    for option, value in (("--window", args.window), ("--count", args.count)):
        if value is not None and value < 1:
            raise ValueError(f"{option} must be a whole number of at least 1, got {value}")
    from rclpy.qos import qos_profile_sensor_data
    topic, got = subscribe(node, args, qos_profile_sensor_data)    # what ros2 topic hz subscribes with
    rate = Rate(args.window)

    def send() -> None:
        reports = 0
        while args.count is None or reports < args.count:
            rate.received(next_message(node, topic, got, args.timeout)[0])
            text = rate.report()
            if text is not None:
                print(text, flush=True)
                reports += 1
    return send
