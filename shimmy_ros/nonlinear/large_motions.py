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
:mod:`shimmy_ros.nonlinear.search`). :func:`large_motions` searches the box at a torque limit
at every speed of the range (one batch), converges each motion that settles to its orbit
and continues that orbit in ``torque_limit`` to the fold where its branch ends: the torque
limit that removes it. Each one says whether it stays in the model's domain.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional, Sequence

from shimmy_ros.model.control import Damper
from shimmy_ros.model.parameters import ShimmyParams
from shimmy_ros.nonlinear.orbits import Branch
from shimmy_ros.nonlinear.search import continued, Motion, search, SearchBox
from shimmy_ros.nonlinear.shooting import Loop

#: the highest torque limit a large motion's branch is continued to [N m]
TORQUE_MAX = 1000.0
#: the continuation's steps over [torque limit, TORQUE_MAX]
STEPS = 60
#: a motion with no orbit to continue is searched again at these multiples of its torque
#: limit (one batch), up to TORQUE_MAX: the first where nothing like it is found bounds it
LADDER = (1.5, 2.0, 3.0, 5.0, 8.0, 13.0, 25.0)


@dataclass
class LargeMotion:
    """A motion the search found at one speed, and the torque limit that removes it."""

    speed: float                 #: [m/s]
    torque_limit: float          #: where it was found [N m]
    motion: Motion
    branch: Optional[Branch] = None   #: its orbit continued in torque_limit (None: no orbit)
    #: the torque limit [N m] above which its branch has no orbit (its largest fold); None:
    #: not found (not periodic, or the branch runs on past TORQUE_MAX)
    removed_at: Optional[float] = None
    #: True where removed_at is a bound from the LADDER's searches, not a fold
    bound: bool = False
    rig: Optional[ShimmyParams] = None   #: the rig it was found on (None: the nominal one)

    @property
    def in_domain(self) -> bool:
        """Say if the motion stays in the model's domain (the contact point rolls forwards)."""
        return self.motion.in_domain

    def text(self) -> str:
        """Say the motion and what removes it, in a line."""
        found = self.motion.text('v, torque_limit')
        if self.removed_at is not None and self.bound:
            return (f'{found}; gone from the box by torque_limit {self.removed_at:.4g} N m '
                    '(searched again at larger ones)')
        if self.removed_at is not None:
            return f'{found}; its branch ends at torque_limit {self.removed_at:.4g} N m (a fold)'
        if self.branch is not None:
            return (f'{found}; its branch runs on past torque_limit {TORQUE_MAX:g} N m '
                    f'({self.branch.end})')
        return (f'{found}; still found at every torque limit searched, up to '
                f'{min(TORQUE_MAX, LADDER[-1] * self.torque_limit):g} N m')

    def as_dict(self) -> dict:
        return {'speed': self.speed, 'torque_limit': self.torque_limit,
                'motion': self.motion.as_dict(), 'in_domain': self.in_domain,
                'removed_at': self.removed_at, 'removed_at_is_bound': self.bound,
                **({} if self.removed_at is not None else {'removed_at_reason': self.text()}),
                'branch': self.branch.as_dict() if self.branch is not None else None}


def large_motions(rig: ShimmyParams, lam: float, torque_limit: float, speeds: Sequence[float],
                  box: SearchBox, ladder: bool = True) -> tuple:
    """
    Return (the search, [LargeMotion]) at ``torque_limit`` over ``speeds``, on ``rig``.

    One batch: the box's starts at every speed. Each distinct motion at a speed is converged
    and continued in torque_limit (:func:`removal`); ``ladder``: those with no orbit are
    searched again up the LADDER (:func:`laddered`).
    """
    loop2 = Loop(rig, Damper(lam, torque_limit), ['v', 'torque_limit'])
    found = search(loop2, None, [(float(v), float(torque_limit)) for v in speeds], box)
    out = [removal(rig, lam, m) for m in found.motions]
    if ladder:
        laddered(rig, lam, out, box)
    return found, out


def laddered(rig: ShimmyParams, lam: float, motions: list, box: SearchBox) -> None:
    """Bound the torque limit that removes each motion with no orbit: searches up a ladder."""
    open_ = [m for m in motions if m.removed_at is None and m.branch is None]
    if not open_:
        return
    points = sorted({(m.speed, min(TORQUE_MAX, f * m.torque_limit))
                     for m in open_ for f in LADDER})
    loop2 = Loop(rig, Damper(lam, open_[0].torque_limit), ['v', 'torque_limit'])
    found = search(loop2, None, points, box).motions
    for m in open_:
        like = [(f.values[1]) for f in found if f.values[0] == m.speed and
                (f.kind == 'left the range') == (m.motion.kind == 'left the range') and
                f.in_domain == m.in_domain]
        clear = [t for v, t in points if v == m.speed and t > m.torque_limit and
                 not any(x >= t for x in like)]
        if clear:
            m.removed_at, m.bound = min(clear), True


def removal(rig: ShimmyParams, lam: float, m: Motion) -> LargeMotion:
    """Continue the motion ``m`` (found at (v, torque_limit)) to its branch's last fold."""
    v, torque = m.values
    out = LargeMotion(speed=v, torque_limit=torque, motion=m)
    if m.kind == 'left the range':
        return out
    loop = Loop(rig.with_(v=v), Damper(lam, torque), ['torque_limit'])
    lo = max(1e-3, 0.5 * torque)
    out.branch = continued(loop, m, torque, lo, TORQUE_MAX, (TORQUE_MAX - lo) / STEPS)
    if out.branch is not None:
        m.orbit = min(out.branch.orbits, key=lambda o: abs(o.value - torque))
        m.kind, m.period = 'orbit', m.orbit.period
        ends = [f.value for f in out.branch.folds if f.value > torque]
        out.removed_at = max(ends) if ends else None
    return out


def needed(motions: list, inside: bool) -> float:
    """
    Return the torque limit that removes every motion in (or out of) the domain [N m].

    NaN: there is none; inf: one of them is not removed by any torque limit searched.
    """
    values = [m.removed_at for m in motions if m.in_domain == inside]
    if any(v is None for v in values):
        return math.inf
    return max(values) if values else math.nan
