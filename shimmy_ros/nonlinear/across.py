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
Many parameter points searched at once, each motion found at one carried to the others (no ROS).

The one mechanism behind ``design`` (its rigs and speeds) and ``regions`` (its cells):
:func:`search_across` runs the box's starts at every point in one batch
(:func:`shimmy_ros.nonlinear.search.search`), then starts every motion found at any point
at every point (its state at a big maximum of delta; a second batch): a branch found at one
point is a branch at its neighbours, wherever it is stable there and a start on it lands
on it. A box of a few dozen starts a point misses a small basin; a motion found at one
point brings its basin's start to all. What each motion found is, and where it came from
(the box's start, or ``{'state': ...}`` carried from another point), is said.
"""
from __future__ import annotations

from typing import Optional, Sequence

import numpy as np
from shimmy_ros.model import batch
from shimmy_ros.nonlinear.search import (DECAY_S, Motion, SAME_MOTION, search, SearchBox,
                                         SearchResult)
from shimmy_ros.nonlinear.shooting import Loop

#: two carried starts within this distance of each other (scaled state): one start
SAME_START = 0.05
#: a motion with no orbit is run on DECAY_S [s] from where it was seen, in pieces of
#: DECAY_PIECE (one batch each, stopping once all decayed); one whose swing falls below
#: DECAYED of the one seen is a slow decay, not a motion
DECAYED, DECAY_PIECE = 0.5, 10.0


def search_across(loop: Loop, points: Sequence[tuple], box: SearchBox,
                  extra_starts: Optional[np.ndarray] = None, carry: bool = True,
                  spread: bool = False) -> SearchResult:
    """
    Search ``box`` at every one of ``points`` (tuples of ``loop``'s free parameters' values).

    ``extra_starts``: dynamic states (n, S) run at every point beside the box's (a test
    plants a start known to persist there, to see a claim fail; or the motions another
    search found). Then (``carry``) every motion found at a point is started at every point
    (:func:`carried`). ``spread``: each point its own set of the box's starts, the points
    together trying that many times as many (a motion found from any carried to all).
    Returns every motion found, with what was searched (``extra``: the starts given, the
    starts carried).
    """
    points = [tuple(float(v) for v in pt) for pt in points]
    first = search(loop, None, points, box, extra_starts, spread=spread)
    if carry:
        carried(loop, first)
    return first


def carried(loop: Loop, found: SearchResult, skip: Optional[np.ndarray] = None,
            inside: bool = False, motions: Optional[Sequence[Motion]] = None) -> list:
    """
    Start every motion ``found`` found at a point at every point it searched (one batch).

    What persists from one where it was not found is added to ``found`` (returned too):
    a branch found at one point is a branch at its neighbours where it is stable there.
    ``skip``: states run at every point already (not carried again). ``inside``: only the
    motions in the model's domain are carried (what a design is sized against); ``motions``:
    only these of them (not the slow decays a caller dropped).
    """
    chosen = found.motions if motions is None else motions
    starts = carried_starts(loop, [m for m in chosen if m.in_domain or not inside], skip)
    if starts.shape[1] == 0:
        return []
    second = search(loop, None, found.values, found.box, starts, with_box=False)
    new = [m for m in second.motions
           if m.kind == 'left the range' or not _known(found.motions, m)]
    found.motions += new
    found.runs += second.runs
    found.seconds += second.seconds
    found.extra = (found.extra[0], found.extra[1] + starts.shape[1])
    return new


def decayed(loop: Loop, motions: Sequence[Motion]) -> list:
    """
    Say which of ``motions`` (each with a start on it) decay when run on DECAY_S: [bool].

    A motion is one the shooting converges as periodic, or one shown not to decay: a slow
    decay (a torque-limited damper, or the ghost of an orbit just gone, taking a minute)
    still swings after the search's runs. A run that swings past the range is kept.
    """
    if not motions:
        return []
    p, damper = loop.at([np.array([m.values[i] for m in motions])
                         for i in range(len(loop.free))])
    X = np.stack([np.array(m.start[0], dtype=float) for m in motions
                  if m.start is not None], axis=1)
    seen = np.array([m.amplitude for m in motions])
    gone = np.zeros(len(motions), dtype=bool)
    for _ in range(int(round(DECAY_S / DECAY_PIECE))):   # stops once every one is decided
        res = batch.run(p, damper, X, DECAY_PIECE)
        X = res.final
        gone |= ~res.ran_away & (res.amplitude_delta < DECAYED * seen)
        if (gone | res.ran_away).all():
            break
    return [bool(g) for g in gone]


def drop_decays(loop: Loop, found: SearchResult) -> list:
    """Drop from ``found`` its motions in the domain that decay (:func:`decayed`); return them."""
    tried = [m for m in found.motions if m.orbit is None and m.kind != 'left the range' and
             m.start is not None and m.in_domain]
    slow = [m for m, g in zip(tried, decayed(loop, tried)) if g]
    found.motions = [m for m in found.motions if all(m is not s for s in slow)]
    found.dropped += len(slow)
    return slow


def carried_starts(loop: Loop, motions: Sequence[Motion],
                   skip: Optional[np.ndarray] = None) -> np.ndarray:
    """
    Return the states (n, S) to carry: one a distinct motion that settled (its big maximum).

    Not those near one of ``skip`` (n, K): states run at every point already.
    """
    done: list = [] if skip is None else [np.array(x, dtype=float) for x in np.asarray(skip).T]
    out: list = []
    for m in motions:
        if m.start is None or m.kind == 'left the range':
            continue
        x = np.array(m.start[0], dtype=float)
        if all(_distance(x, y, loop) > SAME_START * max(1.0, _distance(y, 0.0 * y, loop))
               for y in out + done):
            out.append(x)
    return np.stack(out, axis=1) if out else np.zeros((loop.n, 0))


def _distance(a: np.ndarray, b: np.ndarray, loop: Loop) -> float:
    """Return the scaled distance between two dynamic states."""
    return float(np.linalg.norm((a - b) / loop.scale))


def _known(motions: Sequence[Motion], m: Motion) -> bool:
    """Say if ``m`` is a motion found at its point already (the same swing of delta)."""
    return any(k.values == m.values and k.kind != 'left the range' and
               all(abs(a - b) <= SAME_MOTION * max(m.amplitude, 1e-9)
                   for a, b in zip(k.delta_range, m.delta_range)) for k in motions)
