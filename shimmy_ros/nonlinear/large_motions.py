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
The large motions a designed damper leaves: the global search at its torque limit (no ROS).

The fold of the Hopf branch sizes a damper against the orbit born at the Hopf point. Other
branches live beside it (an isolated branch of large motions, found by the global search of
:mod:`shimmy_ros.nonlinear.search`). :func:`large_motions` searches the box at torque limits
at every speed of the range and on every rig (one batch, each motion found at one point
carried to the others: :mod:`shimmy_ros.nonlinear.across`), converges each motion that
settles to its orbit and continues that orbit in ``torque_limit`` on its rig: the torque
limit that removes it is where the branch's last stable orbit ends (its Floquet
multipliers; a fold where a stable and an unstable orbit meet, or where a multiplier
leaves the unit circle). A motion with no orbit is one only where it is shown not to decay
(:func:`decaying`). Each one says whether it stays in the model's domain.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional, Sequence

import numpy as np
from shimmy_ros.model import batch
from shimmy_ros.model.control import Damper
from shimmy_ros.model.parameters import ShimmyParams
from shimmy_ros.nonlinear.across import carried, carried_starts, decayed, search_across
from shimmy_ros.nonlinear.orbits import Branch, multiplier_crossings
from shimmy_ros.nonlinear.search import continued, Motion, SearchBox, SearchResult
from shimmy_ros.nonlinear.shooting import Loop

#: the rig's parameters a design's tolerances may vary (not the damper, not the speed)
RIG_PARAMETERS = ('k', 'sigma', 'C', 'm', 'Izz', 'e', 'f', 'tyre_peak_force',
                  'tyre_shape_factor', 'tyre_curvature')
#: the highest torque limit a large motion's branch is continued to [N m]
TORQUE_MAX = 1000.0
#: the continuation's steps over [torque limit, TORQUE_MAX], and how far below the torque
#: limit it was found at a branch is followed (its end is above it)
STEPS, LOWER = 60, 0.9
#: a motion with no stable orbit to continue (none, or its branch unstable from where it was
#: found: a quasi-periodic motion about it) has its start run again at these multiples of
#: its torque limit (one batch), up to TORQUE_MAX: the rung from which on it dies away
#: bounds it; each run LADDER_S [s]
LADDER = (1.01, 1.02, 1.04, 1.07, 1.1, 1.15, 1.25, 1.5, 2.0, 3.0, 5.0, 8.0, 13.0, 25.0)
LADDER_S = 30.0


@dataclass
class LargeMotion:
    """A motion the search found at one speed, and the torque limit that removes it."""

    speed: float                 #: [m/s]
    torque_limit: float          #: where it was found [N m]
    motion: Motion
    branch: Optional[Branch] = None   #: its orbit continued in torque_limit (None: no orbit)
    #: the torque limit [N m] above which its branch has no stable orbit; None: not found
    #: (not periodic, or the branch runs on past TORQUE_MAX)
    removed_at: Optional[float] = None
    #: True where removed_at is a bound from the LADDER's searches, not the branch's
    bound: bool = False
    rig: Optional[ShimmyParams] = None   #: the rig it was found on (None: the nominal one)
    names: str = 'v, torque_limit'       #: the names of ``motion.values``
    #: how its branch's last stable orbit ends: 'fold' or a multiplier crossing's kind
    ends_by: str = 'fold'

    @property
    def in_domain(self) -> bool:
        """Say if the motion stays in the model's domain (the contact point rolls forwards)."""
        return self.motion.in_domain

    def text(self) -> str:
        """Say the motion and what removes it, in a line."""
        found = self.motion.text(self.names)
        if self.removed_at is not None and self.bound:
            return (f'{found}; its start dies away from torque_limit {self.removed_at:.4g} N m '
                    'on (run again at larger ones)')
        if self.removed_at is not None and self.ends_by == 'fold':
            return (f'{found}; its last stable orbit ends at torque_limit '
                    f'{self.removed_at:.4g} N m (a fold: a stable and an unstable orbit meet)')
        if self.removed_at is not None:
            return (f'{found}; its last stable orbit ends at torque_limit '
                    f'{self.removed_at:.4g} N m (a {self.ends_by}: a Floquet multiplier '
                    'leaves the unit circle)')
        if self.branch is not None and stable_end(self.branch) is None and \
                any(o.stable for o in self.branch.orbits):
            return (f'{found}; its branch runs on past torque_limit {TORQUE_MAX:g} N m '
                    f'({self.branch.end})')
        return (f'{found}; its start still does not die away at every torque limit tried, up '
                f'to {min(TORQUE_MAX, LADDER[-1] * self.torque_limit):g} N m')

    def as_dict(self) -> dict:
        return {'speed': self.speed, 'torque_limit': self.torque_limit,
                'motion': self.motion.as_dict(), 'in_domain': self.in_domain,
                'removed_at': self.removed_at, 'removed_at_is_bound': self.bound,
                'removed_by': 'not removed' if self.removed_at is None else
                'its start run again up the ladder' if self.bound else self.ends_by,
                **({} if self.removed_at is not None else {'removed_at_reason': self.text()}),
                'rig': rig_values(self.rig, self.names),
                'branch': self.branch.as_dict() if self.branch is not None else None}


