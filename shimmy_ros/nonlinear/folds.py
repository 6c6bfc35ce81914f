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
Folds of cycles continued in a second parameter: the curve where a big orbit is born (no ROS).

:func:`follow` corrects the fold (:mod:`shimmy_ros.nonlinear.fold_system`) at each X of a
range from the fold at the last. The curve ends where Newton no longer finds the fold:
leaving the range, at a cusp (the fold's quadratic coefficient ``w^T G''[t, t]`` through
zero: the two folds of a hysteresis loop meet), at the Hopf curve (the fold's orbit shrinks
to the straight run), or where the only fold near is another branch's.
:func:`all_fold_curves` covers a whole range of X, starting again where curves end.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Any, Callable, Optional

import numpy as np
from shimmy_ros.model import control, parameters
from shimmy_ros.model.arrays import Values
from shimmy_ros.model.control import Damper
from shimmy_ros.model.parameters import ShimmyParams
from shimmy_ros.nonlinear.continuation import Continuation, FOLD_STEPS
from shimmy_ros.nonlinear.diagram import Diagram, diagram
from shimmy_ros.nonlinear.fold_system import fold_start, FoldPoint, FoldSystem
from shimmy_ros.nonlinear.orbits import Fold, multiplier_crossings
from shimmy_ros.nonlinear.search import least_v_long, SearchBox
from shimmy_ros.nonlinear.shooting import Loop


#: a fold whose orbit is below this [rad] has met the Hopf curve
HOPF_AMPLITUDE = 2e-3


#: halvings of an X step before the curve is said to end
HALVINGS = 5


#: a fold whose orbit's amplitude or period moves by more than this (relative) within one
#: step of X is another branch's fold: the step is halved, and the curve not continued on it
JUMP = 0.25


#: the located-by-amplitude fold is looked for within this relative span of the last fold's
#: amplitude
FALLBACK_SPAN = 0.3


#: the searches for folds along X (:func:`all_fold_curves`): the first, and those after it
RESTARTS = 6


@dataclass
class FoldCurve:
    """The folds found along X from one fold of the one-parameter diagram, and why it ended."""

    points: list                 #: [FoldPoint], in the order followed
    end: str                     #: 'at the end of the range', 'at a cusp, ...', ...
    #: period doublings and torus bifurcations of the fold's orbit along the curve
    #: (:func:`shimmy_ros.nonlinear.orbits.multiplier_crossings`; their value is X)
    crossings: list = field(default_factory=list)
    #: the branch of orbits whose fold it is, at the start: 'hopf' (born at the Hopf point)
    #: or 'simulation' (found by simulation, not reached from the Hopf point)
    branch: str = 'hopf'
    #: +1 where the fold's orbits lie above it in Y, -1 below (the side of its branch)
    side: float = -1.0

    def __post_init__(self):
        self.crossings = self.crossings or multiplier_crossings(self.points)

    def branch_text(self) -> str:
        """Say whose fold this is, in words."""
        return ('the fold of the branch born at the Hopf point' if self.branch == 'hopf' else
                'the fold of a branch the global search found (not born at a Hopf point)'
                if self.branch == 'search' else
                'the fold of a branch found by simulation (not born at a Hopf point)')

    def domain_text(self) -> str:
        """Say where along the curve the fold's orbit leaves the model's domain."""
        out = [pt for pt in self.points if pt.in_domain is False]
        if not any(pt.in_domain is not None for pt in self.points):
            return 'the domain not looked at'
        if not out:
            return "its orbits stay in the model's domain (the contact point rolls forwards)"
        least = min(pt.least_v_long for pt in out)
        xs = [pt.x for pt in out]
        return (f"its orbit leaves the model's domain at {len(out)} of {len(self.points)} "
                f'points, X from {min(xs):.6g} to {max(xs):.6g} (v_long down to {least:.3g} '
                "m/s): the model's there, not the rig's")

    def as_dict(self, x_name: str, y_name: str) -> dict:
        return {'end': self.end, 'branch': self.branch,
                'in_domain': all(pt.in_domain is not False for pt in self.points),
                'points': [p.as_dict(x_name, y_name) for p in self.points],
                'bifurcations': [{**c.as_dict(), x_name: c.value} for c in self.crossings]}


