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
Periodic orbits of the rig's closed loop and what is found along their branches (no ROS).

An :class:`Orbit` is solved by multiple shooting (:mod:`shimmy_ros.nonlinear.shooting`);
a :class:`Branch` is continued in one parameter (:mod:`shimmy_ros.nonlinear.continuation`)
from a Hopf point of the straight run (:func:`hopf_points`: the linear crossings) or from an
orbit found by simulation (:mod:`shimmy_ros.nonlinear.diagram`). Along a branch: folds of
cycles (:class:`Fold`: the parameter turns, a stable and an unstable orbit meet), period
doublings (a Floquet multiplier through -1) and torus bifurcations (a complex pair through
the unit circle): :func:`multiplier_crossings`.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Any, Optional

import numpy as np
from shimmy_ros.linear.stability import crossings, growth_rate
from shimmy_ros.model import control, parameters
from shimmy_ros.model.arrays import Values
from shimmy_ros.model.domain import outside
from shimmy_ros.nonlinear.shooting import Loop, multipliers, Shooting, Solution, UNIT_TOL

#: parameters that do not change the straight run's linearisation: no Hopf point in them
NOT_LINEAR = tuple(n for n, i in {**parameters.INFO, **control.INFO}.items() if not i.linear)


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
    #: the least longitudinal speed of the contact point around the orbit [m/s]: at or below
    #: 0 the orbit leaves the model's domain (model.domain); NaN: not looked at
    least_v_long: float = math.nan
    # set by the continuation that solved it (Any: None only until then)
    z: Any = field(default=None, repr=False)   #: its mesh (np.ndarray, of ``shoot``)
    shoot: Any = field(default=None, repr=False, compare=False)        #: its Shooting
    evaluation: Any = field(default=None, repr=False, compare=False)   #: its Evaluation

    @property
    def in_domain(self) -> Optional[bool]:
        """Say if the orbit stays in the model's domain (None: not looked at)."""
        if math.isnan(self.least_v_long):
            return None
        return not bool(outside(self.least_v_long))

    def as_dict(self) -> dict:
        return {'value': self.value, 'amplitude_delta': self.amplitude_delta,
                'amplitude_y': self.amplitude_y, 'period': self.period,
                'frequency_hz': 1.0 / self.period,
                'multipliers': [{'re': float(m.real), 'im': float(m.imag), 'abs': float(abs(m))}
                                for m in self.multipliers], 'stable': self.stable,
                'least_v_long': self.least_v_long, 'in_domain': self.in_domain,
                **domain_reason(self),
                'state_at_max_delta': dict(zip(self.state_names, map(float, self.x0)))}


def domain_reason(o: 'Orbit') -> dict:
    """Say why an orbit's least_v_long is null in JSON (not looked at), beside it."""
    if math.isfinite(o.least_v_long):
        return {}
    return {'least_v_long_reason': 'not looked at: its run over a period was not made'}


def orbit_of(shoot: Shooting, sol: Solution, q: int = 0) -> Orbit:
    """Make the Orbit of a converged solve (its value: free parameter q)."""
    ev = sol.evaluation
    mult = multipliers(ev)
    X, T, mus = shoot.parts(sol.z)
    return Orbit(value=float(mus[q]), x0=X[0].copy(), period=T,
                 amplitude_delta=ev.amplitude_delta, amplitude_y=ev.amplitude_y,
                 multipliers=mult, stable=bool(np.all(np.abs(mult) < 1.0 - UNIT_TOL)),
                 state_names=shoot.loop.state_names, z=sol.z)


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
                'least_v_long': o.least_v_long, 'in_domain': o.in_domain, **domain_reason(o),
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
    #: where it was found: 'hopf' (born at a Hopf point), 'simulation' (runs from rest) or
    #: 'search' (the global search's box of starting states)
    start: str
    hopf: Optional[Hopf] = None
    folds: list = field(default_factory=list)   #: [Fold]
    crossings: list = field(default_factory=list)   #: [Crossing]
    end: str = ''                      #: why the continuation stopped

    def domain_text(self) -> str:
        """Say where along the branch its orbits leave the model's domain."""
        looked = [o for o in self.orbits if o.in_domain is not None]
        out = [o for o in looked if not o.in_domain]
        if not looked:
            return 'the domain not looked at'
        if not out:
            return "every orbit in the model's domain (the contact point rolls forwards)"
        lo, hi = min(o.value for o in out), max(o.value for o in out)
        least = min(o.least_v_long for o in out)
        return (f"OUTSIDE the model's domain from {lo:.6g} to {hi:.6g} (the contact point "
                f"moves backwards, v_long down to {least:.3g} m/s): the model's orbits there, "
                "not the rig's")

    def as_dict(self) -> dict:
        looked = [o.in_domain for o in self.orbits if o.in_domain is not None]
        return {'start': self.start, 'hopf': self.hopf.as_dict() if self.hopf else None,
                'domain': self.domain_text(), 'in_domain': all(looked) if looked else None,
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


def fold_meets(branch: Branch, fold: Fold) -> str:
    """
    Say what meets at a fold, as the branch's Floquet multipliers show it.

    The branch's orbits nearest the fold on either side of its amplitude (within the
    branch's orbits passing near its value): 'a stable and an unstable orbit meet' only
    where the two differ in stability.
    """
    amp = fold.amplitude_delta
    near = sorted(branch.orbits, key=lambda o: abs(o.value - fold.value))[:6]
    below = [o for o in near if o.amplitude_delta < amp]
    above = [o for o in near if o.amplitude_delta > amp]
    if not below or not above:
        return 'its orbits on one side only were computed: what meets there is not known'
    a = max(below, key=lambda o: o.amplitude_delta)
    b = min(above, key=lambda o: o.amplitude_delta)
    if a.stable != b.stable:
        return 'a stable and an unstable orbit meet'
    if not a.stable:
        return 'two unstable orbits meet (their Floquet multipliers: no stable orbit there)'
    return 'two orbits both found stable meet (their multipliers do not show the turn)'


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


def sample_values(lo: float, hi: float, count: int) -> np.ndarray:
    """Return ``count`` values across [lo, hi]: spaced by ratio where the range spans decades."""
    if lo > 0 and hi / lo > 20:
        return np.geomspace(lo, hi, count)
    return np.linspace(lo, hi, count)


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
