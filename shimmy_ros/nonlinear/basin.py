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
How large a kick the damper survives: the basin of the straight run (numpy; no ROS).

:func:`kick_threshold` finds the smallest initial fork angle delta0 (from rest, y0 = 0, a
given delta_dot0) whose run ends on a shimmy orbit rather than at the straight run, by
batches of runs that narrow the bracket; :func:`basin_map` runs a whole grid over two of (a
parameter, delta0, delta_dot0) as one batch. Both use :func:`shimmy_ros.model.batch.run`:
the plant's equations and integrator and the damper's law, numpy over every run at once.
"""
from __future__ import annotations

from dataclasses import dataclass, fields
import math
from typing import Optional

import numpy as np
from shimmy_ros.linear import delay_roots as dr
from shimmy_ros.linear.linearise import eigenvalues
from shimmy_ros.model import batch, control
from shimmy_ros.model.arrays import Values
from shimmy_ros.model.control import Damper, with_value
from shimmy_ros.model.parameters import NUMERIC, ShimmyParams, STEP
from shimmy_ros.model.start import START

#: the axes a map can have besides the parameters: the start state (any part of it)
KICK_AXES = START
#: a cell of a map: the run ended in shimmy, died away, or left the model's domain (the
#: contact point stood or moved backwards: what it did after is the model's, not a rig's)
SHIMMY, DECAYS, OUTSIDE = 'shimmy', 'decays', 'outside'
#: the parameters (besides the model's) an axis can be: the damper's
LOOP_AXES = control.NAMES
#: how long each run lasts by default [s]: a run that starts near the threshold lingers by the
#: unstable orbit before it leaves it either way (seen: 10 s misjudged two of them); the most
DURATION, MAX_DURATION = 20.0, 600.0
#: the most distinct loops of a map with a loop delay (each its delayed roots, ~20 ms)
MAX_DELAYED_LOOPS = 2000


@dataclass
class Threshold:
    status: str                     #: 'threshold' | 'always' | 'never' | 'not monotone'
    value: Optional[float]          #: the smallest delta0 [rad] that ends in shimmy
    bracket: tuple                  #: (largest delta0 that did not, smallest that did)
    tested: np.ndarray              #: every delta0 run
    shimmy: np.ndarray              #: which of them ended in shimmy
    amplitude: np.ndarray           #: and their final amplitudes [rad]
    #: which of them left the model's domain (the contact point stood or moved backwards)
    #: or its range (|delta| past batch.MAX_DELTA, where a batch stops a run)
    outside: Optional[np.ndarray] = None
    #: the straight run's linear growth rate [1/s] (its delay's too; NaN: faults, none)
    linear_growth: float = math.nan

    @property
    def first_outside(self) -> Optional[float]:
        """Return the smallest kick [rad] whose run left the model's domain (None: none did)."""
        if self.outside is None or not np.any(self.outside):
            return None
        return float(np.min(np.asarray(self.tested)[self.outside]))

    @property
    def known(self) -> bool:
        """
        Say if the verdict holds: no run it rests on left the model's domain.

        'always' and 'never' rest on every kick; a threshold on the kicks up to it.
        """
        first = self.first_outside
        if self.status == 'always' and self.linear_growth > 0:
            return True   # the straight run is linearly unstable: every kick grows
        return first is None or (self.value is not None and self.value < first)

    def as_dict(self) -> dict:
        outside = int(np.sum(self.outside)) if self.outside is not None else 0
        return {'status': self.status if self.known else 'unknown',
                'linear_growth': self.linear_growth,
                'delta0': self.value if self.known else None, 'bracket': list(self.bracket),
                'runs': len(self.tested), 'outside': outside,
                **({} if math.isfinite(self.linear_growth) else {
                    'linear_growth_note': 'no linear model has lost answers or a jittered '
                                          'delay'}),
                'first_kick_outside': self.first_outside,
                **({} if self.known else {'reason': unknown_reason(self)})}


def unknown_reason(th: Threshold) -> str:
    """Say why a threshold's verdict is unknown: runs it rests on left the domain."""
    outside = 0 if th.outside is None else int(np.sum(th.outside))
    return (f"{outside} of the {len(th.tested)} kicks left the model's domain "
            f'(the contact point stood or moved backwards) or its range (|delta| past '
            f'{batch.MAX_DELTA:g} rad, where a run is stopped), the smallest delta0 = '
            f"{th.first_outside:.5g} rad: what they did after is the model's, not a rig's")


def _runs(p, damper, delta0, delta_dot0, duration, dt, start=None) -> batch.BatchResult:
    delta0 = np.atleast_1d(np.asarray(delta0, dtype=float))
    rest = {n: v for n, v in (start or {}).items() if n not in ('delta0', 'delta_dot0')}
    return batch.run(p, damper, batch.initial_states(p, len(delta0), delta0, delta_dot0,
                                                     **rest), duration, dt)


