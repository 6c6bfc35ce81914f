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
Sizing the damper: the gain and the least torque limit safe over a box of starts (no ROS).

Safe means no big orbit in the model's domain: the straight run stable (the gain above the
critical gain, :func:`shimmy_ros.linear.stability.margin`; every gain where no gain puts it
on the limit and it is stable undamped), the torque limit above the fold of cycles of the
Hopf branch (:mod:`shimmy_ros.nonlinear.folds`), at every speed of the range and for every
rig the tolerances allow (a set of sampled rigs, the nominal one first), and above where
the last stable motion ends of every other branch the global search finds from a box of
starting states at every speed on every one of those rigs (one batch, each motion found
carried to every speed and rig: :mod:`shimmy_ros.nonlinear.large_motions`;
:func:`searched`): large motions the Hopf branch never reaches. The torque limit is the
worst such end times (1 + margin); the search is made again there, up to SEARCH_ROUNDS
times, until it finds nothing in the domain. What it finds outside the domain (the contact
point moving backwards) is listed apart, with the torque limit that would remove it too.
:func:`self_check` then simulates the largest kicks at the worst speed on every sampled
rig, a kick to each face of the box at every speed and a start on every motion found, with
the plant's integrator (not the shooting's); a design passes only where every run in the
domain decays.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Callable, Optional, Sequence

import numpy as np
from shimmy_ros.linear.linearise import eigenvalues
from shimmy_ros.linear.stability import margin
from shimmy_ros.model import batch
from shimmy_ros.model.arrays import Values
from shimmy_ros.model.control import Damper
from shimmy_ros.model.parameters import ShimmyParams
from shimmy_ros.nonlinear import folds
from shimmy_ros.nonlinear.large_motions import (carried_states, carry_on, laddered,
                                                large_motions, LargeMotion, needed,
                                                TORQUE_MAX)
from shimmy_ros.nonlinear.search import SearchBox

#: the torque limit above the worst fold, by default (2%: a torque limit 5% lower fails)
MARGIN = 0.02
#: the gain chosen without --lambda: this many times the largest critical gain
GAIN_FACTOR = 3.0
#: the self-check's runs [s] (2% past a fold a run takes tens of seconds to decay)
CHECK_S = 60.0
#: a run whose fork angle [rad] and king-pin displacement [m] swing less than this over a
#: window, and less than over the window before, while the straight run is linearly stable,
#: has settled there for good: at that size the tyre's slip and the damper are linear (the
#: torque limit far off), so the rest of the check cannot change its verdict, and the check
#: stops once every run has settled
SETTLED = 1e-6
#: the global search's rounds at most: each searches at the torque limit the last one raised
SEARCH_ROUNDS = 3
#: the torque limits [N m] the first round searches at where the Hopf branch has no fold
FIRST_TORQUES = (5.0, 20.0, 50.0)
#: the check is simulated in pieces of about this [s], each from where the last one ended
#: (the plant's integrator is one-step: the pieces are one run), to stop once all settled
CHECK_PIECE = 5.0


@dataclass
class Check:
    """The self-check: runs of the plant's integrator, and how many ended in shimmy."""

    runs: int
    shimmy: int
    speed: float
    kicks: tuple
    rigs: int
    seconds: float = CHECK_S
    #: the time [s] by which every run had settled at the straight run (SETTLED), where the
    #: check stopped; None: it ran all ``seconds``
    settled_after: Optional[float] = None
    outside: int = 0             #: runs that left the model's domain (not in ``shimmy``)
    outside_shimmy: int = 0      #: of those, how many did not decay (the model's, not a rig's)
    edges: int = 0               #: runs kicked to the search box's faces
    on_orbits: int = 0           #: runs started on the large motions found
    #: runs whose state turned non-finite: failures (counted in ``shimmy`` too), never outside
    nonfinite: int = 0
    extra: int = 0               #: runs from the starts the caller added (extra_starts)
    #: of ``shimmy``, the runs that swung the wheel past the model's range (in the domain)
    past_range: int = 0
    #: runs that swung the wheel past the range at TORQUE_MAX too: the gain's and the start's,
    #: not the torque limit's (counted apart, not in ``shimmy``)
    past_any_torque: int = 0

    @property
    def passed(self) -> bool:
        return self.runs > 0 and self.shimmy == 0 and self.nonfinite == 0

    def as_dict(self) -> dict:
        return {'runs': self.runs, 'shimmy': self.shimmy, 'passed': self.passed,
                'speed': self.speed, 'kicks': list(self.kicks), 'rigs': self.rigs,
                'duration': self.seconds, 'settled_after': self.settled_after,
                'outside_domain': self.outside, 'outside_domain_shimmy': self.outside_shimmy,
                'box_edges': self.edges, 'on_orbits': self.on_orbits,
                'nonfinite': self.nonfinite, 'extra_starts': self.extra,
                'past_the_range': self.past_range,
                'past_the_range_at_any_torque_limit': self.past_any_torque}


