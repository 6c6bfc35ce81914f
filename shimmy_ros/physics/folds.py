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

At a fold of cycles in the parameter Y (a stable and an unstable orbit meet and vanish) the
branch of orbits in Y turns: its tangent has no Y component. That is the fold condition
``g = 0`` added to the shooting system of :mod:`shimmy_ros.physics.shooting`, with X free
beside Y (AUTO-07p's and MatCont's LPC continuation, by shooting instead of collocation):

* the tangent of the Y-branch, ``B t = e`` with ``B = [dG/d(mesh, T, Y); c]`` (c picks the
  fork angle at the mesh's first state, which moves along a fold), and ``g = t_Y``;
* its gradient, ``dg/dz = -w^T (d/dz dG/d(mesh, T, Y)) t`` with ``B^T w = e_Y``: the Jacobian
  taken again at z +/- eps t (two more integrations of the mesh, not one per unknown);
* Newton on ``(G, g, X - x) = 0`` at each X of the range, from the fold at the last X.

The curve ends where Newton no longer finds the fold: leaving the range, at a cusp (the
fold's quadratic coefficient ``w^T G''[t, t]`` through zero: the two folds of a hysteresis
loop meet), or at the Hopf curve (the fold's orbit shrinks to the straight run).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
import math
from typing import Any, Callable, Optional

import numpy as np
from shimmy_ros.physics import control, parameters
from shimmy_ros.physics.arrays import Values
from shimmy_ros.physics.control import Damper
from shimmy_ros.physics.model import ShimmyParams
from shimmy_ros.physics.orbits import (Continuation, Diagram, diagram, Fold, FOLD_STEPS,
                                       multiplier_crossings)
from shimmy_ros.physics.shooting import (Evaluation, Loop, multipliers, NEWTON_TOL, Shooting,
                                         solve_linear)

#: Newton iterations at each X (the fold condition's gradient is a difference: it converges
#: linearly near the end, so more than the orbits' 12)
ITERATIONS = 25
#: the steps along the branch's tangent for the fold condition's gradient (scaled units),
#: tried in turn: the damper's saturation is a kink the plant's fixed-step RK4 steps over,
#: so the Jacobian moves in small jumps, and a stencil across one gives a poor gradient
#: (the fold found does not depend on it: only Newton's way there)
EPS_TRIES = (3e-3, 1e-2, 3e-4)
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
class FoldPoint:
    """A fold of cycles at (x, y): the orbit there and the fold's quadratic coefficient."""

    x: float
    y: float
    amplitude_delta: float       #: max |delta| of the orbit at the fold [rad]
    amplitude_y: float           #: max |y| [m]
    period: float                #: [s]
    multipliers: np.ndarray      #: Floquet multipliers, the trivial one and the fold's 1 out
    quadratic: float             #: w^T G''[t, t]: through zero at a cusp
    x0: np.ndarray               #: the orbit's state at its first mesh point (delta_dot = 0)
    state_names: tuple           #: the names of x0's components
    z: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))

    @property
    def value(self) -> float:
        """Return X: where along the curve it is (as an Orbit's value is along its branch)."""
        return self.x

    def as_dict(self, x_name: str, y_name: str) -> dict:
        return {x_name: self.x, y_name: self.y, 'amplitude_delta': self.amplitude_delta,
                'amplitude_y': self.amplitude_y, 'period': self.period,
                'frequency_hz': 1.0 / self.period,
                'multipliers': [{'re': float(m.real), 'im': float(m.imag), 'abs': float(abs(m))}
                                for m in self.multipliers],
                'state_at_max_delta': dict(zip(self.state_names, map(float, self.x0)))}


@dataclass
class FoldCurve:
    """The folds found along X from one fold of the one-parameter diagram, and why it ended."""

    points: list                 #: [FoldPoint], in the order followed
    end: str                     #: 'at the end of the range', 'at a cusp, ...', ...
    #: period doublings and torus bifurcations of the fold's orbit along the curve
    #: (:func:`shimmy_ros.physics.orbits.multiplier_crossings`; their value is X)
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
                'the fold of a branch found by simulation (not born at a Hopf point)')

    def as_dict(self, x_name: str, y_name: str) -> dict:
        return {'end': self.end, 'branch': self.branch,
                'points': [p.as_dict(x_name, y_name) for p in self.points],
                'bifurcations': [{**c.as_dict(), x_name: c.value} for c in self.crossings]}


