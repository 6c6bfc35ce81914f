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
Reading an MCAP file that may be damaged: everything intact is read, the rest is named.

No ROS. The ``mcap`` library's stream reader stops (or raises) at the first bad byte; a
recording of a long run with one bad chunk still holds everything else. This walker reads
the file record by record itself:

* a file that cannot be a recording (missing, a directory, unreadable, empty, not MCAP)
  raises :class:`UnusableFile` with one line saying why;
* a chunk whose data does not decompress or fails its CRC is skipped, and the message
  indexes that follow it say how many messages and what time span were lost;
* a record whose length runs past the end is where the file was cut (truncated), unless
  a valid chunk follows further on (then the length itself was damaged: the bytes between
  are skipped and reading resumes there);
* schemas and channels also come from the summary section when it is intact, so messages
  in good chunks stay readable when the chunk that defined their channel is the bad one.

What was skipped is in :class:`Damage`, in words (:meth:`Damage.lines`).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from io import BytesIO
import mmap
import os
import struct
from typing import Iterator, Optional
import zlib

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import (Channel, Chunk, DataEnd, Footer, Header, Message, MessageIndex, Metadata,
                          Schema)

MAGIC = b'\x89MCAP0\r\n'
_U64 = struct.Struct('<Q')
#: a Message record's fixed fields: channel id, sequence, log time, publish time
_MESSAGE_HEAD = struct.Struct('<HIQQ')
_KNOWN = {int(op) for op in Opcode}
_READERS = {Opcode.HEADER: Header, Opcode.SCHEMA: Schema, Opcode.CHANNEL: Channel,
            Opcode.METADATA: Metadata,
            Opcode.DATA_END: DataEnd, Opcode.FOOTER: Footer}


class UnusableFile(Exception):
    """The input is not a recording at all (exit code 2); str() is one line."""


@dataclass
class SkippedChunk:
    number: int            #: 1-based, in file order
    reason: str
    messages: Optional[int]  #: from the message indexes after it (None: unknown)
    start_ns: int
    end_ns: int


@dataclass
class Damage:
    """What a read skipped or could not reach; empty for an intact file."""

    size: int = 0
    chunks: int = 0                       #: chunks met in the data section
    skipped: list = field(default_factory=list)   #: [SkippedChunk]
    cut_at: Optional[int] = None          #: byte offset where a record runs past the end
    resynced: list = field(default_factory=list)  #: [(from_byte, to_byte)] skipped bad bytes
    unknown_channel_messages: int = 0     #: messages whose channel definition was lost
    finished: bool = False                #: the file has its footer (writer closed it)
    notes: list = field(default_factory=list)     #: damage outside the chunks, in words
    last_log_ns: Optional[int] = None     #: log time of the last message read

    @property
    def damaged(self) -> bool:
        """Parts were skipped or a record is cut: the output covers only the intact part."""
        return bool(self.skipped or self.cut_at is not None or self.resynced or
                    self.unknown_channel_messages or self.notes)

    #: grows whenever something is skipped (readers reset per-message tracking)
    events: int = 0

    def lines(self, first_log_ns: Optional[int] = None) -> list:
        out = []
        for s in self.skipped:
            n = 'an unknown number of' if s.messages is None else str(s.messages)
            span = max(0, s.end_ns - s.start_ns) * 1e-9
            out.append(f'chunk {s.number} of {self.chunks} is corrupt ({s.reason}): skipped {n} '
                       f'messages, {span:.2f} s')
        for a, b in self.resynced:
            out.append(f'bad record at byte {a}: skipped {b - a} bytes to the next intact chunk')
        if self.unknown_channel_messages:
            out.append(f'{self.unknown_channel_messages} messages skipped: the chunk that '
                       'defined their channel is corrupt')
        out.extend(self.notes)
        if self.cut_at is not None:
            upto = ''
            if self.last_log_ns is not None and first_log_ns is not None:
                upto = f', {(self.last_log_ns - first_log_ns) * 1e-9:.2f} s of messages'
            out.append(f'truncated: the file ends inside a record at byte {self.cut_at} of '
                       f'{self.size}; read up to there{upto}')
        elif not self.finished and not self.notes:
            span = ''
            if self.last_log_ns is not None and first_log_ns is not None:
                span = f' ({(self.last_log_ns - first_log_ns) * 1e-9:.2f} s of messages)'
            out.append(f'unfinished: the file ends at byte {self.size} without its summary (the '
                       f'writer was stopped before closing it); read everything up to there'
                       f'{span}')
        return out


