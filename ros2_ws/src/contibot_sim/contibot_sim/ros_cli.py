"""Small command-line clients for a running graph (what `ros2 param set` and
`ros2 service call` do, without the ros2 CLI).

    python -m contibot_sim.ros_cli param-set /controller_manager active_controller smc
    python -m contibot_sim.ros_cli trigger /plant/resume
    python -m contibot_sim.ros_cli --timeout 30 wait-subscribed /joint_states=6 /reference=5

Prints the result; exits 1 with the node's reason when refused or not reachable, 2 on
bad arguments.
"""
from __future__ import annotations

import argparse
import sys
import time

import rclpy


def parse(text: str):
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return {"true": True, "false": False}.get(text.lower(), text)


def _call(node, srv_type, name: str, request, timeout: float):
    client = node.create_client(srv_type, name)
    if not client.wait_for_service(timeout_sec=timeout):
        raise RuntimeError(f"service {name} is not available (is the node running?)")
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
    if not future.done():
        raise RuntimeError(f"{name} did not answer within {timeout} s")
    return future.result()


def param_set(node, args) -> str:
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    request = SetParameters.Request(parameters=[Parameter(args.name, value=parse(args.value)).to_parameter_msg()])
    result = _call(node, SetParameters, f"{args.node}/set_parameters", request, args.timeout).results[0]
    if not result.successful:
        raise RuntimeError(f"refused: {result.reason}")
    return f"Set parameter successful: {args.node} {args.name} = {args.value}"


def trigger(node, args) -> str:
    from std_srvs.srv import Trigger
    response = _call(node, Trigger, args.service, Trigger.Request(), args.timeout)
    if not response.success:
        raise RuntimeError(f"{args.service}: {response.message}")
    return f"{args.service}: {response.message}"


def wait_subscribed(node, args) -> str:
    wanted = {}
    for item in args.topics:
        topic, sep, count = item.rpartition("=")
        if not sep or not topic or not count.isdigit():
            raise ValueError(f"expected TOPIC=COUNT, got {item!r}")
        wanted[topic] = int(count)
    deadline = time.monotonic() + args.timeout
    while True:
        short = {t: node.count_subscribers(t) for t, n in wanted.items() if node.count_subscribers(t) < n}
        if not short:
            return "subscribed: " + ", ".join(f"{t} ({n})" for t, n in wanted.items())
        if time.monotonic() > deadline:
            raise RuntimeError(f"after {args.timeout} s still too few subscribers: "
                               + ", ".join(f"{t} has {have} of {wanted[t]}" for t, have in short.items()))
        time.sleep(0.05)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="ros_cli", description=__doc__.splitlines()[0])
    parser.add_argument("--timeout", type=float, default=10.0, help="seconds to wait (default 10)")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("param-set", help="set one parameter through SetParameters")
    p.add_argument("node")
    p.add_argument("name")
    p.add_argument("value")
    p.set_defaults(run=param_set)
    t = sub.add_parser("trigger", help="call a std_srvs/Trigger service")
    t.add_argument("service")
    t.set_defaults(run=trigger)
    w = sub.add_parser("wait-subscribed", help="wait until each TOPIC has COUNT subscribers")
    w.add_argument("topics", nargs="+", metavar="TOPIC=COUNT")
    w.set_defaults(run=wait_subscribed)
    args = parser.parse_args(argv)
    if args.timeout <= 0:
        parser.error("--timeout must be > 0")
    rclpy.init()
    node = rclpy.create_node("contibot_ros_cli")
    try:
        print(args.run(node, args))
        return 0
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