def follow(loop: Loop, fold: Fold, xs: Values,
           progress: Optional[Callable] = None) -> FoldCurve:
    """
    Follow the fold ``fold`` (found in Y at X = xs[0]) over the values ``xs`` of X.

    Each X's fold is corrected from the last one (its step halved up to HALVINGS times where
    Newton fails, or where what it finds is not the same fold: its orbit's amplitude or
    period moved by more than JUMP, or Y left its allowed range). Where Newton on the fold
    condition cannot converge (the damper's saturation makes some folds corners), the fold
    at that X is located as the one-parameter diagram locates it: the extreme Y over the
    orbits of fixed amplitude near the last fold's. Ends at the range's end, at a cusp, at
    the Hopf curve, at the edge of Y's range, or where no fold of the same branch is found
    near the last.
    """
    system, z = fold_start(loop, fold, float(xs[0]))
    points: list = []
    last_quadratic = math.nan
    x_prev = float(xs[0])
    prev = _Near(fold.orbit.amplitude_delta, fold.orbit.period, float(fold.value),
                 fold.orbit.x0)
    for x in map(float, xs):
        found = _step(system, z, x_prev, x, prev)
        if isinstance(found, str):
            return FoldCurve(points, _why_ended(points, last_quadratic, x_prev, x, found))
        z, point = found
        points.append(point)
        prev = _Near(point.amplitude_delta, point.period, point.y, point.x0)
        if progress:
            progress(point)
        if point.amplitude_delta < HOPF_AMPLITUDE:
            return FoldCurve(points, f'at the Hopf curve, near {loop.free[1]} = {x:.6g}')
        if points[:-1] and point.quadratic * last_quadratic < 0:
            return FoldCurve(points, f'at a cusp, near {loop.free[1]} = {x:.6g} (two folds '
                                     'meet)')
        last_quadratic, x_prev = point.quadratic, x
    return FoldCurve(points, 'at the end of the range')


@dataclass
class _Near:
    """What the next fold of a curve is compared with: the last one's orbit and Y."""

    amplitude_delta: float
    period: float
    y: float
    x0: np.ndarray


def _step(system: 'FoldSystem', z: np.ndarray, x_prev: float, x: float,
          prev: _Near) -> tuple | str:
    """
    Find the fold at x from z (at x_prev): (z, FoldPoint), or why not (a word).

    Through halved steps where Newton fails or finds another fold than this curve's.
    """
    why = 'newton'
    for halving in range(HALVINGS + 1):
        frac = 0.5 ** halving
        target = x_prev + frac * (x - x_prev)
        found = system.correct(z, target)
        point = system.point(*found) if found is not None else None
        verdict = _same_fold(system, prev, point) if point is not None else 'newton'
        # Newton failed, or found another fold: the fold located by amplitude, at the whole
        # step and at the smallest (each try costs a few dozen orbits)
        if verdict and halving in (0, HALVINGS):
            point = _fold_by_amplitude(system, target, prev)
            verdict = _same_fold(system, prev, point) if point is not None else verdict
            if point is not None:
                found = (system.shoot.mesh(point.x0, point.period, [point.y, target]),)
        if verdict:
            why = verdict if verdict != 'newton' else why
            continue
        assert found is not None and point is not None
        if frac == 1.0:
            return found[0], point
        # the rest of the way from the nearer fold
        return _step(system, found[0], target, x,
                     _Near(point.amplitude_delta, point.period, point.y, point.x0))
    return why