def recording_file(path) -> str:
    """
    Return the MCAP file a path names: itself, or the one .mcap of a rosbag2 folder.

    ``ros2 bag`` takes the bag's folder; so does every command here. UnusableFile when a folder
    holds no .mcap file, or several (a split bag: name the one to read).
    """
    p = os.fspath(path)
    if not os.path.isdir(p):
        return p
    found = sorted(f for f in os.listdir(p) if f.endswith('.mcap'))
    if len(found) == 1:
        return os.path.join(p, found[0])
    if not found:
        raise UnusableFile('is a directory with no MCAP file in it, not an MCAP recording')
    raise UnusableFile(f'is a folder of {len(found)} MCAP files (a split bag): name the one to '
                       f'read ({", ".join(found[:4])}{", ..." if len(found) > 4 else ""})')


def _open(path) -> tuple:
    """(mmap or bytes, size); raises UnusableFile with the reason."""
    p = recording_file(path)
    try:
        fh = open(p, 'rb')
    except FileNotFoundError:
        raise UnusableFile('no such file') from None
    except PermissionError:
        raise UnusableFile('cannot be read: permission denied') from None
    except OSError as exc:
        raise UnusableFile(f'cannot be read: {exc.strerror or exc}') from None
    with fh:
        size = os.fstat(fh.fileno()).st_size
        if size == 0:
            raise UnusableFile('is empty (0 bytes): not an MCAP recording')
        try:
            data = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
        except (OSError, ValueError):
            data = fh.read()
    problem = _not_a_recording(bytes(data[:8]), size)
    if problem:
        if isinstance(data, mmap.mmap):
            data.close()
        raise UnusableFile(problem)
    return data, size


def _not_a_recording(head: bytes, size: int) -> Optional[str]:
    """Say why a file that starts with ``head`` cannot be a recording (None: it may be)."""
    if head != MAGIC:
        what = 'text' if all(32 <= c < 127 or c in (9, 10, 13) for c in head) else 'binary data'
        return f'is not an MCAP file (starts with {what} {head!r}, not the MCAP magic)'
    if size < 8 + 9:
        return f'is cut short ({size} bytes): no record after the MCAP magic'
    return None


def _parse(cls, content: bytes):
    stream = ReadDataStream(BytesIO(content))
    return cls.read(stream, len(content)) if cls is Message else cls.read(stream)


def _chunk_at(data, pos: int, size: int) -> Optional[tuple]:
    """(Chunk, end) if a well-formed chunk record starts at pos, else None."""
    if pos + 9 > size or data[pos] != Opcode.CHUNK:
        return None
    length = _U64.unpack_from(data, pos + 1)[0]
    end = pos + 9 + length
    if end > size or length < 8 * 3 + 4 + 4 + 8:
        return None
    c = pos + 9
    start_ns, end_ns, usize = struct.unpack_from('<QQQ', data, c)
    crc, clen = struct.unpack_from('<II', data, c + 24)
    if clen > 16 or c + 32 + clen + 8 > end:
        return None
    try:
        compression = bytes(data[c + 32:c + 32 + clen]).decode()
    except UnicodeDecodeError:
        return None
    if compression not in ('', 'zstd', 'lz4'):
        return None
    dlen = _U64.unpack_from(data, c + 32 + clen)[0]
    if c + 32 + clen + 8 + dlen != end:
        return None
    body = bytes(data[c + 40 + clen:end])
    return Chunk(compression=compression, data=body, message_end_time=end_ns,
                 message_start_time=start_ns, uncompressed_crc=crc, uncompressed_size=usize), end


