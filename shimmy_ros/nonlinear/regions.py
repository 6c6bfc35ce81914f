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
The safe region of a damper: the (X, Y) plane in kinds of region (no ROS).

* ``unstable``: the straight run is unstable (shimmy from any disturbance), bounded by the
  Hopf curve, exact from the linear model (:func:`shimmy_ros.nonlinear.orbits.hopf_points`);
* ``bistable``: the straight run is stable, but a big orbit lives beside it (shimmy after a
  kick above the basin threshold), bounded by the fold-of-cycles curves
  (:mod:`shimmy_ros.nonlinear.folds`), on the side where the fold's branch has its orbits;
* the cells left, where no branch from the Hopf point lives, are searched (one batch of
  every such cell's box of starting states, :mod:`shimmy_ros.nonlinear.search`, then every
  motion found at any cell started at every such cell: :mod:`shimmy_ros.nonlinear.across`):
  ``isolated`` where a motion that does not die away is found in the model's domain (a large
  motion the Hopf branch never reaches, or a start that swings the wheel across the road,
  past the model's range), ``outside`` where all that is found leaves the domain (the
  contact point moving backwards), ``safe`` where nothing is found: every start tried
  there dies away (the box's few dozen, and a start on each motion found anywhere in the
  grid: safe over those starts, not every start). Not searched, they are ``unsearched``:
  no orbit from the Hopf point, a local claim only.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import time
from typing import Optional

import numpy as np
from shimmy_ros.model.arrays import Values
from shimmy_ros.model.control import Damper
from shimmy_ros.model.parameters import ShimmyParams
from shimmy_ros.nonlinear import basin, folds
from shimmy_ros.nonlinear.across import drop_decays, search_across
from shimmy_ros.nonlinear.orbits import hopf_points, straight_run_growth
from shimmy_ros.nonlinear.search import SearchBox, SearchResult
from shimmy_ros.nonlinear.shooting import Loop

UNSTABLE, BISTABLE, SAFE = 'unstable', 'bistable', 'safe'
ISOLATED, OUTSIDE, UNSEARCHED = 'isolated', 'outside', 'unsearched'
KINDS = (SAFE, BISTABLE, UNSTABLE, ISOLATED, OUTSIDE, UNSEARCHED)
#: the starts per searched cell, by default (a cell's box is the orbits search's, smaller)
CELL_SAMPLES = 32
#: bistable cells whose basin threshold is printed, and how it is found there: runs of
#: THRESHOLD_S, kicks up to THRESHOLD_MAX_KICK [rad] in three rounds of 24 (to ~1e-5 rad)
THRESHOLD_CELLS, THRESHOLD_S, THRESHOLD_MAX_KICK = 3, 10.0, 0.2


@dataclass
class Regions:
    x_name: str
    x: np.ndarray
    y_name: str
    y: np.ndarray
    region: list                 #: [[kind of (x[i], y[j]) for i] for j]: rows along y
    hopf: list                   #: [(x, y)] on the Hopf curve
    fold_curves: list            #: [FoldCurve]
    thresholds: list             #: [(x, y, smallest kick [rad] that ends in shimmy)]
    seconds: float
    #: the search of the cells no Hopf branch reaches (None: not searched)
    search: Optional[SearchResult] = None
    #: [[True: its orbits stay in the model's domain, False: they leave it, None: no orbit]]
    domain: list = field(default_factory=list)

    def found_at(self, x: float, y: float) -> list:
        """Return the motions the search found at the cell (x, y)."""
        if self.search is None:
            return []
        found = [m for m in self.search.motions if m.values == (x, y)]
        return sorted(found, key=lambda m: (not m.in_domain, m.kind == 'left the range'))

    def as_dict(self) -> dict:
        return {'x': {'name': self.x_name, 'values': self.x.tolist()},
                'y': {'name': self.y_name, 'values': self.y.tolist()},
                'region': self.region, 'domain': self.domain,
                'search': self.search.as_dict() if self.search is not None else None,
                'boundaries': {
                    'hopf': [{self.x_name: x, self.y_name: y} for x, y in self.hopf],
                    'folds': [c.as_dict(self.x_name, self.y_name) for c in self.fold_curves]},
                'thresholds': [{self.x_name: x, self.y_name: y, 'delta0': k}
                               for x, y, k in self.thresholds],
                'safe_beside_motion': safe_beside_motion(self),
                'seconds': self.seconds}


def has_orbit(curves: list, x: float, y: float) -> bool:
    """Say if a fold curve's orbits live at (x, y): on the orbits' side of its fold at x."""
    for c in curves:
        side = c.side
        xs = np.array([pt.x for pt in c.points])
        if len(xs) == 0 or not xs.min() <= x <= xs.max():
            continue
        order = np.argsort(xs)
        y_fold = float(np.interp(x, xs[order], np.array([pt.y for pt in c.points])[order]))
        if side * (y - y_fold) > 0:
            return True
    return False