def _solvable_end(y_at: Callable, amp0: float, side: float) -> Optional[tuple]:
    """(amplitude, Y) of an orbit FALLBACK_SPAN beside amp0, or nearer where none is found."""
    span = FALLBACK_SPAN
    for _ in range(3):
        amp = amp0 * (1.0 + side * span)
        y = y_at(amp)
        if math.isfinite(y):
            return amp, y
        span /= 2
    return None


def _same_fold(system: 'FoldSystem', prev: _Near, point: FoldPoint) -> str:
    """'' when ``point`` continues the fold ``prev``; else 'range' or 'jump'."""
    lo, hi = allowed_range(system.loop.free[0])
    if not lo <= point.y <= hi:
        return 'range'
    if abs(point.amplitude_delta - prev.amplitude_delta) > JUMP * prev.amplitude_delta or \
            abs(point.period - prev.period) > JUMP * prev.period:
        return 'jump'
    return ''


def _fold_by_amplitude(system: 'FoldSystem', x: float, prev: _Near) -> Optional[FoldPoint]:
    """
    Locate the fold in Y at X = x without its condition: the extreme Y over amplitude.

    Orbits of fixed amplitude of delta about the last fold's, each solved with Y free at
    this X; the fold is the one where Y turns (golden section, as
    :meth:`shimmy_ros.nonlinear.continuation.Continuation.refine_fold`). None where Y does not turn
    within :data:`FALLBACK_SPAN` of the last fold's amplitude.
    """
    y_name = system.loop.free[0]
    p, damper = system.loop.at([prev.y, x])
    lo, hi = allowed_range(y_name)
    cont = Continuation(Loop(p, damper, [y_name]), lo, hi, max(abs(prev.y), 1.0))
    shoot = cont.shooting(prev.y, prev.period)
    known: list = []

    def y_at(amp: float) -> float:
        near = min(known, key=lambda o: abs(o.amplitude_delta - amp)) if known else None
        z = near.z if near is not None else shoot.mesh(prev.x0, prev.period, [prev.y])
        orbit = cont.at_amplitude(near.shoot if near is not None else shoot, z, amp)
        if orbit is None:
            return math.nan
        known.append(orbit)
        return orbit.value

    amp0 = prev.amplitude_delta
    y_mid = y_at(amp0)         # first, from the last fold's mesh; then the bracket's ends
    below, above = (_solvable_end(y_at, amp0, side) for side in (-1.0, 1.0))
    if not math.isfinite(y_mid) or below is None or above is None:
        return None
    (lo, y_lo), (hi, y_hi) = below, above
    sign = 1.0 if y_mid >= max(y_lo, y_hi) else -1.0 if y_mid <= min(y_lo, y_hi) else 0.0
    if sign == 0.0:
        return None                       # Y does not turn over the bracket: no fold in it
    g = (math.sqrt(5.0) - 1.0) / 2.0
    x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
    f1, f2 = sign * y_at(x1), sign * y_at(x2)
    for _ in range(FOLD_STEPS):
        if not (math.isfinite(f1) and math.isfinite(f2)):
            return None
        if f1 >= f2:
            hi, x2, f2 = x2, x1, f1
            x1 = hi - g * (hi - lo)
            f1 = sign * y_at(x1)
        else:
            lo, x1, f1 = x1, x2, f2
            x2 = lo + g * (hi - lo)
            f2 = sign * y_at(x2)
    best = max(known, key=lambda o: sign * o.value)
    mult = np.asarray(best.multipliers)
    fold = int(np.argmin(np.abs(mult - 1.0))) if len(mult) else None
    return FoldPoint(x=x, y=float(best.value), amplitude_delta=best.amplitude_delta,
                     amplitude_y=best.amplitude_y, period=best.period,
                     multipliers=np.delete(mult, fold) if fold is not None else mult,
                     quadratic=math.nan, x0=np.asarray(best.x0).copy(),
                     state_names=system.loop.state_names)


