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
The global search for motions that do not die away: every orbit, not only the Hopf branch's.

Large motions can live on branches the Hopf point never reaches (an isolated branch, as
Takacs, Stepan and Hogan found for towed wheels). :func:`search` runs the closed loop from
a box of starting states (:class:`SearchBox`), at a few values of the free parameter, all
in one batch at the plant's step, and looks at how each run ends: died away, settled on a
motion, or left the model's range. Each distinct motion that settled is handed to the
shooting Newton: an orbit where it converges (then continued in the parameter by the
diagram, :mod:`shimmy_ros.nonlinear.diagram`), else a motion that is not periodic
(quasi-periodic or chaotic), reported with its amplitude range. What was searched is said:
the box, the values, the samples, how long each run.

Every periodic orbit of delta has a turning point (``delta_dot = 0``), so the box starts
there. Its default, the physically meaningful box: ``|delta| <= 1 rad`` (short of the 1.2 rad
where runs and branches stop: the wheel turned across the road), ``|y| <= 0.6 e`` (every
orbit found here keeps ``|y|`` under 0.35 e), ``|y_dot| <= v / 10``, ``delta_dot = 0``, and
the side force the tyre settles to at the slip ``tan(delta)`` of a fork held at that angle
(the linear tyre's ``C tan(delta)``, the Magic Formula's bounded one). A motion that starts
out of it may still be missed: the claims say which box they cover.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
import math
import time
from typing import Any, Optional

import numpy as np
from shimmy_ros.model import batch
from shimmy_ros.model.domain import outside
from shimmy_ros.model.equations import longitudinal_speed, Y_DOT
from shimmy_ros.model.parameters import ShimmyParams
from shimmy_ros.nonlinear.continuation import Continuation
from shimmy_ros.nonlinear.orbits import Branch, Orbit
from shimmy_ros.nonlinear.search_box import SAMPLES, SearchBox
from shimmy_ros.nonlinear.shooting import Loop

__all__ = ['SAMPLES', 'SearchBox', 'Motion', 'SearchResult', 'search', 'search_values',
           'settle_longer', 'continued', 'domain_of', 'least_v_long']

#: the values searched
VALUES = 5
#: a motion with no orbit is run on this much more [s] to show it does not decay
#: (:func:`shimmy_ros.nonlinear.across.decayed`)
DECAY_S = 60.0
#: how long a run that did not die away is watched on, every state kept [s]
LOOK_S = 5.0
#: the most runs watched in one batch (LOOK_S of every state of each is held: 80 MB)
WATCH_CHUNK = 400
#: a motion Newton did not converge from is run on this much longer [s] and tried again
#: (seen: at 20 m/s a motion of three maxima a period still drifting after 16 s)
SETTLE_MORE_S = 30.0
#: a run that still swings by this much [rad] at its end has not died away
SETTLED_AMPLITUDE = 1e-3
#: two runs that end within this share of each other's amplitude and period: one motion
SAME_MOTION = 0.03
#: a maximum of delta within this share of the largest late one starts the orbit's guess
PEAK_SHARE = 0.02
#: a run whose swing shrinks by more than this share over LOOK_S / 2 is still dying away
SHRINKING = 0.02
#: an earlier maximum this near the last (a share of the motion's size) is a period back
RECURRENCE = 0.05


