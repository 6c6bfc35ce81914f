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

"""The plant's packed CDR (:mod:`shimmy_ros.wire.cdr`) checked against rclpy's own."""
from __future__ import annotations

from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from shimmy_ros.wire.cdr import float64, JointStateWire
from std_msgs.msg import Float64


def matches_rclpy(wire: JointStateWire, names) -> bool:
    """
    Say if rclpy reads our bytes back as the message they stand for, at rclpy's length.

    rclpy leaves its serialization's padding bytes uninitialised, so the bytes themselves are
    compared by decoding, not one by one.
    """
    vals = ([1.5, -2.25], [3.0, 4.125], [-5.5, 6.0])
    ours = wire.pack(123, 456789, *vals)
    msg = deserialize_message(ours, JointState)
    ok_js = (msg.header.stamp.sec, msg.header.stamp.nanosec) == (123, 456789) and \
        msg.header.frame_id == '' and list(msg.name) == list(names) and \
        [list(msg.position), list(msg.velocity), list(msg.effort)] == [list(v) for v in vals]
    ok_js = ok_js and len(serialize_message(msg)) == len(ours)
    ok_f = deserialize_message(float64(-0.125), Float64).data == -0.125
    return ok_js and ok_f
