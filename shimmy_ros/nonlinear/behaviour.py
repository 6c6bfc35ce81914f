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
What a stretch of recorded fork angle does: one mode, a periodic orbit, or neither (no ROS).

A linear loop (the seed's tyres, the damper below its limit) grows or decays as one mode:
its growth rate and frequency are measured (:func:`shimmy_ros.linear.modes.measure`) and
set beside the model's eigenvalue. A loop that can saturate (the ``magic_formula`` tyre, or
a damper at its ``torque_limit``) may instead settle on a limit cycle: then the stretch's
last cycles repeat (:func:`shimmy_ros.nonlinear.cycles.settled_cycle`) and their amplitudes
and frequency are set beside the stable orbit the model has at those parameters
(:func:`shimmy_ros.nonlinear.diagram.predicted_orbit`). A stretch of such a loop that is
neither one mode nor settled is moving from one to the other: a transition, said as such
and not fitted.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
from shimmy_ros.linear.modes import measure, Mode
from shimmy_ros.model.control import Damper
from shimmy_ros.model.parameters import ShimmyParams
from shimmy_ros.nonlinear.cycles import Cycle, settled_cycle, swings
from shimmy_ros.nonlinear.diagram import predicted_orbit
from shimmy_ros.nonlinear.orbits import Orbit

#: the kinds of behaviour, as the report's JSON names them
KINDS = ('mode', 'orbit', 'transition', 'unmeasured')


@dataclass
class Behaviour:
    kind: str                          #: one of KINDS
    mode: Optional[Mode] = None        #: the one-mode fit (kind 'mode', or a poor fit)
    cycle: Optional[Cycle] = None      #: the settled orbit measured (kind 'orbit')
    orbit: Optional[Orbit] = None      #: the model's stable orbit there (kind 'orbit')
    swing: tuple = ()                  #: (first, last) swing of delta [rad] (a transition)
    why: str = ''                      #: why not measured, or why not settled

    def orbit_dict(self) -> Optional[dict]:
        """Give the JSON of a settled orbit: measured, the model's, and the relative errors."""
        if self.cycle is None:
            return None
        predicted = error = None
        if self.orbit is not None:
            o, c = self.orbit, self.cycle
            predicted = {k: v for k, v in o.as_dict().items() if k != 'value'}
            error = {'amplitude_delta': c.amplitude_delta / o.amplitude_delta - 1.0,
                     'amplitude_y': c.amplitude_y / o.amplitude_y - 1.0,
                     'frequency': c.frequency_hz * o.period - 1.0}
        return {'measured': self.cycle.as_dict(), 'predicted': predicted, 'error': error}

    def transition_dict(self) -> Optional[dict]:
        if self.kind != 'transition':
            return None
        first, last = self.swing
        return {'first_swing': first, 'last_swing': last,
                'trend': 'growing' if last > first else 'decaying', 'why': self.why}

    def note(self) -> str:
        """Say in words what the stretch does beyond its table row ('' for one clean mode)."""
        if self.kind == 'orbit':
            assert self.cycle is not None   # an orbit is a measured cycle
            return _orbit_note(self.cycle, self.orbit)
        if self.kind == 'transition':
            first, last = self.swing
            return (f'moving between the straight run and an orbit: the swing of delta '
                    f'{"grows" if last > first else "decays"} from {first:.4g} to {last:.4g} '
                    f'rad and has not settled ({self.why}); neither one mode nor an orbit, '
                    'so nothing is fitted')
        if self.kind == 'unmeasured':
            return f'not measured: {self.why}'
        return ''


def _orbit_note(c: Cycle, o: Optional[Orbit]) -> str:
    head = (f'ends on a periodic orbit (since t={c.since:.2f} s; its last {c.cycles} cycles '
            f'within {100 * c.change:.2g}%): |delta| {c.amplitude_delta:.5g} rad, |y| '
            f'{c.amplitude_y:.5g} m, {c.frequency_hz:.4f} Hz')
    if o is None:
        return head + '; the model has no stable orbit at these parameters'
    return (head + f"; the model's stable orbit: |delta| {o.amplitude_delta:.5g} rad "
            f'({100 * (c.amplitude_delta / o.amplitude_delta - 1):+.2f}%), |y| '
            f'{o.amplitude_y:.5g} m ({100 * (c.amplitude_y / o.amplitude_y - 1):+.2f}%), '
            f'{1 / o.period:.4f} Hz ({100 * (c.frequency_hz * o.period - 1):+.2f}%)')


def can_cycle(p: ShimmyParams, damper: Damper, t: np.ndarray, delta: np.ndarray) -> bool:
    """Say if the loop can have a limit cycle: a saturating tyre, or the damper at its limit."""
    if p.tyre_model == 'magic_formula':
        return True
    if damper.lam <= 0 or len(t) < 3:
        return False
    return bool(damper.lam * np.max(np.abs(np.gradient(delta, t))) >= damper.torque_limit)


def classify(t: np.ndarray, delta: np.ndarray, y: np.ndarray, p: ShimmyParams,
             damper: Damper) -> Behaviour:
    """
    Say what the stretch (t [s], delta [rad], y [m]) of a loop at these parameters does.

    Non-finite samples are left out (the one-mode fit counts them).
    """
    t, delta, y = (np.asarray(a, dtype=float) for a in (t, delta, y))
    finite = np.isfinite(t) & np.isfinite(delta) & np.isfinite(y)
    tf, df, yf = t[finite], delta[finite], y[finite]
    order = np.argsort(tf, kind='stable')
    tf, df, yf = tf[order], df[order], yf[order]
    nonlinear = can_cycle(p, damper, tf, df)
    why_not = ''
    if nonlinear:
        cycle, why_not = settled_cycle(tf, df, yf)
        if cycle is not None:
            return Behaviour('orbit', cycle=cycle,
                             orbit=predicted_orbit(p, damper, cycle.amplitude_delta))
    mode, why = measure(t, delta)
    if mode is None:
        return Behaviour('unmeasured', why=why)
    if mode.ok or not nonlinear:
        return Behaviour('mode', mode=mode)
    s = swings(tf, df)
    swing = (float(s.amplitude[0]), float(s.amplitude[-1])) if len(s.amplitude) else \
        (float(np.abs(df).max()), float(np.abs(df[-max(1, len(df) // 10):]).max()))
    return Behaviour('transition', mode=mode, swing=swing, why=why_not)