def _why_ended(points: list, quadratic: float, x_prev: float, x: float, why: str) -> str:
    if not points:
        return 'at once: the fold was not found again at the start of the range'
    if why == 'range':
        return (f'past {x_prev:.6g}: the only fold found towards {x:.6g} lies outside the '
                "folding parameter's allowed range: this curve is not followed further")
    if why == 'jump':
        return (f'past {x_prev:.6g}: towards {x:.6g} the only fold found is not this one '
                "(its orbit's amplitude or period jumps): this fold meets another there (a "
                'cusp), or its curve turns back')
    if points[-1].amplitude_delta < 5 * HOPF_AMPLITUDE:
        return f'near the Hopf curve, between {x_prev:.6g} and {x:.6g}'
    if len(points) > 2 and abs(quadratic) < 0.2 * abs(points[-3].quadratic):
        return f'near a cusp, between {x_prev:.6g} and {x:.6g} (two folds meet)'
    return f'past {x_prev:.6g}: no fold found towards {x:.6g} (Newton did not converge)'


def fold_curves(p: ShimmyParams, damper: Damper, x_name: str, xs: Values, y_name: str,
                y_range: Optional[tuple] = None, step: Optional[float] = None,
                progress: Optional[Callable] = None, start: int = 0,
                box: Optional[SearchBox] = None) -> tuple:
    """
    Every fold curve in the (X, Y) plane over ``xs``, from the folds in Y at X = xs[start].

    ``y_range``: where to look for folds in Y (default: Y's search range in the table);
    ``step``: the one-parameter continuation's step (default 1/40 of that range). From an
    inner ``start`` each curve is followed both ways. ``box``: the one-parameter diagram's
    global search too (:mod:`shimmy_ros.nonlinear.search`): the folds of the isolated branches
    it finds are followed as well. Returns (the one-parameter diagram at xs[start],
    [FoldCurve]).
    """
    lo, hi = y_range or search_range(y_name)
    p0, damper0 = with_value(p, damper, x_name, float(xs[start]))
    first = diagram(Loop(p0, damper0, [y_name]), lo, hi, step or (hi - lo) / 40.0, box=box)
    loop2 = Loop(p0, damper0, [y_name, x_name])
    curves = []
    for f, branch in distinct_folds(first):
        ahead = follow(loop2, f, xs[start:], progress)
        ahead.branch, ahead.side = branch, orbit_side(first, f)
        if start == 0:
            curves.append(ahead)
            continue
        back = follow(loop2, f, xs[start::-1], progress)
        curves.append(FoldCurve(back.points[::-1] + ahead.points[1:],
                                f'{back.end} (towards {float(xs[0]):g}); {ahead.end} '
                                f'(towards {float(xs[-1]):g})', branch=branch,
                                side=ahead.side))
    return first, curves


def orbit_side(first: Diagram, fold: Fold) -> float:
    """Return +1 where the fold's orbits lie above it in Y, -1 below (its branch's side)."""
    near = [o for b in first.branches if any(f is fold for f in b.folds) for o in b.orbits]
    if not near:
        return -1.0
    closest = sorted(near, key=lambda o: abs(o.amplitude_delta - fold.amplitude_delta))[:6]
    return 1.0 if np.mean([o.value for o in closest]) > fold.value else -1.0


def distinct_folds(first: Diagram) -> list:
    """
    Return the diagram's folds, each once, with the start of its branch: [(Fold, start)].

    Two branches of one diagram can meet the same fold (a branch found by simulation that
    is the Hopf branch's other half): the one fold is followed once, as the Hopf branch's.
    """
    out: list = []
    for b in sorted(first.branches, key=lambda b: b.start != 'hopf'):
        for f in b.folds:
            same = any(abs(f.value - g.value) <= 1e-6 * max(1.0, abs(g.value)) and
                       abs(f.amplitude_delta - g.amplitude_delta) <= 1e-3 * g.amplitude_delta
                       for g, _ in out)
            if not same:
                out.append((f, b.start))
    return out


