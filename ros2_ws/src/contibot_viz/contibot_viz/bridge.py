"""What a Foxglove client may do to the graph, done over the graph's own ROS services.

Runs in the WebSocket server's threads (one per client request), never in the executor:
each request is checked (``bridge_protocol``), then calls a ROS service of the manager or
the plant and waits for its answer, bounded by ``call_timeout``. A refusal is one status
line to the clients and a warning in the log; the server goes on serving.

- parameter ``<namespace>/controller_manager.active_controller``: GetParameters /
  SetParameters of the manager (so its own refusals, e.g. a controller that is not
  running, reach the client);
- services ``pause``, ``resume`` (the plant's ``~/pause``, ``~/resume``), ``reset`` (its
  ``reset``) and ``switch_controller`` (``{"controller": "smc"}``), JSON encoded.
"""
from __future__ import annotations

import time
from collections.abc import Callable

from foxglove import Parameter, Service, ServiceSchema, StatusLevel
from foxglove.websocket import ServerListener
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.node import Node
from rclpy.parameter import Parameter as RosParameter
from std_srvs.srv import Trigger

from contibot_common import service_call
from contibot_control.registry import LAW_NAMES

from . import msg_json
from .bridge_protocol import RequestError, check_controller, parse_request

TRIGGERS = {"pause": "plant/pause", "resume": "plant/resume", "reset": "reset"}


class CallError(Exception):
    """A ROS service a client's request needed did not answer."""


class Actions:
    """The client requests, on the graph's ROS services (names relative to ``node``)."""

    def __init__(self, node: Node, timeout: Callable[[], float]) -> None:
        self.node = node
        self.timeout = timeout                # [s], read at each call (a runtime parameter)
        self.param_name = f"{node.get_namespace().rstrip('/')}/controller_manager.active_controller"
        self.active = ""                      # the manager's latched active_controller topic
        self.server = None                    # the WebSocket server, once started
        self._clients = {
            "get": node.create_client(GetParameters, "controller_manager/get_parameters"),
            "set": node.create_client(SetParameters, "controller_manager/set_parameters"),
            **{k: node.create_client(Trigger, name) for k, name in TRIGGERS.items()}}

    def call(self, which: str, request, what: str):
        """A ROS service call, bounded by the timeout; the request is sent again until
        answered (contibot_common.service_call: an answer just after discovery can be lost),
        except a reset, which must not be served twice."""
        client = self._clients[which]
        timeout = self.timeout()
        resend = service_call.trigger_resend(client.srv_name) if which in TRIGGERS else service_call.RESEND_S
        answer = service_call.call(client, request, timeout, time.sleep, resend=resend)
        if answer is None:
            raise CallError(f"{what}: {client.srv_name} did not answer within {timeout} s "
                            "(is the node running?)")
        return answer

    def active_controller(self) -> str:
        """The manager's parameter, asked over ROS (the latched topic's if it does not answer)."""
        try:
            answer = self.call("get", GetParameters.Request(names=["active_controller"]),
                               f"get {self.param_name}")
            if answer.values:
                return answer.values[0].string_value
        except CallError as exc:
            self.refuse(str(exc), StatusLevel.Warning)
        return self.active

    def set_active_controller(self, value) -> str:
        """Set the manager's parameter; "" when it took it, else why not."""
        reason = check_controller(value, LAW_NAMES)
        if reason:
            return reason
        request = SetParameters.Request(
            parameters=[RosParameter("active_controller", value=value).to_parameter_msg()])
        try:
            result = self.call("set", request, f"set {self.param_name}").results[0]
        except CallError as exc:
            return str(exc)
        if not result.successful:
            return f"the controller manager refused {value!r}: {result.reason}"
        self.active = value
        return ""

    def refuse(self, line: str, level: StatusLevel = StatusLevel.Error) -> None:
        self.node.get_logger().warn(f"client request refused: {line}", throttle_duration_sec=1.0)
        if self.server is not None:
            self.server.publish_status(line, level)

    def services(self) -> list[Service]:
        trigger = ServiceSchema("std_srvs/srv/Trigger")
        services = [Service(name, schema=trigger, handler=lambda req, n=name: self._trigger(n, req))
                    for name in TRIGGERS]
        services.append(Service("switch_controller", schema=ServiceSchema("contibot/SwitchController"),
                                handler=self._switch))
        return services

    def _trigger(self, name: str, req) -> bytes:
        try:
            parse_request(name, req.payload, {})
            answer = self.call(name, Trigger.Request(), name)
        except (RequestError, CallError) as exc:
            self.refuse(str(exc))
            raise
        return msg_json.dumps({"success": answer.success, "message": answer.message})

    def _switch(self, req) -> bytes:
        try:
            controller = parse_request("switch_controller", req.payload, {"controller": str})["controller"]
            reason = self.set_active_controller(controller)
        except RequestError as exc:
            reason = str(exc)
        if reason:
            self.refuse(reason)
            raise RequestError(reason)
        return msg_json.dumps({"success": True, "message": f"active controller: {controller}"})


class Listener(ServerListener):
    """The server's callbacks: parameters, and new subscribers (``on_subscribed(channel id)``)."""

    def __init__(self, actions: Actions, on_subscribed: Callable[[int], None]) -> None:
        self.actions = actions
        self.on_subscribed = on_subscribed

    def on_subscribe(self, client, channel) -> None:
        self.on_subscribed(channel.id)

    def on_get_parameters(self, client, param_names: list[str], request_id: str | None = None) -> list:
        name = self.actions.param_name
        if param_names and name not in param_names:
            return []
        return [Parameter(name, value=self.actions.active_controller())]

    def on_set_parameters(self, client, parameters: list, request_id: str | None = None) -> list:
        name = self.actions.param_name
        out = []
        for p in parameters:
            if p.name != name:
                self.actions.refuse(f"client {client.id}: unknown parameter {p.name!r}; "
                                    f"the one that can be set is {name!r}")
                continue
            reason = self.actions.set_active_controller(p.get_value())
            if reason:
                self.actions.refuse(f"client {client.id}: {reason}")
                out.append(Parameter(name, value=self.actions.active_controller()))
            else:
                out.append(p)
        return out
