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
A node's parameters at its start, on the latched ``start_parameters`` topic.

Plant and controller publish every parameter they start with once, as a standard
``rcl_interfaces/msg/ParameterEvent`` (``new_parameters``, stamped with the node's clock),
on :data:`shimmy_ros.names.START_PARAMETERS` (transient local: :data:`..qos.LATCHED_QOS`
says why). A recorder keeps each in the file, so each run of the plant in one file has its
own parameters, also where the recorder outlived a plant and recorded the next one. Replay
sends a file's snapshots the same way (:func:`start_event`), so a recording of a replay can
be read back with the run's parameters.
"""
from __future__ import annotations

from rcl_interfaces.msg import ParameterEvent
from rclpy.parameter import Parameter
from shimmy_ros import names
from shimmy_ros.nodes.topics import publisher


def start_event(node: str, values: dict, stamp_ns: int) -> ParameterEvent:
    """
    Make the event that says ``values`` {name: value} are node ``node``'s (full name) at start.

    A value no ROS parameter can hold (an empty list: no type) is left out.
    """
    msg = ParameterEvent(node=node)
    msg.stamp.sec, msg.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
    for name, value in sorted(values.items()):
        try:
            msg.new_parameters.append(Parameter(name, value=value).to_parameter_msg())
        except (TypeError, ValueError, AttributeError):
            continue
    return msg


def publish_start_parameters(node) -> tuple:
    """Publish every parameter of ``node`` now, latched: (the publisher, keep it; the event)."""
    pub = publisher(node, names.START_PARAMETERS)
    values = {name: p.value for name, p in node.get_parameters_by_prefix('').items()}
    event = start_event(node.get_fully_qualified_name(), values,
                        node.get_clock().now().nanoseconds)
    pub.publish(event)
    return pub, event