def _chunk_records(chunk: Chunk) -> list:
    """Read the records in a chunk; raises ValueError (with the reason) if it is corrupt."""
    try:
        if chunk.compression == 'zstd':
            import zstandard
            raw = zstandard.ZstdDecompressor().decompress(chunk.data,
                                                          max_output_size=chunk.uncompressed_size)
        elif chunk.compression == 'lz4':
            import lz4.frame
            raw = lz4.frame.decompress(chunk.data)
        else:
            raw = chunk.data
    except Exception as exc:  # noqa: BLE001 - any decoder error means this chunk is lost
        raise ValueError(f'{chunk.compression} data does not decompress: '
                         f'{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}') \
            from None
    if len(raw) != chunk.uncompressed_size:
        raise ValueError(f'{len(raw)} bytes decompressed, {chunk.uncompressed_size} expected')
    if chunk.uncompressed_crc and zlib.crc32(raw) != chunk.uncompressed_crc:
        raise ValueError('CRC mismatch')
    out, pos, n = [], 0, len(raw)
    while pos < n:
        if pos + 9 > n:
            raise ValueError('a record is cut at the end of the chunk')
        op = raw[pos]
        length = _U64.unpack_from(raw, pos + 1)[0]
        end = pos + 9 + length
        if end > n:
            raise ValueError('bad record length inside the chunk')
        if op == Opcode.MESSAGE:   # the bulk of a file: read directly, 2-3x faster
            if end - pos < 9 + 22:
                raise ValueError('a malformed Message record')
            channel_id, sequence, log_time, publish_time = _MESSAGE_HEAD.unpack_from(raw, pos + 9)
            out.append(Message(channel_id=channel_id, log_time=log_time,
                               data=raw[pos + 9 + 22:end], publish_time=publish_time,
                               sequence=sequence))
            pos = end
            continue
        cls = {Opcode.SCHEMA: Schema, Opcode.CHANNEL: Channel}.get(op)
        if cls is not None:
            try:
                out.append(_parse(cls, raw[pos + 9:end]))
            except Exception:  # noqa: BLE001
                raise ValueError(f'a malformed {cls.__name__} record') from None
        pos = end
    return out


def _summary_definitions(data, size: int) -> list:
    """Schemas and channels of an intact summary section ([] if there is none)."""
    try:
        if bytes(data[size - 8:]) != MAGIC or data[size - 8 - 29] != Opcode.FOOTER:
            return []
        footer = _parse(Footer, bytes(data[size - 8 - 20:size - 8]))
        pos, end = footer.summary_start, size - 8 - 29
        if not 8 <= pos <= end:
            return []
        out = []
        while pos + 9 <= end:
            op = data[pos]
            length = _U64.unpack_from(data, pos + 1)[0]
            if pos + 9 + length > end:
                return out
            if op in (Opcode.SCHEMA, Opcode.CHANNEL):
                out.append(_parse(Schema if op == Opcode.SCHEMA else Channel,
                                  bytes(data[pos + 9:pos + 9 + length])))
            pos += 9 + length
        return out
    except Exception:  # noqa: BLE001 - a damaged summary is only a lost shortcut
        return []


def _next_chunk(data, pos: int, size: int) -> Optional[int]:
    """Offset of the next well-formed chunk record after pos, or None."""
    p = pos
    while True:
        p = data.find(bytes([Opcode.CHUNK]), p + 1)
        if p < 0 or p + 9 > size:
            return None
        if _chunk_at(data, p, size) is not None:
            return p


def read_records(path, damage: Optional[Damage] = None) -> Iterator[object]:
    """
    Every intact record (chunk contents broken out), in file order.

    Raises :class:`UnusableFile` before yielding anything if the file is not a recording;
    ``damage`` (if given) is filled as the read goes.
    """
    damage = damage if damage is not None else Damage()
    data, size = _open(path)
    try:
        yield from _Walker(data, size, damage).records()
    finally:
        if isinstance(data, mmap.mmap):
            data.close()   # every record yielded holds copies of its bytes, not views


