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
Branches of periodic orbits of the rig's closed loop, continued in one parameter (no ROS).

Each orbit is solved by multiple shooting (:mod:`shimmy_ros.physics.shooting`). Branches
start at every Hopf point of the straight run in the range (:func:`hopf_points`: the linear
crossings, with the eigenvector as the small orbit's shape) and at orbits found by
simulation (long runs that settle on a cycle), and are followed by pseudo-arclength
continuation through their folds, as AUTO-07p and MatCont do. A trial step that fails (no
convergence, an overflow, a jump onto the straight run, a move past the step allowed) is
retried shorter; a branch ends where the range ends, at the straight run, past the model's
range of delta, or at the smallest step, and says which.

Along a branch: folds of cycles (the parameter turns: a stable and an unstable orbit meet),
period doublings (a Floquet multiplier through -1) and torus bifurcations (a complex pair
through the unit circle). A Hopf point's type comes from its branch: small stable orbits on
the side where the straight run is unstable is supercritical; small unstable ones on the
stable side, subcritical.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Any, Callable, Optional, Sequence

import numpy as np
from shimmy_ros.physics import batch, control, parameters
from shimmy_ros.physics.arrays import Values
from shimmy_ros.physics.control import Damper
from shimmy_ros.physics.model import ShimmyParams
from shimmy_ros.physics.shooting import FREE, Loop, multipliers, Shooting, Solution, UNIT_TOL
from shimmy_ros.physics.stability import crossings, growth_rate

__all__ = ['FREE', 'Loop', 'Orbit', 'Branch', 'Diagram', 'diagram', 'predicted_orbit']

#: parameters that do not change the straight run's linearisation: no Hopf point in them
NOT_LINEAR = tuple(n for n, i in {**parameters.INFO, **control.INFO}.items() if not i.linear)
#: the first orbits of a branch from a Hopf point: these amplitudes of delta [rad]
HOPF_AMPLITUDES = (2e-3, 4e-3)
#: a branch ends where the fork angle passes this [rad] (the wheel turned across the road)
MAX_DELTA = 1.2
#: no orbit is smaller than this [rad]: a Newton solve that ends there found the straight run
MIN_AMPLITUDE = 1e-6
#: a step may change the orbit's amplitude by this share of it (or by a small orbit's size)
MAX_AMPLITUDE_CHANGE = 0.3
#: continuation steps: the first (scaled), the bounds, the growth after an easy step
DS_FIRST, DS_MIN, DS_MAX, DS_GROW = 0.5, 1e-5, 3.0, 1.4
#: a branch has at least this many orbits before it is cut, and room for each STEP
MAX_ORBITS = 400
#: golden-section steps that locate a fold (its bracket shrinks to 0.618^n)
FOLD_STEPS = 18
#: where simulations look for orbits: this many values across the range, these kicks [rad]
SIMULATED_VALUES, KICKS = 7, (0.02, 0.1, 0.3)
#: how long each runs [s], and the step
SIMULATION_S, SIMULATION_DT = 30.0, 5e-3
#: a run that settles with a swing below this [rad] gives no start
SEED_AMPLITUDE = 1e-4
#: a multiplier with |Im| below this counts as real
REAL_TOL = 1e-7


@dataclass
class Orbit:
    value: float                #: the free parameter
    x0: np.ndarray              #: dynamic state at a turning point of delta (delta_dot = 0)
    period: float               #: [s]
    amplitude_delta: float      #: max |delta| over the orbit [rad]
    amplitude_y: float          #: max |y| [m]
    multipliers: np.ndarray     #: Floquet multipliers, the trivial one left out, largest first
    stable: bool
    state_names: tuple = ()     #: the names of x0's components (model.STATE_NAMES)
    # set by the continuation that solved it (Any: None only until then)
    z: Any = field(default=None, repr=False)   #: its mesh (np.ndarray, of ``shoot``)
    shoot: Any = field(default=None, repr=False, compare=False)        #: its Shooting
    evaluation: Any = field(default=None, repr=False, compare=False)   #: its Evaluation

    def as_dict(self) -> dict:
        return {'value': self.value, 'amplitude_delta': self.amplitude_delta,
                'amplitude_y': self.amplitude_y, 'period': self.period,
                'frequency_hz': 1.0 / self.period,
                'multipliers': [{'re': float(m.real), 'im': float(m.imag), 'abs': float(abs(m))}
                                for m in self.multipliers], 'stable': self.stable,
                'state_at_max_delta': dict(zip(self.state_names, map(float, self.x0)))}


def orbit_of(shoot: Shooting, sol: Solution, q: int = 0) -> Orbit:
    """Make the Orbit of a converged solve (its value: free parameter q)."""
    ev = sol.evaluation
    mult = multipliers(ev)
    X, T, mus = shoot.parts(sol.z)
    return Orbit(value=float(mus[q]), x0=X[0].copy(), period=T,
                 amplitude_delta=ev.amplitude_delta, amplitude_y=ev.amplitude_y,
                 multipliers=mult, stable=bool(np.all(np.abs(mult) < 1.0 - UNIT_TOL)),
                 state_names=shoot.loop.state_names, z=sol.z)


# ---------------------------------------------------------------------- Hopf points

@dataclass
class Hopf:
    value: float        #: the free parameter at the crossing
    omega: float        #: [rad/s]
    direction: str      #: 'destabilising' (unstable above) or 'stabilising'
    kind: str = 'undetermined'   #: 'supercritical' | 'subcritical' | 'undetermined'

    def as_dict(self) -> dict:
        return {'value': self.value, 'omega': self.omega, 'direction': self.direction,
                'type': self.kind}


def hopf_points(loop: Loop, lo: float, hi: float) -> list:
    """Every Hopf point of the straight run in [lo, hi] (oscillatory crossings only)."""
    if loop.free[0] in NOT_LINEAR:
        return []
    found = crossings(loop.p, loop.damper, loop.free[0], lo, hi)
    return [Hopf(c.value, c.omega, c.direction) for c in found if c.omega > 1e-6]


def straight_run_growth(loop: Loop, values: Values) -> np.ndarray:
    """Growth rate [1/s] of the straight run's least-damped mode at each value."""
    values = np.atleast_1d(np.asarray(values, dtype=float))
    if loop.free[0] in NOT_LINEAR:
        return np.full(len(values), float(growth_rate(loop.p, loop.damper)[0]))
    return growth_rate(loop.p, loop.damper, loop.free[0], values)


def unstable_intervals(loop: Loop, lo: float, hi: float) -> list:
    """Return the [a, b] stretches of [lo, hi] where the straight run is unstable (exact ends)."""
    if loop.free[0] in NOT_LINEAR:
        return [(lo, hi)] if straight_run_growth(loop, [lo])[0] >= 0 else []
    edges = [lo] + [c.value for c in crossings(loop.p, loop.damper, loop.free[0], lo, hi)] + [hi]
    mids = [0.5 * (a + b) for a, b in zip(edges, edges[1:])]
    unstable = straight_run_growth(loop, mids) >= 0
    out: list = []
    for (a, b), bad in zip(zip(edges, edges[1:]), unstable):
        if bad and out and out[-1][1] == a:
            out[-1] = (out[-1][0], b)
        elif bad:
            out.append((a, b))
    return out


# ---------------------------------------------------------------------- branches

@dataclass
class Fold:
    """Where a branch turns: a stable and an unstable orbit meet (a fold of cycles)."""

    orbit: Orbit             #: the orbit at the fold

    @property
    def value(self) -> float:
        """Return the parameter where the branch turns."""
        return self.orbit.value

    @property
    def amplitude_delta(self) -> float:
        """Return max |delta| of the orbit there [rad]."""
        return self.orbit.amplitude_delta

    def as_dict(self) -> dict:
        o = self.orbit
        return {'value': o.value, 'amplitude_delta': o.amplitude_delta,
                'amplitude_y': o.amplitude_y, 'period': o.period,
                'state_at_max_delta': dict(zip(o.state_names, map(float, o.x0)))}


@dataclass
class Crossing:
    """A Floquet multiplier through the unit circle between two orbits of a branch."""

    kind: str                #: 'period doubling' (through -1) | 'torus' (a complex pair)
    value: float             #: the parameter there (interpolated between the orbits)
    amplitude_delta: float   #: [rad]
    multiplier: complex      #: the one that crossed, at the orbit past the crossing

    def as_dict(self) -> dict:
        return {'type': self.kind, 'value': self.value, 'amplitude_delta': self.amplitude_delta,
                'multiplier': {'re': self.multiplier.real, 'im': self.multiplier.imag}}


@dataclass
class Branch:
    orbits: list                       #: [Orbit], in the order continued
    start: str                         #: 'hopf' or 'simulation'
    hopf: Optional[Hopf] = None
    folds: list = field(default_factory=list)   #: [Fold]
    crossings: list = field(default_factory=list)   #: [Crossing]
    end: str = ''                      #: why the continuation stopped

    def as_dict(self) -> dict:
        return {'start': self.start, 'hopf': self.hopf.as_dict() if self.hopf else None,
                'end': self.end, 'folds': [f.as_dict() for f in self.folds],
                'bifurcations': [c.as_dict() for c in self.crossings],
                'orbits': [o.as_dict() for o in self.orbits]}


def _pairs(a: Orbit, b: Orbit) -> list:
    """Match each multiplier of b (upper half plane) with its nearest of a: [(m_a, m_b)]."""
    left = [m for m in a.multipliers if m.imag >= -REAL_TOL]
    out = []
    for m in (m for m in b.multipliers if m.imag >= -REAL_TOL):
        if left:
            k = int(np.argmin([abs(m - x) for x in left]))
            out.append((left.pop(k), m))
    return out


def multiplier_crossings(orbits: list) -> list:
    """
    Period doublings and torus bifurcations between consecutive orbits of a branch.

    A real multiplier that passes -1 is a period doubling; a complex pair (complex at both
    orbits) whose modulus passes 1, a torus (Neimark-Sacker) bifurcation. Each multiplier
    of an orbit is followed to the nearest of the one before; the place is interpolated
    linearly in the test function (m + 1, or |m| - 1) between the two.
    """
    out = []
    for a, b in zip(orbits, orbits[1:]):
        for ma, mb in _pairs(a, b):
            real = abs(ma.imag) <= REAL_TOL and abs(mb.imag) <= REAL_TOL
            complex_ = abs(ma.imag) > REAL_TOL and abs(mb.imag) > REAL_TOL
            if real and (ma.real + 1.0) * (mb.real + 1.0) < 0:
                kind, ta, tb = 'period doubling', ma.real + 1.0, mb.real + 1.0
            elif complex_ and (abs(ma) - 1.0) * (abs(mb) - 1.0) < 0:
                kind, ta, tb = 'torus', abs(ma) - 1.0, abs(mb) - 1.0
            else:
                continue
            w = ta / (ta - tb)
            out.append(Crossing(kind, a.value + w * (b.value - a.value),
                                a.amplitude_delta + w * (b.amplitude_delta - a.amplitude_delta),
                                complex(mb)))
    return out


class Continuation:
    """Branches of one loop's orbits in its one free parameter over [lo, hi]."""

    def __init__(self, loop: Loop, lo: float, hi: float, step: float,
                 progress: Optional[Callable] = None):
        self.loop, self.lo, self.hi, self.step = loop, lo, hi, step
        self.mu_scale = max((hi - lo) / 20.0, 1e-12)
        self.hopfs: list = []
        self.max_orbits = max(MAX_ORBITS, 4 * int(math.ceil((hi - lo) / step)) + 50)
        self.progress = progress or (lambda orbit: None)

    def shooting(self, value: float, period: float) -> Shooting:
        """Make the shooting of a branch that starts at ``value``, orbits of about ``period``."""
        return Shooting(self.loop, [value], [self.mu_scale], period)

    def solve(self, shoot: Shooting, z: np.ndarray, constraint: Any) -> Optional[Orbit]:
        """One Newton solve: its orbit, or None (no convergence, or an orbit too small)."""
        sol = shoot.solve(z, [constraint])
        if sol is None:
            return None
        orbit = orbit_of(shoot, sol)
        if not orbit.amplitude_delta >= MIN_AMPLITUDE:
            return None
        orbit.shoot, orbit.evaluation = shoot, sol.evaluation
        self.progress(orbit)
        return orbit

    def at_value(self, orbit: Orbit, value: float) -> Optional[Orbit]:
        """Solve for the orbit at ``value`` of the parameter, by Newton from ``orbit``."""
        return self.solve(orbit.shoot, orbit.z, orbit.shoot.fixed(0, value))

    def at_amplitude(self, shoot: Shooting, z: np.ndarray, amplitude: float) -> Optional[Orbit]:
        return self.solve(shoot, z, shoot.fixed_amplitude(amplitude))

    # ------------------------------------------------------------------ starts
    def from_hopf(self, hopf: Hopf) -> list:
        """Return the first two orbits of the branch born at ``hopf``, at small amplitudes."""
        A, _ = self.loop.linear([hopf.value])
        w, V = np.linalg.eig(A)
        j = int(np.argmin(np.abs(w - 1j * hopf.omega)))
        v = (V[:, j] / V[self.loop.i_delta, j]).real      # delta real and 1: delta_dot(0) = 0
        period = 2 * math.pi / hopf.omega
        shoot = self.shooting(hopf.value, period)
        out: list = []
        for amp in HOPF_AMPLITUDES:
            z = shoot.mesh(amp * v, period, [hopf.value]) if not out else \
                _scaled_mesh(shoot, out[-1].z, amp / out[-1].x0[self.loop.i_delta])
            orbit = self.at_amplitude(shoot, z, amp)
            if orbit is None:
                break
            out.append(orbit)
        return out

    def tangent(self, orbit: Orbit, sign: float = 1.0) -> Optional[np.ndarray]:
        """Return the branch's direction at ``orbit``: the parameter growing (sign 1) or not."""
        shoot = orbit.shoot
        t = shoot.tangent(orbit.evaluation, shoot.unit(shoot.i_T + 1))
        if t is None:   # at a fold: the amplitude grows along it
            t = shoot.tangent(orbit.evaluation, shoot.unit(self.loop.i_delta))
        return None if t is None else sign * t

    # ------------------------------------------------------------------ following
    def follow(self, start: Orbit, tangent: np.ndarray, others: Sequence = ()) -> tuple:
        """
        Follow a branch on from ``start`` along ``tangent`` (pseudo-arclength).

        Each step's predictor is the branch's own tangent at the last orbit (the null vector
        of its Jacobian). Returns (the orbits after ``start``, why it stopped). It stops past
        [lo, hi] (with the orbit on the edge), where delta passes MAX_DELTA, back at the
        straight run, on a branch of ``others``, or at the smallest step.
        """
        shoot = start.shoot
        last, t = start, tangent
        ds = DS_FIRST
        out: list = []
        while len(out) < self.max_orbits:
            orbit = self.solve(shoot, last.z + ds * t / shoot.W, shoot.arclength(last.z, t, ds))
            if orbit is None or not self._acceptable(orbit, last):
                ds /= 2.0
                if ds < DS_MIN:
                    return out, self._stuck(last)
                continue
            if not self.lo <= orbit.value <= self.hi:   # the last orbit: on the range's edge
                edge = self.at_value(last, min(max(orbit.value, self.lo), self.hi))
                out.append(edge if edge is not None and self._acceptable(edge, last)
                           else orbit)
                return out, 'left the range'
            out.append(orbit)
            t = self._next_tangent(orbit, last, t)
            last = orbit
            ds = min(DS_MAX, ds * DS_GROW)
            why = self._end(out[-2] if len(out) > 1 else start, orbit, others)
            if why:
                return out, why
        return out, f'{self.max_orbits} orbits'

    def _next_tangent(self, orbit: Orbit, last: Orbit, t: np.ndarray) -> np.ndarray:
        """Return the tangent at ``orbit``, on the way the branch came (else the secant)."""
        shoot = orbit.shoot
        new = shoot.tangent(orbit.evaluation, t * shoot.W)
        if new is None or not np.all(np.isfinite(new)):
            new = (orbit.z - last.z) * shoot.W
            new /= np.linalg.norm(new)
        return new if float(new @ t) >= 0 else -new

    def _acceptable(self, orbit: Optional[Orbit], last: Orbit) -> bool:
        """
        Say if a trial step landed on the branch, near enough to the last orbit.

        Converged; the parameter moved by at most STEP; the amplitude by at most
        MAX_AMPLITUDE_CHANGE of itself (or a small orbit's size), so the branch is drawn
        smoothly and Newton never jumps to another solution (the straight run most often).
        """
        if orbit is None:
            return False
        if abs(orbit.value - last.value) > self.step * 1.0001:
            return False
        change = abs(orbit.amplitude_delta - last.amplitude_delta)
        return change <= max(MAX_AMPLITUDE_CHANGE * last.amplitude_delta, 0.5 * HOPF_AMPLITUDES[0])

    def _stuck(self, last: Orbit) -> str:
        if last.amplitude_delta < HOPF_AMPLITUDES[0]:
            return 'back at the straight run'
        return 'no convergence at the smallest step (no orbit beyond it, or the ' \
            'integration overflows there)'

    def _end(self, prev: Orbit, orbit: Orbit, others: Sequence) -> str:
        """Why the branch ends at ``orbit`` ('' if it goes on)."""
        if orbit.amplitude_delta > MAX_DELTA:
            return f'|delta| passed {MAX_DELTA} rad'
        shrinking = orbit.amplitude_delta < prev.amplitude_delta
        if shrinking and orbit.amplitude_delta < 0.5 * HOPF_AMPLITUDES[0] and \
                self._near_hopf(prev.value, orbit.value):
            return 'back at the straight run (a Hopf point)'
        for i, b in enumerate(others, 1):
            if on_branch(orbit, b):
                return f'joined branch {i}'
        return ''

    def _near_hopf(self, a: float, b: float) -> bool:
        lo, hi = sorted((a, b))
        reach = 2.0 * self.step
        return any(lo - reach <= h.value <= hi + reach for h in self.hopfs)

    def both_ways(self, orbit: Orbit, others: Sequence) -> Branch:
        """Follow a branch through an orbit found by simulation, to both sides of it."""
        sides: list = []
        for sign in (1.0, -1.0):
            edge = orbit.value >= self.hi if sign > 0 else orbit.value <= self.lo
            t = None if edge else self.tangent(orbit, sign)
            if t is None:
                sides.append(([], 'the range ends at it' if edge else 'no tangent there'))
                continue
            sides.append(self.follow(orbit, t, others))
        orbits = sides[1][0][::-1] + [orbit] + sides[0][0]
        return Branch(orbits=orbits, start='simulation', end=f'down: {sides[1][1]}; '
                      f'up: {sides[0][1]}')

    def hopf_branch(self, h: Hopf, others: Sequence) -> Optional[Branch]:
        """Follow the branch born at ``h``; None where it is one found already."""
        first = [o for o in self.from_hopf(h) if self.lo <= o.value <= self.hi]
        if not first:
            return Branch(orbits=[], start='hopf', hopf=h, end='no orbit converged next to '
                          'it inside the range')
        h.kind = hopf_type(self.loop, first[0])
        if any(on_branch(first[-1], b) for b in others):
            return None
        if len(first) > 1:   # on from the second, away from the Hopf point
            secant = (first[-1].z - first[0].z) * first[0].shoot.W
            t = self._next_tangent(first[-1], first[0], secant / np.linalg.norm(secant))
        else:   # the amplitude growing: away from the Hopf point
            shoot = first[0].shoot
            t = shoot.tangent(first[0].evaluation, shoot.unit(self.loop.i_delta))
        rest, why = self.follow(first[-1], t, others) if t is not None else \
            ([], 'no tangent there')
        return Branch(orbits=first + rest, start='hopf', hopf=h, end=why)

    def lies_on(self, orbit: Orbit, branch: Branch, tol: float = 1e-3) -> bool:
        """
        Say if ``orbit`` is one of ``branch``'s: by interpolation, else by a Newton solve.

        The solve starts from the branch's nearest orbit at ``orbit``'s value, wherever the
        branch passes that value with about that amplitude, and must land on ``orbit``.
        """
        if on_branch(orbit, branch):
            return True
        for a, b in zip(branch.orbits, branch.orbits[1:]):
            lo, hi = sorted((a.value, b.value))
            amps = sorted((a.amplitude_delta, b.amplitude_delta))
            if not (lo <= orbit.value <= hi and
                    0.7 * amps[0] <= orbit.amplitude_delta <= 1.3 * amps[1]):
                continue
            near = min((a, b), key=lambda o: abs(o.value - orbit.value))
            same = self.at_value(near, orbit.value)
            if same is not None and abs(same.amplitude_delta - orbit.amplitude_delta) <= \
                    tol * orbit.amplitude_delta:
                return True
        return False

    # ------------------------------------------------------------------ folds
    def folds(self, orbits: list) -> list:
        """Where the branch's parameter turns inside the range: each fold, refined."""
        inside = [o for o in orbits if self.lo < o.value < self.hi]
        out: list = []
        for a, b, c in zip(inside, inside[1:], inside[2:]):
            if (b.value - a.value) * (c.value - b.value) < 0:
                fold = self.refine_fold(a, b, c)
                new = all(abs(fold.value - f.value) > 1e-9 * max(1.0, abs(f.value)) for f in out)
                if self.lo <= fold.value <= self.hi and new:
                    out.append(fold)
        return out

    def refine_fold(self, a: Orbit, b: Orbit, c: Orbit) -> Fold:
        """
        Locate the fold between a and c (b the turning orbit): the extreme parameter.

        Orbits at fixed amplitudes of delta between a's and c's, by golden section on the
        amplitude: it needs no smoothness, and the damper's saturation makes a fold nearly
        a corner.
        """
        i = self.loop.i_delta
        sign = 1.0 if b.value > a.value else -1.0   # a maximum of the parameter, or a minimum
        known = [a, b, c]

        def mu_at(amp: float) -> float:
            near = min(known, key=lambda o: abs(o.x0[i] - amp))
            orbit = self.at_amplitude(near.shoot, near.z, amp)
            if orbit is None:
                return -math.inf
            known.append(orbit)
            return sign * orbit.value

        lo, hi = sorted((a.x0[i], c.x0[i]))
        g = (math.sqrt(5.0) - 1.0) / 2.0
        x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
        f1, f2 = mu_at(x1), mu_at(x2)
        for _ in range(FOLD_STEPS):
            if f1 >= f2:
                hi, x2, f2 = x2, x1, f1
                x1 = hi - g * (hi - lo)
                f1 = mu_at(x1)
            else:
                lo, x1, f1 = x1, x2, f2
                x2 = lo + g * (hi - lo)
                f2 = mu_at(x2)
        return Fold(max(known, key=lambda o: sign * o.value))


def _scaled_mesh(shoot: Shooting, z: np.ndarray, factor: float) -> np.ndarray:
    """Return a mesh with its states scaled by ``factor`` (period and parameters kept)."""
    out = z.copy()
    out[:shoot.N] *= factor
    return out


def on_branch(orbit: Orbit, branch: Branch, tol: float = 0.02) -> bool:
    """Say if an orbit (or a Settled run) lies on a branch (same value, amplitude within tol)."""
    for a, b in zip(branch.orbits, branch.orbits[1:]):
        lo, hi = sorted((a.value, b.value))
        if lo <= orbit.value <= hi and hi > lo:
            w = (orbit.value - a.value) / (b.value - a.value)
            amp = a.amplitude_delta + w * (b.amplitude_delta - a.amplitude_delta)
            if abs(amp - orbit.amplitude_delta) <= tol * max(amp, orbit.amplitude_delta):
                return True
    return False


# ---------------------------------------------------------------------- orbits by simulation

@dataclass
class Settled:
    """Where a run from rest ended: near an orbit, not yet one (Newton makes it one)."""

    value: float             #: the free parameter of the run
    x0: np.ndarray           #: the state at its last maximum of delta
    period: float            #: the time between its last two maxima [s]
    amplitude_delta: float   #: max |delta| over its last window [rad]


def sample_values(lo: float, hi: float, count: int) -> np.ndarray:
    """Return ``count`` values across [lo, hi]: spaced by ratio where the range spans decades."""
    if lo > 0 and hi / lo > 20:
        return np.geomspace(lo, hi, count)
    return np.linspace(lo, hi, count)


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


# ---------------------------------------------------------------------- the diagram

@dataclass
class Diagram:
    param: str
    lo: float
    hi: float
    branches: list            #: [Branch]
    hopfs: list               #: [Hopf]
    values: np.ndarray        #: the straight run, sampled: parameter values
    growth: np.ndarray        #: and its growth rate there [1/s] (< 0: stable)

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
                'branches': [b.as_dict() for b in self.branches]}


def diagram(loop: Loop, lo: float, hi: float, step: float,
            progress: Optional[Callable] = None) -> Diagram:
    """
    Every branch of orbits in [lo, hi]: from each Hopf point, then from simulations.

    ``step``: the most a continuation step moves the parameter (and the straight run's
    sampling). ``progress(orbit)`` is called for every orbit solved.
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
    for b in branches:
        b.folds = cont.folds(b.orbits)
        b.crossings = multiplier_crossings(b.orbits)
    grid = np.linspace(lo, hi, max(2, int(math.ceil((hi - lo) / step - 1e-9)) + 1))
    return Diagram(param=loop.free[0], lo=lo, hi=hi, branches=branches, hopfs=hopfs,
                   values=grid, growth=straight_run_growth(loop, grid))


def hopf_type(loop: Loop, first: Orbit) -> str:
    """
    Say a Hopf point's type from the branch born there.

    Small stable orbits where the straight run is unstable: supercritical; small unstable ones
    where it is stable: subcritical.
    """
    straight_stable = bool(straight_run_growth(loop, [first.value])[0] < 0)
    if first.stable and not straight_stable:
        return 'supercritical'
    if not first.stable and straight_stable:
        return 'subcritical'
    return 'undetermined'
