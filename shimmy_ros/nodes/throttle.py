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
Log lines throttled before rclpy is asked: :class:`LogThrottle`.

rclpy's own ``throttle_duration_sec`` looks up its caller's frame and source line at every
call, throttled or not: 2 ms a call here. Where a bad input can come every step (a NaN
answer, a torque of 1e300 N m that blows the state up), that made each such step a
thousand times dearer than the physics; here the check is one clock read.
"""
from __future__ import annotations

import math
import time

#: the shortest wall time between two lines of one kind [s]
PERIOD_S = 1.0


class LogThrottle:
    """Say when a line of a kind may be logged again: once a ``period_s`` (wall clock)."""

    def __init__(self, period_s: float = PERIOD_S):
        self.period_s = float(period_s)
        self._said_at: dict = {}

    def due(self, kind: str) -> bool:
        """Return True (and count it as said) if a line of ``kind`` may be logged now."""
        now = time.monotonic()
        if now < self._said_at.get(kind, -math.inf) + self.period_s:
            return False
        self._said_at[kind] = now
        return True