def kick_threshold(p: ShimmyParams, damper: Damper, delta_dot0: float = 0.0,
                   lo: float = 1e-4, hi: float = 0.5, duration: float = DURATION,
                   dt: float = STEP, per_round: int = 24, rounds: int = 4,
                   start: Optional[dict] = None) -> Threshold:
    """
    Find the smallest kick delta0 in [lo, hi] that ends in shimmy, to about (hi - lo) / 24^rounds.

    ``start``: the rest of the start state (y0 [m], y_dot0 [m/s], Y0 [N]; at rest by default).

    Every round runs ``per_round`` kicks as one batch, between the largest that ended at the
    straight run and the smallest that ended in shimmy. A basin whose kicks do not part
    cleanly (a larger one that ends at the straight run) is said ('not monotone').
    """
    th = kick_thresholds([(p, damper)], delta_dot0, lo, hi, duration, dt, per_round,
                         rounds, start)[0]
    th.linear_growth = straight_run_growth(p, damper)
    return th


def straight_run_growth(p: ShimmyParams, damper: Damper) -> float:
    """
    Return the straight run's linear growth rate [1/s]: its rightmost root, with the delay.

    NaN where the loop has lost answers or a jittered delay (no linear model has them).
    """
    if float(damper.loss) > 0 or float(damper.jitter) > 0:
        return math.nan
    gain = float(damper.linear_gain)
    roots = dr.rightmost_roots(p, gain, float(damper.delay) if gain > 0 else 0.0, 2).roots
    return float(roots[0].real) if len(roots) else math.nan


class _Bracket:
    """One loop's search for its threshold: the kicks of each round and what they did."""

    def __init__(self, lo: float, hi: float):
        self.lo, self.a, self.b = lo, lo, hi
        self.status = 'threshold'
        self.done = False
        self.tested: list = []
        self.flags: list = []
        self.amps: list = []
        self.outside: list = []

    def kicks(self, first: bool, per_round: int) -> np.ndarray:
        return np.geomspace(self.a, self.b, per_round) if first and self.lo > 0 else \
            np.linspace(self.a, self.b, per_round)

    def take(self, first: bool, kicks: np.ndarray, shimmy: np.ndarray,
             amplitude: np.ndarray, outside: np.ndarray) -> None:
        """Narrow the bracket to the round's kicks either side of the first shimmy."""
        self.tested.extend(kicks)
        self.flags.extend(shimmy)
        self.amps.extend(amplitude)
        self.outside.extend(outside)
        if first and (shimmy.all() or not shimmy.any()):
            self.status, self.done = ('always' if shimmy.all() else 'never'), True
            return
        i = int(np.argmax(shimmy))
        if not shimmy[i:].all():
            self.status = 'not monotone'
        self.a, self.b = (kicks[i - 1] if i else self.a), kicks[i]

    def threshold(self) -> Threshold:
        order = np.argsort(self.tested)
        value = None if self.status in ('always', 'never') else float(self.b)
        return Threshold(status=self.status, value=value,
                         bracket=(float(self.a), float(self.b)),
                         tested=np.asarray(self.tested)[order],
                         shimmy=np.asarray(self.flags)[order],
                         amplitude=np.asarray(self.amps)[order],
                         outside=np.asarray(self.outside, dtype=bool)[order])


def kick_thresholds(loops: list, delta_dot0: float = 0.0, lo: float = 1e-4, hi: float = 0.5,
                    duration: float = DURATION, dt: float = STEP, per_round: int = 24,
                    rounds: int = 4, start: Optional[dict] = None) -> list:
    """
    Return :func:`kick_threshold` of each (ShimmyParams, Damper) of ``loops``, searched together.

    Each round of every loop still searching is one batch: a batch's step costs little more
    for three loops' kicks than for one's (numpy's cost per call, not per run, dominates).
    """
    brackets = [_Bracket(lo, hi) for _ in loops]
    for r in range(rounds):
        searching = [i for i, b in enumerate(brackets) if not b.done]
        if not searching:
            break
        kicks = [brackets[i].kicks(r == 0, per_round) for i in searching]
        p, damper = _stacked([loops[i] for i in searching], per_round)
        res = _runs(p, damper, np.concatenate(kicks), delta_dot0, duration, dt, start)
        shimmy = np.asarray(res.shimmy)
        for k, i in enumerate(searching):
            part = slice(k * per_round, (k + 1) * per_round)
            brackets[i].take(r == 0, kicks[k], shimmy[part], res.amplitude_delta[part],
                             res.left_domain[part] | res.ran_away[part])
    return [b.threshold() for b in brackets]


def _stacked(loops: list, each: int) -> tuple:
    """Return one batch's (ShimmyParams, Damper): each loop's values repeated ``each`` times."""
    p0, d0 = loops[0]

    def column(values: list):
        if len(loops) == 1:
            return values[0]
        return np.repeat(np.asarray(values, dtype=float), each)
    p = p0.with_(**{n: column([getattr(q, n) for q, _ in loops]) for n in NUMERIC})
    damper = d0.with_(**{f.name: column([getattr(d, f.name) for _, d in loops])
                         for f in fields(Damper)})
    return p, damper


