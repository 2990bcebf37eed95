"""Set one parameter of a running node, like `ros2 param set NODE NAME VALUE`.

    python -m contibot_sim.param_cli /controller_manager active_controller smc
Prints the result; exits 1 with the node's reason when the value is refused.
"""
from __future__ import annotations

import sys

import rclpy
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter


def parse(text: str):
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return {"true": True, "false": False}.get(text.lower(), text)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 3:
        print("usage: param_cli NODE NAME VALUE", file=sys.stderr)
        return 2
    node_name, name, value = argv
    rclpy.init()
    node = rclpy.create_node("contibot_param_cli")
    try:
        client = node.create_client(SetParameters, f"{node_name}/set_parameters")
        if not client.wait_for_service(timeout_sec=5.0):
            print(f"param_cli: node {node_name} is not running (no {node_name}/set_parameters)",
                  file=sys.stderr)
            return 1
        request = SetParameters.Request(parameters=[Parameter(name, value=parse(value)).to_parameter_msg()])
        future = client.call_async(request)
        rclpy.spin_until_future_complete(node, future, timeout_sec=5.0)
        if not future.done():
            print(f"param_cli: {node_name} did not answer", file=sys.stderr)
            return 1
        result = future.result().results[0]
        if not result.successful:
            print(f"param_cli: refused: {result.reason}", file=sys.stderr)
            return 1
        print(f"Set parameter successful: {node_name} {name} = {value}")
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
