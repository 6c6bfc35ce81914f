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
  with the recording (in lockstep too, where stamps count from 0);
- the 3D panel (:mod:`shimmy_ros.views.foxglove_scene`): ``/tf`` (the joints' transforms
  from every ``joint_states``), ``/shimmy/scene`` (the side-force arrow and the contact
  point's trace) and the URDF on ``/robot_description`` (latched: each new client gets it).

The server's own per-client backlog drops the oldest data for a client that does not read;
the rig and the other clients go on. Malformed client input is refused by the server
(logged), and parameter or service requests that fail here are refused with the reason.

The node keeps its four jobs apart: :class:`TopicForwarder` (channels and their ROS
subscriptions), :class:`SimClock` (the rig's simulated time), :class:`ServiceOffer` (the
Service Call panel) and :class:`PanelParameters` (the Parameters panel); :class:`Listener`
(the SDK's ``ServerListener``) hands the server's callbacks to them.
"""
from __future__ import annotations

import sys
import threading
import time
from typing import Optional

import foxglove
from foxglove import Channel, Schema
from foxglove.websocket import Capability, ServerListener
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from rclpy.qos import DurabilityPolicy
from shimmy_ros import names
from shimmy_ros.nodes.capture import Capture
from shimmy_ros.nodes.descriptors import declare_from_table
from shimmy_ros.nodes.foxglove_panels import node_in_namespace, PanelParameters, ServiceOffer
from shimmy_ros.nodes.qos import RECORDING_QOS
from shimmy_ros.nodes.topics import discover, import_message_type, resolve, type_name_of
from shimmy_ros.views.foxglove_scene import GEOMETRY, log_soon, SceneChannels
from shimmy_ros.wire.cdr import header_stamp_ns
from shimmy_ros.wire.msgdefs import DefinitionNotFound, full_text, starts_with_header

#: how long a Foxglove request waits for a ROS parameter or service answer [s]
ROS_CALL_TIMEOUT_S = 3.0
#: the server's time is sent at most this often [s of wall time]
TIME_PERIOD_S = 0.02


#: the server's time is sent at most this often [s of wall time]
TIME_PERIOD_S = 0.02


class SimClock:
    """
    The rig's simulated time [ns], from the stamps of its joint states.

    Every forwarded message is logged at it (a stamped one at its own stamp), and the server's
    time follows it, so Foxglove's plots line up with a recording, in lockstep too.
    """

    def __init__(self):
        self.sim_time_ns = 0                 #: the stamp of the last joint state [ns]
        self._state_source_ns = None         #: publication time of that state [ns]
        self._step_ns = 0                    #: the plant's step, from its stamps [ns]
        self._last_time_sent = 0.0

    def on_state(self, stamp_ns: int, source_ns: int) -> None:
        """Take a joint state published at ``source_ns``, stamped ``stamp_ns``."""
        if 0 < stamp_ns - self.sim_time_ns < 1_000_000_000:
            self._step_ns = stamp_ns - self.sim_time_ns
        self.sim_time_ns = stamp_ns
        self._state_source_ns = source_ns

    def unstamped_time(self, source_ns: int) -> int:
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

    def broadcast(self, server, now: float) -> None:
        """Send the server's time, at most every TIME_PERIOD_S of wall time."""
        if now - self._last_time_sent >= TIME_PERIOD_S and self.sim_time_ns:
            self._last_time_sent = now
            server.broadcast_time(self.sim_time_ns)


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
        #: transient local (robot_description): the last message, for each new client
        self.latched = qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
        self.last = None


class TopicForwarder:
    """
    ROS topics as Foxglove channels: the exact CDR bytes, with the recorder's schemas.

    A topic is subscribed in ROS (raw, by the capture thread) only while a client watches its
    channel; the time topic always, for the clock.
    """

    def __init__(self, node: Node, clock: SimClock, context, values: dict):
        self.node, self.clock, self.context, self.values = node, clock, context, values
        self.server = None                   #: set by start(), once the server runs
        self.capture = None                  #: likewise: nothing is taken before there is a server
        self.time_topic = node.resolve_topic_name(names.JOINT_STATES.name)
        self.tyre_topic = node.resolve_topic_name(names.TYRE_FORCE.name)
        #: the 3D part (FoxgloveBridge sets it): fed the states and the side force
        self.scene: Optional[SceneChannels] = None
        self.forwarded: dict[str, _Forwarded] = {}
        self.by_channel: dict[int, _Forwarded] = {}
        self._lock = threading.Lock()

    def start(self, server) -> None:
        """Serve ``server``: the capture thread that takes the ROS messages starts here."""
        self.server = server
        self.capture = Capture(self.node, self.on_message, name='foxglove capture',
                               ordered=True)

    def stop(self) -> None:
        if self.capture is not None:
            self.capture.stop()

    def forward(self, topic: str, msg_type, qos) -> None:
        """Advertise ``topic`` to Foxglove; subscribe in ROS once a client watches it."""
        type_name = type_name_of(msg_type)
        try:
            schema = Schema(name=type_name, encoding='ros2msg', data=full_text(type_name).encode())
        except (DefinitionNotFound, OSError) as exc:
            self.node.get_logger().warning(f'cannot forward {topic}: {exc}')
            return
        channel = Channel(topic, message_encoding='cdr', schema=schema, context=self.context)
        fwd = _Forwarded(topic, msg_type, qos, channel, starts_with_header(type_name))
        with self._lock:
            self.forwarded[topic] = fwd
            self.by_channel[channel.id()] = fwd
        if topic == self.time_topic:
            fwd.sub = self.capture.subscribe(topic, msg_type, qos)

    def hold(self, topic: str, holder: str, on: bool) -> None:
        """Take ``topic`` in ROS for ``holder`` (a part of the bridge), as a client would."""
        with self._lock:
            fwd = self.forwarded.get(topic)
        if fwd is not None:
            self._follow(fwd, holder, on)

    def watch(self, channel_id: int, client_id: int, watching: bool) -> None:
        """(server thread) A client subscribed to (or left) a channel: ROS follows."""
        if self.scene is not None and self.scene.watch(channel_id, client_id, watching):
            return
        with self._lock:
            fwd = self.by_channel.get(channel_id)
        if fwd is not None:
            self._follow(fwd, client_id, watching)

    def _follow(self, fwd: _Forwarded, who, watching: bool) -> None:
        with self._lock:
            new = watching and who not in fwd.clients
            (fwd.clients.add if watching else fwd.clients.discard)(who)
            if new and fwd.last is not None:   # latched: a new client gets the last one
                log_soon(fwd.channel, *fwd.last)
            if fwd.topic == self.time_topic:
                return
            if fwd.clients and fwd.sub is None:
                fwd.sub = self.capture.subscribe(fwd.topic, fwd.msg_type, fwd.qos)
            elif not fwd.clients and fwd.sub is not None:
                self.capture.unsubscribe(fwd.sub)
                fwd.sub = None

    def on_message(self, topic: str, data: bytes, info: dict) -> None:
        """(capture thread) Log one message at the rig's simulated time."""
        fwd = self.forwarded.get(topic)
        if fwd is None:
            return
        log_time = self._log_time(fwd, data, info['source_timestamp'])
        now = time.monotonic()
        self.clock.broadcast(self.server, now)
        if self.scene is not None:
            if topic == self.time_topic:
                self.scene.on_state(log_time, data)
            elif topic == self.tyre_topic:
                self.scene.on_tyre_force(data)
        if not fwd.channel.has_sinks() or self._over_rate(fwd, now):
            return
        fwd.channel.log(data, log_time=log_time)
        fwd.count += 1
        if fwd.latched:
            fwd.last = (data, log_time)

    def _log_time(self, fwd: _Forwarded, data: bytes, source_ns: int) -> int:
        """Return a message's own stamp (the time topic's moves the clock), else its step's."""
        if not fwd.stamped:
            return self.clock.unstamped_time(source_ns)
        try:
            stamp = header_stamp_ns(data)
        except ValueError:
            return self.clock.sim_time_ns
        if fwd.topic == self.time_topic:
            self.clock.on_state(stamp, source_ns)
        return stamp

    def _over_rate(self, fwd: _Forwarded, now: float) -> bool:
        """Say if max_rate_hz leaves this message out (counted)."""
        rate = self.values['max_rate_hz']
        if rate <= 0:
            return False
        if now < fwd.next_time:
            fwd.dropped += 1
            return True
        fwd.next_time = max(fwd.next_time + 1.0 / rate, now)
        return False

    def summary(self) -> str:
        parts = [f'{t} {f.count}' + (f' ({f.dropped} over max_rate_hz)' if f.dropped else '')
                 for t, f in self.forwarded.items() if f.count or f.dropped]
        return 'foxglove: forwarded ' + (', '.join(parts) or 'nothing')


class Listener(ServerListener):
    """The server's callbacks, run in its threads, handed to the bridge's parts."""

    def __init__(self, topics: TopicForwarder, parameters: PanelParameters):
        self.topics, self.parameters = topics, parameters

    def on_get_parameters(self, client, param_names, request_id=None):
        return self.parameters.get(param_names)

    def on_set_parameters(self, client, parameters, request_id=None):
        return self.parameters.set(parameters)

    def on_subscribe(self, client, channel):
        self.topics.watch(channel.id, client.id, True)

    def on_unsubscribe(self, client, channel):
        self.topics.watch(channel.id, client.id, False)


class FoxgloveBridge(Node):
    def __init__(self, node_name: str = names.FOXGLOVE, **kwargs):
        super().__init__(node_name, **kwargs)
        # the values in force, max_rate_hz live (post-set: after validation)
        self.values = v = declare_from_table(self, names.FOXGLOVE, self._on_params_changed)
        self.fx_context = foxglove.Context()    # a server of its own (two bridges, one process)
        self.clock = SimClock()
        self.topics = TopicForwarder(self, self.clock, self.fx_context, v)
        self.topics.scene = SceneChannels(self.fx_context, lambda on: self.topics.hold(
            self.topics.tyre_topic, 'scene', on))
        self.parameters = PanelParameters(self, v['nodes'])
        self._asking = False
        self.offer = ServiceOffer(self, v['services'])
        self.server = self._start_server(v['host'], v['port'])
        self.topics.start(self.server)
        self.parameters.server = self.offer.server = self.server
        self.port = self.server.port
        ready, self.pending = resolve(self, v['topics'])
        for topic, msg_type, qos in ready:
            self.topics.forward(topic, msg_type, qos)
        self.create_subscription(import_message_type(names.PARAMETER_EVENTS.type),
                                 names.PARAMETER_EVENTS.name, self._on_parameter_event,
                                 RECORDING_QOS[names.PARAMETER_EVENTS.qos])
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.5, self._on_discovery_timer, clock=steady)
        self.get_logger().info(
            f'Foxglove WebSocket on ws://{v["host"]}:{self.port} (protocol foxglove.sdk.v1): '
            f'{len(v["topics"])} topics, parameters of {", ".join(self.parameters.targets)}')

    def _on_params_changed(self, changed: dict) -> None:
        self.values.update(changed)

    def _start_server(self, host: str, port: int):
        """Start the Foxglove WebSocket server; SystemExit (exit 2) with the reason if not."""
        if names.serves_other_machines(host):
            self.get_logger().warning(
                f'serving on {host}: other machines can watch the rig and set its parameters')
        try:
            return foxglove.start_server(
                name=f'shimmy_ros {self.get_fully_qualified_name()}', host=host, port=port,
                capabilities=[Capability.Parameters, Capability.Services, Capability.Time],
                server_listener=Listener(self.topics, self.parameters),
                supported_encodings=['cdr'], context=self.fx_context)
        except RuntimeError as exc:   # address in use, bad host
            raise SystemExit(f'shimmy foxglove: cannot serve on {host}:{port}: {exc}') from None

    def _on_discovery_timer(self) -> None:
        for topic, msg_type, qos in discover(self, self.pending, 'forward'):
            self.topics.forward(topic, msg_type, qos)
        self.offer.offer_new()
        self._ask_geometry()

    def _ask_geometry(self) -> None:
        """Ask the plant once for the scene's e and v (changes come by /parameter_events)."""
        scene = self.topics.scene
        client = self.parameters.targets.get(node_in_namespace(self, names.PLANT))
        if scene.geometry_known or self._asking or client is None or \
                not client.services_are_ready():
            return
        self._asking = True
        keys = list(GEOMETRY)

        def got(future) -> None:
            self._asking = False
            try:
                values = [parameter_value_to_python(v) for v in future.result().values]
            except Exception:  # noqa: BLE001 - asked again at the next timer
                return
            scene.on_plant_parameters(dict(zip(keys, values)))
        client.get_parameters(keys).add_done_callback(got)

    def _on_parameter_event(self, msg) -> None:
        self.parameters.on_event(msg)
        if msg.node == node_in_namespace(self, names.PLANT):
            self.topics.scene.on_plant_parameters(
                {p.name: parameter_value_to_python(p.value) for p in
                 list(msg.new_parameters) + list(msg.changed_parameters)})

    def summary(self) -> str:
        return self.topics.summary()

    def close(self) -> None:
        self.topics.stop()
        self.server.stop()

    def destroy_node(self):
        self.close()
        return super().destroy_node()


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
    from shimmy_ros.nodes.spin import exit_program
    exit_program(main())