class FoldSystem:
    """The shooting system of one loop with Y and X free, and the fold condition on it."""

    def __init__(self, loop: Loop, shoot: Shooting):
        self.loop, self.shoot = loop, shoot
        s = shoot
        self.i_y, self.i_x = s.i_T + 1, s.i_T + 2       #: Y's and X's places in z
        #: the border row c of B: the fork angle at the mesh's first state
        self.c = np.zeros(s.N + 2)
        self.c[loop.i_delta] = 1.0

    def _branch_part(self, ev: Evaluation) -> Evaluation:
        """Return the evaluation with only the period's and Y's columns (the Y-branch's)."""
        return replace(ev, C=ev.C[:, :, :2])

    def condition(self, z: np.ndarray, ev: Evaluation, eps: float) -> Optional[tuple]:
        """
        Return (g, dg/dz, quadratic coefficient) at z, or None where a solve fails.

        ``g``: the Y component of the Y-branch's tangent (normalised: its delta at the
        mesh's first state is 1); zero at a fold. ``eps``: the gradient's step (scaled).
        """
        s = self.shoot
        branch = self._branch_part(ev)
        rhs = np.zeros(s.N + 2)
        rhs[-1] = 1.0
        t = branch.solve([self.c], rhs)
        if t is None:
            return None
        B = _bordered(branch.matrix(), self.c)
        e_y = np.zeros(s.N + 2)
        e_y[s.N + 1] = 1.0
        w = _solve_transposed(B, e_y)
        if w is None:
            return None
        w_G = w[:s.N + 1]
        along = np.concatenate([t, [0.0]])                 # X does not move along the branch
        eps = eps / max(float(np.max(np.abs(along * s.S))), 1e-300)
        plus, minus = s.evaluate(z + eps * along), s.evaluate(z - eps * along)
        if plus is None or minus is None:
            return None
        grad = -(transposed_product(plus, w_G) - transposed_product(minus, w_G)) / (2 * eps)
        quadratic = float(w_G @ (plus.G + minus.G - 2.0 * ev.G)) / eps ** 2
        return float(t[s.N + 1]), grad, quadratic

    def correct(self, z0: np.ndarray, x: float) -> Optional[tuple]:
        """Newton for the fold at X = x from z0: (z, evaluation, quadratic), or None."""
        for eps in EPS_TRIES:
            found = self._newton(z0, x, eps)
            if found is not None:
                return found
        return None

    def _newton(self, z0: np.ndarray, x: float, eps: float) -> Optional[tuple]:
        s = self.shoot
        z = np.array(z0, dtype=float)
        z[self.i_x] = x
        e_x = np.zeros(len(z))
        e_x[self.i_x] = 1.0
        for _ in range(ITERATIONS):
            ev = s.evaluate(z)
            if ev is None:
                return None
            cond = self.condition(z, ev, eps)
            if cond is None:
                return None
            g, grad, quadratic = cond
            dz = ev.solve([grad, e_x], -np.concatenate([ev.G, [g, z[self.i_x] - x]]))
            if dz is None or not np.all(np.isfinite(dz)):
                return None
            z = z + dz
            if not z[s.i_T] > 0:
                return None
            if float(np.max(np.abs(dz * s.S))) < NEWTON_TOL:
                ev = s.evaluate(z)
                return None if ev is None else (z, ev, quadratic)
        return None

    def point(self, z: np.ndarray, ev: Evaluation, quadratic: float) -> FoldPoint:
        mult = multipliers(ev)
        fold = int(np.argmin(np.abs(mult - 1.0)))          # the fold's own multiplier 1
        return FoldPoint(x=float(z[self.i_x]), y=float(z[self.i_y]),
                         amplitude_delta=ev.amplitude_delta, amplitude_y=ev.amplitude_y,
                         period=float(z[self.shoot.i_T]), multipliers=np.delete(mult, fold),
                         quadratic=quadratic, x0=z[:self.loop.n].copy(),
                         state_names=self.loop.state_names, z=z)


