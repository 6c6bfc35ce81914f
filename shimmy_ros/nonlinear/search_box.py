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
The global search's box of starting states: its half-widths, its Sobol starts (no ROS).

Every periodic orbit of delta has a turning point (``delta_dot = 0``), so the box starts
there; the default is the physically meaningful box (:mod:`shimmy_ros.nonlinear.search`
says which).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
import math

import numpy as np
from shimmy_ros.model import batch
from shimmy_ros.model.parameters import ShimmyParams
from shimmy_ros.model.tyre import steady_side_force

#: the box's starting states per value, the runs' length [s]
SAMPLES, SECONDS = 256, 10.0
#: the default box's fork angle [rad], and its king pin's reach as a share of e
DELTA_BOX, Y_SHARE = 1.0, 0.6
#: the most starts a box takes a value, and the longest runs [s] (its memory and time)
MAX_SAMPLES, MAX_SECONDS = 20000, 600.0


@dataclass(frozen=True)
class SearchBox:
    """Half-widths of the starting states tried (delta_dot = 0 at each), and how many."""

    y: float          #: |y| [m]
    y_dot: float      #: |y_dot| [m/s]
    delta: float      #: |delta| [rad]
    samples: int = SAMPLES
    seconds: float = SECONDS
    seed: int = 0

    @classmethod
    def default(cls, p: ShimmyParams) -> 'SearchBox':
        """Return the physically meaningful box of ``p`` (the module says which)."""
        return cls(y=Y_SHARE * float(np.max(p.e)), y_dot=0.1 * float(np.max(p.v)),
                   delta=DELTA_BOX)

    def parsed(self, text: str) -> 'SearchBox':
        """Return this box with ``NAME=HALF_WIDTH,...`` (y, y_dot, delta, samples, seconds)."""
        changes: dict = {}
        for part in filter(None, (s.strip() for s in text.split(','))):
            name, _, value = part.partition('=')
            if name not in ('y', 'y_dot', 'delta', 'samples', 'seconds', 'seed'):
                raise ValueError(f'--search-box: {name!r} is not one of y, y_dot, delta, '
                                 'samples, seconds, seed')
            try:
                number = float(value)
            except ValueError:
                raise ValueError(f'--search-box {name}: not a number: {value!r}') from None
            if not (math.isfinite(number) and number >= 0):
                raise ValueError(f'--search-box {name}: a finite number >= 0, got {value}')
            if name in ('samples', 'seed') and number != int(number):
                raise ValueError(f'--search-box {name}: a whole number, got {value}')
            changes[name] = int(number) if name in ('samples', 'seed') else number
        box = replace(self, **changes)
        if not (1 <= box.samples <= MAX_SAMPLES and batch.MIN_DURATION <= box.seconds <=
                MAX_SECONDS and box.delta <= batch.MAX_DELTA and box.seed < 2 ** 32):
            raise ValueError(f'--search-box: samples in [1, {MAX_SAMPLES}], seconds in '
                             f'[{batch.MIN_DURATION:g}, {MAX_SECONDS:g}], delta <= '
                             f'{batch.MAX_DELTA:g} rad and seed < 2^32')
        return box

    def text(self) -> str:
        """Say the box in words."""
        return (f'{self.samples} starts in |y| <= {self.y:g} m, |y_dot| <= {self.y_dot:g} m/s, '
                f"|delta| <= {self.delta:g} rad, delta_dot = 0, Y the tyre's steady force at "
                f'the slip tan(delta), {self.seconds:g} s each')

    def as_dict(self) -> dict:
        return {'y': self.y, 'y_dot': self.y_dot, 'delta': self.delta, 'delta_dot': 0.0,
                'Y': 'steady force at the slip tan(delta)', 'samples': self.samples,
                'seconds': self.seconds, 'seed': self.seed}

    def edges(self, p: ShimmyParams) -> list:
        """
        Return a kick to each of the box's six faces: [{y0, y_dot0, delta0, Y0}].

        One half-width at a time, +-, the others at zero (delta_dot0 = 0; Y0 the steady
        force at the kick's fork angle): the largest kick of each kind the box holds.
        """
        out = []
        for name, half in (('y0', self.y), ('y_dot0', self.y_dot), ('delta0', self.delta)):
            for sign in (-1.0, 1.0):
                kick = {'y0': 0.0, 'y_dot0': 0.0, 'delta0': 0.0, name: sign * half}
                kick['Y0'] = float(steady_side_force(math.tan(kick['delta0']), p))
                out.append(kick)
        return out

    def starts(self, p: ShimmyParams, sets: int = 1) -> dict:
        """
        Return the box's starts {y0, y_dot0, delta0, Y0: (sets * samples,)} (Sobol, seeded).

        ``sets`` > 1: that many sets of ``samples``, one Sobol sequence on (each point of a
        search its own; the first set is the one of ``sets = 1``).
        """
        from scipy.stats import qmc
        count = self.samples * sets   # drawn as a power of 2 (Sobol's balance), the first kept
        u = qmc.Sobol(3, scramble=True, seed=self.seed).random_base2(
            max(0, math.ceil(math.log2(count))))[:count]
        w = 2.0 * u - 1.0
        delta = self.delta * w[:, 2]
        return {'y0': self.y * w[:, 0], 'y_dot0': self.y_dot * w[:, 1], 'delta0': delta,
                'Y0': steady_side_force(np.tan(delta), p, np)}

    def initial(self, p: ShimmyParams, copies: int) -> np.ndarray:
        """Return the dynamic states (n, copies * samples) of the box's starts, repeated."""
        st = self.starts(p)
        return batch.initial_states(p, copies * self.samples, np.tile(st['delta0'], copies),
                                    0.0, np.tile(st['y0'], copies),
                                    np.tile(st['y_dot0'], copies), np.tile(st['Y0'], copies))