@dataclass
class Design:
    lam: float                    #: the damper's gain [N m s/rad]
    lam_min: float                #: the largest critical gain over speeds and rigs
    torque_limit: float           #: [N m]
    worst_fold: float             #: the largest fold over speeds and rigs [N m]
    worst_speed: float            #: [m/s]
    speeds: np.ndarray
    needed: np.ndarray            #: the fold (needed torque limit) [rig, speed]; nan: none
    check: Optional[Check] = None
    curves: dict = field(default_factory=dict)   #: {gain: needed torque over speed}, nominal
    #: the torque limit the Hopf branch's folds alone need (with the margin) [N m]
    hopf_torque_limit: float = math.nan
    box: Optional[SearchBox] = None   #: the global search's box (None: not searched)
    #: [(torque limit searched [N m], [LargeMotion] found there)], one per round
    rounds: list = field(default_factory=list)
    rigs: int = 1                 #: the rigs searched (the nominal and the sampled)
    carried: int = 0              #: starts on motions found, carried to every point (most)
    #: the motions with no orbit that decayed when run on (slow decays, not motions)
    slow: list = field(default_factory=list)

    @property
    def motions(self) -> list:
        """Return every large motion the rounds found, each round's."""
        return [m for _, found in self.rounds for m in found]

    @property
    def final(self) -> list:
        """Return the motions found at the final torque limit (none: not searched there)."""
        if not self.rounds or self.rounds[-1][0] != self.torque_limit:
            return []
        return self.rounds[-1][1]

    @property
    def left_in_domain(self) -> list:
        """Return the motions in the domain that live on at the final torque limit."""
        return [m for m in self.final if m.in_domain and m.motion.kind != 'left the range']

    @property
    def too_big(self) -> list:
        """Return the starts that swing past the model's range in the domain, at the end."""
        return [m for m in self.final if m.in_domain and m.motion.kind == 'left the range']

    @property
    def outside(self) -> list:
        """Return what the search finds outside the model's domain at the final torque limit."""
        return [m for m in self.final if not m.in_domain]

    @property
    def margin(self) -> float:
        """Return how far above the worst fold the torque limit is (0.02: 2%)."""
        return self.torque_limit / self.worst_fold - 1.0

    def as_dict(self) -> dict:
        return {'lambda': self.lam, 'lambda_range': [self.lam_min, None],
                'lambda_range_reason': 'no upper end: every gain above the lower one keeps '
                'the straight run stable at every speed and rig',
                'torque_limit': self.torque_limit, 'worst_speed': self.worst_speed,
                'margin': self.margin, 'worst_fold': self.worst_fold,
                'speeds': self.speeds.tolist(),
                'needed_torque_limit': [[None if math.isnan(v) else float(v) for v in row]
                                        for row in self.needed],
                'needed_torque_limit_reason': "null: no fold of the Hopf branch's orbits in "
                'torque_limit at that rig and speed',
                'check': self.check.as_dict() if self.check else None,
                'hopf_torque_limit': self.hopf_torque_limit,
                **({} if math.isfinite(self.hopf_torque_limit) else {
                    'hopf_torque_limit_reason': "no fold of the Hopf branch's orbits in "
                    'torque_limit at any speed and rig'}),
                'search': None if self.box is None else {
                    'box': self.box.as_dict(), 'rigs': self.rigs,
                    'slow_decays': [m.as_dict() for m in self.slow],
                    'rounds': [{'torque_limit': t, **({} if math.isfinite(t) else {
                        'torque_limit_reason': 'no fold of the Hopf branch: searched at '
                        f'torque limits {_listed(FIRST_TORQUES)} N m'}),
                        'motions': [m.as_dict() for m in found]} for t, found in self.rounds],
                    'left_in_domain': [m.as_dict() for m in self.left_in_domain],
                    'past_the_range_in_domain': [m.as_dict() for m in self.too_big],
                    'outside_domain': [m.as_dict() for m in self.outside],
                    'outside_needs': needed(self.outside, False),
                    **_needs_reason(needed(self.outside, False))},
                'gains': _gains(self.curves)}


