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
Every branch of orbits in a range of one parameter: the bifurcation diagram (no ROS).

:func:`diagram` continues a branch from each Hopf point in the range, then from the orbits
that simulations settle on (long runs from a few kicks at a few values, one batch) and that
no branch found yet. A Hopf point's type comes from its branch: small stable orbits on the
side where the straight run is unstable is supercritical; small unstable ones on the stable
side, subcritical.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Callable, Optional

import numpy as np
from shimmy_ros.model import batch, control
from shimmy_ros.model.control import Damper
from shimmy_ros.model.parameters import ShimmyParams
from shimmy_ros.nonlinear.continuation import Continuation
from shimmy_ros.nonlinear.orbits import (hopf_points, multiplier_crossings, on_branch, Orbit,
                                         sample_values, straight_run_growth)
from shimmy_ros.nonlinear.search import domain_of, search, search_values, SearchBox, SearchResult
from shimmy_ros.nonlinear.shooting import Loop


#: where simulations look for orbits: this many values across the range, these kicks [rad]
SIMULATED_VALUES, KICKS = 7, (0.02, 0.1, 0.3)


#: how long each runs [s], and the step
SIMULATION_S, SIMULATION_DT = 30.0, 5e-3


#: a run that settles with a swing below this [rad] gives no start
SEED_AMPLITUDE = 1e-4


@dataclass
class Settled:
    """Where a run from rest ended: near an orbit, not yet one (Newton makes it one)."""

    value: float             #: the free parameter of the run
    x0: np.ndarray           #: the state at its last maximum of delta
    period: float            #: the time between its last two maxima [s]
    amplitude_delta: float   #: max |delta| over its last window [rad]


def settled_runs(loop: Loop, mus: np.ndarray, kicks: np.ndarray) -> list:
    """
    Simulate runs from rest, one per (mu, kick delta0), as one batch: [Settled].

    Each run that ends on a sustained oscillation, not too small and not run away, gives the
    state at its last maximum of delta and the time between its last maxima.
    """
    p, d = loop.at([mus])
    res = batch.run(p, d, batch.initial_states(loop.p, len(mus), kicks), SIMULATION_S,
                    SIMULATION_DT, window=2.0, keep_last=True)
    found = []
    keep = res.shimmy & ~res.ran_away & (res.amplitude_delta > SEED_AMPLITUDE)
    assert res.last is not None   # kept: keep_last=True
    for j in np.nonzero(keep)[0]:
        guess = _orbit_guess(loop, res.last[:, :, j], res.dt)
        if guess is not None:
            found.append(Settled(float(mus[j]), guess[0], guess[1],
                                 float(res.amplitude_delta[j])))
    return found


def _orbit_guess(loop: Loop, path: np.ndarray, dt: float):
    """(state at the last maximum of delta, time between the last two) of a run's end."""
    rate = path[:, loop.i_rate]
    turns = np.nonzero((rate[:-1] > 0) & (rate[1:] <= 0))[0]
    if len(turns) < 2:
        return None
    i = turns[-1]
    frac = rate[i] / (rate[i] - rate[i + 1])
    x0 = path[i] + frac * (path[i + 1] - path[i])
    x0[loop.i_rate] = 0.0
    prev = turns[-2]
    period = (i - prev + frac - rate[prev] / (rate[prev] - rate[prev + 1])) * dt
    return x0, period


def refined(cont: Continuation, run: Settled) -> Optional[Orbit]:
    """Solve for the orbit a run settled near, at its value (None: no orbit near it)."""
    shoot = cont.shooting(run.value, run.period)
    orbit = cont.solve(shoot, shoot.mesh(run.x0, run.period, [run.value]),
                       shoot.fixed(0, run.value))
    if orbit is None or not 1 / 3 < orbit.amplitude_delta / run.amplitude_delta < 3:
        return None
    return orbit


