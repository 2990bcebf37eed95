"""Small command-line clients for a running graph (what `ros2 param set` and
`ros2 service call` do, and the ros2 CLI's first verbs, without the ros2 CLI).

    python -m contibot_common.ros_cli param-set /controller_manager active_controller smc
    python -m contibot_common.ros_cli param-set /pd_controller kp "[3000,3000,3000,30,10,3]"
    python -m contibot_common.ros_cli param-get /controller_manager active_controller
    python -m contibot_common.ros_cli trigger /plant/resume
    python -m contibot_common.ros_cli --timeout 30 wait-subscribed /joint_states=6 /reference=5
    python -m contibot_common.ros_cli --at-sim-time 3 param-set /controller_manager active_controller pd_fsmc
    python -m contibot_common.ros_cli topic list -t
    python -m contibot_common.ros_cli topic echo /joint_states --once
    python -m contibot_common.ros_cli topic hz /joint_states --window 500 --count 5
    python -m contibot_common.ros_cli node list
    python -m contibot_common.ros_cli param list /plant
    python -m contibot_common.ros_cli service list -t

``topic list|echo|hz``, ``node list``, ``param list`` and ``service list`` print what the
ros2 verbs of the same names print (contibot_common.ros_cli_graph). ``ros2 bag info`` is
``python -m contibot_bag.bag_cli info BAG`` (contibot_bag depends on contibot_common, not
the reverse).

``--at-sim-time T`` with ``param-set MANAGER active_controller X`` schedules the switch in
the controller manager (its scheduled_time and scheduled_controller, set atomically): it
lands on the first state stamped at or after T, however fast lockstep runs, and is
refused when the robot has passed T. With any other command it waits until the graph's
``/clock`` reaches T seconds (at most ``--timeout``), then runs the command.

param-set asks the node for the parameter's declared type (DescribeParameters) and reads
the text as that type, as a user types it: ``50`` for a double is 50.0, ``[1, 2]`` is a
double, integer, bool or string array, ``true``/``false`` a bool. param-get prints the
value alone, in the form param-set reads (``ros2 param get --hide-type``).

Each request is sent again every 0.5 s until answered (contibot_common.service_call: an
answer just after discovery can be lost), except a Trigger other than ``.../pause`` and
``.../resume`` (a reset, a play_next must not be served twice), which is sent once.

Every wait is bounded by ``--timeout``; a command that is not a stream and is still
running after ``GUARD_WAITS`` times that (plus ``GUARD_SLACK_S``), stuck somewhere no
bound covers (in DDS, or in the node's shutdown), prints where it is (every thread's
stack) and exits 1.

Prints the result; exits 1 with the node's reason when refused or not reachable (or a
node, topic or message that is not there in time), 2 on bad arguments (text that is not
of the parameter's type, a topic name that is not one, a window below 1).
"""
from __future__ import annotations

import argparse
import faulthandler
import os
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.signals import SignalHandlerOptions

from .ros_cli_graph import STOP, add_verbs, pause, wait_for_service
from .service_call import RESEND_S, call, trigger_resend

TYPE_WORDS = {1: "a bool", 2: "an integer", 3: "a double", 4: "a string", 5: "a byte array",
              6: "a bool array", 7: "an integer array", 8: "a double array", 9: "a string array"}
_BOOLS = {"true": True, "false": False}
GUARD_WAITS = 6        # no command waits more than this many times (clock, services, calls)
GUARD_SLACK_S = 30.0   # starting Python and rclpy, and shutting down, on a loaded machine


def _unquote(text: str) -> str:
    text = text.strip()
    if len(text) >= 2 and text[0] == text[-1] and text[0] in "'\"":
        return text[1:-1]
    return text


def _scalar(text: str, kind: int):
    """One value of type kind (ParameterType number) from text; ValueError if it is not."""
    text = text.strip()
    if kind == 1:
        return _BOOLS[text.lower()]          # KeyError -> caught by coerce
    if kind == 2:
        return int(text)
    if kind == 3:
        return float(text)                   # "50" -> 50.0; "nan"/"inf" go to the node
    if kind == 4:
        return _unquote(text)
    if kind == 5:
        value = int(text)
        if not 0 <= value <= 255:
            raise ValueError(text)
        return bytes([value])
    raise ValueError(kind)


def coerce(name: str, kind: int, text: str):
    """The text a user typed, as the value of a parameter of type kind (ParameterType).

    Raises ValueError("kp is a double array; 'abc' is not") when it cannot be that type.
    """
    if kind not in TYPE_WORDS:
        raise ValueError(f"{name} has no settable type (type {kind})")
    bad = ValueError(f"{name} is {TYPE_WORDS[kind]}; {text!r} is not")
    try:
        if kind < 5:
            return _scalar(text, kind)
        inner = text.strip()
        if not (inner.startswith("[") and inner.endswith("]")):
            raise ValueError(inner)
        inner = inner[1:-1].strip()
        element = {5: 5, 6: 1, 7: 2, 8: 3, 9: 4}[kind]    # byte, bool, integer, double, string
        return [_scalar(x, element) for x in (inner.split(",") if inner else [])]
    except (ValueError, KeyError, OverflowError):
        raise bad from None