class NeedsGain(ValueError):
    """No gain follows from the critical gain (every gain keeps the straight run stable)."""


def _gains(curves: dict) -> dict:
    """Return {gain: needed torque over speed}, a reason beside a row with a null."""
    out: dict = {}
    for g, row in curves.items():
        out[f'{g:g}'] = [None if math.isnan(v) else float(v) for v in row]
        if np.any(np.isnan(row)):
            out[f'{g:g}_reason'] = "null: no fold of the Hopf branch's orbits at that speed"
    return out


def _needs_reason(value: float) -> dict:
    """Say why ``outside_needs`` is null in JSON: nothing outside, or none removes it."""
    if math.isfinite(value):
        return {}
    return {'outside_needs_reason': 'nothing found outside the domain' if math.isnan(value)
            else 'not removed by any torque limit searched (see outside_domain)'}


def critical_gain(rigs: Sequence[ShimmyParams], speeds: Values) -> float:
    """
    Return the largest critical gain over every rig at every speed [N m s/rad].

    Where no gain puts the closed loop on the stability limit (no phase crossover) and the
    straight run is stable without damping, every gain keeps it stable there: 0. Where it is
    unstable without damping and no gain reaches the limit, ValueError (no gain helps).
    """
    return max(_critical(r.with_(v=float(v))) for r in rigs for v in speeds)


def _critical(p: ShimmyParams) -> float:
    try:
        return margin(p).lambda_critical
    except ValueError:
        if np.all(eigenvalues(p, 0.0)[..., 0].real < 0):
            return 0.0
        raise ValueError(f'at v = {float(p.v):g} m/s the straight run is unstable without '
                         'damping and no gain puts the closed loop on the stability limit: '
                         'no damper gain makes it stable') from None


def needed_torque(rig: ShimmyParams, lam: float, speeds: Values,
                  y_range: tuple = (0.5, 400.0), progress: Optional[Callable] = None
                  ) -> np.ndarray:
    """Return the fold in torque_limit at each speed (nan where none was found) [N m]."""
    curves = folds.all_fold_curves(rig, Damper(lam), 'v', np.asarray(speeds, float),
                                   'torque_limit', y_range).curves
    out = np.full(len(speeds), np.nan)
    for c in curves:
        for pt in c.points:
            i = int(np.argmin(np.abs(np.asarray(speeds) - pt.x)))
            out[i] = pt.y if math.isnan(out[i]) else max(out[i], pt.y)
    if progress:
        progress(rig)
    return out