@dataclass
class Motion:
    """A motion the search found at one value of the parameter."""

    value: Any                   #: the free parameter's value (a tuple: two of them)
    #: 'orbit' (Newton converged), 'not periodic' (it did not), 'settled' (not refined),
    #: 'left the range'
    kind: str
    delta_range: tuple           #: (least, largest) delta over the run's last window [rad]
    starts: int                  #: how many starts ended on it
    orbit: Optional[Orbit] = None
    least_v_long: float = math.nan   #: over the last windows of the runs on it [m/s]
    period: float = math.nan     #: between its last two big maxima of delta [s]
    box_seconds: float = 0.0     #: how long its runs ran, watched included [s]
    #: the first run's guess of its orbit: (state at a big maximum, period [s], swing)
    start: Optional[tuple] = field(default=None, repr=False)
    #: the box's start of the first run that ended on it {y0, y_dot0, delta0, delta_dot0, Y0}
    origin: dict = field(default_factory=dict)

    @property
    def values(self) -> tuple:
        """Return the free parameters' values the motion was found at."""
        return self.value if isinstance(self.value, tuple) else (self.value,)

    @property
    def amplitude(self) -> float:
        """Return the largest |delta| of the motion [rad]."""
        return max(abs(self.delta_range[0]), abs(self.delta_range[1]))

    @property
    def in_domain(self) -> bool:
        """Say if the motion stays in the model's domain (the contact point rolls on)."""
        return not bool(outside(self.least_v_long))

    def text(self, name: str) -> str:
        """Say the motion in a line (``name``: the free parameter's, or names joined by ', ')."""
        at = ', '.join(f'{n} = {v:g}' for n, v in zip(name.split(', '), self.values))
        where = 'in the domain' if self.in_domain else \
            f'OUTSIDE the domain (v_long down to {self.least_v_long:.3g} m/s)'
        if self.kind == 'left the range':
            starts = f'{self.starts} starts' if self.starts != 1 else 'a start'
            return (f"{at}: {starts} left the model's range (|delta| past "
                    f'{batch.MAX_DELTA:g} rad: the wheel turned across the road), {where}')
        what = (f'an orbit of |delta| {self.orbit.amplitude_delta:.4g} rad, period '
                f'{self.orbit.period:.4g} s' if self.orbit is not None else
                f'a motion still swinging after {self.box_seconds:g} s'
                + (f' (about {self.period:.3g} s a swing)' if math.isfinite(self.period) else '')
                if self.kind == 'settled' else
                'a motion that is not periodic (quasi-periodic, chaotic or still drifting)')
        return (f'{at}: {what}, delta from {self.delta_range[0]:.3g} to '
                f'{self.delta_range[1]:.3g} rad, {self.starts} starts, {where}')

    def reasons(self) -> dict:
        """Say why each null of :meth:`as_dict` is null (a key ``NAME_reason`` beside it)."""
        out = {}
        if not math.isfinite(self.period):
            out['period_reason'] = (
                f'not periodic: its runs swung the wheel past {batch.MAX_DELTA:g} rad and '
                'were stopped' if self.kind == 'left the range' else
                'not periodic: no two big maxima of delta in the window watched')
        if not math.isfinite(self.least_v_long):
            out['least_v_long_reason'] = 'not measured: the runs kept no contact-point speed'
        return out

    def as_dict(self) -> dict:
        return {'value': list(self.values) if len(self.values) > 1 else self.value,
                'kind': self.kind, 'period': self.period, **self.reasons(),
                'origin': self.origin,
                'delta_range': list(self.delta_range),
                'amplitude_delta': self.amplitude, 'starts': self.starts,
                'least_v_long': self.least_v_long, 'in_domain': self.in_domain,
                'orbit': self.orbit.as_dict() if self.orbit is not None else None}