def rig_values(rig: Optional[ShimmyParams], names: str) -> dict:
    """Return the varied parameters of the rig a motion was found on {name: value}."""
    if rig is None:
        return {}
    return {n: float(getattr(rig, n)) for n in names.split(', ')[2:]}


def varied(rigs: Sequence[ShimmyParams]) -> list:
    """Return the rig parameters that differ among ``rigs``."""
    return [n for n in RIG_PARAMETERS
            if any(float(getattr(r, n)) != float(getattr(rigs[0], n)) for r in rigs)]


def large_motions(rigs: Sequence[ShimmyParams], lam: float, torques: Sequence[float],
                  speeds: Sequence[float], box: SearchBox, ladder: bool = True,
                  extra_starts: Optional[np.ndarray] = None, carry: bool = True) -> tuple:
    """
    Return (the search, [LargeMotion], [slow decays]) at ``torques`` over ``speeds`` and rigs.

    One batch: the box's starts (and ``extra_starts``, dynamic states (n, S)) at every
    speed, torque limit and rig; with ``carry``, each motion found carried to every other
    point (:func:`shimmy_ros.nonlinear.across.search_across`; :func:`carry_on` later
    otherwise). Each distinct motion is converged and continued in torque_limit on its rig
    (:func:`removal`); those with no orbit are kept only where they do not decay
    (:func:`decaying`), and with ``ladder`` their start is run again up the LADDER
    (:func:`laddered`).
    """
    names = ['v', 'torque_limit'] + varied(rigs)
    loop = Loop(rigs[0], Damper(lam, float(torques[0])), names)
    points = [(float(v), float(t)) + tuple(float(getattr(r, n)) for n in names[2:])
              for r in rigs for v in speeds for t in torques]
    found = search_across(loop, sorted(set(points), key=points.index), box, extra_starts,
                          carry)
    out, slow = settled(rigs[0], lam, loop, found.motions)
    if ladder:
        laddered(rigs, lam, out, box)
    return found, out, slow


def carry_on(rigs: Sequence[ShimmyParams], lam: float, found: SearchResult,
             kept: Sequence[LargeMotion], skip: Optional[np.ndarray] = None) -> tuple:
    """Carry the motions ``kept`` of a search made without ``carry`` to its other points."""
    names = ['v', 'torque_limit'] + varied(rigs)
    loop = Loop(rigs[0], Damper(lam, float(found.values[0][1])), names)
    return settled(rigs[0], lam, loop, carried(loop, found, skip, inside=True,
                                               motions=[m.motion for m in kept]))


def carried_states(rigs: Sequence[ShimmyParams], lam: float,
                   kept: Sequence[LargeMotion]) -> np.ndarray:
    """Return the states (n, S) on the motions ``kept`` in the domain, to carry elsewhere."""
    names = ['v', 'torque_limit'] + varied(rigs)
    return carried_starts(Loop(rigs[0], Damper(lam), names),
                          [m.motion for m in kept if m.in_domain])


def settled(nominal: ShimmyParams, lam: float, loop: Loop, motions: Sequence[Motion]) -> tuple:
    """Return ([LargeMotion] of ``motions`` continued on their rigs, [slow decays] dropped)."""
    names = list(loop.free)
    out = [removal(rig_of(nominal, names, m.values), lam, m, ', '.join(names))
           for m in motions]
    slow = decaying(loop, out)
    return [m for m in out if m not in slow], slow


def rig_of(nominal: ShimmyParams, names: Sequence[str], values: tuple) -> ShimmyParams:
    """Return the rig of a point (v, torque_limit, varied parameters...)."""
    return nominal.with_(**dict(zip(names[2:], values[2:])))


def decaying(loop: Loop, motions: Sequence[LargeMotion]) -> list:
    """
    Return the motions in the domain with no orbit that decay: run on DECAY_S from there.

    A motion is one the shooting converges as periodic, or one shown not to decay: a slow
    decay (a torque-limited damper taking a minute over it) still swings after the
    search's runs. One batch; a run that swings past the range is kept (not a decay). Those
    outside the domain (listed apart, never sized against) are not run on.
    """
    tried = [m for m in motions if m.branch is None and m.motion.kind != 'left the range'
             and m.motion.start is not None and m.in_domain]
    return [m for m, gone in zip(tried, decayed(loop, [m.motion for m in tried])) if gone]


