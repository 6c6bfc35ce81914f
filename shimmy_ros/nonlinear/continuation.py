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
Pseudo-arclength continuation of a branch of orbits in one parameter, as AUTO-07p does.

:class:`Continuation` starts a branch at a Hopf point (the eigenvector as the small orbit's
shape) or at an orbit, and follows it through its folds. A trial step that fails (no
convergence, an overflow, a jump onto the straight run, a move past the step allowed) is
retried shorter; a branch ends where the range ends, at the straight run, past the model's
range of delta, or at the smallest step, and says which. Folds are located by golden
section on the amplitude (the damper's saturation makes a fold nearly a corner). No ROS.
"""
from __future__ import annotations

import math
from typing import Any, Callable, Optional, Sequence

import numpy as np
from shimmy_ros.nonlinear.orbits import Branch, Fold, Hopf, hopf_type, on_branch, Orbit, orbit_of
from shimmy_ros.nonlinear.shooting import Loop, Shooting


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
