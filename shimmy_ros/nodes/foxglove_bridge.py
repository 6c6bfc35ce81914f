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
Foxglove bridge node: the rig live in Foxglove, with no ROS install on the viewing side.

``shimmy foxglove``, ``ros2 run shimmy_ros foxglove`` or ``shimmy rig --ros-args -p
foxglove:=true``. A Foxglove WebSocket server (the Foxglove SDK's, in-process) with:

- one channel per topic: the exact CDR bytes as they arrived (taken raw by a capture thread,
  as the recorder takes them), with the ``ros2msg`` schema the recorder embeds; no
  re-encoding. A topic is subscribed in ROS only while a Foxglove client watches it (as
  foxglove_bridge does: each reader costs the publisher), ``joint_states`` always;
- the Parameters capability: ``/plant.k``, ``/controller.lambda``... (the node's full name, a
  dot, the parameter, as foxglove_bridge names them), read and set through the nodes' ROS
  parameter services, so their validation applies; a refusal comes back as a status
  message with the node's reason and the panel keeps the value in force. Changes made
  elsewhere (``ros2 param set``) reach the panel from ``/parameter_events``;
- the Services capability: ``/plant/reset`` (``services``) for the Service Call panel;
- the Time capability: the server's time is the rig's simulated time (the stamp of the
  last ``joint_states``), and every message is logged at that time, so plots line up
  with the recording (in lockstep too, where stamps count from 0).

The server's own per-client backlog drops the oldest data for a client that does not read;
the rig and the other clients go on. Malformed client input is refused by the server
(logged), and parameter or service requests that fail here are refused with the reason.
"""
from __future__ import annotations

import sys
import threading
import time

import foxglove
from foxglove import Channel, Schema
from foxglove.websocket import Capability, MessageSchema
from foxglove.websocket import Parameter as FxParameter
from foxglove.websocket import ParameterType as FxType
from foxglove.websocket import Service, ServiceSchema, StatusLevel
from rcl_interfaces.msg import ParameterEvent
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.serialization import deserialize_message, serialize_message
from shimmy_ros.nodes.capture import Capture
from shimmy_ros.nodes.qos import RECORD_QOS_RELIABLE
from shimmy_ros.nodes.ros_params import declare_from_table
from shimmy_ros.nodes.topics import discover, import_message_type, resolve, type_name_of
from shimmy_ros.nodes.wire import header_stamp_ns
from shimmy_ros.recording.msgdefs import DefinitionNotFound, full_text, service_texts

#: how long a Foxglove request waits for a ROS parameter or service answer [s]
ROS_CALL_TIMEOUT_S = 3.0
#: the server's time is sent at most this often [s of wall time]
TIME_PERIOD_S = 0.02
LOOPBACK = ('127.0.0.1', 'localhost', '::1')
#: types whose messages start with a std_msgs/Header (their stamp is simulated time)
STAMPED = {'sensor_msgs/msg/JointState', 'diagnostic_msgs/msg/DiagnosticArray'}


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


class _Forwarded:
    """One forwarded topic: its Foxglove channel, ROS subscription and rate limit."""

    def __init__(self, topic: str, msg_type, qos, channel: Channel, stamped: bool):
        self.topic, self.msg_type, self.qos = topic, msg_type, qos
        self.channel = channel
        self.stamped = stamped
        self.next_time = 0.0  #: wall time [s] before which max_rate_hz drops the next one
        self.clients = set()  #: ids of the Foxglove clients subscribed
        self.sub = None       #: the raw ROS subscription, while someone watches
        self.count = 0        #: messages logged to the server
        self.dropped = 0      #: messages left out by max_rate_hz


class FoxgloveBridge(Node):
    def __init__(self, node_name: str = 'foxglove', **kwargs):
        super().__init__(node_name, **kwargs)
        # the values in force, max_rate_hz live (post-set: after validation)
        self.values = v = declare_from_table(self, 'foxglove', lambda c: self.values.update(c))
        self.sim_time_ns = 0                 #: the rig's simulated time [ns]
        self._state_source_ns = None         #: publication time of that state [ns]
        self._step_ns = 0                    #: the plant's step, from its stamps [ns]
        self._last_time_sent = 0.0
        self.forwarded: dict[str, _Forwarded] = {}
        self.by_channel: dict[int, _Forwarded] = {}
        self._lock = threading.Lock()
        self.time_topic = self.resolve_topic_name('joint_states')
        self.fx_context = foxglove.Context()    # a server of its own (two bridges, one process)
        self._targets = {}                   #: full node name -> AsyncParameterClient
        ns = self.get_namespace().rstrip('/')
        for name in v['nodes']:
            full = name if name.startswith('/') else f'{ns}/{name}'
            self._targets[full] = AsyncParameterClient(self, full)
        self._service_names = [self.resolve_service_name(s) for s in v['services']]
        self._services_offered = set()
        host, port = v['host'], v['port']
        if host not in LOOPBACK:
            self.get_logger().warning(
                f'serving on {host}: other machines can watch the rig and set its parameters')
        try:
            self.server = foxglove.start_server(
                name=f'shimmy_ros {self.get_fully_qualified_name()}', host=host, port=port,
                capabilities=[Capability.Parameters, Capability.Services, Capability.Time],
                server_listener=_Listener(self), supported_encodings=['cdr'],
                context=self.fx_context)
        except RuntimeError as exc:   # address in use, bad host: exit 2 with the reason
            raise SystemExit(f'shimmy foxglove: cannot serve on {host}:{port}: {exc}') from None
        self.port = self.server.port
        self.capture = Capture(self, self._on_message, name='foxglove capture', ordered=True)
        ready, self.pending = resolve(self, v['topics'])
        for topic, msg_type, qos in ready:
            self._forward(topic, msg_type, qos)
        self.create_subscription(ParameterEvent, '/parameter_events', self._on_parameter_event,
                                 RECORD_QOS_RELIABLE)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.5, self._on_discovery_timer, clock=steady)
        self.get_logger().info(
            f'Foxglove WebSocket on ws://{host}:{self.port} (protocol foxglove.sdk.v1): '
            f'{len(v["topics"])} topics, parameters of {", ".join(self._targets)}')

    # ------------------------------------------------------------------ topics
    def _forward(self, topic: str, msg_type, qos) -> None:
        """
        Advertise ``topic`` to Foxglove; subscribe in ROS once a client watches it.

        ``joint_states`` is always subscribed: its stamps are the server's time.
        """
        type_name = type_name_of(msg_type)
        try:
            schema = Schema(name=type_name, encoding='ros2msg', data=full_text(type_name).encode())
        except (DefinitionNotFound, OSError) as exc:
            self.get_logger().warning(f'cannot forward {topic}: {exc}')
            return
        channel = Channel(topic, message_encoding='cdr', schema=schema, context=self.fx_context)
        fwd = _Forwarded(topic, msg_type, qos, channel, type_name in STAMPED)
        with self._lock:
            self.forwarded[topic] = fwd
            self.by_channel[channel.id()] = fwd
        if topic == self.time_topic:
            fwd.sub = self.capture.subscribe(topic, msg_type, qos)

    def watch(self, channel_id: int, client_id: int, watching: bool) -> None:
        """(server thread) A client subscribed to (or left) a channel: ROS follows."""
        with self._lock:
            fwd = self.by_channel.get(channel_id)
            if fwd is None:
                return
            (fwd.clients.add if watching else fwd.clients.discard)(client_id)
            if fwd.topic == self.time_topic:
                return
            if fwd.clients and fwd.sub is None:
                fwd.sub = self.capture.subscribe(fwd.topic, fwd.msg_type, fwd.qos)
            elif not fwd.clients and fwd.sub is not None:
                self.capture.unsubscribe(fwd.sub)
                fwd.sub = None

    def _on_message(self, topic: str, data: bytes, info: dict) -> None:
        """(capture thread) log one message at the rig's simulated time."""
        fwd = self.forwarded.get(topic)
        if fwd is None:
            return
        if fwd.stamped:
            try:
                stamp = header_stamp_ns(data)
            except ValueError:
                stamp = None
            if stamp is not None and topic == self.time_topic:
                if 0 < stamp - self.sim_time_ns < 1_000_000_000:
                    self._step_ns = stamp - self.sim_time_ns
                self.sim_time_ns = stamp
                self._state_source_ns = info['source_timestamp']
            log_time = stamp if stamp is not None else self.sim_time_ns
        else:
            log_time = self._unstamped_time(info['source_timestamp'])
        now = time.monotonic()
        if now - self._last_time_sent >= TIME_PERIOD_S and self.sim_time_ns:
            self._last_time_sent = now
            self.server.broadcast_time(self.sim_time_ns)
        if not fwd.channel.has_sinks():
            return
        rate = self.values['max_rate_hz']
        if rate > 0:
            if now < fwd.next_time:
                fwd.dropped += 1
                return
            fwd.next_time = max(fwd.next_time + 1.0 / rate, now)
        fwd.channel.log(data, log_time=log_time)
        fwd.count += 1

    def _unstamped_time(self, source_ns: int) -> int:
        """
        Return the simulated time of the step a message without a stamp belongs to [ns].

        Messages come in publication order (the capture sorts each batch by source time). The
        plant sends ``fork_rate`` just before the state of its step and the readouts just
        after it, each step one step of wall time after the last in real time: a message
        published more than half a step after the last state is the next step's.
        """
        if self._state_source_ns is None or not self._step_ns:
            return self.sim_time_ns
        ahead = (source_ns - self._state_source_ns) * 2 > self._step_ns
        return self.sim_time_ns + (self._step_ns if ahead else 0)

    def _on_discovery_timer(self) -> None:
        for topic, msg_type, qos in discover(self, self.pending, 'forward'):
            self._forward(topic, msg_type, qos)
        self._offer_services()

    # ------------------------------------------------------------------ services
    def _offer_services(self) -> None:
        wanted = [s for s in self._service_names if s not in self._services_offered]
        if not wanted:
            return
        types = dict(self.get_service_names_and_types())
        for name in wanted:
            if name not in types:
                continue
            type_name = types[name][0]
            try:
                srv_type = import_message_type(type_name)
                request_text, response_text = service_texts(type_name)
            except (ImportError, AttributeError, ValueError, DefinitionNotFound, OSError) as exc:
                self.get_logger().warning(f'cannot offer {name}: {exc}')
                self._services_offered.add(name)
                continue
            client = self.create_client(srv_type, name)

            def schema(text, part):
                return MessageSchema(encoding='cdr', schema=Schema(
                    name=f'{type_name}_{part}', encoding='ros2msg', data=text.encode()))
            service = Service(name, schema=ServiceSchema(
                type_name, request=schema(request_text, 'Request'),
                response=schema(response_text, 'Response')),
                handler=_ServiceCall(self, client, srv_type, name))
            self.server.add_services([service])
            self._services_offered.add(name)
            self.get_logger().info(f'offering service {name} ({type_name})')

    # ------------------------------------------------------------------ parameters
    def _split(self, names) -> dict:
        """'/plant.k' names -> {full node name: [parameter names]}; other nodes left out."""
        out: dict = {}
        for full in names:
            node, dot, param = full.partition('.')
            if dot and node in self._targets:
                out.setdefault(node, []).append(param)
        return out

    def panel_parameters(self, names) -> list:
        """
        Foxglove parameters of the target nodes: all of them if ``names`` is empty.

        (server thread) A node that does not answer is left out, with a warning.
        """
        wanted = self._split(names) if names else {n: [] for n in self._targets}
        out = []
        for node, params in wanted.items():
            client = self._targets[node]
            try:
                if not client.services_are_ready():
                    continue
                if not params:
                    params = list(wait_future(client.list_parameters()).result.names)
                values = wait_future(client.get_parameters(params)).values
            except TimeoutError as exc:
                self.get_logger().warning(f'parameters of {node}: {exc}')
                continue
            for name, value in zip(params, values):
                if value.type == 0:   # PARAMETER_NOT_SET: no such parameter
                    continue
                out.append(to_foxglove(f'{node}.{name}', parameter_value_to_python(value)))
        return out

    def set_panel_parameters(self, params) -> list:
        """
        Set Foxglove parameters through the nodes' services; the values now in force.

        (server thread) Each refusal is logged and sent to the clients as an error status
        with the node's reason.
        """
        by_node: dict = {}
        refusals = []
        for p in params:
            node, dot, name = p.name.partition('.')
            if not dot or node not in self._targets:
                refusals.append(f'{p.name}: no such node (parameters here belong to '
                                f'{", ".join(self._targets)})')
                continue
            try:
                by_node.setdefault(node, []).append(Parameter(name, value=from_foxglove(p)))
            except (ValueError, TypeError) as exc:
                refusals.append(f'{p.name}: {exc}')
        for node, ros_params in by_node.items():
            try:
                results = wait_future(self._targets[node].set_parameters(ros_params)).results
            except TimeoutError as exc:
                refusals.append(f'{node}: {exc}')
                continue
            for param, result in zip(ros_params, results):
                if not result.successful:
                    refusals.append(f'{node}.{param.name}: {result.reason}')
        for text in refusals:
            self.get_logger().warning(f'refused from Foxglove: {text}')
            self.server.publish_status(f'Setting parameter failed: {text}', StatusLevel.Error)
        return self.panel_parameters([p.name for p in params])

    def _on_parameter_event(self, msg: ParameterEvent) -> None:
        if msg.node not in self._targets:
            return
        changed = [to_foxglove(f'{msg.node}.{p.name}', parameter_value_to_python(p.value))
                   for p in list(msg.new_parameters) + list(msg.changed_parameters)]
        if changed:
            self.server.publish_parameter_values(changed)

    # ------------------------------------------------------------------ closing
    def summary(self) -> str:
        parts = [f'{t} {f.count}' + (f' ({f.dropped} over max_rate_hz)' if f.dropped else '')
                 for t, f in self.forwarded.items() if f.count or f.dropped]
        return 'foxglove: forwarded ' + (', '.join(parts) or 'nothing')

    def close(self) -> None:
        self.capture.stop()
        self.server.stop()

    def destroy_node(self):
        self.close()
        return super().destroy_node()


class _Listener:
    """The server's callbacks (foxglove.websocket.ServerListener), run in its threads."""

    def __init__(self, bridge: FoxgloveBridge):
        self.bridge = bridge

    def on_get_parameters(self, client, param_names, request_id=None):
        return self.bridge.panel_parameters(param_names)

    def on_set_parameters(self, client, parameters, request_id=None):
        return self.bridge.set_panel_parameters(parameters)

    def on_parameters_subscribe(self, param_names):
        return None

    def on_parameters_unsubscribe(self, param_names):
        return None

    def on_subscribe(self, client, channel):
        self.bridge.watch(channel.id, client.id, True)

    def on_unsubscribe(self, client, channel):
        self.bridge.watch(channel.id, client.id, False)


class _ServiceCall:
    """A Foxglove service call (CDR in, CDR out) answered by a ROS service."""

    def __init__(self, bridge: FoxgloveBridge, client, srv_type, name: str):
        self.bridge, self.client, self.srv_type, self.name = bridge, client, srv_type, name

    def __call__(self, request) -> bytes:
        """Answer one call (in a server thread); raise to refuse: the client gets the message."""
        try:
            payload = bytes(request.payload)
            ros_request = deserialize_message(payload, self.srv_type.Request) if payload \
                else self.srv_type.Request()
        except Exception as exc:  # noqa: BLE001 - any undecodable payload is refused
            self.bridge.get_logger().warning(f'{self.name}: bad request from Foxglove: {exc}')
            raise ValueError(f'{self.name}: the request is not a CDR '
                             f'{type_name_of(self.srv_type)} request: {exc}') from None
        if not self.client.service_is_ready():
            raise RuntimeError(f'{self.name} is not available')
        response = wait_future(self.client.call_async(ros_request))
        return serialize_message(response)


def main(args=None) -> int:
    from shimmy_ros.nodes.spin import run_nodes
    nodes = []

    def make():
        nodes.append(FoxgloveBridge())
        return nodes

    def on_exit(_nodes) -> int:
        if nodes:
            print(nodes[0].summary(), file=sys.stderr, flush=True)
        return 0

    return run_nodes(make, args, on_exit=on_exit)


if __name__ == '__main__':
    sys.exit(main())