def regions(p: ShimmyParams, damper: Damper, x_name: str, xs: Values, y_name: str,
            ys: Values, duration: float = THRESHOLD_S,
            box: Optional[SearchBox] = None, extra_starts: Optional[np.ndarray] = None
            ) -> Regions:
    """
    Map the (X, Y) plane: the straight run's stability, the fold curves' side, the search.

    ``box``: the starting states each cell no Hopf branch reaches is searched from (None:
    not searched, those cells ``unsearched``); every motion found at one such cell is
    started at all. ``extra_starts``: dynamic states (n, S) tried at each such cell too (a
    test plants a start known to persist, to see ``safe`` fail).
    """
    t0 = time.perf_counter()
    xs, ys = np.asarray(xs, dtype=float), np.asarray(ys, dtype=float)
    growth, hopf = _linear(p, damper, x_name, xs, y_name, ys)
    curves = folds.all_fold_curves(p, damper, x_name, xs, y_name,
                                   (float(ys[0]), float(ys[-1]))).curves
    region = [[UNSTABLE if growth[j, i] >= 0 else
               BISTABLE if has_orbit(curves, x, y) else UNSEARCHED
               for i, x in enumerate(xs)] for j, y in enumerate(ys)]
    out = Regions(x_name, xs, y_name, ys, region, hopf, curves, [], 0.0)
    out.domain = [[_fold_domain(curves, x) if kind == BISTABLE else None
                   for x, kind in zip(xs, row)] for row in region]
    if box is not None:
        _searched(out, Loop(p, damper, [x_name, y_name]), box, extra_starts)
    out.thresholds = _thresholds(p, damper, out, duration)
    out.seconds = time.perf_counter() - t0
    return out


def _linear(p: ShimmyParams, damper: Damper, x_name: str, xs: np.ndarray, y_name: str,
            ys: np.ndarray) -> tuple:
    """Return the straight run's growth rate (Y, X) [1/s] and the Hopf curve's points."""
    growth = np.empty((len(ys), len(xs)))
    hopf: list = []
    for i, x in enumerate(xs):
        loop = Loop(*folds.with_value(p, damper, x_name, float(x)), [y_name])
        growth[:, i] = straight_run_growth(loop, ys)
        hopf += [(float(x), h.value) for h in hopf_points(loop, float(ys[0]), float(ys[-1]))]
    for y in ys:   # the Hopf curve crossed along X too (where Y does not act on it linearly)
        loop = Loop(*folds.with_value(p, damper, y_name, float(y)), [x_name])
        hopf += [(h.value, float(y)) for h in hopf_points(loop, float(xs[0]), float(xs[-1]))]
    return growth, hopf


def _fold_domain(curves: list, x: float) -> Optional[bool]:
    """Say if the fold orbits nearest ``x`` stay in the domain (None: not looked at)."""
    near = [min(c.points, key=lambda pt: abs(pt.x - x)) for c in curves if c.points]
    looked = [pt.in_domain for pt in near if pt.in_domain is not None]
    return all(looked) if looked else None


def _searched(r: Regions, loop2: Loop, box: SearchBox,
              extra_starts: Optional[np.ndarray] = None) -> None:
    """Search every cell still unsearched (one batch, motions carried), name what it finds."""
    cells = [(i, j) for j, row in enumerate(r.region) for i, kind in enumerate(row)
             if kind == UNSEARCHED]
    if not cells:
        r.search = SearchResult(box=box, values=[])
        return
    r.search = search_across(loop2, [(float(r.x[i]), float(r.y[j])) for i, j in cells], box,
                             extra_starts, spread=True)
    drop_decays(loop2, r.search)   # a motion is one shown not to decay
    for i, j in cells:
        found = r.found_at(float(r.x[i]), float(r.y[j]))
        inside = [m for m in found if m.in_domain]
        r.region[j][i] = ISOLATED if inside else OUTSIDE if found else SAFE
        r.domain[j][i] = None if not found else all(m.in_domain for m in found)


def _thresholds(p: ShimmyParams, damper: Damper, r: Regions, duration: float,
                count: int = THRESHOLD_CELLS) -> list:
    """Return the basin threshold at a few bistable cells, spread over the region."""
    cells = [(i, j) for j, row in enumerate(r.region) for i, kind in enumerate(row)
             if kind == BISTABLE]
    chosen = cells[::max(1, len(cells) // count)][:count]
    loops = []
    for i, j in chosen:
        pi, di = folds.with_value(p, damper, r.x_name, float(r.x[i]))
        loops.append(folds.with_value(pi, di, r.y_name, float(r.y[j])))
    found = basin.kick_thresholds(loops, hi=THRESHOLD_MAX_KICK, duration=duration, rounds=3)
    return [(float(r.x[i]), float(r.y[j]), th.value if th.value is not None else float('nan'))
            for (i, j), th in zip(chosen, found)]


def safe_beside_motion(r: Regions) -> int:
    """
    Count the safe cells next to (along X or Y) a cell where a motion in the domain persists.

    A cell is safe over the starts tried only: a branch found beside it may live on there
    with a basin none of its starts hit (at 20 m/s, lambda 300, 260 N m, the 1.1 rad orbit
    does: DOP853 keeps it 60 s). Those cells' claim is the weakest; the text says how many.
    """
    ny, nx = len(r.y), len(r.x)
    count = 0
    for j in range(ny):
        for i in range(nx):
            if r.region[j][i] != SAFE:
                continue
            near = [(i + a, j + b) for a, b in ((1, 0), (-1, 0), (0, 1), (0, -1))
                    if 0 <= i + a < nx and 0 <= j + b < ny]
            count += any(r.region[b][a] in (ISOLATED, BISTABLE) and
                         r.domain[b][a] is not False for a, b in near)
    return count


def kind_at(r: Regions, x: float, y: float) -> Optional[str]:
    """Return the region of the cell nearest (x, y)."""
    i = int(np.argmin(np.abs(r.x - x)))
    j = int(np.argmin(np.abs(r.y - y)))
    return r.region[j][i]
