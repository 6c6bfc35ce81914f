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
Where a run starts: any full state, ``y0, y_dot0, delta0, delta_dot0, Y0`` (no ROS).

The plant's parameters of the same names (its start and ``~/reset``), a study's, a basin
map's, the damper design's check and the test fixture's kick all name a start this way. Two
tyres take only part of it: the no-slip tyre's ``y_dot`` and ``Y`` follow from its
constraint, and the stretched string's side force from its patch, laid undeformed at the
start (its ``Y0`` is not used).
"""
from __future__ import annotations

from typing import Any

#: the full state's components at the start, in the state's order (model.equations)
START = ('y0', 'y_dot0', 'delta0', 'delta_dot0', 'Y0')
#: each one's unit
START_UNITS = {'y0': 'm', 'y_dot0': 'm/s', 'delta0': 'rad', 'delta_dot0': 'rad/s', 'Y0': 'N'}
#: the start of a run when nothing is said: the plant's kick of 0.01 rad, at rest
DEFAULT_START = {'y0': 0.0, 'y_dot0': 0.0, 'delta0': 0.01, 'delta_dot0': 0.0, 'Y0': 0.0}


def start_vector(values: dict) -> list:
    """Return the full state [y, y_dot, delta, delta_dot, Y] of a start given by ``values``."""
    given: dict[str, Any] = {**DEFAULT_START, **{k: v for k, v in values.items() if k in START}}
    return [given[name] for name in START]


def unused_start(tyre_model: str) -> tuple:
    """Return the parts of a start ``tyre_model`` does not take (they follow from its state)."""
    return {'nonholonomic': ('y_dot0', 'Y0'), 'stretched_string': ('Y0',)}.get(tyre_model, ())
