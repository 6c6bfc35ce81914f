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
  been over the last :data:`TRACE_S`, as seen from the rig that moves on at v;
* :class:`PatchTrace`: the stretched-string tyre's contact patch, the string's shape under
  the wheel (its deflection drawn :data:`PATCH_SCALE` times larger). It is rebuilt from the
  states as the plant built it: the leading edge's equation over each state's interval, the
  same :class:`~shimmy_ros.model.string_tyre.Patch` of road points, so a recording draws
  it as the live rig does, with no topic of its own.

Foxglove takes JSON messages of its schemas by schema name (``foxglove.FrameTransforms``,
``foxglove.SceneUpdate``); the bridge (live and in replay) and the tests use these.
"""
from __future__ import annotations

import collections
import math

from shimmy_ros import names
from shimmy_ros.model.geometry import contact_point, contact_velocity, lateral_axis
from shimmy_ros.model.parameters import ShimmyParams, STRING_TYRES
from shimmy_ros.model.string_tyre import leading_edge_rate, Patch
from shimmy_ros.wire import strict_json

FRAME_TRANSFORMS_SCHEMA = 'foxglove.FrameTransforms'
SCENE_UPDATE_SCHEMA = 'foxglove.SceneUpdate'
#: the channels the bridge adds for the 3D panel
TF_TOPIC = '/tf'
SCENE_TOPIC = '/shimmy/scene'
#: arrow length per newton of side force [m/N]: the Magic Formula's 2000 N peak is 1 m
ARROW_M_PER_N = 5e-4
#: how long a stretch of the contact point's trace is kept [s of simulated time]
TRACE_S = 2.0
#: how many times larger the scene draws the string's deflection than it is (millimetres)
PATCH_SCALE = 20.0
#: a gap between states longer than this [s] starts the drawn patch afresh (a seek)
PATCH_GAP_S = 0.1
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
    return strict_json.dumps({'transforms': transforms(stamp_ns, y, delta, e)}).encode()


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


class PatchTrace:
    """
    The string tyre's patch, rebuilt from the states the scene is given.

    ``values``: the plant's parameters (e, v, sigma, tyre_contact_half_length, tyre_model);
    nothing is drawn unless the tyre is the stretched string.
    """

    def __init__(self) -> None:
        self.p = ShimmyParams()
        self.patch: Patch | None = None
        self.eta1 = self.travel = 0.0
        self.last_ns: int | None = None

    def use(self, values: dict) -> None:
        """Take the plant's parameters (as the scene learns them); the patch goes on."""
        known = {k: v for k, v in values.items() if k in ShimmyParams.__dataclass_fields__}
        self.p = self.p.with_(**known)
        if self.p.tyre_model not in STRING_TYRES:
            self.patch = None

    def add(self, stamp_ns: int, y: float, y_dot: float, delta: float, delta_dot: float) -> None:
        """One state: the leading edge over the interval since the last, then the laying."""
        p = self.p
        if p.tyre_model not in STRING_TYRES:
            return
        dt = 0.0 if self.last_ns is None else (stamp_ns - self.last_ns) * 1e-9
        self.last_ns = stamp_ns
        if self.patch is None or not 0.0 <= dt <= PATCH_GAP_S:
            self.eta1 = 0.0
            self.patch = Patch(p, self.travel, y, delta)
            return
        v_long, v_lat = contact_velocity(y_dot, delta, delta_dot, p.v, p.e)
        # d(eta1)/dt = f - r eta1 with the state held over the interval: its exact solution
        r = float(v_long) / p.sigma
        f = float(leading_edge_rate(v_lat, v_long, delta_dot, 0.0, p))
        decay = math.exp(-r * dt)
        self.eta1 = self.eta1 * decay + (f / r * (1.0 - decay) if r > 0 else f * dt)
        self.travel += p.v * dt
        self.patch.lay(self.travel, y, delta, self.eta1, p)

    def on_ground(self, y: float, delta: float) -> list:
        """Return the string's points (x, y) [m] in the rig's frame, deflection scaled."""
        if self.patch is None:
            return []
        xi, eta = self.patch.shape(self.travel, y, delta, self.eta1, self.p)
        x0, y0 = contact_point(y, delta, self.p.e)
        (rx, ry), (lx, ly) = (math.cos(delta), math.sin(delta)), lateral_axis(delta)
        k = PATCH_SCALE
        return [(float(x0 + a * rx + k * b * lx), float(y0 + a * ry + k * b * ly))
                for a, b in zip(xi, eta)]


def scene_update(stamp_ns: int, y: float, delta: float, Y: float, e: float, v: float,
                 trace: Trace, patch: list = ()) -> bytes:
    """
    ``foxglove.SceneUpdate`` JSON: the side-force arrow and the contact point's trace.

    ``patch``: the string tyre's points on the ground (:meth:`PatchTrace.on_ground`), drawn
    as a line beside the arrow where given.
    """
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
    entities = [entity('tyre_force', arrows=[arrow]), entity('contact_trace', lines=[line])]
    if patch:
        points = [{'x': px, 'y': py, 'z': 0.02} for px, py in patch]
        string = {**line, 'thickness': 0.03, 'points': points,
                  'color': {'r': 0.1, 'g': 0.3, 'b': 0.9, 'a': 1.0}}
        entities.append(entity('tyre_patch', lines=[string]))
    return strict_json.dumps({'deletions': [], 'entities': entities}).encode()
