# Copyright 2026 The shimmy_ros authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
The Foxglove bridge's panels: the Parameters panel and the Service Call panel (rclpy).

:class:`PanelParameters` lists and sets the loop nodes' parameters through their ROS
parameter services (so their validation applies: a refusal comes back as a status message
with the node's reason) and follows ``/parameter_events``; :class:`ServiceOffer` offers ROS
services (``/plant/reset``) to the Service Call panel. The values cross between the two
worlds by :func:`to_foxglove` and :func:`from_foxglove`. Used by
:class:`shimmy_ros.nodes.foxglove_bridge.FoxgloveBridge`.
"""
from __future__ import annotations

import threading

from foxglove import Schema
from foxglove.websocket import MessageSchema, Service, ServiceSchema, StatusLevel
from foxglove.websocket import Parameter as FxParameter
from foxglove.websocket import ParameterType as FxType
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.serialization import deserialize_message, serialize_message
from shimmy_ros.nodes.topics import import_message_type, type_name_of
from shimmy_ros.wire.msgdefs import DefinitionNotFound, service_texts

#: how long a Foxglove request waits for a ROS parameter or service answer [s]
ROS_CALL_TIMEOUT_S = 3.0
#: the server's time is sent at most this often [s of wall time]
TIME_PERIOD_S = 0.02


#: how long a Foxglove request waits for a ROS parameter or service answer [s]
ROS_CALL_TIMEOUT_S = 3.0


def node_in_namespace(node: Node, name: str) -> str:
    """Return the full name of the node ``name`` (relative: in ``node``'s namespace)."""
    ns = node.get_namespace().rstrip('/')
    return name if name.startswith('/') else f'{ns}/{name}'


def wait_future(future, timeout: float = ROS_CALL_TIMEOUT_S):
    """
    Wait, in a server thread, for a future the executor completes; its result.

    TimeoutError if no answer came in ``timeout`` seconds.
    """
    done = threading.Event()
    future.add_done_callback(lambda _f: done.set())
    if not done.wait(timeout):
        future.cancel()
        raise TimeoutError(f'no answer in {timeout:g} s')
    return future.result()


def to_foxglove(name: str, value) -> FxParameter:
    """Make a Foxglove parameter of a ROS parameter value (Python), keeping floats float."""
    if isinstance(value, float):
        return FxParameter(name, value=value, type=FxType.Float64)
    if isinstance(value, (list, tuple)) and value and all(isinstance(v, float) for v in value):
        return FxParameter(name, value=list(value), type=FxType.Float64Array)
    if isinstance(value, tuple):
        value = list(value)
    return FxParameter(name, value=value)


def from_foxglove(param: FxParameter):
    """Return the Python value of a Foxglove parameter for rclpy; ValueError if ROS has none."""
    value = param.get_value()
    if value is None:
        raise ValueError('no value (ROS parameters cannot be unset from here)')
    if isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, bytes):
        return list(value)
    if isinstance(value, list):
        kinds = {type(v) for v in value}
        if kinds == {int, float}:
            return [float(v) for v in value]
        if len(kinds) > 1:
            raise ValueError('an array must hold one type')
        if not kinds <= {bool, int, float, str}:
            raise ValueError('an array of arrays or objects is not a ROS parameter type')
        return value
    raise ValueError(f'a {type(value).__name__} is not a ROS parameter type')


class ServiceOffer:
    """ROS services for the Service Call panel, offered once they appear in the graph."""

    def __init__(self, node: Node, service_names):
        self.node = node
        self.server = None                   #: set once the server runs
        self.wanted = [node.resolve_service_name(s) for s in service_names]
        self.offered = set()

    def offer_new(self) -> None:
        """Offer each wanted service that the graph now has (a type we cannot load: skipped)."""
        if self.server is None:
            return
        types = dict(self.node.get_service_names_and_types())
        for name in [s for s in self.wanted if s not in self.offered and s in types]:
            self.offered.add(name)
            try:
                self.server.add_services([self._service(name, types[name][0])])
            except (ImportError, AttributeError, ValueError, DefinitionNotFound, OSError) as exc:
                self.node.get_logger().warning(f'cannot offer {name}: {exc}')
                continue
            self.node.get_logger().info(f'offering service {name} ({types[name][0]})')

    def _service(self, name: str, type_name: str) -> Service:
        srv_type = import_message_type(type_name)
        request_text, response_text = service_texts(type_name)

        def schema(text, part):
            return MessageSchema(encoding='cdr', schema=Schema(
                name=f'{type_name}_{part}', encoding='ros2msg', data=text.encode()))
        return Service(name, schema=ServiceSchema(
            type_name, request=schema(request_text, 'Request'),
            response=schema(response_text, 'Response')),
            handler=ServiceCall(self.node, self.node.create_client(srv_type, name), srv_type,
                                name))


class ServiceCall:
    """A Foxglove service call (CDR in, CDR out) answered by a ROS service."""

    def __init__(self, node: Node, client, srv_type, name: str):
        self.node, self.client, self.srv_type, self.name = node, client, srv_type, name

    def __call__(self, request) -> bytes:
        """Answer one call (in a server thread); raise to refuse: the client gets the message."""
        try:
            payload = bytes(request.payload)
            ros_request = deserialize_message(payload, self.srv_type.Request) if payload \
                else self.srv_type.Request()
        except Exception as exc:  # noqa: BLE001 - any undecodable payload is refused
            self.node.get_logger().warning(f'{self.name}: bad request from Foxglove: {exc}')
            raise ValueError(f'{self.name}: the request is not a CDR '
                             f'{type_name_of(self.srv_type)} request: {exc}') from None
        if not self.client.service_is_ready():
            raise RuntimeError(f'{self.name} is not available')
        response = wait_future(self.client.call_async(ros_request))
        return serialize_message(response)


class PanelParameters:
    """
    The Parameters panel: the parameters of the target nodes, through their ROS services.

    Named as foxglove_bridge names them: the node's full name, a dot, the parameter
    (``/plant.k``). Setting goes through the node's own service, so its validation applies.
    """

    def __init__(self, node: Node, node_names):
        self.node = node
        self.server = None                   #: set once the server runs
        self.targets = {}                    #: full node name -> AsyncParameterClient
        for name in node_names:
            full = node_in_namespace(node, name)
            self.targets[full] = AsyncParameterClient(node, full)

    def _split(self, full_names) -> dict:
        """'/plant.k' names -> {full node name: [parameter names]}; other nodes left out."""
        out: dict = {}
        for full in full_names:
            node, dot, param = full.partition('.')
            if dot and node in self.targets:
                out.setdefault(node, []).append(param)
        return out

    def get(self, full_names) -> list:
        """
        Foxglove parameters of the target nodes: all of them if ``full_names`` is empty.

        (server thread) A node that does not answer is left out, with a warning.
        """
        wanted = self._split(full_names) if full_names else {n: [] for n in self.targets}
        out = []
        for node, params in wanted.items():
            client = self.targets[node]
            try:
                if not client.services_are_ready():
                    continue
                if not params:
                    params = list(wait_future(client.list_parameters()).result.names)
                values = wait_future(client.get_parameters(params)).values
            except TimeoutError as exc:
                self.node.get_logger().warning(f'parameters of {node}: {exc}')
                continue
            for name, value in zip(params, values):
                if value.type == 0:   # PARAMETER_NOT_SET: no such parameter
                    continue
                out.append(to_foxglove(f'{node}.{name}', parameter_value_to_python(value)))
        return out

    def set(self, params) -> list:  # noqa: A003 - the panel's verb
        """
        Set Foxglove parameters through the nodes' services; the values now in force.

        (server thread) Each refusal is logged and sent to the clients as an error status
        with the node's reason.
        """
        by_node, refusals = self._ros_parameters(params)
        for node, ros_params in by_node.items():
            try:
                results = wait_future(self.targets[node].set_parameters(ros_params)).results
            except TimeoutError as exc:
                refusals.append(f'{node}: {exc}')
                continue
            for param, result in zip(ros_params, results):
                if not result.successful:
                    refusals.append(f'{node}.{param.name}: {result.reason}')
        for text in refusals:
            self.node.get_logger().warning(f'refused from Foxglove: {text}')
            self.server.publish_status(f'Setting parameter failed: {text}', StatusLevel.Error)
        return self.get([p.name for p in params])

    def _ros_parameters(self, params) -> tuple:
        """({node: [rclpy Parameter]}, [refusals]) of Foxglove parameters to set."""
        by_node: dict = {}
        refusals = []
        for p in params:
            node, dot, name = p.name.partition('.')
            if not dot or node not in self.targets:
                refusals.append(f'{p.name}: no such node (parameters here belong to '
                                f'{", ".join(self.targets)})')
                continue
            try:
                by_node.setdefault(node, []).append(Parameter(name, value=from_foxglove(p)))
            except (ValueError, TypeError) as exc:
                refusals.append(f'{p.name}: {exc}')
        return by_node, refusals

    def on_event(self, msg) -> None:
        """Pass a /parameter_events message on: changes made elsewhere reach the panel."""
        if msg.node not in self.targets or self.server is None:
            return
        changed = [to_foxglove(f'{msg.node}.{p.name}', parameter_value_to_python(p.value))
                   for p in list(msg.new_parameters) + list(msg.changed_parameters)]
        if changed:
            self.server.publish_parameter_values(changed)
