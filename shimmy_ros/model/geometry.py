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
Where the rig's parts are, from its state (no ROS): the plane the equations of motion use.

The frame moves forward with the king pin at speed v (x forward, y to the left, z up). The
king pin sits at (0, y), held by the spring; the fork swings about it by delta, so the
tyre's contact point is ``e`` behind it along the fork, and the centre of mass ``f``
behind it: the contact point's lateral velocity in the wheel's own frame is then exactly
eq. (20), v_lat = -v sin(delta) - e delta_dot + y_dot cos(delta) (checked in the tests).
The side force Y acts at the contact point along the wheel's lateral axis.
Floats or numpy arrays.
"""
from __future__ import annotations

import numpy as np
from shimmy_ros.model.arrays import Real


def king_pin(y: Real) -> tuple:
    """(x, y) [m] of the king pin."""
    return np.zeros_like(np.asarray(y, dtype=float)), np.asarray(y, dtype=float)


def along_fork(y: Real, delta: Real, distance: Real) -> tuple:
    """(x, y) [m] of the point ``distance`` [m] behind the king pin along the fork."""
    delta = np.asarray(delta, dtype=float)
    return -distance * np.cos(delta), np.asarray(y, dtype=float) - distance * np.sin(delta)


def contact_point(y: Real, delta: Real, e: Real) -> tuple:
    """(x, y) [m] of the tyre's contact point: ``e`` [m] behind the king pin."""
    return along_fork(y, delta, e)


def centre_of_mass(y: Real, delta: Real, f: Real) -> tuple:
    """(x, y) [m] of the fork's centre of mass: ``f`` [m] behind the king pin."""
    return along_fork(y, delta, f)


def lateral_axis(delta: Real) -> tuple:
    """Return the unit (x, y) of the wheel's lateral axis: where the side force Y acts."""
    delta = np.asarray(delta, dtype=float)
    return -np.sin(delta), np.cos(delta)


def contact_velocity(y_dot: Real, delta: Real, delta_dot: Real, v: Real, e: Real) -> tuple:
    """(v_long, v_lat) [m/s] of the contact point in the wheel's frame (eqs. 20, 21)."""
    vx = v + e * np.sin(delta) * delta_dot          # ground frame: forward speed + swing
    vy = y_dot - e * np.cos(delta) * delta_dot
    c, s = np.cos(delta), np.sin(delta)
    return vx * c + vy * s, -vx * s + vy * c
