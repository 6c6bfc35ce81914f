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
MCAP files as rosbag2 (Jazzy) writes them, read back: messages, gaps, what a file holds.

:func:`read_messages` and :func:`bag_info` read finished files and also files whose writer
was killed (no summary), up to their last complete chunk; the file is walked with
:mod:`shimmy_ros.recording.salvage`'s reader, so a damaged or cut file is read as far as it is
intact and :class:`~shimmy_ros.recording.salvage.Damage` says what was skipped (a file that is
no recording raises :class:`~shimmy_ros.recording.salvage.UnusableFile`). :class:`SequenceGaps`
counts what was lost in transit. No rclpy.
"""
from __future__ import annotations

from array import array
from dataclasses import dataclass, field
import math
import os
import time
from typing import Iterator, Optional

from mcap.records import Channel, Message, Metadata, Schema
import numpy as np
from shimmy_ros import names
from shimmy_ros.recording.bag import parse_qos_yaml
from shimmy_ros.recording.salvage import Damage, read_records, recording_file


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


#: a channel whose numbers go back more often than this holds two writers interleaved (a
#: recorder that wrote one channel for both): its gaps are not losses
INTERLEAVED = 20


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

    def _compute(self, lo: float = -math.inf, hi: float = math.inf) -> tuple:
        """({topic: lost}, {topic: sent before the first}) of what was received in [lo, hi)."""
        lost, before_first = {}, {}
        for topic, log, seq, epochs in self._seen.values():
            log_ns = np.frombuffer(log, dtype=np.int64)
            order = np.argsort(log_ns, kind='stable')
            s = np.frombuffer(seq, dtype=np.uint32).astype(np.int64)[order]   # MCAP's u32
            e = np.zeros(len(log), dtype=np.int64)
            for start, epoch in epochs:
                e[start:] = epoch
            e = e[order]
            inside = (log_ns[order] >= lo) & (log_ns[order] < hi)
            if not inside.any():
                continue
            s, e = s[inside], e[inside]
            steps = np.diff(s)
            if np.count_nonzero(steps < 0) > INTERLEAVED:   # two writers' numbers: no count
                continue
            same = np.diff(e) == 0
            n = int(np.sum(np.where(same & (steps > 1), steps - 1, 0)))
            if n:
                lost[topic] = lost.get(topic, 0) + n
            first = int(s[0]) - 1
            before_first[topic] = first if topic not in before_first else \
                min(before_first[topic], first)
        return lost, before_first

    def within(self, lo: float, hi: float) -> tuple:
        """({topic: lost}, {topic: sent before the first}) of one window [lo, hi) of log time."""
        return self._compute(lo, hi)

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
