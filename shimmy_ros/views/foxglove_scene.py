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
The 3D part of a Foxglove server: the rig's frames and scene, from the states it sends.

Used by the live bridge (:mod:`shimmy_ros.nodes.foxglove_bridge`) and by the replay of a
recording (:mod:`shimmy_ros.views.foxglove_playback`); no ROS import.

Two JSON channels (:mod:`shimmy_ros.views.scene`): ``/tf`` (``foxglove.FrameTransforms``)
from every ``joint_states``, and ``/shimmy/scene`` (``foxglove.SceneUpdate``: the side-force
arrow, the contact point's trace) at :data:`SCENE_HZ` of simulated time. With the URDF on
``/robot_description`` (forwarded as any topic) Foxglove's 3D panel shows the rig moving, in
step with the plots. The side force comes from ``tyre_force``, taken only while a client
watches the scene; ``e`` and ``v`` from the plant's parameters (asked once, then followed
through ``/parameter_events``).
"""
from __future__ import annotations

import threading

from foxglove import Channel, Schema
from shimmy_ros import names, table
from shimmy_ros.views.scene import (ANY_OBJECT, frame_transforms, FRAME_TRANSFORMS_SCHEMA,
                                    PatchTrace, SCENE_TOPIC, scene_update, SCENE_UPDATE_SCHEMA,
                                    TF_TOPIC, Trace)
from shimmy_ros.wire.cdr import float64_value, JointStateReader

#: scene updates per second of simulated time
SCENE_HZ = 30.0
#: the plant's parameters the scene is drawn with
#: the plant's parameters the scene draws with (the string tyre's patch: the last three)
GEOMETRY = ('e', 'v', 'tyre_model', 'sigma', 'tyre_contact_half_length')


def log_soon(channel: Channel, data: bytes, log_time: int) -> None:
    """
    Log one message from a thread of its own: a latched one again, for a client that just came.

    From a server callback (a client subscribed) the callback then returns at once.
    """
    threading.Thread(target=channel.log, args=(data,), kwargs={'log_time': log_time},
                     daemon=True).start()


def json_channel(topic: str, schema_name: str, context) -> Channel:
    return Channel(topic, message_encoding='json', context=context,
                   schema=Schema(name=schema_name, encoding='jsonschema', data=ANY_OBJECT))


class SceneChannels:
    """``/tf`` and ``/shimmy/scene`` for Foxglove's 3D panel, from the forwarded states."""

    def __init__(self, context, hold_tyre_force):
        self.tf = json_channel(TF_TOPIC, FRAME_TRANSFORMS_SCHEMA, context)
        self.scene = json_channel(SCENE_TOPIC, SCENE_UPDATE_SCHEMA, context)
        self.hold_tyre_force = hold_tyre_force   #: (bool) take tyre_force in ROS, or not
        self.reader = JointStateReader()
        self.trace = Trace()
        self.patch = PatchTrace()
        self.Y = 0.0
        self.geometry = {k: table.BY_NODE[(names.PLANT, k)].default for k in GEOMETRY}
        self.patch.use(self.geometry)
        self.geometry_known = False
        self.next_scene_ns = 0
        self.watchers: set = set()
        self.sent = 0   #: FrameTransforms sent

    def on_state(self, stamp_ns: int, data: bytes) -> None:
        """(capture thread) One joint_states: its transforms; the scene when it is due."""
        if not (self.tf.has_sinks() or self.scene.has_sinks()):
            return
        try:
            _, joints, position, velocity = self.reader.read(data)[:4]
            i, j = joints.index(names.LATERAL_JOINT), joints.index(names.STEER_JOINT)
            y, delta = position[i], position[j]
            rates = (velocity[i], velocity[j]) if len(velocity) == len(joints) else (0.0, 0.0)
        except (ValueError, IndexError):
            return   # the forwarder logged the message as it came; nothing to draw
        e = self.geometry['e']
        if self.tf.has_sinks():
            self.tf.log(frame_transforms(stamp_ns, y, delta, e), log_time=stamp_ns)
            self.sent += 1
        self.trace.add(stamp_ns, y, delta, e)
        self.patch.add(stamp_ns, y, rates[0], delta, rates[1])
        if self.scene.has_sinks() and stamp_ns >= self.next_scene_ns:
            self.next_scene_ns = stamp_ns + int(1e9 / SCENE_HZ)
            self.scene.log(scene_update(stamp_ns, y, delta, self.Y, e, self.geometry['v'],
                                        self.trace, self.patch.on_ground(y, delta)),
                           log_time=stamp_ns)

    def on_tyre_force(self, data: bytes) -> None:
        try:
            self.Y = float64_value(data)
        except ValueError:
            pass

    def watch(self, channel_id: int, client_id: int, watching: bool) -> bool:
        """(server thread) Say if the channel is the scene's; take tyre_force while watched."""
        if channel_id != self.scene.id():
            return channel_id == self.tf.id()
        (self.watchers.add if watching else self.watchers.discard)(client_id)
        self.hold_tyre_force(bool(self.watchers))
        return True

    def on_plant_parameters(self, values: dict) -> None:
        """Take the plant's geometry and tyre, asked or changed (other parameters left out)."""
        self.geometry.update({k: v if k == 'tyre_model' else float(v)
                              for k, v in values.items() if k in GEOMETRY})
        self.patch.use(self.geometry)
        self.geometry_known = True