@dataclass
class FoldMap:
    """Every fold curve found over a range of X, and where each search for folds began."""

    curves: list                 #: [FoldCurve]
    starts: list                 #: [(X, the one-parameter diagram in Y there)]

    @property
    def first(self) -> Any:
        """Return the first start's diagram (None when none was made)."""
        return self.starts[0][1] if self.starts else None


def all_fold_curves(p: ShimmyParams, damper: Damper, x_name: str, xs: Values, y_name: str,
                    y_range: Optional[tuple] = None, progress: Optional[Callable] = None,
                    restarts: int = RESTARTS, box: Optional[SearchBox] = None) -> FoldMap:
    """
    Find the fold curves over all of ``xs``, not only those through the first X's folds.

    A curve ends where its fold meets another, turns back in X or leaves Y's range, and a
    fold can be born further on (at a cusp): so after the first X where Y has a fold, the
    folds are looked for again at the first X no curve reached, and followed both ways from
    there, up to ``restarts`` times. Where an X has no fold (the straight run unstable
    there, say), the next try skips a fifth of the range. ``box``: each one-parameter diagram
    searches that box too (:func:`fold_curves`). Every fold's orbit has its domain looked at.
    """
    xs = np.asarray(xs, dtype=float)
    curves: list = []
    starts: list = []
    stride = max(1, len(xs) // 5)
    i = 0
    while len(starts) < restarts and i < len(xs):
        first, new = fold_curves(p, damper, x_name, xs, y_name, y_range, progress=progress,
                                 start=i, box=box)
        starts.append((float(xs[i]), first))
        curves += [c for c in new if c.points and not any(_overlaps(c, o) for o in curves)]
        covered = {round(float(pt.x), 12) for c in curves for pt in c.points}
        later = [j for j in range(i + 1, len(xs)) if round(float(xs[j]), 12) not in covered]
        if not later:
            break
        i = later[0] if new else max(later[0], i + stride)
    fold_domain(Loop(p, damper, [y_name, x_name]), [pt for c in curves for pt in c.points])
    return FoldMap(curves, starts)


def fold_domain(loop2: Loop, points: list) -> None:
    """Set each fold point's least_v_long, its orbit run over a period (one batch)."""
    if not points:
        return
    X0 = np.stack([np.asarray(pt.x0, dtype=float) for pt in points], axis=1)
    least = least_v_long(loop2, [np.array([pt.y for pt in points]),
                                 np.array([pt.x for pt in points])], X0,
                         [pt.period for pt in points])
    for pt, v in zip(points, least):
        pt.least_v_long = float(v)


def _overlaps(c: FoldCurve, other: FoldCurve) -> bool:
    """Say if two curves share a fold (the same X and Y): one curve found twice."""
    return any(abs(a.x - b.x) <= 1e-12 * max(1.0, abs(b.x)) and
               abs(a.y - b.y) <= 1e-6 * max(1.0, abs(b.y)) and
               abs(a.amplitude_delta - b.amplitude_delta) <= 1e-3 * b.amplitude_delta
               for a in c.points for b in other.points)


def allowed_range(name: str) -> tuple:
    """Return the values a model or damper parameter may take: its table range [min, max]."""
    info = {**parameters.INFO, **control.INFO}[name]
    return (info.min if info.min is not None else -math.inf,
            info.max if info.max is not None else math.inf)


def search_range(name: str) -> tuple:
    """Return where folds in ``name`` are looked for by default: its search range."""
    info = {**parameters.INFO, **control.INFO}[name]
    return info.search if info.search else (info.min, info.max)


def with_value(p: ShimmyParams, damper: Damper, name: str,
               value: float) -> tuple[ShimmyParams, Damper]:
    """Return (p, damper) with ``name`` (a model or damper parameter) at ``value``."""
    return control.with_value(p, damper, name, value)
