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
The damper's law, as the controller node runs it and as the analysis closes the loop with it.

``T = -sat(lambda * delta_dot, torque_limit)`` (seed section 10, with the damper's
saturation): one function for the controller (:mod:`shimmy_ros.nodes.controller`), the
offline simulation, the batch runs, the orbit continuation and the basin of the straight
run. Floats or numpy arrays (a batch of runs).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np


def damping_torque(delta_dot, lam, torque_limit):
    """T [N m] = -lam * delta_dot [rad/s], saturated to +/- torque_limit [N m]."""
    T = -lam * delta_dot
    if isinstance(T, np.ndarray) or isinstance(torque_limit, np.ndarray):
        return np.clip(T, -torque_limit, torque_limit)
    return min(max(T, -torque_limit), torque_limit)


@dataclass(frozen=True)
class Damper:
    """
    The rig's damper: ``T = -sat(lam * delta_dot, torque_limit)``.

    ``lam`` [N m s/rad] is the gain (the parameter ``lambda``), ``torque_limit`` [N m] the
    most torque it gives. Either may be a numpy array (a batch of dampers).
    """

    lam: Any = 0.0
    torque_limit: Any = 2000.0

    def torque(self, delta_dot):
        """T [N m] for the fork rate ``delta_dot`` [rad/s] (float or array)."""
        return damping_torque(delta_dot, self.lam, self.torque_limit)

    @property
    def linear_gain(self):
        """
        The gain of the law about the straight run [N m s/rad]: what the linearisation sees.

        ``lam`` wherever the damper gives any torque at all (torque_limit > 0: a small
        delta_dot never saturates it); 0 for a damper limited to no torque.
        """
        return np.where(np.asarray(self.torque_limit) > 0, self.lam, 0.0) \
            if isinstance(self.lam, np.ndarray) or isinstance(self.torque_limit, np.ndarray) \
            else (self.lam if self.torque_limit > 0 else 0.0)

    def with_(self, **changes) -> 'Damper':
        """Return a copy with some fields changed."""
        return replace(self, **changes)
