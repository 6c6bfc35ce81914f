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
The model's domain: where its tyre holds, and when a motion leaves it (numpy; no ROS).

Every tyre model here is a wheel's that rolls forwards: the side slip is ``v_lat / v_long``
and the relaxation takes ``sigma / v_long`` seconds, ``v_long = v cos(delta) + y_dot
sin(delta)`` being the contact point's speed along the wheel (eq. 21,
:func:`shimmy_ros.model.equations.longitudinal_speed`). Where ``v_long <= 0`` the contact
point stands or rolls backwards: the slip means nothing, and the plant's convention (it
takes ``|v_long|``) and the signed one give different motions from there on. What a
simulation does there is the model's, not the rig's.

The bound: the model holds while ``v_long > DOMAIN_V_LONG``, with ``DOMAIN_V_LONG = 0``. Zero and
not a margin above it: the models are continuous down to it (the relaxation slows, the
slip grows), and a margin would flag a real rig's slow wobble; what is said beside the flag
is the least ``v_long``, so how near a motion came is there too. A fork turned past 90
degrees (a full turn, a wheel going backwards) has ``v cos(delta) < 0`` and leaves with it.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Optional

import numpy as np

#: the model holds while the contact point's longitudinal speed is above this [m/s]
DOMAIN_V_LONG = 0.0


def outside(v_long: Any) -> Any:
    """Say where the model is outside its domain (``v_long <= DOMAIN_V_LONG``; NaN: outside)."""
    return ~(np.asarray(v_long) > DOMAIN_V_LONG)


@dataclass(frozen=True)
class DomainExit:
    """How a motion left the model's domain: when, for how long, how far."""

    first_s: float          #: when it first left [s]
    total_s: float          #: how long it was outside, in all [s]
    times: int              #: how many times it left
    least_v_long: float     #: the least longitudinal speed of the contact point [m/s]

    def text(self) -> str:
        """Say it in words, as the reports do."""
        again = f', {self.times} times' if self.times > 1 else ''
        return (f'the contact point moved backwards (v_long <= {DOMAIN_V_LONG:g} m/s, down to '
                f'{self.least_v_long:.3g} m/s) from t = {self.first_s:.3f} s, for '
                f"{self.total_s:.3f} s in all{again}: outside the tyre model's domain; what "
                "it does there is the model's, not the rig's")

    def as_dict(self) -> dict:
        return {'first_s': self.first_s, 'total_s': self.total_s, 'times': self.times,
                'least_v_long': self.least_v_long}


def domain_exit(t: np.ndarray, v_long: np.ndarray) -> Optional[DomainExit]:
    """
    Return how the samples ``v_long`` [m/s] at times ``t`` [s] left the domain (None: never).

    A sample outside counts for the interval up to the next one (the last for the median
    interval).
    """
    t, v_long = np.asarray(t, dtype=float), np.asarray(v_long, dtype=float)
    if not len(t):
        return None
    out = outside(v_long)
    if not np.any(out):
        return None
    dt = np.diff(t)
    width = np.append(dt, np.median(dt) if len(dt) else 0.0)
    starts = np.count_nonzero(out[1:] & ~out[:-1]) + int(out[0])
    finite = v_long[np.isfinite(v_long)]
    return DomainExit(first_s=float(t[np.argmax(out)]), total_s=float(np.sum(width[out])),
                      times=int(starts), least_v_long=float(np.min(finite)) if len(finite)
                      else -math.inf)