@dataclass
class BasinMap:
    x_name: str
    x: np.ndarray
    y_name: str
    y: np.ndarray
    amplitude: np.ndarray    #: final max |delta| [rad], shape (len(y), len(x)); inf: ran away
    shimmy: np.ndarray       #: ends in shimmy, same shape
    growth: np.ndarray       #: the straight run's linear growth rate at each point [1/s]
    seconds: float           #: wall time of the batch [s]
    left_domain: Optional[np.ndarray] = None   #: left the model's domain, same shape

    @property
    def state(self) -> np.ndarray:
        """Return each cell's state: SHIMMY, DECAYS or OUTSIDE (left the domain)."""
        out = np.where(self.shimmy, SHIMMY, DECAYS).astype(object)
        if self.left_domain is not None:
            out[self.left_domain] = OUTSIDE
        return out

    def as_dict(self) -> dict:
        amp = np.where(np.isfinite(self.amplitude), self.amplitude, -1.0)
        return {'x': {'name': self.x_name, 'values': self.x.tolist()},
                'y': {'name': self.y_name, 'values': self.y.tolist()},
                'amplitude_delta': amp.tolist(), 'shimmy': self.shimmy.tolist(),
                'state': self.state.tolist(),
                'left_domain': (self.left_domain.tolist() if self.left_domain is not None
                                else None),
                'linear_growth': self.growth.tolist(), 'seconds': self.seconds,
                'note': 'amplitude -1: the run left the model (|delta| > 1.2 rad or unbounded);'
                        " state 'outside': it left the model's domain (the contact point "
                        "stood or moved backwards), its shimmy or decay is the model's there; "
                        'linear_growth null: lost answers or a jittered delay, which no linear '
                        'model has (the runs alone decide)'}


def axis_ok(name: str) -> bool:
    """Say if ``name`` can be an axis of a map: a parameter of the loop, or the kick's."""
    return name in NUMERIC or name in LOOP_AXES or name in KICK_AXES


def basin_map(p: ShimmyParams, damper: Damper, x_name: str, x: Values, y_name: str,
              y: Values,
              delta0: float = 0.01, delta_dot0: float = 0.0, duration: float = DURATION,
              dt: float = STEP, start: Optional[dict] = None) -> BasinMap:
    """
    Run every point of the grid x by y as one batch; the final amplitude and shimmy of each.

    The axes are any two of a parameter of the loop (the model's or the damper's) and the
    parts of the start state (``y0, y_dot0, delta0, delta_dot0, Y0``); the rest as given
    (``start``: the other parts of the start, from rest by default).
    """
    import time
    for name in (x_name, y_name):
        if not axis_ok(name):
            raise ValueError(f'{name!r} is no axis of a basin map')
    X, Y = np.meshgrid(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
    size = X.size
    given = {x_name: X.ravel(), y_name: Y.ravel()}
    q, d = p, damper
    for name, values in given.items():
        if name not in KICK_AXES:
            q, d = with_value(q, d, name, values)
    state0 = {**{'delta0': delta0, 'delta_dot0': delta_dot0}, **(start or {})}
    x0 = batch.initial_states(q, size, **{n: given.get(n, state0.get(n, 0.0)) for n in START})
    t0 = time.perf_counter()
    res = batch.run(q, d, x0, duration, dt)
    seconds = time.perf_counter() - t0
    growth = _linear_growth(q, d, size)
    return BasinMap(x_name=x_name, x=np.asarray(x, float), y_name=y_name, y=np.asarray(y, float),
                    amplitude=res.amplitude_delta.reshape(X.shape),
                    shimmy=batch.ends_in_shimmy(res.shimmy, growth).reshape(X.shape),
                    growth=growth.reshape(X.shape), seconds=seconds,
                    left_domain=res.left_domain.reshape(X.shape))


def _linear_growth(q, damper: Damper, size: int) -> np.ndarray:
    """
    Return the straight run's growth rate [1/s] per run's parameters (batched eigenvalues).

    With a loop delay, the rightmost root of the delayed loop for each distinct loop of the
    batch; NaN with faults (lost answers, jitter: the simulation alone decides there).
    """
    if np.any(np.asarray(damper.loss) > 0) or np.any(np.asarray(damper.jitter) > 0):
        return np.full(size, np.nan)
    if not np.any(np.asarray(damper.delay) > 0):
        ev = eigenvalues(q, np.asarray(damper.linear_gain, dtype=float))
        return np.broadcast_to(ev[..., 0].real, (size,)).copy()
    columns = [np.broadcast_to(np.asarray(getattr(q, n), dtype=float), (size,)) for n in NUMERIC]
    columns += [np.broadcast_to(np.asarray(v, dtype=float), (size,))
                for v in (damper.linear_gain, damper.delay)]
    loops, which = np.unique(np.stack(columns, axis=1), axis=0, return_inverse=True)
    if len(loops) > MAX_DELAYED_LOOPS:
        raise ValueError(f'{len(loops)} distinct loops with a loop delay: at most '
                         f'{MAX_DELAYED_LOOPS} (each its rightmost roots)')
    growth = [straight_run_growth(q.with_(**dict(zip(NUMERIC, row[:-2].tolist()))),
                                  Damper(row[-2], delay=row[-1])) for row in loops]
    return np.asarray(growth)[np.ravel(which)]