class _Walker:
    """One walk over a file's records: what is intact is yielded, the rest noted in ``damage``."""

    def __init__(self, data, size: int, damage: Damage):
        self.data, self.size, self.damage = data, size, damage
        damage.size = size
        self.known_channels = set()
        #: the last chunk skipped, until its message indexes have said what it held
        self.pending_skip: Optional[SkippedChunk] = None

    def records(self) -> Iterator[object]:
        for rec in _summary_definitions(self.data, self.size):
            if isinstance(rec, Channel):
                self.known_channels.add(rec.id)
            yield rec
        pos = 8
        while pos < self.size:
            if pos + 9 > self.size:
                self.damage.cut_at = pos
                return
            op = self.data[pos]
            end = pos + 9 + _U64.unpack_from(self.data, pos + 1)[0]
            if op not in _KNOWN or op == 0 or end > self.size:
                pos = self._resync(pos)
                if pos is None:
                    return
                continue
            if op == Opcode.CHUNK:
                yield from self._chunk(pos)
            elif op == Opcode.MESSAGE_INDEX:
                self._message_index(pos, end)
            elif op in _READERS:
                rec = self._record(op, pos, end)
                if rec is not None:
                    yield rec
                if op == Opcode.DATA_END:
                    _check_data_end(self.data, pos, self.size, rec, self.damage)
                    return
            elif op == Opcode.MESSAGE:   # unchunked messages (other writers)
                rec = self._unchunked_message(pos, end)
                if rec is not None:
                    yield rec
            pos = end

    def _resync(self, pos: int) -> Optional[int]:
        """Skip a bad record at pos: the next intact chunk's offset, None where the file ends."""
        nxt = _next_chunk(self.data, pos, self.size)
        if nxt is None:
            self.damage.cut_at = pos
        else:
            self.damage.resynced.append((pos, nxt))
            self.damage.events += 1
        return nxt

    def _chunk(self, pos: int) -> Iterator[object]:
        """Yield the records of the chunk at pos; a corrupt chunk is skipped and noted."""
        damage = self.damage
        damage.chunks += 1
        self.pending_skip = None
        parsed = _chunk_at(self.data, pos, self.size)
        try:
            if parsed is None:
                raise ValueError('malformed chunk header')
            records = _chunk_records(parsed[0])
        except ValueError as exc:
            chunk = parsed[0] if parsed else None
            self.pending_skip = SkippedChunk(damage.chunks, str(exc), None,
                                             chunk.message_start_time if chunk else 0,
                                             chunk.message_end_time if chunk else 0)
            damage.skipped.append(self.pending_skip)
            damage.events += 1
            return
        for rec in records:
            if isinstance(rec, Channel):
                self.known_channels.add(rec.id)
            elif isinstance(rec, Message):
                if rec.channel_id not in self.known_channels:
                    damage.unknown_channel_messages += 1
                    damage.events += 1
                    continue
                damage.last_log_ns = rec.log_time if damage.last_log_ns is None \
                    else max(damage.last_log_ns, rec.log_time)
            yield rec

    def _message_index(self, pos: int, end: int) -> None:
        """Count the messages a skipped chunk held, from its message index."""
        if self.pending_skip is None:
            return
        try:
            idx = _parse(MessageIndex, bytes(self.data[pos + 9:end]))
            self.pending_skip.messages = (self.pending_skip.messages or 0) + len(idx.records)
        except Exception:  # noqa: BLE001 - a damaged index only leaves the count unknown
            pass

    def _record(self, op: int, pos: int, end: int):
        """Read a record outside the chunks (header, schema, channel, ...); None if damaged."""
        try:
            rec = _parse(_READERS[op], bytes(self.data[pos + 9:end]))
        except Exception:  # noqa: BLE001 - a damaged record outside chunks: skip it
            return None
        if isinstance(rec, Channel):
            self.known_channels.add(rec.id)
        return rec

    def _unchunked_message(self, pos: int, end: int):
        try:
            rec = _parse(Message, bytes(self.data[pos + 9:end]))
        except Exception:  # noqa: BLE001
            return None
        return rec if rec.channel_id in self.known_channels else None


def _check_data_end(data, pos: int, size: int, data_end, damage: Damage) -> None:
    """
    Check the CRCs that cover what is outside the chunks.

    The data section's (in DataEnd) and the summary's (in the footer); sets damage.finished when
    the footer is intact.
    """
    crc = getattr(data_end, 'data_section_crc', 0)
    if crc and zlib.crc32(data[:pos]) != crc and not damage.skipped and not damage.resynced:
        damage.notes.append('data section CRC mismatch: a record outside the chunks is '
                            'damaged (the chunks themselves are intact and were read)')
    ok = size >= pos + 8 + 37 and bytes(data[size - 8:]) == MAGIC and \
        data[size - 8 - 29] == Opcode.FOOTER
    if not ok:
        damage.notes.append(f'truncated or damaged after the data section (byte {pos} of '
                            f'{size}): its summary and footer are missing; all the data was '
                            'read')
        return
    try:
        footer = _parse(Footer, bytes(data[size - 8 - 20:size - 8]))
    except Exception:  # noqa: BLE001
        damage.notes.append('the footer is damaged')
        return
    if footer.summary_crc and footer.summary_start and \
            zlib.crc32(data[footer.summary_start:size - 8 - 4]) != footer.summary_crc:
        damage.notes.append('summary section CRC mismatch: the index at the end of the file '
                            'is damaged (the data was read without it)')
        return
    damage.finished = True