@dataclass
class SearchResult:
    """What a search tried and what it found."""

    box: SearchBox
    values: list                 #: the parameter's values searched
    motions: list = field(default_factory=list)   #: [Motion]
    runs: int = 0
    seconds: float = 0.0
    #: starts beside the box's run at every value: (the caller's, motions' carried from
    #: other values) (:mod:`shimmy_ros.nonlinear.across`)
    extra: tuple = (0, 0)
    spread: bool = False         #: each value its own set of the box's starts
    dropped: int = 0             #: motions found that decayed when run on (slow decays)

    def starts_text(self) -> str:
        """Say the starts tried at each value: the box's, their sets, the others."""
        given, carried = self.extra
        sets = (f' (a set of its own at each point: {self.box.samples * len(self.values)} '
                'starts in all)' if self.spread and len(self.values) > 1 else '')
        return (f'{self.box.text()}{sets}' +
                (f', and a start on each of the {carried} motion(s) found at any point'
                 if carried else '') + (f', and {given} start(s) given' if given else '') +
                (f'; {self.dropped} motion(s) that decayed when run on {DECAY_S:g} s more '
                 'dropped'
                 if self.dropped else ''))

    def scope(self, name: str) -> str:
        """Say what the search covered: the claim's scope."""
        given, carried = self.extra
        more = (f', and from {carried} start(s) on the motions found at the other points'
                if carried else '') + (f', and {given} start(s) given' if given else '')
        if len(self.values) > 6 or any(isinstance(v, tuple) for v in self.values):
            return (f'searched from {self.box.text()} at {len(self.values)} points of '
                    f'{name}{more}')
        vals = ', '.join(f'{v:g}' for v in self.values)
        return f'searched from {self.box.text()} at {name} = {vals}{more}'

    def as_dict(self) -> dict:
        values = [list(v) if isinstance(v, tuple) else v for v in self.values]
        return {'box': self.box.as_dict(), 'values': values, 'runs': self.runs,
                'extra_starts': self.extra[0], 'carried_starts': self.extra[1],
                'own_starts_each_point': self.spread, 'slow_decays_dropped': self.dropped,
                'seconds': self.seconds, 'motions': [m.as_dict() for m in self.motions]}


def search_values(lo: float, hi: float, count: int = VALUES) -> list:
    """Return the values of a range a search runs at: its ends and between (spread)."""
    if count <= 1 or hi <= lo:
        return [float(lo)]
    return [float(v) for v in np.linspace(lo, hi, count)]


