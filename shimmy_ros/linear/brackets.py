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
A root of a scalar function in a bracket, without scipy.optimize (plain Python).

Importing scipy.optimize costs half a second: every run's report computes a delay margin
(:mod:`shimmy_ros.linear.loop_delay`) and every ``shimmy analyze sweep`` refines its
crossings (:func:`shimmy_ros.linear.stability.crossings`); both take their roots here.
"""
from __future__ import annotations

from typing import Callable


def bracketed_root(f: Callable, a: float, b: float, xtol: float, maxiter: int = 200) -> float:
    """
    Return x in [a, b] with f(x) = 0, f(a) and f(b) of opposite signs (Illinois regula falsi).

    Superlinear (order 1.44 a step) and never leaves the bracket: each step keeps the side
    whose sign differs, and halves the value kept twice in a row. Stops when the bracket is
    narrower than ``xtol``, at an exact zero, when a step no longer moves, or after
    ``maxiter`` steps (at the middle of what is left).
    """
    fa, fb = f(a), f(b)
    if fa == 0.0:
        return a
    if fb == 0.0:
        return b
    side = 0
    for _ in range(maxiter):
        x = (a * fb - b * fa) / (fb - fa)
        if not min(a, b) <= x <= max(a, b):   # rounding: stay inside
            x = 0.5 * (a + b)
        fx = f(x)
        if fx == 0.0 or abs(b - a) <= xtol or x in (a, b):
            return x
        if (fx > 0) == (fb > 0):
            b, fb = x, fx
            if side == -1:
                fa *= 0.5
            side = -1
        else:
            a, fa = x, fx
            if side == 1:
                fb *= 0.5
            side = 1
    return 0.5 * (a + b)
