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
MCAP files as rosbag2 (Jazzy) writes them: the bag writer, its QoS metadata, its file names.

Writer (:class:`BagWriter`): profile ``ros2``; schemas ``pkg/msg/Type`` with encoding
``ros2msg`` and the text of :func:`shimmy_ros.wire.msgdefs.full_text`; channels with message
encoding ``cdr`` and metadata ``offered_qos_profiles`` (YAML, rosbag2 metadata version 9)
and ``topic_type_hash``; log time = receive time, publish time = source time; zstd chunks
closed and flushed at least every ``flush_period`` seconds, so a killed recorder loses at
most that much; on :meth:`close` a ``rosbag2`` metadata record, then summary and indexes.
The records themselves are :class:`shimmy_ros.recording.mcap_writer.McapWriter`'s; the
reader is :mod:`shimmy_ros.recording.bag_reader`. No rclpy.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import errno
import functools
import os
from pathlib import Path
import time
from typing import Optional

from shimmy_ros import __version__
from shimmy_ros.recording.mcap_writer import McapWriter
from shimmy_ros.wire import strict_json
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
    """
    ``path``, or ``path`` with _1, _2 ... before the suffix if it exists: never overwrite.

    Only a file is renamed so: a folder or a device given as the output is itself
    (:func:`output_problem` refuses it), not ``runs_1`` beside the folder ``runs`` or
    ``/dev/null_1``.
    """
    if not path.is_file():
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
    if path.is_dir():
        return 'a folder: give the file to write in it (output:=FOLDER/run.mcap)'
    if path.exists() and not path.is_file():
        return 'not a regular file (a device, a pipe or a socket): give a file to write'
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, 'xb') as fh:
            fh.write(b'\0' * 4096)   # a full disk refuses here, not at the open
            fh.flush()
            os.fsync(fh.fileno())
        path.unlink()
    except FileExistsError as exc:
        if exc.filename is not None and str(exc.filename) != str(path):
            return f'{exc.filename} is a file, not a folder'   # f/x.mcap with f a file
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
    #: the channels of its further publishers, one each (:meth:`BagWriter.add_publisher`)
    more_channels: list = field(default_factory=list)

    @property
    def count(self) -> int:
        return sum(self.counts.get(cid, 0) for cid in [self.channel_id] + self.more_channels)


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
                  type_hash: str = '', publisher: str = '') -> None:
        """Register a topic's channel (``publisher``: the GID, in hex, of its one writer)."""
        if name in self.topics:
            return
        if type_name not in self._schemas:
            self._schemas[type_name] = self._writer.register_schema(
                name=type_name, encoding='ros2msg', data=full_text(type_name).encode())
        cid = self._register_channel(name, type_name, qos_profiles, type_hash, publisher)
        self.topics[name] = _Topic(name, type_name, cid, qos_profiles, type_hash,
                                   self._writer.counts)

    def _register_channel(self, name: str, type_name: str, qos_profiles: list,
                          type_hash: str, publisher: str) -> int:
        metadata = {'offered_qos_profiles': qos_yaml(qos_profiles), 'topic_type_hash': type_hash}
        if publisher:
            metadata['publisher_gid'] = publisher
        return self._writer.register_channel(topic=name, message_encoding='cdr',
                                             schema_id=self._schemas[type_name],
                                             metadata=metadata)

    def add_publisher(self, name: str, qos_profiles: list[dict], publisher: str) -> int:
        """
        Register one more channel of topic ``name`` (added before), for another publisher.

        Each DDS writer counts its own sequence numbers: one channel each keeps them apart
        (a reader counts gaps per channel, and tells two plants' states apart). Returns
        the channel id, for :meth:`write_channel`.
        """
        t = self.topics[name]
        cid = self._register_channel(name, t.type, qos_profiles, t.type_hash, publisher)
        t.more_channels.append(cid)
        return cid

    def write_channel(self, channel_id: int, data: bytes, log_time_ns: int,
                      publish_time_ns: int, sequence: int = 0) -> None:
        """Write a message to a channel by its id (:meth:`add_publisher`'s)."""
        self._writer.add_message(channel_id, int(log_time_ns), data, int(publish_time_ns),
                                 int(sequence) & 0xFFFFFFFF)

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
                                                'values': strict_json.dumps(values, default=list)})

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