def laddered(rigs: Sequence[ShimmyParams], lam: float, motions: list, box: SearchBox) -> None:
    """
    Bound the torque limit that removes each motion with no orbit: its start up a ladder.

    The start the search named for each (its state on the motion, or the box's start it
    came from) is run again at each multiple of LADDER of its torque limit on its rig and
    speed (one batch, ``box.seconds`` each): the least rung from which on it dies away
    bounds it (:attr:`LargeMotion.bound`; said as its start's, not the box's).
    """
    open_ = [m for m in motions if m.removed_at is None]
    if not open_:
        return
    names = open_[0].names.split(', ')
    loop = Loop(rigs[0], Damper(lam, open_[0].torque_limit), names)
    rungs = [(m, min(TORQUE_MAX, f * m.torque_limit)) for m in open_ for f in LADDER]
    mus = [np.array([(m.motion.values[:1] + (t,) + m.motion.values[2:])[i] for m, t in rungs])
           for i in range(len(names))]
    X0 = np.stack([start_state(loop, m.motion) for m, _ in rungs], axis=1)
    p, damper = loop.at(mus)
    res = batch.run(p, damper, X0, max(box.seconds, LADDER_S))
    still = res.shimmy | res.ran_away
    for m in open_:
        mine = [(t, bool(s)) for (k, t), s in zip(rungs, still) if k is m]
        clear = [t for t, _ in mine if t > m.torque_limit and
                 not any(s for u, s in mine if u >= t)]
        if clear:
            m.removed_at, m.bound = min(clear), True


def start_state(loop: Loop, m: Motion) -> np.ndarray:
    """Return the dynamic state a motion's run can start from: on it, or the box's start."""
    if m.start is not None:
        return np.asarray(m.start[0], dtype=float)
    o = m.origin
    if 'state' in o:
        return np.array(list(o['state'].values()), dtype=float)
    p = loop.p
    return batch.initial_states(p, 1, o['delta0'], o['delta_dot0'], o['y0'], o['y_dot0'],
                                o['Y0'])[:, 0]


def removal(rig: ShimmyParams, lam: float, m: Motion, names: str = 'v, torque_limit'
            ) -> LargeMotion:
    """Continue the motion ``m`` (found at (v, torque_limit, ...) on ``rig``) to its end."""
    v, torque = m.values[:2]
    out = LargeMotion(speed=v, torque_limit=torque, motion=m, rig=rig, names=names)
    if m.kind == 'left the range':
        return out
    loop = Loop(rig.with_(v=v), Damper(lam, torque), ['torque_limit'])
    lo = max(1e-3, LOWER * torque)   # its end lies above: little of the branch below
    out.branch = continued(loop, m, torque, lo, TORQUE_MAX, (TORQUE_MAX - lo) / STEPS)
    if out.branch is not None:
        m.orbit = min(out.branch.orbits, key=lambda o: abs(o.value - torque))
        m.kind, m.period = 'orbit', m.orbit.period
        end = stable_end(out.branch)
        if end is not None and end[0] >= torque:
            out.removed_at, out.ends_by = end
        # else no stable orbit of its branch at or above where it was seen (a motion about
        # an unstable orbit): its start up the ladder bounds it (:func:`laddered`)
    return out


def stable_end(branch: Branch) -> Optional[tuple]:
    """
    Return (the largest torque limit where the branch has a stable orbit [N m], how it ends).

    Along the branch, between a stable orbit and an unstable neighbour the stability ends at
    the multiplier crossing between them (a torus or a period doubling, interpolated), or at
    the fold between them (a stable and an unstable orbit meet: its refined value), or else
    at the larger of the two (a real multiplier through +1 with no fold located). None: no
    orbit of the branch is stable, or its stable orbits run on to its end.
    """
    best: Optional[tuple] = None
    for a, b in zip(branch.orbits, branch.orbits[1:]):
        if a.stable == b.stable:
            if a.stable and (best is None or max(a.value, b.value) > best[0]):
                best = (max(a.value, b.value), None)
            continue
        crossed = multiplier_crossings([a, b])
        lo, hi = sorted((a.amplitude_delta, b.amplitude_delta))
        folds = [f.value for f in branch.folds
                 if lo * (1 - 1e-6) <= f.amplitude_delta <= hi * (1 + 1e-6)]
        here = ((crossed[0].value, crossed[0].kind) if crossed else
                (max(folds), 'fold') if folds else
                (max(a.value, b.value), 'real multiplier through +1'))
        if best is None or here[0] >= best[0]:
            best = here
    if best is None or best[1] is None:
        return None
    return best


def needed(motions: list, inside: bool) -> float:
    """
    Return the torque limit that removes every motion in (or out of) the domain [N m].

    NaN: there is none; inf: one of them is not removed by any torque limit searched.
    """
    values = [m.removed_at for m in motions if m.in_domain == inside]
    if any(v is None for v in values):
        return math.inf
    return max(values) if values else math.nan