def design(rigs: Sequence[ShimmyParams], speeds: Values, lam: Optional[float] = None,
           margin_: float = MARGIN, gains: Sequence[float] = (),
           progress: Optional[Callable] = None, searching: bool = False) -> Design:
    """
    Size the damper for every rig in ``rigs`` (the nominal first) at every speed.

    ``lam``: the gain (default GAIN_FACTOR times the largest critical gain); ``gains``: more
    gains whose needed torque over speed is drawn (nominal rig). Where no fold of the Hopf
    branch is found at any speed, the torque limit is NaN until the search (``searching``,
    :func:`searched`) sizes it; without it, ValueError (nothing to size against).
    """
    speeds = np.asarray(speeds, dtype=float)
    lam_min = critical_gain(rigs, speeds)
    if lam is None and lam_min == 0:
        raise NeedsGain('the straight run is stable without damping at every speed and rig: '
                        'no gain to choose from its critical gain (give --lambda)')
    lam = GAIN_FACTOR * lam_min if lam is None else float(lam)
    if lam <= lam_min:
        raise ValueError(f'lambda {lam:g} is not above the critical gain {lam_min:.6g} N m s/rad '
                         'at every speed and rig: the straight run would shimmy by itself')
    needed = np.array([needed_torque(r, lam, speeds, progress=progress) for r in rigs])
    if np.all(np.isnan(needed)) and not searching:
        raise ValueError('no fold of cycles in torque_limit at any speed, and no search '
                         '(--no-search): no big orbit to size the damper against')
    worst_fold, worst_speed = math.nan, math.nan
    if not np.all(np.isnan(needed)):
        worst = np.unravel_index(int(np.nanargmax(needed)), needed.shape)
        worst_fold, worst_speed = float(needed[worst]), float(speeds[worst[1]])
    d = Design(lam=lam, lam_min=lam_min, torque_limit=worst_fold * (1.0 + margin_),
               worst_fold=worst_fold, worst_speed=worst_speed, speeds=speeds,
               needed=needed)
    d.curves = {float(g): needed_torque(rigs[0], g, speeds) for g in gains if g > lam_min}
    d.curves[lam] = needed[0]
    d.hopf_torque_limit = d.torque_limit
    return d


def searched(d: Design, rigs: Sequence[ShimmyParams], box: SearchBox,
             margin_: float = MARGIN, rounds: int = SEARCH_ROUNDS,
             extra_starts: Optional[np.ndarray] = None) -> Design:
    """
    Raise the design's torque limit above every large motion in the domain the search finds.

    Each round searches ``box`` at the torque limit at every speed on every one of ``rigs``
    (one batch, each motion found carried to every speed and rig; ``extra_starts``: dynamic
    states (n, S) run at each too, as a test plants one); where it finds motions in the
    domain, the torque limit becomes the largest at which one's branch still has a stable
    orbit, times (1 + margin), and the next round searches there. With no fold of the Hopf
    branch the first round searches at FIRST_TORQUES. A motion no torque limit up to
    TORQUE_MAX removes is named and left (:attr:`Design.left_in_domain`). ValueError where
    there is nothing to size against at all.
    """
    d.box, d.rigs = box, len(rigs)
    extra = extra_starts
    for _ in range(rounds):
        torques = [d.torque_limit] if math.isfinite(d.torque_limit) else list(FIRST_TORQUES)
        result, found, slow = large_motions(rigs, d.lam, torques, [float(v) for v in d.speeds],
                                            box, ladder=False, extra_starts=extra, carry=False)
        d.rounds.append((d.torque_limit, found))
        d.slow += slow
        laddered(rigs, d.lam, _sized(found), box)
        if not _raised(d, found, margin_):   # the last round: carry its motions here too
            more, slow = carry_on(rigs, d.lam, result, found, extra)
            laddered(rigs, d.lam, _sized(more), box)
            found += more
            d.slow += slow
            d.carried = max(d.carried, result.extra[1])
            if not _raised(d, found, margin_):
                break
        # the next round starts every motion found here at every point, with the box
        states = carried_states(rigs, d.lam, found)
        extra = states if extra_starts is None else np.concatenate([extra_starts, states], 1)
        d.carried = max(d.carried, states.shape[1])
    if not math.isfinite(d.torque_limit):
        raise ValueError('no fold of cycles of the Hopf branch, and the search finds no large '
                         f'motion in the domain at torque limits {_listed(FIRST_TORQUES)} N m: '
                         'nothing to size the torque limit against')
    if d.final:
        laddered(rigs, d.lam, d.final, box)
    return d