def search(loop: Loop, cont: Optional[Continuation], values: list,
           box: SearchBox, extra: Optional[np.ndarray] = None,
           with_box: bool = True, spread: bool = False) -> SearchResult:
    """
    Run the box's starts at each of ``values`` of ``loop``'s free parameters, as one batch.

    ``extra``: more starts, dynamic states (n, S), run at every value beside the box's (the
    states of motions found elsewhere, or a start a test plants); a motion found from one
    has ``origin`` ``{'state': {name: value}}``. ``with_box`` False: those alone.
    ``spread``: each value its own set of the box's starts (one Sobol sequence on), so the
    values together try ``samples`` times as many (:meth:`SearchBox.starts`).

    ``values``: floats (one free parameter) or tuples (one value per free parameter). The runs
    that did not die away run on for LOOK_S more, watched (a second batch), and each distinct
    motion is refined by the shooting Newton (``cont``'s solver; None: not refined, each
    motion then named by its swing): an :class:`Orbit` where it converges. Returns every
    motion found, with what was searched.
    """
    t0 = time.perf_counter()
    extra = np.zeros((loop.n, 0)) if extra is None else np.asarray(extra, dtype=float)
    own = box.samples if with_box else 0
    n = own + extra.shape[1]
    points = [v if isinstance(v, tuple) else (float(v),) for v in values]
    which = np.repeat(np.arange(len(points)), n)
    mus = [np.array([pt[i] for pt in points], dtype=float)[which] for i in range(len(loop.free))]
    p, damper = loop.at(mus)
    sets = len(points) if spread else 1
    starts, x0 = _starts(loop, box, own, extra, len(points), sets)
    res = batch.run(p, damper, x0, box.seconds)
    out = SearchResult(box=box, values=list(values), runs=len(which), extra=(extra.shape[1], 0),
                       spread=spread)
    away = res.ran_away
    settled = np.nonzero(~away & (res.amplitude_delta > SETTLED_AMPLITUDE) & res.shimmy)[0]
    endings = _still_shrinking(loop, [m[settled] for m in mus],
                               _endings(loop, [m[settled] for m in mus], res.final[:, settled]))

    def origin(j: int) -> dict:
        if j % n >= own:
            return {'state': dict(zip(loop.state_names, map(float, x0[:, j])))}
        k = (j // n % sets) * own + j % n
        return {'y0': float(starts['y0'][k]), 'y_dot0': float(starts['y_dot0'][k]),
                'delta0': float(starts['delta0'][k]), 'delta_dot0': 0.0,
                'Y0': float(starts['Y0'][k])}
    for i, value in enumerate(values):
        gone = (which == i) & away
        if gone.any():
            least = res.least_v_long[gone] if res.least_v_long is not None else [math.nan]
            out.motions.append(Motion(value, 'left the range',
                                      (-batch.MAX_DELTA, batch.MAX_DELTA), int(gone.sum()),
                                      least_v_long=float(np.min(least)),
                                      origin=origin(int(np.argmax(gone)))))
        mine = [e for e in endings if which[settled[e.run]] == i]
        for m in _motions_at(cont, value, points[i], mine, box.seconds + 2 * LOOK_S):
            m.origin = origin(int(settled[m.origin['run']]))
            out.motions.append(m)
    if cont is not None:
        settle_longer(loop, cont, [m for m in out.motions if m.kind == 'not periodic'])
    out.seconds = time.perf_counter() - t0
    return out


def _starts(loop: Loop, box: SearchBox, own: int, extra: np.ndarray, count: int,
            sets: int) -> tuple:
    """Return (the box's starts, the states (n, count * (own + S))) of a search's runs."""
    starts = box.starts(loop.p, sets)
    cut = own * sets
    boxed = batch.initial_states(loop.p, cut, starts['delta0'][:cut], 0.0, starts['y0'][:cut],
                                 starts['y_dot0'][:cut], starts['Y0'][:cut])
    x0 = np.concatenate([np.concatenate([boxed[:, (i % sets) * own:(i % sets + 1) * own],
                                         extra], axis=1) for i in range(count)], axis=1)
    return starts, x0


def settle_longer(loop: Loop, cont: Continuation, motions: list) -> None:
    """
    Run the motions Newton did not converge from on for SETTLE_MORE_S (one batch), then again.

    ``loop``'s one free parameter is at each motion's value. Each that lands becomes an orbit.
    """
    tried = [m for m in motions if m.start is not None and m.orbit is None]
    if not tried:
        return
    X0 = np.stack([m.start[0] for m in tried], axis=1)
    endings = _endings(loop, [np.array([m.values[0] for m in tried])], X0,
                       SETTLE_MORE_S + 2 * LOOK_S)
    for m, e in zip(tried, endings):
        if e.guess is None:
            continue
        m.start = e.guess
        m.orbit = _refined(cont, m.values[0], *e.guess)
        if m.orbit is not None:
            m.kind, m.period = 'orbit', m.orbit.period


@dataclass
class _Ending:
    """How a watched run ends: its swing, its contact point's least speed, its orbit's guess."""

    span: tuple                  #: (least, largest) delta over the last LOOK_S [rad]
    least_v_long: float          #: [m/s]
    guess: Optional[tuple]       #: :func:`_guess` (None: no two big maxima)
    #: the largest |delta| of the window's last half over its first half's (< 1: shrinking)
    shrink: float = 1.0
    run: int = 0                 #: its place among the runs watched
    final: Optional[np.ndarray] = field(default=None, repr=False)   #: the state at the end

    @property
    def amplitude(self) -> float:
        return max(abs(self.span[0]), abs(self.span[1]))


def _endings(loop: Loop, mus: list, X: np.ndarray, seconds: float = 2 * LOOK_S) -> list:
    """Run the states X (n, B) on at their values and say how each ends (batches of a chunk)."""
    out: list = []
    for a in range(0, X.shape[1], WATCH_CHUNK):
        cut = slice(a, a + WATCH_CHUNK)
        p, damper = loop.at([m[cut] for m in mus])
        res = batch.run(p, damper, X[:, cut], seconds, window=LOOK_S, keep_last=True)
        assert res.last is not None
        delta = res.last[:, loop.i_delta, :]
        least = np.min(_v_long(loop, p, res.last), axis=0)
        half = len(delta) // 2
        shrink = np.max(np.abs(delta[half:]), axis=0) / \
            np.maximum(np.max(np.abs(delta[:half]), axis=0), 1e-300)
        for k in range(delta.shape[1]):
            out.append(_Ending((float(np.min(delta[:, k])), float(np.max(delta[:, k]))),
                               float(least[k]), _guess(loop, res.last[:, :, k], res.dt),
                               float(shrink[k]), a + k, res.final[:, k]))
    return out


def _still_shrinking(loop: Loop, mus: list, endings: list) -> list:
    """
    Watch the runs still shrinking on for SETTLE_MORE_S; drop those that still do.

    A slow decay (the straight run barely stable) still swings after the box's runs: it dies
    away, and is not a motion. A run that stops shrinking (it reached its orbit) is kept.
    Watched in pieces of 2 LOOK_S (one batch each): a run that has died away, or stopped
    shrinking, leaves the batch there.
    """
    out = list(endings)
    slow = [k for k, e in enumerate(endings) if e.shrink < 1.0 - SHRINKING]
    for _ in range(int(round((SETTLE_MORE_S + 2 * LOOK_S) / (2 * LOOK_S)))):
        if not slow:
            break
        later = _endings(loop, [m[slow] for m in mus],
                         np.stack([out[k].final for k in slow], axis=1), 2 * LOOK_S)
        for k, e in zip(slow, later):
            out[k] = None if e.amplitude <= SETTLED_AMPLITUDE else replace(e, run=k)
        slow = [k for k in slow if out[k] is not None and out[k].shrink < 1.0 - SHRINKING]
    for k in slow:   # still shrinking at the end: a slow decay
        out[k] = None
    return [e for e in out if e is not None]


def _motions_at(cont: Optional[Continuation], value, point: tuple, endings: list,
                ran: float) -> list:
    """Return the distinct motions the runs ending so (at ``point``, ``ran`` s) are on."""
    out: list = []
    for e in endings:
        if e.amplitude <= SETTLED_AMPLITUDE:
            continue   # it died away while watched
        same = next((m for m in out if
                     all(abs(a - b) <= SAME_MOTION * e.amplitude
                         for a, b in zip(m.delta_range, e.span))), None)
        if same is not None:
            same.starts += 1
            same.least_v_long = min(same.least_v_long, e.least_v_long)
            continue
        guess = e.guess
        orbit = _refined(cont, point[0], *guess) if guess is not None and cont else None
        kind = 'orbit' if orbit is not None else 'settled' if cont is None else 'not periodic'
        period = guess[1] if guess is not None else math.nan
        out.append(Motion(value, kind, e.span, 1, orbit, e.least_v_long, period, ran, guess,
                          {'run': e.run}))
    return out


def continued(loop: Loop, motion: Motion, value: float, lo: float, hi: float,
              step: float) -> Optional[Branch]:
    """
    Return the branch of the orbit a motion settled on, continued over [lo, hi] of ``loop``.

    ``loop``: one free parameter, at ``value`` where the motion was found. The motion's orbit
    (or its run's guess, converged by the shooting Newton) continued both ways to its ends,
    its folds and every orbit's domain found. None where the motion has no orbit.
    """
    cont = Continuation(loop, lo, hi, step)
    orbit = motion.orbit
    if orbit is None and motion.start is not None:
        orbit = _refined(cont, value, *motion.start)
    if orbit is None:
        alone = replace(motion, value=value)   # at the one free parameter's value
        settle_longer(loop, cont, [alone])
        orbit = alone.orbit
    if orbit is None:
        return None
    branch = cont.both_ways(orbit, [])
    branch.start = 'search'
    domain_of(loop, branch.orbits)
    branch.folds = cont.folds(branch.orbits)
    return branch


def _v_long(loop: Loop, p: ShimmyParams, path: np.ndarray) -> np.ndarray:
    """Give the contact point's longitudinal speed [m/s] along paths of states (N, n[, B])."""
    delta = path[:, loop.i_delta]
    if Y_DOT in loop.idx:
        y_dot = path[:, loop.idx.index(Y_DOT)]
    else:   # no side slip: y_dot from its constraint (eq. 29)
        y_dot = (p.v * np.sin(delta) + p.e * path[:, loop.i_rate]) / np.cos(delta)
    return np.asarray(longitudinal_speed(y_dot, delta, p, np))


def _guess(loop: Loop, path: np.ndarray, dt: float) -> Optional[tuple]:
    """
    (state at the last big maximum of delta, the period, (least, largest) swing), or None.

    A big motion can swing twice or more a period (smaller maxima between the big ones), and
    a run may still drift towards its orbit: the period is the time back from the last big
    maximum (within PEAK_SHARE of the largest of the window's last half) to the earlier
    maximum whose whole state is nearest its own (the motion's recurrence; of those within
    twice the nearest's distance or RECURRENCE of the motion's size, the latest, lest it be
    a multiple of the period).
    """
    rate, delta = path[:, loop.i_rate], path[:, loop.i_delta]
    turns = np.nonzero((rate[:-1] > 0) & (rate[1:] <= 0))[0]
    late = turns[turns >= len(delta) // 2]
    if len(turns) < 2 or not len(late):
        return None
    top = np.max(delta[late])
    i = late[delta[late] >= top - PEAK_SHARE * abs(top)][-1]
    earlier = turns[turns < i]
    if not len(earlier):
        return None
    gap = np.linalg.norm((path[earlier] - path[i]) / loop.scale, axis=1)
    size = np.linalg.norm((np.max(path, axis=0) - np.min(path, axis=0)) / loop.scale)
    near = earlier[gap <= max(2.0 * np.min(gap), RECURRENCE * size)]
    j = near[-1]   # the shortest recurrence: not twice the period
    frac = rate[i] / (rate[i] - rate[i + 1])
    x0 = path[i] + frac * (path[i + 1] - path[i])
    x0[loop.i_rate] = 0.0
    peaks = np.abs(delta[turns])
    return x0, (i - j) * dt, (float(np.min(peaks)), float(np.max(np.abs(delta))))


def _refined(cont: Continuation, value: float, x0: np.ndarray, period: float,
             swing: tuple) -> Optional[Orbit]:
    """Solve for the orbit a run settled near, at its value; None where Newton does not land."""
    shoot = cont.shooting(value, period)
    orbit = cont.solve(shoot, shoot.mesh(x0, period, [value]), shoot.fixed(0, value))
    if orbit is None or not 1 / 3 < orbit.amplitude_delta / swing[1] < 3:
        return None
    return orbit


def domain_of(loop: Loop, orbits: list) -> None:
    """Set each orbit's least_v_long: its contact point's least longitudinal speed [m/s]."""
    if not orbits:
        return
    X0 = np.stack([np.asarray(o.x0, dtype=float) for o in orbits], axis=1)
    least = least_v_long(loop, [np.array([o.value for o in orbits])], X0,
                         [o.period for o in orbits])
    for o, v in zip(orbits, least):
        o.least_v_long = float(v)


def least_v_long(loop: Loop, mus: list, X0: np.ndarray, periods: list) -> np.ndarray:
    """
    Return the least longitudinal speed [m/s] of the contact point over orbits (one batch).

    Each orbit (its state X0[:, i] at ``mus`` [i] of the loop's free parameters) is run over
    its own period from its state, at the plant's step.
    """
    p, damper = loop.at(mus)
    res = batch.run(p, damper, X0, max(periods) * 1.02, window=min(periods) / 4)
    assert res.least_v_long is not None
    return res.least_v_long
