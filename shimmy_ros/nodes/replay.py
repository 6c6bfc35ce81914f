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
Replay node: republish a recording onto its topics, paced by the recorded log time.

``ros2 run shimmy_ros replay --ros-args -p file:=FILE.mcap -p rate:=4.0``, or
``shimmy replay FILE.mcap [--rate R] [--loop] [--start-offset S] [--topics PATTERN ...]``
(:mod:`shimmy_ros.cli.replay`, which also serves a file to Foxglove with ``--foxglove``).
Raw CDR bytes are republished with their original types and QoS (reliability, durability
and depth of the first offered profile). Files whose recorder was killed are replayed up to
their last complete chunk. Messages go out from a pacing thread (``publish`` is
thread-safe), so parameter services stay responsive. The file's parameter snapshots (its
metadata) go out first, as each node's ``start_parameters``: a recording of the replay has
the run's parameters. With ``start_offset``, the parameter events and start messages before
the offset go out at once, not paced: a recording of it has the parameters in force there.
"""
from __future__ import annotations

import collections
import fnmatch
import json
import queue
import sys
import threading
import time

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from shimmy_ros import names
from shimmy_ros.nodes.descriptors import declare_from_table
from shimmy_ros.nodes.qos import RECORDING_QOS
from shimmy_ros.nodes.start_parameters import start_event
from shimmy_ros.nodes.stepping import LatencyStats
from shimmy_ros.nodes.topics import import_message_type, message_from_dict
from shimmy_ros.recording.bag import parse_qos_yaml
from shimmy_ros.recording.bag_reader import BagContents, read_messages
from shimmy_ros.recording.run_params import parameter_snapshots
from shimmy_ros.recording.salvage import recording_file, UnusableFile

#: messages read ahead of the pacing thread, and the most kept in memory
READ_AHEAD = 20000
PRELOAD_MAX = 1_000_000
#: longest wait at the end for reliable subscribers to have every message [s]
ACK_WAIT_S = 5.0


#: the topics whose messages before ``start_offset`` are sent at once, not skipped: the
#: parameters set before the offset are still in force at it (a recording of a replay from
#: 4 s of a run whose lambda was raised at 3 s had lambda 0)
PARAMETER_TOPICS = (names.PARAMETER_EVENTS.short, names.START_PARAMETERS.short)


def qos_from_recorded(profiles: list) -> QoSProfile:
    p = profiles[0] if profiles else {}
    reliability = ReliabilityPolicy.BEST_EFFORT if p.get('reliability') == 'best_effort' \
        else ReliabilityPolicy.RELIABLE
    durability = DurabilityPolicy.TRANSIENT_LOCAL if p.get('durability') == 'transient_local' \
        else DurabilityPolicy.VOLATILE
    # discovery reports depth 0 (history unknown); keep 1 s at 1 kHz for late subscribers
    depth = max(int(p.get('depth') or 0), 1000)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=reliability,
                      durability=durability)


class ReplayNode(Node):
    def __init__(self, node_name: str = names.REPLAY, **kwargs):
        super().__init__(node_name, **kwargs)
        self.values = declare_from_table(self, names.REPLAY, self._on_params_changed)
        self.path = self.values['file']
        if not self.path:
            raise SystemExit('replay: parameter file is empty (-p file:=run.mcap)')
        self.publishers_by_topic = {}
        #: channel id -> its own publisher: each publisher of a topic recorded apart (two
        #: plants, a plant and the next) is again a writer of its own, with its own numbers
        self.publishers_by_channel = {}
        self.unplayable = {}     #: topic -> why it is not replayed
        self.from_json = {}      #: topic -> its message type, for a json channel
        self.bad_json = 0        #: json messages that did not fit their type
        self.preloaded = None
        self.skipped = 0         #: messages of topics that are not replayed
        self.published = 0
        #: delay of each publish behind its due time [s] (constant memory for any length)
        self.lateness = LatencyStats(window=False)
        self.loops = 0
        self.done = threading.Event()
        self._stop = threading.Event()
        self._prepare()
        self.thread = threading.Thread(target=self._run, name='replay', daemon=True)
        self.thread.start()

    def _on_params_changed(self, changed: dict) -> None:
        self.values.update(changed)

    def _selected(self, topic: str) -> bool:
        return any(fnmatch.fnmatchcase(topic, pat) for pat in self.values['topics'])

    def _prepare(self) -> None:
        """
        Create a publisher for every selected channel; keep the messages if few enough.

        One pass over the file. Up to PRELOAD_MAX messages are kept in memory, in log-time
        order (MCAP does not require a file to be in it; ros2 bag play replays in it), so
        playback never waits for a chunk to be decompressed; a longer file is streamed again
        at each loop from a read-ahead thread, in log-time order through the file's index.
        """
        contents = BagContents()
        kept, first, latest, self.in_order = [], None, None, True
        #: messages recorded on each topic (a topic with none is never waited on)
        self.recorded = collections.Counter()
        try:
            for m in read_messages(self.path, contents=contents):
                self.recorded[m.topic] += 1
                first = m.log_time if first is None else min(first, m.log_time)
                if latest is not None and m.log_time < latest:
                    self.in_order = False
                latest = m.log_time if latest is None else max(latest, m.log_time)
                if kept is not None and self._selected(m.topic):
                    kept.append((m.log_time, m.topic, m.data, m.channel.id))
                    if len(kept) > PRELOAD_MAX:
                        kept = None
        except UnusableFile as exc:
            raise SystemExit(f'shimmy replay: {self.path}: {exc}') from None
        self.damage = contents.damage
        for line in contents.damage.lines(first):
            self.get_logger().warning(f'{self.path}: {line}')
        self._make_publishers(contents)
        self._make_start_parameters(contents)
        if kept is not None:
            self.preloaded = [r for r in map(self._playable, kept) if r is not None]
            self.preloaded.sort(key=lambda r: r[0])   # stable: file order among equal times
            self.skipped = len(kept) - len(self.preloaded)
        elif not self.in_order and not contents.complete:
            self.get_logger().warning(
                f'{self.path} is not in log-time order, has no index (unfinished) and holds '
                f'more than {PRELOAD_MAX} messages: replayed in file order')
        self.get_logger().info(f'replaying {len(self.publishers_by_topic)} topics of {self.path}')

    def _make_publishers(self, contents: BagContents) -> None:
        """Make a publisher per selected topic whose type can be had; name the others."""
        for ch in contents.channels.values():
            if not self._selected(ch.topic):
                continue
            schema = contents.schemas.get(ch.schema_id)
            if schema is None:
                self._unplayable(ch.topic, 'its channel has no schema, so no type')
                continue
            try:
                msg_type = import_message_type(schema.name)
            except (AttributeError, ImportError, ValueError) as exc:
                self._unplayable(ch.topic, f'no type {schema.name!r} here ({exc})')
                continue
            if ch.message_encoding == 'json':   # Foxglove's JSON: made into the ROS message
                self.from_json[ch.topic] = msg_type
            elif ch.message_encoding != 'cdr':
                self._unplayable(ch.topic, f'its messages are {ch.message_encoding!r}, not cdr '
                                 'or json')
                continue
            qos = qos_from_recorded(parse_qos_yaml(ch.metadata.get('offered_qos_profiles', '')))
            if ch.topic.rsplit('/', 1)[-1] == names.START_PARAMETERS.short:
                qos = RECORDING_QOS[names.START_PARAMETERS.qos]   # latched, whatever the file says
            pub = self.create_publisher(msg_type, ch.topic, qos)
            self.publishers_by_channel[ch.id] = pub
            self.publishers_by_topic.setdefault(ch.topic, pub)

    def _make_start_parameters(self, contents: BagContents) -> None:
        """
        Make the file's parameter snapshots messages of ``start_parameters``, sent first.

        The recorder's snapshot of each loop node is file metadata, which no topic carries:
        a recording of this replay would hold no parameters, and its report would assume
        the defaults. Sent as each node's start (latched, so a recorder that comes later
        has them too), stamped when the snapshot was taken.
        """
        #: (topic, CDR bytes) of each snapshot, published once before the first message
        self.start_rows = []
        for node, stamp_ns, values in parameter_snapshots(contents.metadata, full_names=True):
            namespace = node.rsplit('/', 1)[0] if node.startswith('/') else ''
            topic = f'{namespace}/{names.START_PARAMETERS.short}'
            if not self._selected(topic):
                continue
            if topic not in self.publishers_by_topic:
                self.publishers_by_topic[topic] = self.create_publisher(
                    import_message_type(names.START_PARAMETERS.type), topic,
                    RECORDING_QOS[names.START_PARAMETERS.qos])
            self.start_rows.append((topic, serialize_message(start_event(node, values,
                                                                         stamp_ns))))

    def _playable(self, row: tuple):
        """Return the row (log time, topic, CDR bytes, channel) as published; None if not."""
        if row[1] not in self.publishers_by_topic:
            return None
        msg_type = self.from_json.get(row[1])
        if msg_type is None:
            return row
        try:
            data = serialize_message(message_from_dict(msg_type, json.loads(row[2])))
        except (ValueError, TypeError, AttributeError, AssertionError) as exc:
            self.bad_json += 1
            self.get_logger().warning(f'a json message on {row[1]} does not fit '
                                      f'{msg_type.__name__}: {exc}', throttle_duration_sec=1.0)
            return None
        return row[0], row[1], data, row[3]

    def _unplayable(self, topic: str, why: str) -> None:
        if topic not in self.unplayable:
            self.unplayable[topic] = why
            self.get_logger().warning(f'not replaying {topic}: {why}')

    def _wait_for_subscribers(self) -> None:
        """
        Block until each publisher of a topic with messages has a subscriber (or the node stops).

        A topic the file has a channel for but no message on has nothing to be listened to.
        """
        said = None
        while not self._stop.is_set():
            missing = sorted(t for t, pub in self.publishers_by_topic.items()
                             if self.recorded[t] and pub.get_subscription_count() < 1)
            if not missing:
                return
            if missing != said:
                self.get_logger().info(f'waiting for a subscriber on {", ".join(missing)}')
                said = missing
            self._stop.wait(0.05)

    def _run(self) -> None:
        if self.values['wait_for_subscribers']:
            self._wait_for_subscribers()
        time.sleep(self.values['delay'])  # let discovery match the subscribers both ways
        for topic, data in self.start_rows:   # latched: later subscribers get them too
            self.publishers_by_topic[topic].publish(data)
        try:
            while not self._stop.is_set():
                self._play_once()
                self.loops += 1
                if not self.values['loop']:
                    break
            self._deliver()
        finally:
            self.done.set()

    def _deliver(self) -> None:
        """
        Wait (up to ACK_WAIT_S) until every reliable subscriber has the last messages.

        The process ends without Fast DDS's teardown once the replay is done: what a
        reliable writer has not yet delivered then would be lost with it.
        """
        from rclpy.duration import Duration
        end = time.monotonic() + ACK_WAIT_S
        every = set(self.publishers_by_topic.values()) | set(self.publishers_by_channel.values())
        for pub in every:
            left = max(0.0, end - time.monotonic())
            pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))

    def _messages(self):
        if self.preloaded is not None:
            yield from self.preloaded
            return
        topics = set(self.publishers_by_topic)
        if not self.in_order and self.damage.finished:   # through the index, in log-time order
            from mcap.reader import make_reader
            with open(recording_file(self.path), 'rb') as fh:
                rows = ((m.log_time, ch.topic, m.data, ch.id) for _, ch, m in
                        make_reader(fh).iter_messages(topics=topics, log_time_order=True))
                yield from filter(None, map(self._playable, rows))
            return
        rows = ((m.log_time, m.topic, m.data, m.channel.id)
                for m in read_messages(self.path, topics=topics))
        yield from filter(None, map(self._playable, rows))

    def _read_ahead(self, out: queue.Queue) -> None:
        """Reader thread: decompressing a chunk takes tens of ms; never on the pacing path."""
        try:
            for m in self._messages():
                while not self._stop.is_set():
                    try:
                        out.put(m, timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if self._stop.is_set():
                    return
        finally:
            out.put(None)

    def _play_once(self) -> None:
        pending: queue.Queue = queue.Queue(maxsize=READ_AHEAD)
        reader = threading.Thread(target=self._read_ahead, args=(pending,), daemon=True)
        reader.start()
        first = last = None
        t0, cut = None, 0   # cut: silence left out so far [ns of the recording]
        while not self._stop.is_set():
            item = pending.get()
            if item is None:
                break
            log_time, topic, data, channel = item
            if first is None:
                first = log_time + int(self.values['start_offset'] * 1e9)
            if log_time < first:   # skipped; but what set the parameters still holds there
                if topic.rsplit('/', 1)[-1] in PARAMETER_TOPICS:
                    self.publishers_by_channel.get(channel,
                                                   self.publishers_by_topic[topic]).publish(data)
                    self.published += 1
                continue
            if t0 is None:
                t0 = time.monotonic()
            cut += self._silence_cut(last, log_time)
            last = log_time
            due = t0 + (log_time - first - cut) * 1e-9 / self.values['rate']
            wait = due - time.monotonic()
            if wait > 0:
                self._stop.wait(wait)
            self.publishers_by_channel.get(channel, self.publishers_by_topic[topic]).publish(data)
            self.published += 1
            self.lateness.add(time.monotonic() - due)
        reader.join(timeout=5)

    def _silence_cut(self, last, log_time: int) -> int:
        """How much of a silence before ``log_time`` is left out: its part over max_gap [ns]."""
        gap, limit = (log_time - last) if last is not None else 0, self.values['max_gap']
        if not limit or gap <= limit * 1e9:
            return 0
        self.get_logger().warning(f'the recording is silent for {gap * 1e-9:.6g} s: replaying '
                                  f'{limit:g} s of it (max_gap)')
        return gap - int(limit * 1e9)

    def summary(self) -> str:
        late = self.lateness
        left = f'; {self.skipped} messages of {", ".join(sorted(self.unplayable))} not ' \
            'replayed (no type)' if self.unplayable else ''
        if self.start_rows:
            left += f'; the parameter snapshots of {len(self.start_rows)} nodes sent first on ' \
                f'{", ".join(sorted({topic for topic, _ in self.start_rows}))}'
        if late.count == 0:
            return f'replayed 0 messages of {self.path}{left}'
        return (f'replayed {self.published} messages of {self.path} in {self.loops} pass(es); '
                f'publish behind schedule: median {1e3 * late.percentile(50):.3f} ms, p99 '
                f'{1e3 * late.percentile(99):.3f} ms, max {1e3 * late.max:.1f} ms{left}')

    def stop(self) -> None:
        self._stop.set()
        self.thread.join(timeout=5)

    def destroy_node(self):
        self.stop()
        return super().destroy_node()


def main(args=None) -> int:
    """``ros2 run shimmy_ros replay --ros-args -p file:=FILE.mcap ...`` (the ROS way)."""
    from shimmy_ros.nodes.spin import run_nodes

    # the pacing thread must get the GIL back within a fraction of a millisecond when a
    # message is due, not after CPython's default 5 ms switch interval (a setting of the
    # process, so here and not in the node)
    sys.setswitchinterval(min(sys.getswitchinterval(), 0.0002))
    nodes = []

    def make():
        nodes.append(ReplayNode())
        return nodes

    def on_exit(_nodes) -> int:
        print(nodes[0].summary(), flush=True)
        # played, but only the intact part, or not every topic or message
        node = nodes[0]
        return 1 if node.damage.damaged or node.unplayable or node.bad_json else 0

    return run_nodes(make, args, until=lambda _e: bool(nodes) and nodes[0].done.is_set(),
                     on_exit=on_exit)


if __name__ == '__main__':
    from shimmy_ros.nodes.spin import exit_program
    exit_program(main())
