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
Recorder node: the rig's topics into one rosbag2-compatible MCAP file.

The file is written by :class:`shimmy_ros.recording.bag.BagWriter`. Subscribes with
``raw=True`` so the exact wire bytes are stored (``serialize_message`` pads buffers, which
strict CDR readers reject). The rig's own topics are subscribed at once with their known
types and QoS, so nothing is missed while discovery runs; other topics are subscribed when
discovery shows them, with a QoS that matches every publisher (best effort if any publisher
is). The offered QoS and type hash of each topic come from its discovered publishers when
its first message arrives. The subscriptions are served by
:class:`shimmy_ros.nodes.capture.Capture` (a thread draining a wait set), so every message
keeps its DDS receive time, source time and sequence number. Parameters in force at the
start are snapshotted from the plant and the controller into an MCAP metadata record; every
later change is in ``/parameter_events``.
"""
from __future__ import annotations

from pathlib import Path
import sys
import threading

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile
from shimmy_ros import names
from shimmy_ros.nodes.capture import Capture
from shimmy_ros.nodes.descriptors import declare_from_table
from shimmy_ros.nodes.topics import discover, offered_qos, publisher, resolve, type_name_of
from shimmy_ros.recording.bag import BagWriter, default_output, output_problem, unique_path

#: the nodes whose parameters are snapshotted at the start of a recording
SNAPSHOT_NODES = names.LOOP_NODES
READY_LINE = 'shimmy recorder: matched all'
#: the topics every node publishes on: one channel each, whoever publishes (not
#: /diagnostics: a plant's loop reports are told from another plant's by their channel)
SHARED_SHORT = {t.short for t in names.SHARED if t is not names.DIAGNOSTICS}
STOPPED_LINE = 'shimmy recorder: stopped:'


class RecorderNode(Node):
    def __init__(self, node_name: str = names.RECORDER, **kwargs):
        super().__init__(node_name, **kwargs)
        self.values = declare_from_table(self, names.RECORDER, self._on_params_changed)
        out = self.values['output']
        path = default_output() if not out else unique_path(Path(out))
        if out and str(path) != out:
            self.get_logger().warning(f'{out} exists: writing {path} instead (never overwrite)')
        try:
            self.writer = BagWriter(path, flush_period=self.values['flush_period'])
        except OSError as exc:   # refused before anything runs: exit 2 with the reason
            raise SystemExit(f'shimmy recorder: cannot write {path}: '
                             f'{output_problem(path) or exc.strerror or exc}') from None
        #: why the recording stopped during the run (None while it goes on)
        self.failure = None
        self._closed = False
        self.pub_diagnostics = publisher(self, names.DIAGNOSTICS)
        self._write_lock = threading.Lock()   # the capture thread writes, this one snapshots
        self.path = path
        self.subscriptions_by_topic = {}
        self._type_names = {}
        #: (topic, publisher GID or None) -> its channel in the file
        self._channels = {}
        self.capture = Capture(self, self._on_message, self._on_capture_idle)
        ready, self.pending = resolve(self, self.values['topics'])   # pending: for discovery
        for topic, msg_type, qos in ready:
            self._subscribe(topic, msg_type, qos)
        self._snapshotted = set()
        self._param_clients = {}
        # steady-clock timers: under use_sim_time a ROS-time timer waits for /clock, which
        # the plant sends only once it starts, and it starts only once this node is matched
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.5, self._on_discovery_timer, clock=steady)
        self.all_matched = False
        self._match_timer = self.create_timer(0.05, self._on_match_timer, clock=steady)
        self.get_logger().info(f'recording {len(self.values["topics"])} topics to {path}')

    def _on_params_changed(self, changed: dict) -> None:
        """flush_period applies to the next flush (the rest is read-only)."""
        self.values.update(changed)
        if 'flush_period' in changed:
            with self._write_lock:
                self.writer.flush_period = float(changed['flush_period'])

    # ---------------------------------------------------------------- subscriptions
    def _subscribe(self, topic: str, msg_type, qos: QoSProfile) -> None:
        self._type_names[topic] = type_name_of(msg_type)
        self.subscriptions_by_topic[topic] = self.capture.subscribe(topic, msg_type, qos)

    def _on_message(self, topic: str, data: bytes, info: dict) -> None:
        """(capture thread) one message, with the DDS receive and source times."""
        with self._write_lock:
            if self.writer.closed:
                return
            try:
                self.writer.write_channel(self._channel(topic, info.get('publisher_gid')), data,
                                          info['received_timestamp'], info['source_timestamp'],
                                          info.get('publication_sequence_number') or 0)
            except OSError as exc:
                self._fail(exc)

    def _channel(self, topic: str, gid) -> int:
        """
        Return the channel of a topic's message: one per publisher (its GID), as DDS sees them.

        Two plants in one domain, or a plant restarted beside this recorder, are two writers
        of joint_states: each counts its own sequence numbers, and a reader must not mix
        their states. The topics every node publishes on (SHARED_SHORT) are one channel.
        """
        if gid is None or topic.rsplit('/', 1)[-1] in SHARED_SHORT:
            gid = None
        key = (topic, gid)
        cid = self._channels.get(key)
        if cid is None:
            if topic not in self.writer.topics:
                self._register(topic, self._type_names[topic], gid)
                cid = self.writer.topics[topic].channel_id
            else:
                cid = self.writer.add_publisher(topic, self._offered(topic, gid)[0], gid.hex())
            self._channels[key] = cid
        return cid

    def _offered(self, topic: str, gid) -> tuple:
        """([offered QoS], type hash) of a topic's publishers: the one of ``gid`` where known."""
        from shimmy_ros.wire.msgdefs import type_hash
        infos = self.get_publishers_info_by_topic(topic)
        own = [i for i in infos if gid is not None and bytes(i.endpoint_gid)[:len(gid)] == gid]
        infos = own or infos
        qos = [offered_qos(i.qos_profile) for i in infos]
        hashes = [str(i.topic_type_hash) for i in infos]
        h = hashes[0] if hashes and hashes[0].startswith('RIHS') else \
            type_hash(self._type_names[topic])
        return qos, h

    def _on_capture_idle(self) -> None:
        """(capture thread) after each batch: close the chunk if flush_period has passed."""
        with self._write_lock:
            if not self.writer.closed:
                try:
                    self.writer.maybe_flush()
                except OSError as exc:
                    self._fail(exc)

    def _fail(self, exc: OSError) -> None:
        """
        Stop after a failed write (disk full, file size limit, file or folder removed).

        Stop recording, keep what is on disk, say so in the log, on stdout (for the rig) and as
        ERROR on /diagnostics. The process then ends with exit code 1.
        """
        self.writer.abandon()
        self.failure = self.writer.stopped_text(exc)
        self.get_logger().error(self.failure)
        print(f'{STOPPED_LINE} {self.failure}', flush=True)
        status = DiagnosticStatus(level=DiagnosticStatus.ERROR,
                                  name=f'{self.get_name()}: recording', message=self.failure,
                                  hardware_id='shimmy_ros')
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        try:
            self.pub_diagnostics.publish(msg)
        except Exception:  # noqa: BLE001 - shutting down: the log and stdout have it
            pass

    def _register(self, topic: str, type_name: str, gid=None) -> None:
        qos, h = self._offered(topic, gid)
        self.writer.add_topic(topic, type_name, qos, h, gid.hex() if gid else '')

    def _on_discovery_timer(self) -> None:
        for topic, msg_type, qos in discover(self, self.pending, 'record'):
            self._subscribe(topic, msg_type, qos)
        self._snapshot_parameters()

    def _snapshot_parameters(self) -> None:
        """Write the parameters of /plant and /controller once, when they appear."""
        ns = self.get_namespace().rstrip('/')
        present = {(n_ns.rstrip('/') + '/' + n) for n, n_ns in
                   self.get_node_names_and_namespaces()}
        for name in SNAPSHOT_NODES:
            full = f'{ns}/{name}'
            if full in self._snapshotted or full not in present:
                continue
            client = self._param_clients.get(full)
            if client is None:
                client = self._param_clients[full] = AsyncParameterClient(self, full)
            if not client.services_are_ready():
                continue
            self._snapshotted.add(full)
            listed = client.list_parameters()

            def got_names(fut, full=full, client=client):
                names = list(fut.result().result.names)
                client.get_parameters(names).add_done_callback(
                    lambda f2: self._write_snapshot(full, names, f2.result().values))
            listed.add_done_callback(got_names)

    def _write_snapshot(self, node: str, names, values) -> None:
        from rclpy.parameter import parameter_value_to_python
        data = {n: parameter_value_to_python(v) for n, v in zip(names, values)}
        with self._write_lock:
            self.writer.add_parameters(node, data, self.get_clock().now().nanoseconds)

    def _on_match_timer(self) -> None:
        """
        Say once, on stdout, when every subscription has matched a publisher.

        Matching is seen from each side on its own: a best-effort publisher that sees this
        subscriber may still send before this subscriber knows it, and those samples are
        dropped here. The rig starts the plant only after this line.
        """
        if not self.pending and all(s.get_publisher_count() > 0
                                    for s in self.subscriptions_by_topic.values()):
            self.all_matched = True
            self._match_timer.cancel()
            print(f'{READY_LINE} {len(self.subscriptions_by_topic)} topics', flush=True)

    # ---------------------------------------------------------------- closing
    def close(self) -> None:
        """Stop capturing and finish the file (once); a failure is said on stderr."""
        if self._closed:
            return
        self._closed = True
        self.capture.stop()   # its last batch is in the file before the summary
        if self.failure is None and not self.writer.closed:
            try:
                self.writer.close()
            except OSError as exc:   # the summary did not fit (disk full at the very end)
                self._fail(exc)
        if self.failure is not None:
            print(self.failure, file=sys.stderr, flush=True)
        else:
            counts = ', '.join(f'{t.name} {t.count}' for t in self.writer.topics.values())
            print(f'recorded {self.writer.message_count} messages to {self.path}: {counts}',
                  file=sys.stderr, flush=True)

    def destroy_node(self):
        self.close()
        return super().destroy_node()


def main(args=None) -> int:
    from shimmy_ros.nodes.spin import run_nodes
    nodes = []

    def make():
        nodes.append(RecorderNode())
        return nodes

    def failed(_executor=None) -> bool:
        return bool(nodes) and nodes[0].failure is not None

    def on_exit(_nodes) -> int:
        nodes[0].close()   # the file finished (or its failure known) before the exit code
        return 1 if failed() else 0

    return run_nodes(make, args, until=failed, on_exit=on_exit)


if __name__ == '__main__':
    from shimmy_ros.nodes.spin import exit_program
    exit_program(main())
