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
The rig's messages as CDR bytes, packed and read directly (no ROS import).

Building a ``sensor_msgs/JointState`` in Python and letting rclpy serialize it costs ~10 us
(every field assignment is type-checked); the plant sends one per step, with four Float64s.
Its layout never changes (two fixed joint names, three arrays of two doubles), so the bytes
are a template with the stamp and six doubles packed in: ~1 us. The plant checks the
template against rclpy's own serialization at start-up (``nodes.wire.matches_rclpy``) and
falls back to message objects if they ever disagree. The readers of a recording and the
Foxglove bridge read Float64 values and header stamps from the bytes with the same layout.

CDR (XCDR1, little endian): a 4-byte encapsulation header, then each field aligned to its
size counted from the end of the header.
"""
from __future__ import annotations

import struct

ENCAPSULATION = b'\x00\x01\x00\x00'   # CDR_LE, no options

_FLOAT64 = struct.Struct('<4sd')


def float64(value: float) -> bytes:
    """std_msgs/Float64 {data: value}."""
    return _FLOAT64.pack(ENCAPSULATION, value)


def float64_value(data: bytes) -> float:
    """
    Read the value of a serialized std_msgs/Float64.

    Either byte order (the encapsulation says which); ValueError if it is not 12 bytes.
    """
    if len(data) != 12:
        raise ValueError(f'a Float64 is 12 bytes, not {len(data)}')
    return struct.unpack_from('<d' if data[1] & 1 else '>d', data, 4)[0]


def header_stamp_ns(data: bytes) -> int:
    """
    Read the stamp [ns] of a serialized message that starts with a std_msgs/Header.

    Either byte order; ValueError if it is too short to hold one.
    """
    if len(data) < 12:
        raise ValueError(f'{len(data)} bytes hold no header stamp')
    sec, nanosec = struct.unpack_from('<iI' if data[1] & 1 else '>iI', data, 4)
    return sec * 1_000_000_000 + nanosec


class JointStateWire:
    """sensor_msgs/JointState with fixed names, empty frame_id and 2-element arrays."""

    def __init__(self, names):
        body = bytearray()

        def align(n):
            while len(body) % n:
                body.append(0)

        def string(s):
            align(4)
            raw = s.encode() + b'\x00'
            body.extend(struct.pack('<I', len(raw)))
            body.extend(raw)

        body.extend(b'\x00' * 8)          # stamp: sec (int32), nanosec (uint32)
        string('')                        # frame_id
        align(4)
        body.extend(struct.pack('<I', len(names)))
        for name in names:
            string(name)
        self.offsets = []
        n = len(names)
        for _ in range(3):                # position, velocity, effort
            align(4)
            body.extend(struct.pack('<I', n))
            align(8)
            self.offsets.append(len(body) + 4)
            body.extend(b'\x00' * (8 * n))
        self.n = n
        self.template = bytes(ENCAPSULATION + body)
        self._stamp = struct.Struct('<iI')
        self._doubles = struct.Struct(f'<{n}d')

    def pack(self, sec: int, nanosec: int, position, velocity, effort) -> bytes:
        buf = bytearray(self.template)
        self._stamp.pack_into(buf, 4, sec, nanosec)
        for off, values in zip(self.offsets, (position, velocity, effort)):
            self._doubles.pack_into(buf, off, *values)
        return bytes(buf)


class _Packer:
    """CDR fields appended in order, each aligned to its size (counted after the header)."""

    def __init__(self):
        self.body = bytearray()

    def align(self, n: int) -> None:
        self.body.extend(b'\x00' * (-len(self.body) % n))

    def uint32(self, value: int) -> None:
        self.align(4)
        self.body.extend(struct.pack('<I', value))

    def string(self, text: str) -> None:
        raw = text.encode() + b'\x00'
        self.uint32(len(raw))
        self.body.extend(raw)

    def payload(self) -> bytes:
        self.align(4)   # as Fast DDS pads a payload: zeros up to a multiple of 4
        return ENCAPSULATION + bytes(self.body)


def string(text: str) -> bytes:
    """std_msgs/String {data: text}: deterministic bytes (zero padding)."""
    out = _Packer()
    out.string(text)
    return out.payload()


def diagnostic_array(stamp_ns: int, statuses) -> bytes:
    """
    diagnostic_msgs/DiagnosticArray with an empty frame_id; deterministic bytes.

    ``statuses``: (level, name, message, hardware_id, [(key, value)]). rclpy's own
    serialisation leaves its padding uninitialised, so two equal messages could differ.
    """
    out = _Packer()
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    out.body.extend(struct.pack('<iI', sec, nanosec))
    out.string('')
    out.uint32(len(statuses))
    for level, name, message, hardware_id, values in statuses:
        out.body.append(level & 0xFF)
        for text in (name, message, hardware_id):
            out.string(text)
        out.uint32(len(values))
        for key, value in values:
            out.string(key)
            out.string(value)
    return out.payload()


def restamped(data: bytes, stamp_ns: int) -> bytes:
    """
    Return a serialized message whose first field is a ``builtin_interfaces/Time``, restamped.

    The stamp of rcl_interfaces/ParameterEvent, or of a std_msgs/Header, in either byte order.
    """
    if len(data) < 12:
        raise ValueError(f'{len(data)} bytes hold no stamp')
    buf = bytearray(data)
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    struct.pack_into('<iI' if data[1] & 1 else '>iI', buf, 4, sec, nanosec)
    return bytes(buf)


def _align(pos: int, n: int) -> int:
    """Offset ``pos`` moved up to a multiple of ``n`` counted from the end of the header."""
    return 4 + ((pos - 4 + n - 1) // n) * n


def joint_state(data: bytes) -> tuple:
    """
    Read a serialized sensor_msgs/JointState: (stamp ns, names, position, velocity, effort).

    Any writer's: either byte order, any names and array lengths. ValueError (with the reason)
    if the bytes are cut short or do not hold one.
    """
    try:
        end = '<' if data[1] & 1 else '>'
        sec, nanosec = struct.unpack_from(end + 'iI', data, 4)
        pos = 12
        frame_len = struct.unpack_from(end + 'I', data, pos)[0]
        pos = _align(pos + 4 + frame_len, 4)
        count = struct.unpack_from(end + 'I', data, pos)[0]
        pos += 4
        if count > len(data):
            raise ValueError(f'{count} names in {len(data)} bytes')
        joint_names = []
        for _ in range(count):
            pos = _align(pos, 4)
            n = struct.unpack_from(end + 'I', data, pos)[0]
            pos += 4
            if n == 0 or pos + n > len(data):
                raise ValueError('a name runs past the end')
            joint_names.append(data[pos:pos + n - 1].decode())
            pos += n
        arrays = []
        for _ in range(3):
            pos = _align(pos, 4)
            n = struct.unpack_from(end + 'I', data, pos)[0]
            pos += 4
            if n:
                pos = _align(pos, 8)
                arrays.append(struct.unpack_from(f'{end}{n}d', data, pos))
                pos += 8 * n
            else:
                arrays.append(())
    except (struct.error, IndexError, UnicodeDecodeError) as exc:
        raise ValueError(f'not a JointState ({len(data)} bytes): {exc}') from None
    return (sec * 1_000_000_000 + nanosec, tuple(joint_names), *arrays)


class JointStateReader:
    """
    :func:`joint_state` for a stream of messages, fast for the common case.

    A recording's joint states nearly always share one layout (the same names and array
    lengths): once one has been read, a message of the same length whose bytes up to the
    arrays are the same, and whose array lengths are too, is read at the known offsets in one
    unpack (~1 us instead of ~4).
    """

    def __init__(self):
        self._layouts = {}   #: payload length -> (head end, head bytes, Struct, names, lengths)

    def read(self, data: bytes) -> tuple:
        layout = self._layouts.get(len(data))
        if layout is not None and data[12:layout[0]] == layout[1]:
            _, _, fields, joint_names, lengths = layout
            sec, nanosec, *rest = fields.unpack_from(data, 4)
            arrays, i = [], 0
            for n in lengths:
                if rest[i] != n:
                    break
                arrays.append(tuple(rest[i + 1:i + 1 + n]))
                i += 1 + n
            else:
                return (sec * 1_000_000_000 + nanosec, joint_names, *arrays)
        out = joint_state(data)
        self._learn(data, out)
        return out

    def _learn(self, data: bytes, parsed: tuple) -> None:
        """Keep the layout of a message read the slow way: the offsets of its arrays."""
        try:
            end = '<' if data[1] & 1 else '>'
            pos = 12
            frame_len = struct.unpack_from(end + 'I', data, pos)[0]
            pos = _align(pos + 4 + frame_len, 4)
            count = struct.unpack_from(end + 'I', data, pos)[0]
            pos += 4
            for _ in range(count):
                pos = _align(pos, 4)
                pos += 4 + struct.unpack_from(end + 'I', data, pos)[0]
            head_end, fmt, at = pos, end + 'iI', 12   # at: where the format has got to
            for values in parsed[2:]:
                pos = _align(pos, 4)
                fmt += (f'{pos - at}x' if pos > at else '') + 'I'
                pos += 4
                at = pos
                if values:
                    pos = _align(pos, 8)
                    fmt += (f'{pos - at}x' if pos > at else '') + f'{len(values)}d'
                    pos += 8 * len(values)
                    at = pos
            fields = struct.Struct(fmt)
        except (struct.error, IndexError):
            return
        self._layouts[len(data)] = (head_end, data[12:head_end], fields, parsed[1],
                                    tuple(len(v) for v in parsed[2:]))
