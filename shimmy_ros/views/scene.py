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
The rig as Foxglove's 3D panel draws it: frame transforms and scene entities (no ROS import).

From a state (stamp, y, delta) and the side force Y:

* :func:`frame_transforms`: a ``foxglove.FrameTransforms`` (JSON) with the transforms of the
  URDF's joints (:mod:`shimmy_ros.views.urdf`): ``base`` -> ``carriage`` by y along y,
  ``carriage`` -> ``fork`` by delta about z, and the fixed ``fork`` -> ``wheel``, e behind;
* :class:`Trace` and :func:`scene_update`: a ``foxglove.SceneUpdate`` (JSON) with an arrow at
  the contact point along the wheel's lateral axis, as long as Y is large
  (:data:`ARROW_M_PER_N`), and the contact point's trace on the ground: where the tyre has
  been over the last :data:`TRACE_S`, as seen from the rig that moves on at v.

Foxglove takes JSON messages of its schemas by schema name (``foxglove.FrameTransforms``,
``foxglove.SceneUpdate``); the bridge (live and in replay) and the tests use these.
"""
from __future__ import annotations

import collections
import json
import math

from shimmy_ros import names
from shimmy_ros.physics.geometry import contact_point, lateral_axis

FRAME_TRANSFORMS_SCHEMA = 'foxglove.FrameTransforms'
SCENE_UPDATE_SCHEMA = 'foxglove.SceneUpdate'
#: the channels the bridge adds for the 3D panel
TF_TOPIC = '/tf'
SCENE_TOPIC = '/shimmy/scene'
#: arrow length per newton of side force [m/N]: the Magic Formula's 2000 N peak is 1 m
ARROW_M_PER_N = 5e-4
#: how long a stretch of the contact point's trace is kept [s of simulated time]
TRACE_S = 2.0
#: a JSON schema Foxglove accepts for its own schemas (it goes by the schema's name)
ANY_OBJECT = b'{"type": "object"}'


def _time(stamp_ns: int) -> dict:
    return {'sec': int(stamp_ns // 1_000_000_000), 'nsec': int(stamp_ns % 1_000_000_000)}


def _transform(stamp_ns, parent, child, xyz=(0.0, 0.0, 0.0), yaw=0.0) -> dict:
    return {'timestamp': _time(stamp_ns), 'parent_frame_id': parent, 'child_frame_id': child,
            'translation': dict(zip('xyz', map(float, xyz))),
            'rotation': {'x': 0.0, 'y': 0.0, 'z': math.sin(yaw / 2), 'w': math.cos(yaw / 2)}}


def transforms(stamp_ns: int, y: float, delta: float, e: float) -> list:
    """Return the transforms of the rig's frames at one state, parent to child."""
    return [_transform(stamp_ns, names.BASE_LINK, names.CARRIAGE_LINK, (0.0, y, 0.0)),
            _transform(stamp_ns, names.CARRIAGE_LINK, names.FORK_LINK, yaw=delta),
            _transform(stamp_ns, names.FORK_LINK, names.WHEEL_LINK, (-e, 0.0, 0.0))]


def frame_transforms(stamp_ns: int, y: float, delta: float, e: float) -> bytes:
    """``foxglove.FrameTransforms`` JSON of one state."""
    return json.dumps({'transforms': transforms(stamp_ns, y, delta, e)}).encode()


class Trace:
    """The contact point's last TRACE_S of positions (stamp ns, x, y) [m] in the rig's frame."""

    def __init__(self, seconds: float = TRACE_S):
        self.points = collections.deque()
        self.seconds = seconds

    def add(self, stamp_ns: int, y: float, delta: float, e: float) -> None:
        x, yc = contact_point(y, delta, e)
        self.points.append((stamp_ns, float(x), float(yc)))
        while self.points and stamp_ns - self.points[0][0] > self.seconds * 1e9:
            self.points.popleft()

    def on_ground(self, now_ns: int, v: float) -> list:
        """Return the trace as points on the ground, seen from the rig at ``now_ns``."""
        return [(x - v * (now_ns - t) * 1e-9, yc) for t, x, yc in self.points]


def scene_update(stamp_ns: int, y: float, delta: float, Y: float, e: float, v: float,
                 trace: Trace) -> bytes:
    """``foxglove.SceneUpdate`` JSON: the side-force arrow and the contact point's trace."""
    x, yc = contact_point(y, delta, e)
    ax, ay = lateral_axis(delta)
    sign = 1.0 if Y >= 0 else -1.0
    yaw = math.atan2(sign * ay, sign * ax)
    length = abs(Y) * ARROW_M_PER_N
    arrow = {'pose': {'position': {'x': float(x), 'y': float(yc), 'z': 0.05},
                      'orientation': {'x': 0.0, 'y': 0.0, 'z': math.sin(yaw / 2),
                                      'w': math.cos(yaw / 2)}},
             'shaft_length': 0.8 * length, 'shaft_diameter': 0.03,
             'head_length': 0.2 * length, 'head_diameter': 0.08,
             'color': {'r': 0.9, 'g': 0.1, 'b': 0.1, 'a': 1.0}}
    line = {'type': 0, 'pose': {'position': {'x': 0.0, 'y': 0.0, 'z': 0.0},
                                'orientation': {'x': 0.0, 'y': 0.0, 'z': 0.0, 'w': 1.0}},
            'thickness': 0.02, 'scale_invariant': False,
            'points': [{'x': px, 'y': py, 'z': 0.0} for px, py in trace.on_ground(stamp_ns, v)],
            'color': {'r': 0.1, 'g': 0.6, 'b': 0.1, 'a': 1.0}, 'colors': [], 'indices': []}

    def entity(entity_id, **shapes):
        return {'timestamp': _time(stamp_ns), 'frame_id': names.BASE_LINK, 'id': entity_id,
                'lifetime': {'sec': 0, 'nsec': 0}, 'frame_locked': False, 'metadata': [],
                'arrows': [], 'cubes': [], 'spheres': [], 'cylinders': [], 'lines': [],
                'triangles': [], 'texts': [], 'models': [], **shapes}
    return json.dumps({'deletions': [], 'entities': [
        entity('tyre_force', arrows=[arrow]), entity('contact_trace', lines=[line])]}).encode()