def _raised(d: Design, found: list, margin_: float) -> bool:
    """Raise the torque limit above the motions found in the domain; say if it was raised."""
    ends = [m for m in _sized(found) if m.removed_at is not None]
    if not ends or max(m.removed_at for m in ends) * (1.0 + margin_) <= d.torque_limit:
        return False
    worst = max(ends, key=lambda m: m.removed_at)
    d.torque_limit = worst.removed_at * (1.0 + margin_)
    d.worst_fold, d.worst_speed = worst.removed_at, worst.speed
    return True


def _sized(found: list) -> list:
    """Return the motions a torque limit is sized against: in the domain, in the range."""
    return [m for m in found if m.in_domain and m.motion.kind != 'left the range']


def _listed(values: Sequence[float]) -> str:
    return ', '.join(f'{v:g}' for v in values)


def self_check(rigs: Sequence[ShimmyParams], lam: float, torque_limit: float, speed: float,
               kick: float, duration: float = CHECK_S, box: Optional[SearchBox] = None,
               speeds: Sequence[float] = (), motions: Sequence = (),
               extra_starts: Sequence['Start'] = ()) -> Check:
    """
    Simulate the largest kicks, to see that every run in the domain decays.

    Kicks at ``speed`` on every rig: ``kick`` and half of it in the fork angle, from rest,
    and a rate kick of the same size in the fork's angular velocity (kick times the shimmy
    frequency, 17 rad/s). With ``box``: a kick to each of its faces at every one of
    ``speeds`` too (:meth:`SearchBox.edges`), and a
    start on every one of ``motions`` (LargeMotion: at its speed, from its orbit's state), on
    the rig it was found on; and every one of ``extra_starts`` (:class:`Start`; a test plants
    one known to persist, to see the check fail). A run that leaves the model's domain is
    counted apart; one whose state turns non-finite is a failure.
    """
    kicks = (kick, 0.5 * kick)
    rate = 17.0 * kick
    starts = [Start(r, speed, delta0=d0) for r in rigs for d0 in kicks] + \
        [Start(r, speed, delta_dot0=rate) for r in rigs]
    if box is not None:
        starts += [Start(rigs[0], float(v), **edge) for v in speeds
                   for edge in box.edges(rigs[0])]
        starts += [Start(m.rig or rigs[0], m.speed, state=start_on(m, torque_limit))
                   for m in motions if m.motion.start is not None]
    starts += list(extra_starts)
    p = _stacked(rigs[0], starts)
    x0 = np.stack([s.state if s.state is not None else
                   batch.initial_states(p, 1, s.delta0, s.delta_dot0, s.y0, s.y_dot0,
                                        s.Y0)[:, 0] for s in starts], axis=1)
    shimmy, left, bad, away, settled_after = _simulate_check(p, Damper(lam, torque_limit), x0,
                                                             duration)
    left &= ~bad
    past = away & ~left & ~bad
    gains = _past_at_any_torque(p, lam, x0, past, duration)
    shimmy &= ~gains
    return Check(runs=len(starts), shimmy=int(np.sum((shimmy & ~left) | bad)), speed=speed,
                 kicks=(kick, 0.5 * kick, rate), rigs=len(rigs), seconds=duration,
                 settled_after=settled_after, outside=int(np.sum(left)),
                 outside_shimmy=int(np.sum(shimmy & left)),
                 edges=len(box.edges(rigs[0])) * len(speeds) if box is not None else 0,
                 on_orbits=sum(1 for m in motions if m.motion.start is not None)
                 if box is not None else 0, nonfinite=int(np.sum(bad)),
                 extra=len(extra_starts), past_range=int(np.sum(past & ~gains)),
                 past_any_torque=int(np.sum(gains)))


