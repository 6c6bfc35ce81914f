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
MCAP files as rosbag2 (Jazzy) writes and reads them: the writer and reader (no rclpy).

Writer (:class:`BagWriter`): profile ``ros2``; schemas ``pkg/msg/Type`` with encoding
``ros2msg`` and the text of :func:`shimmy_ros.wire.msgdefs.full_text`; channels with message
encoding ``cdr`` and metadata ``offered_qos_profiles`` (YAML, rosbag2 metadata version 9)
and ``topic_type_hash``; log time = receive time, publish time = source time; zstd chunks
closed and flushed at least every ``flush_period`` seconds, so a killed recorder loses at
most that much; on :meth:`close` a ``rosbag2`` metadata record, then summary and indexes.

Reader (:func:`read_messages`, :func:`bag_info`): reads finished files and also files whose
writer was killed (no summary), up to their last complete chunk.
"""
from __future__ import annotations

from array import array
from dataclasses import dataclass, field
import errno
import functools
import json
import os
from pathlib import Path
import time
from typing import Iterator, Optional

from mcap.records import Channel, Message, Metadata, Schema
import numpy as np
from shimmy_ros import __version__, names
from shimmy_ros.recording.mcap_writer import McapWriter
from shimmy_ros.recording.salvage import Damage, read_records, recording_file
# the reader walks the file with salvage's reader: a damaged or cut file is read as far as it
# is intact, and Damage says what was skipped; a file that is no recording raises UnusableFile
from shimmy_ros.recording.salvage import UnusableFile  # noqa: F401 - for the commands
from shimmy_ros.wire.msgdefs import full_text
import yaml

INFINITE_NS = 9223372036854775807
#: the metadata record of a node's parameters at the start: node (full name), time_ns, values
#: (JSON); written by the recorder and the lockstep plant, read by the report and the replay
PARAMETERS_METADATA = 'shimmy_parameters'
_HISTORY = {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'}
_RELIABILITY = {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown',
                4: 'best_available'}
_DURABILITY = {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown',
               4: 'best_available'}
_LIVELINESS = {0: 'system_default', 1: 'automatic', 3: 'manual_by_topic', 4: 'unknown',
               5: 'best_available'}


def _duration(ns: int) -> dict:
    ns = INFINITE_NS if ns <= 0 or ns >= INFINITE_NS else int(ns)
    return {'sec': ns // 1_000_000_000, 'nsec': ns % 1_000_000_000}


def qos_entry(history=3, depth=0, reliability=1, durability=2, deadline_ns=0, lifespan_ns=0,
              liveliness=1, liveliness_lease_ns=0, avoid_ros_namespace_conventions=False) -> dict:
    """One offered QoS profile in rosbag2's (version 9) YAML shape, from rmw enum values."""
    return {
        'history': _HISTORY.get(history, 'unknown'), 'depth': int(depth),
        'reliability': _RELIABILITY.get(reliability, 'unknown'),
        'durability': _DURABILITY.get(durability, 'unknown'),
        'deadline': _duration(deadline_ns), 'lifespan': _duration(lifespan_ns),
        'liveliness': _LIVELINESS.get(liveliness, 'unknown'),
        'liveliness_lease_duration': _duration(liveliness_lease_ns),
        'avoid_ros_namespace_conventions': bool(avoid_ros_namespace_conventions),
    }


def qos_yaml(profiles: list[dict]) -> str:
    return yaml.safe_dump(profiles, sort_keys=False, default_flow_style=False)


#: libyaml's safe loader where PyYAML has it (ten times the pure-Python one's speed: each
#: channel's QoS text was an eighth of a ``shimmy info``), else the pure-Python one
_SAFE_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)


def parse_qos_yaml(text: str) -> list[dict]:
    try:
        data = yaml.load(text, Loader=_SAFE_LOADER) if text else []  # noqa: S506 - a safe one
    except yaml.YAMLError:
        return []
    return data if isinstance(data, list) else []


def unique_path(path: Path) -> Path:
    """``path``, or ``path`` with _1, _2 ... before the suffix if it exists: never overwrite."""
    if not path.exists():
        return path
    i = 1
    while True:
        candidate = path.with_name(f'{path.stem}_{i}{path.suffix}')
        if not candidate.exists():
            return candidate
        i += 1