def transposed_product(ev: Evaluation, w: np.ndarray) -> np.ndarray:
    """Return dG/dz^T w for the shooting Jacobian of ``ev`` (by blocks, nothing assembled)."""
    M, n, _ = ev.Phi.shape
    W = w[:M * n].reshape(M, n)
    states = np.einsum('jab,ja->jb', ev.Phi, W) - np.roll(W, 1, axis=0)
    states[0, ev.i_rate] += w[M * n]                        # the phase condition
    columns = np.einsum('jaq,ja->q', ev.C, W)               # the period, each parameter
    return np.concatenate([states.ravel(), columns])


def _bordered(J, c: np.ndarray):
    if isinstance(J, np.ndarray):
        return np.vstack([J, c])
    from scipy import sparse
    return sparse.vstack([J, sparse.csr_matrix(c)], format='csc')


def _solve_transposed(B, rhs: np.ndarray) -> Optional[np.ndarray]:
    """Solve B^T w = rhs; None where B is singular."""
    if isinstance(B, np.ndarray):
        return solve_linear(B.T, [], rhs)
    return solve_linear(B.T.tocsr(), [], rhs)


def _start(loop: Loop, fold: Fold, x: float) -> tuple:
    """Return the fold system and mesh of the loop with (Y, X) free, from a one-parameter fold."""
    orbit = fold.orbit
    y = float(orbit.value)
    scales = [max(abs(y), 1e-3), max(abs(x), 1e-3)]
    shoot = Shooting(loop, (y, x), scales, orbit.period)
    return FoldSystem(loop, shoot), shoot.mesh(orbit.x0, orbit.period, [y, x])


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
    system, z = _start(loop, fold, float(xs[0]))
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
    :meth:`shimmy_ros.physics.orbits.Continuation.refine_fold`). None where Y does not turn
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
                progress: Optional[Callable] = None, start: int = 0) -> tuple:
    """
    Every fold curve in the (X, Y) plane over ``xs``, from the folds in Y at X = xs[start].

    ``y_range``: where to look for folds in Y (default: Y's search range in the table);
    ``step``: the one-parameter continuation's step (default 1/40 of that range). From an
    inner ``start`` each curve is followed both ways. Returns (the one-parameter diagram at
    xs[start], [FoldCurve]).
    """
    lo, hi = y_range or search_range(y_name)
    p0, damper0 = with_value(p, damper, x_name, float(xs[start]))
    first = diagram(Loop(p0, damper0, [y_name]), lo, hi, step or (hi - lo) / 40.0)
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
                    restarts: int = RESTARTS) -> FoldMap:
    """
    Find the fold curves over all of ``xs``, not only those through the first X's folds.

    A curve ends where its fold meets another, turns back in X or leaves Y's range, and a
    fold can be born further on (at a cusp): so after the first X where Y has a fold, the
    folds are looked for again at the first X no curve reached, and followed both ways from
    there, up to ``restarts`` times. Where an X has no fold (the straight run unstable
    there, say), the next try skips a fifth of the range.
    """
    xs = np.asarray(xs, dtype=float)
    curves: list = []
    starts: list = []
    stride = max(1, len(xs) // 5)
    i = 0
    while len(starts) < restarts and i < len(xs):
        first, new = fold_curves(p, damper, x_name, xs, y_name, y_range, progress=progress,
                                 start=i)
        starts.append((float(xs[i]), first))
        curves += [c for c in new if c.points and not any(_overlaps(c, o) for o in curves)]
        covered = {round(float(pt.x), 12) for c in curves for pt in c.points}
        later = [j for j in range(i + 1, len(xs)) if round(float(xs[j]), 12) not in covered]
        if not later:
            break
        i = later[0] if new else max(later[0], i + stride)
    return FoldMap(curves, starts)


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