def _past_at_any_torque(p: ShimmyParams, lam: float, x0: np.ndarray, past: np.ndarray,
                        duration: float) -> np.ndarray:
    """
    Say which runs that swung the wheel past the range do so at TORQUE_MAX [N m] too.

    Those are the gain's and the start's (no torque limit holds them), not the torque
    limit's: run again at TORQUE_MAX, in the domain, they still pass the range.
    """
    out = np.zeros(len(past), dtype=bool)
    idx = np.nonzero(past)[0]
    if not len(idx):
        return out
    sub = p.with_(**{name: np.asarray(getattr(p, name))[idx] if np.ndim(getattr(p, name))
                     else getattr(p, name) for name in _STACKED})
    res = batch.run(sub, Damper(lam, TORQUE_MAX), x0[:, idx], duration)
    out[idx] = res.ran_away & ~res.left_domain
    return out


def start_on(m: LargeMotion, torque_limit: float) -> np.ndarray:
    """
    Return the state a check starts a LargeMotion from, at ``torque_limit`` [N m].

    On its branch's stable orbit nearest below the torque limit checked (where its branch
    still has a stable orbit there, a start on it persists: the check fails), else where the
    search saw it.
    """
    below = [o for o in (m.branch.orbits if m.branch is not None else [])
             if o.stable and o.value <= torque_limit]
    if below:
        return np.asarray(max(below, key=lambda o: o.value).x0, dtype=float)
    assert m.motion.start is not None, 'a check starts only motions with a start'
    return np.array(m.motion.start[0], dtype=float)


@dataclass
class Start:
    """One start of the self-check: a rig at a speed, from a state (or the start's values)."""

    rig: ShimmyParams
    speed: float                 #: [m/s]
    delta0: float = 0.0
    delta_dot0: float = 0.0
    y0: float = 0.0
    y_dot0: float = 0.0
    Y0: float = 0.0
    state: Optional[np.ndarray] = None   #: the dynamic state, where one is given


def _stacked(nominal: ShimmyParams, starts: list) -> ShimmyParams:
    """Return the parameters of every start's rig and speed, one column each."""
    values = {name: np.array([float(getattr(s.rig, name)) for s in starts])
              for name in ('k', 'sigma', 'C', 'm', 'Izz', 'e', 'f', 'tyre_peak_force',
                           'tyre_shape_factor', 'tyre_curvature')}
    return nominal.with_(v=np.array([s.speed for s in starts]), **values)


#: the parameters a check's runs each have their own of (its starts' rigs and speeds)
_STACKED = ('v', 'k', 'sigma', 'C', 'm', 'Izz', 'e', 'f', 'tyre_peak_force',
            'tyre_shape_factor', 'tyre_curvature')


def _simulate_check(p: ShimmyParams, damper: Damper, x0: np.ndarray, duration: float) -> tuple:
    """
    Return the runs in shimmy, out of the domain, non-finite, past the range; when all settled.

    The verdict is the one run of ``duration`` gives (its last two windows, or ran away on the
    way); the pieces only let the check stop once every run has settled (SETTLED).
    """
    stable = bool(np.all(eigenvalues(p, damper.linear_gain)[..., 0].real < 0))
    pieces = max(1, int(round(duration / CHECK_PIECE)))
    away = np.zeros(x0.shape[1], dtype=bool)
    left = np.zeros(x0.shape[1], dtype=bool)
    bad = ~np.all(np.isfinite(x0), axis=0)
    X = x0
    for i in range(pieces):
        res = batch.run(p, damper, X, duration / pieces)
        X, away = res.final, away | res.ran_away   # a run out of range is zeroed: keep it
        left |= res.left_domain
        bad |= res.nonfinite if res.nonfinite is not None else False
        if stable and i < pieces - 1 and _all_settled(res) and not bad.any():
            return away, left, bad, away, duration * (i + 1) / pieces
    return res.shimmy | away, left, bad, away, None


def _all_settled(res: batch.BatchResult) -> bool:
    return bool(np.all(res.amplitude_delta < SETTLED) and np.all(res.amplitude_y < SETTLED)
                and np.all(res.amplitude_delta <= res.previous_delta) and not res.ran_away.any())
