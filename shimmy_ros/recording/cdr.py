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