def format_value(value) -> str:
    """A ParameterValue as param-set would read it back."""
    from rclpy.parameter import parameter_value_to_python
    if value.type == 0:
        raise RuntimeError("the parameter is not set")
    v = parameter_value_to_python(value)

    def one(x) -> str:
        if isinstance(x, bool):
            return "true" if x else "false"
        if isinstance(x, bytes):
            return str(x[0])
        return repr(x) if isinstance(x, float) else str(x)
    if isinstance(v, (list, tuple)) or hasattr(v, "tolist"):
        return "[" + ", ".join(one(x) for x in list(v)) + "]"
    return one(v)


def _client(node, srv_type, name: str, timeout: float):
    client = node.create_client(srv_type, name)
    if not wait_for_service(node, client, timeout):
        raise RuntimeError(f"service {name} is not available (is the node running?)")
    return client


def _send(node, client, request, timeout: float, resend: float | None = RESEND_S):
    answer = call(client, request, timeout, lambda s: pause(node, s), resend)
    if answer is None:
        raise RuntimeError(f"{client.srv_name} did not answer within {timeout} s")
    return answer


def _call(node, srv_type, name: str, request, timeout: float):
    return _send(node, _client(node, srv_type, name, timeout), request, timeout)


def _describe(node, args):
    from rcl_interfaces.srv import DescribeParameters
    request = DescribeParameters.Request(names=[args.name])
    found = _call(node, DescribeParameters, f"{args.node}/describe_parameters", request,
                  args.timeout).descriptors
    if not found or found[0].type == 0:
        raise RuntimeError(f"{args.node} has no parameter {args.name}")
    return found[0]


SCHEDULE = ("scheduled_time", "scheduled_controller")   # the controller manager's switch at a time


def _schedule(node, args):
    """``--at-sim-time T param-set MANAGER active_controller X`` on a node that declares
    SCHEDULE: the switch is kept by the manager (scheduled_time T, scheduled_controller X
    in one SetParametersAtomically), so that it lands on the state of time T instead of
    whenever this client hears the clock. None for any other node or parameter."""
    from rcl_interfaces.srv import DescribeParameters, SetParametersAtomically
    from rclpy.parameter import Parameter
    if args.at_sim_time is None or args.name != "active_controller":
        return None
    request = DescribeParameters.Request(names=list(SCHEDULE))
    try:
        found = _call(node, DescribeParameters, f"{args.node}/describe_parameters", request,
                      args.timeout).descriptors
    except RuntimeError:
        return None               # the plain set reports the missing service
    if len(found) != 2 or any(d.type == 0 for d in found):
        return None
    atomic = SetParametersAtomically.Request(parameters=[
        Parameter("scheduled_time", value=float(args.at_sim_time)).to_parameter_msg(),
        Parameter("scheduled_controller", value=_unquote(args.value)).to_parameter_msg()])
    client = _client(node, SetParametersAtomically, f"{args.node}/set_parameters_atomically", args.timeout)

    def send() -> str:
        result = _send(node, client, atomic, args.timeout).result
        if not result.successful:
            raise RuntimeError(f"refused: {result.reason}")
        return (f"Scheduled: {args.node} switches to {_unquote(args.value)} at the first state "
                f"stamped at or after robot time {args.at_sim_time:g} s")
    return send