def predicted_orbit(p: ShimmyParams, damper: Damper, amplitude: float) -> Optional[Orbit]:
    """
    Find the stable orbit of the loop at these parameters nearest ``amplitude`` of delta [rad].

    Runs from rest at kicks about that amplitude, refined by Newton; None when none of them
    settles on a stable orbit (the straight run holds, or the shimmy grows without bound).
    """
    loop = Loop(p, damper, control.LINEAR)
    lam = float(damper.lam)
    cont = Continuation(loop, lam, lam + 1.0, 1.0)
    kicks = np.minimum(amplitude * np.array([0.8, 1.0, 1.25]), 0.5)
    runs = settled_runs(loop, np.full(len(kicks), lam), kicks)
    # one Newton solve per distinct orbit the runs settled near
    distinct = [r for i, r in enumerate(runs)
                if all(abs(r.amplitude_delta - q.amplitude_delta) > 0.01 * r.amplitude_delta
                       for q in runs[:i])]
    stable = [o for o in (refined(cont, r) for r in distinct) if o is not None and o.stable]
    if not stable:
        return None
    return min(stable, key=lambda o: abs(o.amplitude_delta - amplitude))


@dataclass
class Diagram:
    param: str
    lo: float
    hi: float
    branches: list            #: [Branch]
    hopfs: list               #: [Hopf]
    values: np.ndarray        #: the straight run, sampled: parameter values
    growth: np.ndarray        #: and its growth rate there [1/s] (< 0: stable)
    #: the global search's box, values and what it found (None: no search was made)
    search: Optional[SearchResult] = None

    @property
    def folds(self) -> list:
        return [f for b in self.branches for f in b.folds]

    @property
    def crossings(self) -> list:
        return [c for b in self.branches for c in b.crossings]

    def as_dict(self) -> dict:
        return {'parameter': self.param, 'range': [self.lo, self.hi],
                'hopf_points': [h.as_dict() for h in self.hopfs],
                'folds': [f.as_dict() for f in self.folds],
                'bifurcations': [c.as_dict() for c in self.crossings],
                'straight_run': [{'value': float(v), 'growth': float(g), 'stable': bool(g < 0)}
                                 for v, g in zip(self.values, self.growth)],
                'branches': [b.as_dict() for b in self.branches],
                'search': self.search.as_dict() if self.search is not None else None}


def diagram(loop: Loop, lo: float, hi: float, step: float,
            progress: Optional[Callable] = None, box: Optional[SearchBox] = None) -> Diagram:
    """
    Every branch of orbits in [lo, hi]: from each Hopf point, then from simulations.

    ``step``: the most a continuation step moves the parameter (and the straight run's
    sampling). ``progress(orbit)`` is called for every orbit solved. ``box``: the global
    search (:mod:`shimmy_ros.nonlinear.search`) too, from those starting states at a few
    values of the range: each orbit it finds on no branch yet starts a branch of its own.
    Every orbit's domain is looked at.
    """
    hopfs = hopf_points(loop, lo, hi)
    cont = Continuation(loop, lo, hi, step, progress)
    cont.hopfs = hopfs
    branches: list = []
    for h in hopfs:
        branch = cont.hopf_branch(h, branches)
        if branch is not None:
            branches.append(branch)
    values = sample_values(lo, hi, SIMULATED_VALUES)
    for run in settled_runs(loop, np.repeat(values, len(KICKS)), np.tile(KICKS, len(values))):
        if any(on_branch(run, b) for b in branches):
            continue   # its orbit is one of a branch found already: no Newton for it
        orbit = refined(cont, run)
        if orbit is not None and not any(cont.lies_on(orbit, b) for b in branches):
            branches.append(cont.both_ways(orbit, branches))
    found = None
    if box is not None:
        found = search(loop, cont, search_values(lo, hi), box)
        for m in found.motions:
            if m.orbit is not None and not any(cont.lies_on(m.orbit, b) for b in branches):
                branch = cont.both_ways(m.orbit, branches)
                branch.start = 'search'
                branches.append(branch)
    for b in branches:
        b.folds = cont.folds(b.orbits)
        b.crossings = multiplier_crossings(b.orbits)
    domain_of(loop, [o for b in branches for o in b.orbits] +
              [f.orbit for b in branches for f in b.folds])
    grid = np.linspace(lo, hi, max(2, int(math.ceil((hi - lo) / step - 1e-9)) + 1))
    return Diagram(param=loop.free[0], lo=lo, hi=hi, branches=branches, hopfs=hopfs,
                   values=grid, growth=straight_run_growth(loop, grid), search=found)
