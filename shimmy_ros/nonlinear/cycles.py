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
A settled periodic orbit measured in a recorded signal, cycle by cycle (pure numpy; no ROS).

A loop with a friction-limited tyre or a saturated damper does not grow or decay for ever: it
settles on a limit cycle, where one mode's growth rate says nothing. :func:`swings` cuts the
fork angle delta(t) into cycles (between its upward crossings of zero, with hysteresis, so
noise does not count as cycles) and gives each one's swing (half its peak-to-peak) and length;
:func:`settled_cycle` says whether the last cycles repeat (the swing changes by less than
:data:`SETTLED` over them): the amplitudes of delta and y and the period of that orbit, and
since when the run has been on it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from shimmy_ros.model.batch import SHIMMY_AMPLITUDE

#: the last this many cycles are compared; at least MIN_CYCLES must be there
CYCLES, MIN_CYCLES = 8, 4
#: a swing that changes by less than this share over those cycles is settled
SETTLED = 0.02
#: a crossing counts once the signal has passed this share of its final swing on each side
HYSTERESIS = 0.1


@dataclass
class Swings:
    """The cycles of a signal: their start times [s], swings [rad] and lengths [s]."""

    t: np.ndarray
    amplitude: np.ndarray
    period: np.ndarray
    bounds: np.ndarray    #: sample index of each cycle's start (and the last one's end)


@dataclass
class Cycle:
    """A settled periodic orbit at the end of a signal."""

    amplitude_delta: float   #: max |delta| over the compared cycles [rad]
    amplitude_y: float       #: max |y| over them [m]
    period: float            #: their mean length [s]
    cycles: int              #: how many were compared
    change: float            #: (largest - smallest swing) / mean swing among them
    since: float             #: [s] the run has been on the orbit (within SETTLED) since then

    @property
    def frequency_hz(self) -> float:
        return 1.0 / self.period

    def as_dict(self) -> dict:
        return {'amplitude_delta': self.amplitude_delta, 'amplitude_y': self.amplitude_y,
                'period': self.period, 'frequency_hz': self.frequency_hz,
                'cycles': self.cycles, 'change': self.change, 'since': self.since}


def swings(t: np.ndarray, delta: np.ndarray) -> Swings:
    """Cut delta(t) (sorted, finite) into cycles between its upward crossings of zero."""
    t = np.asarray(t, dtype=float)
    d = np.asarray(delta, dtype=float)
    empty = Swings(np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0, dtype=int))
    if len(d) < 4:
        return empty
    tail = np.abs(d[-max(4, len(d) // 5):]).max()
    h = max(HYSTERESIS * tail, 1e-12)
    side = np.where(d > h, 1, np.where(d < -h, -1, 0))
    marked = np.nonzero(side)[0]
    ups = marked[1:][(side[marked[:-1]] == -1) & (side[marked[1:]] == 1)]
    zero = np.nonzero((d[:-1] <= 0) & (d[1:] > 0))[0]
    if len(ups) < 2 or len(zero) == 0:
        return empty
    i = zero[np.clip(np.searchsorted(zero, ups) - 1, 0, len(zero) - 1)]
    frac = d[i] / (d[i] - d[i + 1])
    tc = t[i] + frac * (t[i + 1] - t[i])
    starts = i + 1
    hi = np.maximum.reduceat(d, starts)[:-1]
    lo = np.minimum.reduceat(d, starts)[:-1]
    return Swings(t=tc[:-1], amplitude=0.5 * (hi - lo), period=np.diff(tc), bounds=starts)


def settled_cycle(t: np.ndarray, delta: np.ndarray, y: np.ndarray) -> tuple:
    """
    (Cycle, '') when the signal ends on a periodic orbit, else (None, why not).

    ``t`` [s], ``delta`` [rad] and ``y`` [m]: one segment of a run, sorted and finite.
    """
    s = swings(t, delta)
    n = min(CYCLES, len(s.amplitude))
    if n < MIN_CYCLES:
        return None, f'{len(s.amplitude)} cycles at the end: fewer than {MIN_CYCLES}'
    a = s.amplitude[-n:]
    mean = float(a.mean())
    if mean <= SHIMMY_AMPLITUDE:
        return None, f'at the straight run (swing {mean:.2g} rad)'
    change = float((a.max() - a.min()) / mean)
    if change > SETTLED:
        return None, f'the swing still changes by {100 * change:.1f}% over its last {n} cycles'
    last = s.amplitude[-1]
    off = np.nonzero(np.abs(s.amplitude - last) > SETTLED * last)[0]
    first = int(off[-1]) + 1 if len(off) else 0
    span = slice(int(s.bounds[-n - 1]), int(s.bounds[-1]))
    return Cycle(amplitude_delta=float(np.abs(np.asarray(delta)[span]).max()),
                 amplitude_y=float(np.abs(np.asarray(y)[span]).max()),
                 period=float(s.period[-n:].mean()), cycles=n, change=change,
                 since=float(s.t[first])), ''
