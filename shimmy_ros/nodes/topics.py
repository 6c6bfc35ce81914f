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
The rig's topics as a subscriber sees them: known types and QoS, and discovery of the rest.

Shared by the nodes that take topics raw (recorder, Foxglove bridge) and the replay.
"""
from __future__ import annotations

from functools import lru_cache
import importlib

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from shimmy_ros import names
from shimmy_ros.nodes.qos import PUBLISHED, record_qos, RECORDING_QOS
from shimmy_ros.recording.bag import qos_entry


@lru_cache(maxsize=None)
def import_message_type(type_name: str):
    """
    Import the Python class of 'pkg/msg/Type' (or 'pkg/srv/Type').

    ROS 1's 'pkg/Type' (as some writers name schemas) means 'pkg/msg/Type'. ValueError for a
    name of neither form, ImportError or AttributeError where the type is not installed.
    """
    parts = type_name.split('/')
    if len(parts) == 2:
        parts.insert(1, 'msg')
    if len(parts) != 3 or not all(parts):
        raise ValueError(f'{type_name!r} is no message type name (pkg/msg/Type)')
    pkg, ns, name = parts
    return getattr(importlib.import_module(f'{pkg}.{ns}'), name)


def message_type(topic: names.Topic):
    """Return the message class of one of the rig's topics."""
    return import_message_type(topic.type)


def publisher(node, topic: names.Topic):
    """Make ``node``'s publisher of one of the rig's topics: its type, name and QoS."""
    return node.create_publisher(message_type(topic), topic.name, PUBLISHED[topic.qos])


def subscription(node, topic: names.Topic, callback, **kwargs):
    """Make ``node``'s subscription to one of the rig's topics, as its publisher offers it."""
    return node.create_subscription(message_type(topic), topic.name, callback,
                                    PUBLISHED[topic.qos], **kwargs)


def known(topic: str):
    """(message type, recording QoS) of one of the rig's topics by its full name, else None."""
    entry = names.BY_SHORT.get(topic.rsplit('/', 1)[-1])
    return None if entry is None else (message_type(entry), RECORDING_QOS[entry.qos])


def resolve(node, names) -> tuple:
    """
    Sort the topic names a node was given into ([(full name, type, QoS)], [full name]).

    The first list holds the rig's own topics (subscribed at once), the second the others,
    for :func:`discover`. Relative names resolve in the node's namespace.
    """
    ready, pending = [], []
    for name in names:
        full = node.resolve_topic_name(name)
        kind = known(full)
        if kind is not None:
            ready.append((full, *kind))
        else:
            pending.append(full)
    return ready, pending


def offered_qos(profile: QoSProfile) -> dict:
    """One QoS profile as a recording's ``offered_qos_profiles`` entry (rosbag2's YAML shape)."""
    return qos_entry(int(profile.history), profile.depth, int(profile.reliability),
                     int(profile.durability), profile.deadline.nanoseconds,
                     profile.lifespan.nanoseconds, int(profile.liveliness),
                     profile.liveliness_lease_duration.nanoseconds,
                     profile.avoid_ros_namespace_conventions)


def type_name_of(msg_type) -> str:
    module = msg_type.__module__.split('.')
    return f'{module[0]}/{module[1]}/{msg_type.__name__}'


def matching_qos(infos) -> QoSProfile:
    """Return a QoS that matches every publisher: best effort if any is, latched if all are."""
    best_effort = any(i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for i in infos)
    latched = all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
    return record_qos(ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
                      DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def discover(node, pending: list, what: str) -> list:
    """
    Return (topic, message type, QoS) for each topic of ``pending`` that has publishers now.

    Found topics leave ``pending``; one whose type cannot be imported leaves it with a
    warning ("cannot {what} TOPIC: ...").
    """
    if not pending:
        return []
    types = dict(node.get_topic_names_and_types())
    found = []
    for topic in list(pending):
        infos = node.get_publishers_info_by_topic(topic) if topic in types else []
        if not infos:
            continue
        pending.remove(topic)
        try:
            msg_type = import_message_type(types[topic][0])
        except (ImportError, AttributeError, ValueError) as exc:
            node.get_logger().warning(f'cannot {what} {topic}: {exc}')
            continue
        found.append((topic, msg_type, matching_qos(infos)))
    return found


def message_from_dict(msg_type, data: dict):
    """
    Make a message of ``msg_type`` from a dict (a JSON message, as Foxglove writes them).

    Fields missing from the dict keep their defaults; ``nsec`` is taken for ``nanosec``.
    ValueError (or TypeError) when a value does not fit its field.
    """
    msg = msg_type()
    for slot, kind in zip(msg.__slots__, msg.SLOT_TYPES):
        name = slot.lstrip('_')
        if name == 'check_fields':
            continue
        value = data.get(name, data.get('nsec') if name == 'nanosec' else None)
        if value is None:
            continue
        setattr(msg, name, _field_value(kind, value))
    return msg


def _field_value(kind, value):
    """Return a JSON value as the value of a field of rosidl type ``kind``."""
    nested = getattr(kind, 'namespaces', None)
    if nested is not None:   # a message
        if not isinstance(value, dict):
            raise ValueError(f'{kind.name} wants an object, got {value!r}')
        return message_from_dict(import_message_type('/'.join(nested + [kind.name])), value)
    element = getattr(kind, 'value_type', None)
    if element is not None and getattr(element, 'namespaces', None) is not None:
        if not isinstance(value, list):
            raise ValueError(f'a sequence of {element.name} wants a list, got {value!r}')
        return [_field_value(element, v) for v in value]
    return value
