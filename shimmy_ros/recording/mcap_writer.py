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
A chunked MCAP writer whose per-message cost is one struct pack (no ROS).

It writes what ``mcap.writer.Writer`` (chunked, zstd, CRCs, every index, statistics and
summary offsets) writes, record for record, and uses that library's record classes for
everything but the messages. ``mcap``'s writer builds a ``Message`` object and updates its
statistics per message: 3.7 us a message here, which is most of what a lockstep step costs
when the plant records its own four messages a step. Here a message is one precompiled
``struct`` pack appended to the chunk's buffer and one entry in its channel's index (0.7 us).
"""
from __future__ import annotations

from collections import defaultdict
import struct
from typing import BinaryIO
import zlib

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, MessageIndex,
                          Metadata, MetadataIndex, Schema, Statistics, SummaryOffset)
import zstandard

MAGIC = bytes((137, 77, 67, 65, 80, 48, 13, 10))
#: opcode, record length, channel id, sequence, log time, publish time: then the data
_MESSAGE_HEADER = struct.Struct('<BQHIQQ')
_MESSAGE_FIXED = 2 + 4 + 8 + 8


def _record_bytes(record) -> bytes:
    builder = RecordBuilder()
    record.write(builder)
    return builder.end()


class McapWriter:
    """Write one chunked MCAP file to an open binary stream (the caller closes it)."""

    def __init__(self, stream: BinaryIO, chunk_size: int = 4 * 1024 * 1024):
        self._stream = stream
        self.chunk_size = int(chunk_size)
        self._crc = 0                       #: CRC of the data section so far
        self._schemas: dict = {}
        self._channels: dict = {}
        self._chunk_indexes: list = []
        self._metadata_indexes: list = []
        self.counts: dict = defaultdict(int)   #: messages per channel id
        self._closed_count = 0                 #: messages in closed chunks
        self.start_time = self.end_time = 0    #: log times over the closed chunks [ns]
        self._chunk_count = 0
        self._metadata_count = 0
        self._new_chunk()

    # ------------------------------------------------------------------ the data section
    def _write(self, data: bytes) -> None:
        self._crc = zlib.crc32(data, self._crc)
        self._stream.write(data)

    def _new_chunk(self) -> None:
        self._chunk = bytearray()
        self._chunk_index: dict = {}        #: channel id -> [(log time, offset in chunk)]
        self._chunk_start = self._chunk_end = 0
        self._chunk_messages = 0

    def start(self, profile: str = '', library: str = '') -> None:
        self._stream.write(MAGIC)
        self._crc = zlib.crc32(MAGIC, self._crc)
        self._write(_record_bytes(Header(profile, library)))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema_id = len(self._schemas) + 1
        schema = Schema(id=schema_id, data=data, encoding=encoding, name=name)
        self._schemas[schema_id] = schema
        self._chunk += _record_bytes(schema)
        return schema_id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict) -> int:
        channel_id = len(self._channels) + 1
        channel = Channel(id=channel_id, topic=topic, message_encoding=message_encoding,
                          schema_id=schema_id, metadata=dict(metadata))
        self._channels[channel_id] = channel
        self._chunk += _record_bytes(channel)
        return channel_id

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int,
                    sequence: int = 0) -> None:
        """Append one message record to the open chunk (closed once it passes chunk_size)."""
        chunk = self._chunk
        index = self._chunk_index.get(channel_id)
        if index is None:
            index = self._chunk_index[channel_id] = []
        index.append((log_time, len(chunk)))
        chunk += _MESSAGE_HEADER.pack(Opcode.MESSAGE, _MESSAGE_FIXED + len(data), channel_id,
                                      sequence, log_time, publish_time)
        chunk += data
        self.counts[channel_id] += 1
        self._note(log_time, 1)
        if len(chunk) > self.chunk_size:
            self._close_chunk()

    def add_messages(self, channel_ids: tuple, log_time: int, datas: tuple, publish_time: int,
                     sequence: int = 0) -> None:
        """
        Append one message on each of ``channel_ids`` (``datas`` in the same order), one time.

        The plant's state (fork_rate, joint_states, tyre_force): one call for three records.
        """
        chunk = self._chunk
        index = self._chunk_index
        pack = _MESSAGE_HEADER.pack
        for channel_id, data in zip(channel_ids, datas):
            entries = index.get(channel_id)
            if entries is None:
                entries = index[channel_id] = []
            entries.append((log_time, len(chunk)))
            chunk += pack(Opcode.MESSAGE, _MESSAGE_FIXED + len(data), channel_id, sequence,
                          log_time, publish_time)
            chunk += data
            self.counts[channel_id] += 1
        self._note(log_time, len(channel_ids))
        if len(chunk) > self.chunk_size:
            self._close_chunk()

    def _note(self, log_time: int, messages: int) -> None:
        """Count ``messages`` more in the open chunk, at ``log_time`` (its time span grows)."""
        if self._chunk_messages:
            if log_time < self._chunk_start:
                self._chunk_start = log_time
            if log_time > self._chunk_end:
                self._chunk_end = log_time
        else:
            self._chunk_start = self._chunk_end = log_time
        self._chunk_messages += messages

    def _close_chunk(self) -> None:
        """Write the open chunk and its message indexes (nothing if it holds no message)."""
        if not self._chunk_messages:
            return
        data = bytes(self._chunk)
        compressed = zstandard.compress(data)
        chunk = Chunk(compression='zstd', data=compressed, message_start_time=self._chunk_start,
                      message_end_time=self._chunk_end, uncompressed_crc=zlib.crc32(data),
                      uncompressed_size=len(data))
        start = self._stream.tell()
        record = _record_bytes(chunk)
        self._write(record)
        offsets, indexes = {}, bytearray()
        index_start = start + len(record)
        for channel_id, entries in self._chunk_index.items():
            offsets[channel_id] = index_start + len(indexes)
            indexes += _record_bytes(MessageIndex(channel_id=channel_id, records=entries))
        self._write(bytes(indexes))
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=self._chunk_start, message_end_time=self._chunk_end,
            chunk_start_offset=start, chunk_length=len(record), message_index_offsets=offsets,
            message_index_length=len(indexes), compression='zstd',
            compressed_size=len(compressed), uncompressed_size=len(data)))
        if self._closed_count:
            self.start_time = min(self.start_time, self._chunk_start)
            self.end_time = max(self.end_time, self._chunk_end)
        else:
            self.start_time, self.end_time = self._chunk_start, self._chunk_end
        self._closed_count += self._chunk_messages
        self._chunk_count += 1
        self._new_chunk()

    @property
    def message_count(self) -> int:
        return self._closed_count + self._chunk_messages

    def time_span(self) -> tuple:
        """(first, last) log time [ns] of every message so far, (None, None) before any."""
        spans = [(self.start_time, self.end_time)] if self._closed_count else []
        if self._chunk_messages:
            spans.append((self._chunk_start, self._chunk_end))
        if not spans:
            return None, None
        return min(a for a, _ in spans), max(b for _, b in spans)

    def add_metadata(self, name: str, data: dict) -> None:
        self._close_chunk()
        offset = self._stream.tell()
        record = _record_bytes(Metadata(name=name, metadata=dict(data)))
        self._write(record)
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(record), name=name))
        self._metadata_count += 1

    def flush(self) -> None:
        """Close the open chunk and flush the stream (no fsync)."""
        self._close_chunk()
        self._stream.flush()

    # ------------------------------------------------------------------ the summary
    def finish(self) -> None:
        """Write the last chunk, the data end, the summary, its offsets and the footer."""
        self._close_chunk()
        self._write(_record_bytes(DataEnd(self._crc)))
        summary_start = self._stream.tell()
        summary, offsets = bytearray(), []

        def group(opcode, records) -> None:
            begin = len(summary)
            for record in records:
                summary.extend(_record_bytes(record))
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + begin,
                                         group_length=len(summary) - begin))

        group(Opcode.SCHEMA, self._schemas.values())
        group(Opcode.CHANNEL, self._channels.values())
        group(Opcode.STATISTICS, [self.statistics()])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.ATTACHMENT_INDEX, [])
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        offset_start = summary_start + len(summary)
        for offset in offsets:
            summary.extend(_record_bytes(offset))
        crc = zlib.crc32(bytes(summary))
        crc = zlib.crc32(struct.pack('<BQQQ', Opcode.FOOTER, 20, summary_start, offset_start), crc)
        self._stream.write(bytes(summary))
        self._stream.write(_record_bytes(Footer(summary_start=summary_start,
                                                summary_offset_start=offset_start,
                                                summary_crc=crc)))
        self._stream.write(MAGIC)

    def statistics(self) -> Statistics:
        first, last = self.time_span()
        return Statistics(attachment_count=0, channel_count=len(self._channels),
                          channel_message_counts=dict(self.counts), chunk_count=self._chunk_count,
                          message_count=self.message_count, metadata_count=self._metadata_count,
                          message_start_time=first or 0, message_end_time=last or 0,
                          schema_count=len(self._schemas))