def output_problem(path: Path) -> Optional[str]:
    """
    Say why a recording cannot be written at ``path`` (None: it can).

    Tries for real: makes the missing folders and creates and removes the file, since permission
    bits say nothing to root and nothing about /proc, a read-only mount or a full disk.
    """
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, 'xb') as fh:
            fh.write(b'\0' * 4096)   # a full disk refuses here, not at the open
            fh.flush()
            os.fsync(fh.fileno())
        path.unlink()
    except FileExistsError:
        return 'the file exists (a recording is never overwritten)'
    except OSError as exc:
        where = f' ({exc.filename})' if exc.filename and str(exc.filename) != str(path) else ''
        return f'{exc.strerror or exc}{where}'
    return None


def default_output(directory: str = 'runs') -> Path:
    stamp = time.strftime('%Y%m%d_%H%M%S')
    return unique_path(Path(directory) / f'shimmy_{stamp}.mcap')


@dataclass
class _Topic:
    name: str
    type: str  # noqa: A003 - the name rosbag2 gives it
    channel_id: int
    qos: list
    type_hash: str
    counts: dict = field(default_factory=dict)   #: the writer's messages per channel id

    @property
    def count(self) -> int:
        return self.counts.get(self.channel_id, 0)


class BagWriter:
    """Write ROS 2 messages (raw CDR bytes) into one rosbag2-compatible MCAP file."""

    def __init__(self, path, flush_period: float = 0.5, chunk_size: int = 4 * 1024 * 1024):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(self.path, 'xb')  # exclusive: never overwrite a run
        # zstd chunks with their CRCs, and a data CRC: the DataEnd record then covers the
        # chunk headers and message indexes, which the chunks' own CRCs do not, so any
        # damaged byte can be named
        self._writer = McapWriter(self._fh, chunk_size=chunk_size)
        self._writer.start(profile='ros2', library=f'shimmy_ros {__version__}')
        self.flush_period = float(flush_period)
        self._last_flush = time.monotonic()
        self._schemas: dict[str, int] = {}
        self.topics: dict[str, _Topic] = {}
        self.closed = False
        #: messages, and the last log time, safely on disk at the last flush
        self.flushed_count = 0
        self.flushed_last_ns: Optional[int] = None
        self._inode = os.fstat(self._fh.fileno()).st_ino

    def add_topic(self, name: str, type_name: str, qos_profiles: list[dict],
                  type_hash: str = '') -> None:
        if name in self.topics:
            return
        if type_name not in self._schemas:
            self._schemas[type_name] = self._writer.register_schema(
                name=type_name, encoding='ros2msg', data=full_text(type_name).encode())
        cid = self._writer.register_channel(
            topic=name, message_encoding='cdr', schema_id=self._schemas[type_name],
            metadata={'offered_qos_profiles': qos_yaml(qos_profiles),
                      'topic_type_hash': type_hash})
        self.topics[name] = _Topic(name, type_name, cid, qos_profiles, type_hash,
                                   self._writer.counts)

    def channel_writer(self, topic: str):
        """
        Return ``write(log_time_ns, data, publish_time_ns, sequence)`` for one topic.

        The fastest way in (about 0.8 us a message): for a writer that knows its topics, as the
        plant recording its own messages does. Times are ints [ns], sequence a uint32.
        """
        return functools.partial(self._writer.add_message, self.topics[topic].channel_id)

    def group_writer(self, topics: tuple):
        """
        Return ``write(log_time_ns, datas, publish_time_ns, sequence)``: one message per topic.

        ``datas`` in the order of ``topics``, all at one time (the plant's state: three topics).
        """
        return functools.partial(self._writer.add_messages,
                                 tuple(self.topics[t].channel_id for t in topics))

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int,
              sequence: int = 0) -> None:
        t = self.topics[topic]
        self._writer.add_message(t.channel_id, int(log_time_ns), data, int(publish_time_ns),
                                 int(sequence) & 0xFFFFFFFF)

    def add_parameters(self, node: str, values: dict, time_ns: int) -> None:
        """Write the parameters of ``node`` (full name) in force at ``time_ns`` [ns]."""
        self.add_metadata(PARAMETERS_METADATA, {'node': node, 'time_ns': time_ns,
                                                'values': json.dumps(values, default=list)})

    def add_metadata(self, name: str, data: dict) -> None:
        self._writer.add_metadata(name=name, data={k: str(v) for k, v in data.items()})

    def maybe_flush(self, now: Optional[float] = None) -> bool:
        """Close the open chunk and flush to disk if flush_period has passed."""
        now = time.monotonic() if now is None else now
        if now - self._last_flush < self.flush_period:
            return False
        self.flush()
        return True

    def flush(self) -> None:
        """
        Close the chunk and put it on disk.

        Raises OSError if the file cannot take it or is gone (a removed file or folder would
        otherwise swallow writes silently).
        """
        self._writer.flush()
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self._last_flush = time.monotonic()
        try:
            same = os.stat(self.path).st_ino == self._inode
        except OSError:
            same = False
        if not same:
            raise OSError(2, 'the file (or its folder) was removed during the run', str(self.path))
        self.flushed_count = self.message_count
        self.flushed_last_ns = self.last_ns

    def stopped_text(self, exc: OSError) -> str:
        """Say that a failed write stopped the recording: the reason, and what the file kept."""
        reason = exc.strerror or str(exc)
        if exc.errno is not None and exc.errno in errno.errorcode:
            reason += f' ({errno.errorcode[exc.errno]})'
        return f'recording stopped: {reason} writing {self.path}; {self.kept_text()}'

    def kept_text(self) -> str:
        """Say what is safely in the file: messages and span up to the last flush."""
        span = 0.0 if self.flushed_last_ns is None or self.first_ns is None else \
            (self.flushed_last_ns - self.first_ns) * 1e-9
        return f'kept {self.flushed_count} messages ({span:.2f} s) up to the last flush'

    def abandon(self) -> None:
        """
        Stop writing after a failed write.

        Closes the handle, ignoring further errors (the file reads as unfinished, up to its last
        complete chunk).
        """
        self.closed = True
        try:
            self._fh.close()
        except OSError:
            pass

    @property
    def message_count(self) -> int:
        return self._writer.message_count

    @property
    def first_ns(self) -> Optional[int]:
        """Return the earliest log time written [ns] (None before any message)."""
        return self._writer.time_span()[0]

    @property
    def last_ns(self) -> Optional[int]:
        """Return the latest log time written [ns] (None before any message)."""
        return self._writer.time_span()[1]

    def rosbag2_metadata(self) -> str:
        start = self.first_ns or 0
        duration = (self.last_ns or start) - start
        topics = [{'topic_metadata': {'name': t.name, 'type': t.type,
                                      'serialization_format': 'cdr',
                                      'offered_qos_profiles': t.qos,
                                      'type_description_hash': t.type_hash},
                   'message_count': t.count} for t in self.topics.values()]
        info = {'rosbag2_bagfile_information': {
            'version': 9, 'storage_identifier': 'mcap',
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': self.message_count,
            'topics_with_message_count': topics,
            'compression_format': '', 'compression_mode': '',
            'relative_file_paths': [self.path.name],
            'files': [{'path': self.path.name,
                       'starting_time': {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': duration},
                       'message_count': self.message_count}],
            'custom_data': None, 'ros_distro': 'jazzy'}}
        return yaml.safe_dump(info, sort_keys=False)

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        self._writer.add_metadata(name='rosbag2',
                                  data={'serialized_metadata': self.rosbag2_metadata()})
        self._writer.finish()
        self._fh.close()


# --------------------------------------------------------------------------------------------
# Reading (finished or not)
# --------------------------------------------------------------------------------------------

@dataclass
class RecordedMessage:
    topic: str
    type: str  # noqa: A003 - the name rosbag2 gives it
    log_time: int       #: receive time [ns]
    publish_time: int   #: source time [ns]
    data: bytes
    channel: Channel
    schema: Optional[Schema]
    sequence: int = 0   #: the publisher's sequence number (0 = unknown)
    after_skip: bool = False   #: the read skipped damaged data just before this message


#: topics every node publishes on (their numbers interleave even when the recorder saw one
#: publisher when it registered the topic)
SHARED_TOPICS = tuple(t.short for t in names.SHARED)


class SequenceGaps:
    """
    Messages lost between publisher and file, from gaps in the publication sequence numbers.

    Each DDS writer counts 1, 2, 3, ... and the recorder stores the number.

    Counted per channel (two channels of one topic are two publishers, each with its own
    count; other writers make one channel per publisher), and only on channels with one
    publisher (their QoS list has one entry): two publishers' numbers interleave. The
    numbers are taken in log-time order, whatever order the file holds them in (MCAP does not
    require log-time order: a shuffled file is no loss). A number that goes back starts a new
    series (the publisher restarted); a gap across a skipped part of a damaged file is damage,
    not a loss in transit. ``lost`` sums a topic's channels.
    """

    def __init__(self):
        #: channel id -> (topic, log times, sequence numbers, [(from index, damage epoch)])
        self._seen: dict = {}
        self._judged: dict = {}   #: channel id -> one publisher
        self._epoch = 0           #: grows at every skip of damaged data
        self._result = None

    def add(self, m: 'RecordedMessage') -> None:
        if m.after_skip:
            self._epoch += 1
        judged = self._judged.get(m.channel.id)
        if judged is None:
            qos = parse_qos_yaml(m.channel.metadata.get('offered_qos_profiles', ''))
            shared = m.topic.rsplit('/', 1)[-1] in SHARED_TOPICS
            judged = self._judged[m.channel.id] = len(qos) <= 1 and not shared
        if not m.sequence or not judged:
            return
        seen = self._seen.get(m.channel.id)
        if seen is None:
            seen = self._seen[m.channel.id] = (m.topic, array('q'), array('I'), [])
        if seen[3] and seen[3][-1][1] != self._epoch or not seen[3] and self._epoch:
            seen[3].append((len(seen[1]), self._epoch))   # from this message on
        seen[1].append(m.log_time)
        seen[2].append(m.sequence)
        self._result = None

    def _compute(self) -> tuple:
        lost, before_first = {}, {}
        for topic, log, seq, epochs in self._seen.values():
            order = np.argsort(np.frombuffer(log, dtype=np.int64), kind='stable')
            s = np.frombuffer(seq, dtype=np.uint32).astype(np.int64)[order]   # MCAP's u32
            e = np.zeros(len(log), dtype=np.int64)
            for start, epoch in epochs:
                e[start:] = epoch
            e = e[order]
            steps = np.diff(s)
            same = np.diff(e) == 0
            n = int(np.sum(np.where(same & (steps > 1), steps - 1, 0)))
            if n:
                lost[topic] = lost.get(topic, 0) + n
            first = int(s[0]) - 1
            before_first[topic] = first if topic not in before_first else \
                min(before_first[topic], first)
        return lost, before_first

    @property
    def lost(self) -> dict:
        """{topic: messages missing from its publishers' sequence numbers}."""
        if self._result is None:
            self._result = self._compute()
        return self._result[0]

    @property
    def before_first(self) -> dict:
        """{topic: messages its publisher sent before the first one in the file}."""
        if self._result is None:
            self._result = self._compute()
        return self._result[1]


@dataclass
class BagContents:
    schemas: dict = field(default_factory=dict)
    channels: dict = field(default_factory=dict)
    metadata: list = field(default_factory=list)
    profile: str = ''
    complete: bool = False   #: the file ended with a footer (writer finished cleanly)
    damage: Damage = field(default_factory=Damage)   #: what a read skipped


def read_messages(path, topics: Optional[set] = None,
                  contents: Optional[BagContents] = None) -> Iterator[RecordedMessage]:
    """
    Messages in file order (log-time order within a chunk); optional topic filter.

    ``contents``, if given, is filled with schemas, channels, metadata and completeness.
    """
    contents = contents if contents is not None else BagContents()
    from mcap.records import Header
    damage, channels, schemas = contents.damage, contents.channels, contents.schemas
    events = 0
    for rec in read_records(path, damage):
        if type(rec) is Message:   # the bulk: checked first
            ch = channels.get(rec.channel_id)
            if ch is None or (topics is not None and ch.topic not in topics):
                continue
            schema = schemas.get(ch.schema_id)
            skipped, events = damage.events != events, damage.events
            yield RecordedMessage(ch.topic, schema.name if schema else '', rec.log_time,
                                  rec.publish_time, rec.data, ch, schema, rec.sequence, skipped)
        elif isinstance(rec, Header):
            contents.profile = rec.profile
        elif isinstance(rec, Schema):
            schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            channels[rec.id] = rec
        elif isinstance(rec, Metadata):
            contents.metadata.append(rec)
    contents.complete = damage.finished


@dataclass
class TopicInfo:
    topic: str
    type: str  # noqa: A003 - the name rosbag2 gives it
    count: int
    first_ns: int
    last_ns: int
    qos: list
    lost: int = 0   #: messages missing from the publisher's sequence (see SequenceGaps)
    encoding: str = 'cdr'   #: the channel's message encoding (its first channel's)

    @property
    def rate_hz(self) -> float:
        span = (self.last_ns - self.first_ns) * 1e-9
        return (self.count - 1) / span if self.count > 1 and span > 0 else 0.0


def bag_info(path) -> dict:
    """Tell what ``ros2 bag info`` tells: duration, start/end, messages, topics with counts."""
    contents = BagContents()
    topics: dict[str, TopicInfo] = {}
    n = 0
    gaps = SequenceGaps()
    for m in read_messages(path, contents=contents):
        n += 1
        gaps.add(m)
        t = topics.get(m.topic)
        if t is None:
            t = topics[m.topic] = TopicInfo(
                m.topic, m.type, 0, m.log_time, m.log_time,
                parse_qos_yaml(m.channel.metadata.get('offered_qos_profiles', '')),
                encoding=m.channel.message_encoding or 'unknown')
        t.count += 1
        # (comparisons, not min() and max(): a fifth of the loop's own time)
        if m.log_time < t.first_ns:
            t.first_ns = m.log_time
        elif m.log_time > t.last_ns:
            t.last_ns = m.log_time
    first = min((t.first_ns for t in topics.values()), default=None)
    last = max((t.last_ns for t in topics.values()), default=None)
    for ch in contents.channels.values():  # topics without messages
        if ch.topic not in topics:
            sch = contents.schemas.get(ch.schema_id)
            topics[ch.topic] = TopicInfo(ch.topic, sch.name if sch else '', 0, 0, 0, [],
                                         encoding=ch.message_encoding or 'unknown')
    for topic, lost in gaps.lost.items():
        topics[topic].lost = lost
    return {'path': str(path), 'size': os.path.getsize(recording_file(path)),
            'profile': contents.profile,
            'complete': contents.complete, 'damage': contents.damage, 'messages': n,
            'start_ns': first or 0, 'end_ns': last or 0,
            'duration_s': ((last or 0) - (first or 0)) * 1e-9,
            'topics': sorted(topics.values(), key=lambda t: t.topic)}


def _unfinished(damage: Damage) -> str:
    if damage.damaged:
        return 'no (damaged: read what is intact, see the lines below)'
    return 'no (the writer did not close it: read up to its last complete chunk)'


def info_text(path, info: Optional[dict] = None) -> str:
    info = bag_info(path) if info is None else info
    fmt_t = lambda ns: time.strftime('%b %d %Y %H:%M:%S', time.localtime(ns * 1e-9)) + \
        f'.{int(ns % 1_000_000_000):09d} ({ns * 1e-9:.9f})'  # noqa: E731
    lines = [f"Files:             {info['path']}",
             f"Bag size:          {info['size'] / 1024:.1f} KiB",
             'Storage id:        mcap',
             f"Duration:          {info['duration_s']:.9f}s",
             f"Start:             {fmt_t(info['start_ns'])}",
             f"End:               {fmt_t(info['end_ns'])}",
             f"Messages:          {info['messages']}",
             f"Finished cleanly:  {'yes' if info['complete'] else _unfinished(info['damage'])}"]
    for i, t in enumerate(info['topics']):
        head = 'Topic information: ' if i == 0 else '                   '
        lines.append(f'{head}Topic: {t.topic} | Type: {t.type} | Count: {t.count} | '
                     f'Rate: {t.rate_hz:.1f} Hz | Serialization Format: {t.encoding}' +
                     (f' | Lost: {t.lost}' if t.lost else ''))
    lines.extend(f'Damaged:           {line}' for line in
                 info['damage'].lines(info['start_ns'] or None))
    return '\n'.join(lines)