def param_set(node, args):
    """Resolves the parameter's type and the service first; returns the call itself."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    scheduled = _schedule(node, args)
    if scheduled is not None:
        args.scheduled = True     # the graph keeps the time: no wait for the clock here
        return scheduled
    descriptor = _describe(node, args)
    value = coerce(args.name, descriptor.type, args.value)
    msg = Parameter(args.name, Parameter.Type(descriptor.type), value).to_parameter_msg()
    request = SetParameters.Request(parameters=[msg])
    client = _client(node, SetParameters, f"{args.node}/set_parameters", args.timeout)

    def send() -> str:
        result = _send(node, client, request, args.timeout).results[0]
        if not result.successful:
            raise RuntimeError(f"refused: {result.reason}")
        return f"Set parameter successful: {args.node} {args.name} = {format_value(msg.value)}"
    return send


def param_get(node, args):
    from rcl_interfaces.srv import GetParameters
    request = GetParameters.Request(names=[args.name])
    client = _client(node, GetParameters, f"{args.node}/get_parameters", args.timeout)

    def send() -> str:
        values = _send(node, client, request, args.timeout).values
        if not values or values[0].type == 0:
            raise RuntimeError(f"{args.node} has no parameter {args.name}")
        return format_value(values[0])
    return send


def trigger(node, args):
    from std_srvs.srv import Trigger
    client = _client(node, Trigger, args.service, args.timeout)

    def send() -> str:
        response = _send(node, client, Trigger.Request(), args.timeout, trigger_resend(args.service))
        if not response.success:
            raise RuntimeError(f"{args.service}: {response.message}")
        return f"{args.service}: {response.message}"
    return send


def wait_subscribed(node, args):
    wanted = {}
    for item in args.topics:
        topic, sep, count = item.rpartition("=")
        if not sep or not topic or not count.isdigit():
            raise ValueError(f"expected TOPIC=COUNT, got {item!r}")
        wanted[topic] = int(count)

    def send() -> str:
        deadline = time.monotonic() + args.timeout
        while True:
            short = {t: node.count_subscribers(t) for t, n in wanted.items() if node.count_subscribers(t) < n}
            if not short:
                return "subscribed: " + ", ".join(f"{t} ({n})" for t, n in wanted.items())
            if time.monotonic() > deadline:
                raise RuntimeError(f"after {args.timeout} s still too few subscribers: "
                                   + ", ".join(f"{t} has {have} of {wanted[t]}" for t, have in short.items()))
            pause(None)
    return send


class SimClock:
    """The graph's /clock as this node last heard it. Subscribed at once, before anything
    else, so that a run that starts while the command is still being prepared is heard."""

    def __init__(self, node) -> None:
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        self.node, self.now = node, None
        # best effort: compatible with a reliable or a best-effort /clock publisher
        self.sub = node.create_subscription(Clock, "/clock", self._on_clock,
                                            QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))

    def _on_clock(self, msg) -> None:
        self.now = msg.clock.sec + msg.clock.nanosec * 1e-9

    def wait(self, target: float, timeout: float) -> None:
        """Spin until /clock reaches ``target`` seconds; RuntimeError after ``timeout``."""
        deadline = time.monotonic() + timeout
        while self.now is None or self.now < target:
            if time.monotonic() > deadline:
                seen = "no /clock message" if self.now is None else f"/clock at {self.now:.3f} s"
                raise RuntimeError(f"waited {timeout} s for /clock to reach {target} s: {seen}")
            pause(self.node)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="ros_cli", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--timeout", type=float, default=10.0, help="seconds to wait (default 10)")
    parser.add_argument("--at-sim-time", type=float, metavar="T",
                        help="first wait until /clock reaches T seconds (at most --timeout)")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("param-set", help="set one parameter through SetParameters")
    p.add_argument("node")
    p.add_argument("name")
    p.add_argument("value")
    p.set_defaults(run=param_set)
    g = sub.add_parser("param-get", help="print one parameter's value (GetParameters)")
    g.add_argument("node")
    g.add_argument("name")
    g.set_defaults(run=param_get)
    t = sub.add_parser("trigger", help="call a std_srvs/Trigger service")
    t.add_argument("service")
    t.set_defaults(run=trigger)
    w = sub.add_parser("wait-subscribed", help="wait until each TOPIC has COUNT subscribers")
    w.add_argument("topics", nargs="+", metavar="TOPIC=COUNT")
    w.set_defaults(run=wait_subscribed)
    add_verbs(sub)
    args = parser.parse_args(argv)
    if args.timeout <= 0:
        parser.error("--timeout must be > 0")
    if args.at_sim_time is not None and not (0 <= args.at_sim_time < 1e7):
        parser.error(f"--at-sim-time must be a number of seconds from 0, got {args.at_sim_time}")
    if not getattr(args, "stream", False):
        # The last bound: where a command is stuck past every wait's, on stderr, exit 1.
        faulthandler.dump_traceback_later(GUARD_WAITS * args.timeout + GUARD_SLACK_S, exit=True)
    with STOP:        # Ctrl-C / SIGTERM: a flag the waits check, never an exception in rclpy
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        node = rclpy.create_node(getattr(args, "cli_node", "contibot_ros_cli"))
        return _run(node, args)


def _run(node, args) -> int:
    try:
        clock = SimClock(node) if args.at_sim_time is not None else None
        # Each command checks its arguments and finds its service first, and returns what
        # is left to do, so that --at-sim-time sends it at once when the time comes.
        send = args.run(node, args)
        if clock is not None and not getattr(args, "scheduled", False):
            clock.wait(args.at_sim_time, args.timeout)
            node.destroy_subscription(clock.sub)     # a lockstep /clock floods the answer's wait
        out = send()
        if out is not None:           # None: it printed as it went, or has nothing to list
            print(out, flush=True)    # (before the shutdown, which the guard may cut short)
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0 if getattr(args, "stream", False) else 130    # Ctrl-C is how a stream ends
    except BrokenPipeError:
        # The reader of a stream stopped (`| head`): no more output, no traceback.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0 if getattr(args, "stream", False) else 1
    except RuntimeError as exc:
        print(f"ros_cli: {exc}", file=sys.stderr)
        return 1
    except ValueError as exc:
        print(f"ros_cli: {exc}", file=sys.stderr)
        return 2
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
