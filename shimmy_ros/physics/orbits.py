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
Periodic orbits of the rig's closed loop, continued in a parameter (pure numpy/scipy; no ROS).

The system is the loop the rig runs: the plant's own equations
(:func:`shimmy_ros.physics.model.dynamic_derivatives`) closed by the damper's law
(:func:`shimmy_ros.physics.control.damping_torque`, its saturation a kink, not smoothed).
An orbit is found by single shooting: the state x0 at a maximum of the fork angle (phase
condition ``delta_dot(0) = 0``), the period T and the parameter solve
``phi(x0, T) = x0``, where phi is a fixed-step RK4 flow (batched: the orbit and its
finite-difference Jacobian columns in one integration). The Jacobian's state block is the
monodromy matrix: its eigenvalues are the Floquet multipliers (one of them 1, the
trivial one); the orbit is stable when all the others lie inside the unit circle.

Branches start at every Hopf point of the straight run in the range (:func:`hopf_points`:
the linear crossings, with the eigenvector as the small orbit's shape) and at orbits found by
simulation (a long run that settles on a cycle), and are followed by pseudo-arclength
continuation through their folds, as AUTO-07p and MatCont do. A Hopf point's type comes from
its branch: small stable orbits on the side where the straight run is unstable is
supercritical; small unstable ones on the stable side, subcritical.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Optional

import numpy as np
from shimmy_ros.physics import batch, parameters
from shimmy_ros.physics.control import damping_torque
from shimmy_ros.physics.model import (DELTA, DELTA_DOT, dynamic_derivatives, DYNAMIC_STATES,
                                      linearise, ShimmyParams, STATE_NAMES, STATE_SCALE, Y_POS)
from shimmy_ros.physics.stability import crossings, growth_rate

#: the parameters an orbit can be continued in: the model's, the damping gain and its limit
FREE = parameters.NUMERIC + ('lambda', 'torque_limit')
#: parameters that do not change the straight run's linearisation: no Hopf point in them
NOT_LINEAR = ('torque_limit', 'tyre_peak_force', 'tyre_shape_factor', 'tyre_curvature')
#: fewest RK4 steps a period, and the largest h |lambda| of the stiffest linear mode
MIN_STEPS, MAX_H_LAMBDA = 160, 0.5
#: Newton: iterations, and the scaled step below which it has converged
NEWTON_ITERATIONS, NEWTON_TOL = 12, 1e-8
#: the first orbits of a branch from a Hopf point: these amplitudes of delta [rad]
HOPF_AMPLITUDES = (2e-3, 4e-3)
#: a branch ends where the fork angle passes this [rad] (the wheel turned across the road)
MAX_DELTA = 1.2
#: a multiplier counts as on the unit circle (stability undecided) within this
UNIT_TOL = 1e-6


@dataclass
class Loop:
    """The closed loop with one parameter ``param`` free: plant, damper law and its limit."""

    p: ShimmyParams
    lam: float
    torque_limit: float
    param: str

    def __post_init__(self):
        if self.param not in FREE:
            raise ValueError(f'{self.param!r} cannot be continued in (one of {", ".join(FREE)})')
        self.idx = DYNAMIC_STATES[self.p.tyre_model]
        self.n = len(self.idx)
        self.i_delta, self.i_rate = self.idx.index(DELTA), self.idx.index(DELTA_DOT)
        self.i_y = self.idx.index(Y_POS)
        self.scale = np.array([STATE_SCALE[i] for i in self.idx])
        self._fastest = {}   #: mu -> the fastest linear mode's |eigenvalue| [1/s]

    def at(self, mu):
        """(ShimmyParams, lam, torque_limit) with the free parameter at ``mu`` (or an array)."""
        if self.param == 'lambda':
            return self.p, mu, self.torque_limit
        if self.param == 'torque_limit':
            return self.p, self.lam, mu
        return self.p.with_(**{self.param: mu}), self.lam, self.torque_limit

    def value(self) -> float:
        """Return the free parameter's value in the loop as given."""
        if self.param == 'lambda':
            return float(self.lam)
        if self.param == 'torque_limit':
            return float(self.torque_limit)
        return float(getattr(self.p, self.param))

    def field(self, mu: float):
        """Return the field x -> dx/dt of one state (a list of floats), the parameter at mu."""
        p, lam, tl = self.at(mu)
        i_rate = self.i_rate

        def f(x):
            return dynamic_derivatives(x, damping_torque(x[i_rate], lam, tl), p, math)
        return f

    def rhs(self, X: np.ndarray, mu: float) -> np.ndarray:
        """dX/dt of states X (n, B), the free parameter at mu."""
        f = self.field(mu)
        return np.array([f(list(col)) for col in np.asarray(X, dtype=float).T]).T

    def linear(self, mu: float):
        """Return the straight run's linear model at mu: (closed-loop A, its eigenvalues)."""
        p, lam, _ = self.at(mu)
        A = linearise(p).closed_loop(lam)
        return A, np.linalg.eigvals(A)

    def steps(self, period: float, mu: float) -> int:
        """RK4 steps for one period: enough for the stiffest linear mode and the orbit."""
        key = round(float(mu), 6)
        fastest = self._fastest.get(key)
        if fastest is None:
            fastest = self._fastest[key] = float(np.max(np.abs(self.linear(mu)[1])))
        return max(MIN_STEPS, int(math.ceil(period * fastest / MAX_H_LAMBDA)))


def flow(loop: Loop, X0: np.ndarray, period: float, mu, steps: int) -> tuple:
    """
    Integrate the closed loop from X0 (n, B) over ``period``, RK4 in ``steps`` steps.

    ``mu``: the parameter, one for all columns or one per column. Each column is stepped on
    plain floats (for five states that is twice as fast as numpy on a batch of seven).
    Returns (X(period), max |delta| and max |y| of the first column over the way).
    """
    h = period / steps
    X0 = np.asarray(X0, dtype=float)
    mus = np.broadcast_to(np.asarray(mu, dtype=float), (X0.shape[1],))
    out = np.empty_like(X0)
    amp = (0.0, 0.0)
    for j in range(X0.shape[1]):
        f = loop.field(float(mus[j]))
        out[:, j], path = _rk4(f, X0[:, j].tolist(), h, steps, (loop.i_delta, loop.i_y), j == 0)
        if j == 0:
            amp = path
    return out, amp[0], amp[1]


def _rk4(f, x: list, h: float, steps: int, watched: tuple, watch: bool) -> tuple:
    """RK4 on a list of floats; (the end state, max |x[i]| of the watched components)."""
    h2, h6 = 0.5 * h, h / 6.0
    i, j = watched
    top_i, top_j = abs(x[i]), abs(x[j])
    for _ in range(steps):
        k1 = f(x)
        k2 = f([a + h2 * b for a, b in zip(x, k1)])
        k3 = f([a + h2 * b for a, b in zip(x, k2)])
        k4 = f([a + h * b for a, b in zip(x, k3)])
        x = [a + h6 * (b + 2.0 * c + 2.0 * d + e) for a, b, c, d, e in zip(x, k1, k2, k3, k4)]
        if watch:
            top_i, top_j = max(top_i, abs(x[i])), max(top_j, abs(x[j]))
    return x, (top_i, top_j)


@dataclass
class Orbit:
    value: float                #: the free parameter
    x0: np.ndarray              #: dynamic state at a maximum of delta
    period: float               #: [s]
    amplitude_delta: float      #: max |delta| over the orbit [rad]
    amplitude_y: float          #: max |y| [m]
    multipliers: np.ndarray     #: Floquet multipliers, the trivial one left out, largest first
    stable: bool
    state_names: tuple = ()     #: the names of x0's components (model.STATE_NAMES)

    @property
    def u(self) -> np.ndarray:
        return np.concatenate([self.x0, [self.period, self.value]])

    def as_dict(self) -> dict:
        return {'value': self.value, 'amplitude_delta': self.amplitude_delta,
                'amplitude_y': self.amplitude_y, 'period': self.period,
                'frequency_hz': 1.0 / self.period,
                'multipliers': [{'re': float(m.real), 'im': float(m.imag), 'abs': float(abs(m))}
                                for m in self.multipliers], 'stable': self.stable,
                'state_at_max_delta': dict(zip(self.state_names, map(float, self.x0)))}


class Shooting:
    """Newton on (x0, T, mu) for one loop: the shooting residual, its Jacobian, constraints."""

    def __init__(self, loop: Loop, mu_scale: float, period_scale: float):
        self.loop = loop
        n = loop.n
        self.S = np.concatenate([1.0 / loop.scale, [1.0 / period_scale, 1.0 / mu_scale]])
        self.n = n

    def residual_and_jacobian(self, u: np.ndarray) -> tuple:
        """(G (n+1), J (n+1, n+2), monodromy (n, n), amplitudes) at u = (x0, T, mu)."""
        loop, n = self.loop, self.n
        x0, period, mu = u[:n], u[n], u[n + 1]
        hx = 1e-7 * (loop.scale + np.abs(x0))
        hmu = 1e-7 * (abs(mu) + 1.0 / self.S[-1])
        X0 = np.tile(x0[:, None], (1, n + 2))
        X0[np.arange(n), np.arange(1, n + 1)] += hx
        mus = np.full(n + 2, mu)
        mus[-1] += hmu
        steps = loop.steps(period, mu)
        XT, amp_d, amp_y = flow(loop, X0, period, mus if loop.param else mu, steps)
        base = XT[:, 0]
        M = (XT[:, 1:n + 1] - base[:, None]) / hx[None, :]
        dmu = (XT[:, -1] - base) / hmu
        dT = loop.rhs(base[:, None], mu)[:, 0]
        G = np.concatenate([base - x0, [x0[loop.i_rate]]])
        J = np.zeros((n + 1, n + 2))
        J[:n, :n] = M - np.eye(n)
        J[:n, n] = dT
        J[:n, n + 1] = dmu
        J[n, loop.i_rate] = 1.0
        return G, J, M, (amp_d, amp_y)

    def solve(self, u0: np.ndarray, constraint) -> Optional[tuple]:
        """
        Newton from u0 with one more equation ``constraint(u) -> (value, row)``.

        Returns (u, monodromy, amplitudes, iterations) or None if it did not converge.
        """
        u = np.array(u0, dtype=float)
        for it in range(1, NEWTON_ITERATIONS + 1):
            G, J, M, amps = self.residual_and_jacobian(u)
            c, row = constraint(u)
            F = np.concatenate([G, [c]])
            K = np.vstack([J, row])
            try:
                du = np.linalg.solve(K, -F)
            except np.linalg.LinAlgError:
                return None
            if not np.all(np.isfinite(du)):
                return None
            u = u + du
            if u[self.n] <= 0:
                return None
            if np.max(np.abs(du * self.S)) < NEWTON_TOL:
                # the monodromy matrix and amplitudes of the last iterate: they differ from
                # those at u by O(du), below 1e-8, and a last integration would double
                # the cost of a step along the branch
                return u, M, amps, it
        return None

    def orbit(self, result) -> Orbit:
        u, M, (amp_d, amp_y), _ = result
        mult = np.linalg.eigvals(M)
        trivial = int(np.argmin(np.abs(mult - 1.0)))
        rest = np.delete(mult, trivial)
        rest = rest[np.argsort(-np.abs(rest))]
        stable = bool(np.all(np.abs(rest) < 1.0 - UNIT_TOL))
        n = self.n
        return Orbit(value=float(u[n + 1]), x0=u[:n].copy(), period=float(u[n]),
                     amplitude_delta=float(amp_d), amplitude_y=float(amp_y), multipliers=rest,
                     stable=stable, state_names=tuple(STATE_NAMES[i] for i in self.loop.idx))

    # ---------------------------------------------------------------- constraints
    def fixed_value(self, mu: float):
        n = self.n
        row = np.zeros(n + 2)
        row[n + 1] = 1.0
        return lambda u: (u[n + 1] - mu, row)

    def fixed_amplitude(self, amplitude: float):
        row = np.zeros(self.n + 2)
        row[self.loop.i_delta] = 1.0
        return lambda u: (u[self.loop.i_delta] - amplitude, row)

    def arclength(self, u_prev: np.ndarray, tangent: np.ndarray, ds: float):
        row = tangent * self.S
        return lambda u: (float(tangent @ ((u - u_prev) * self.S)) - ds, row)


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
    if loop.param in NOT_LINEAR:
        return []
    found = crossings(loop.p, loop.param, lo, hi, lam=loop.lam)   # (lambda: swept itself)
    return [Hopf(c.value, c.omega, c.direction) for c in found if c.omega > 1e-6]


def straight_run_growth(loop: Loop, values) -> np.ndarray:
    """Growth rate [1/s] of the straight run's least-damped mode at each value."""
    values = np.atleast_1d(np.asarray(values, dtype=float))
    if loop.param in NOT_LINEAR:
        return np.full(len(values), float(growth_rate(loop.p, loop.lam)[0]))
    if loop.param == 'lambda':
        return growth_rate(loop.p, 0.0, 'lambda', values)
    return growth_rate(loop.p, loop.lam, loop.param, values)


def hopf_start(loop: Loop, shoot: Shooting, hopf: Hopf) -> list:
    """Return the first two orbits of the branch born at ``hopf``, at small amplitudes of delta."""
    A, _ = loop.linear(hopf.value)
    w, V = np.linalg.eig(A)
    j = int(np.argmin(np.abs(w - 1j * hopf.omega)))
    v = (V[:, j] / V[loop.i_delta, j]).real      # delta real and 1: delta_dot(0) = 0
    out = []
    u = np.concatenate([HOPF_AMPLITUDES[0] * v, [2 * math.pi / hopf.omega, hopf.value]])
    for k, amp in enumerate(HOPF_AMPLITUDES):
        if k:   # the first orbit scaled up: its shape, period and parameter
            u = np.concatenate([u[:-2] * amp / HOPF_AMPLITUDES[k - 1], u[-2:]])
        res = shoot.solve(u, shoot.fixed_amplitude(amp))
        if res is None:
            break
        out.append(shoot.orbit(res))
        u = res[0]
    return out


# ---------------------------------------------------------------------- continuation

@dataclass
class Fold:
    value: float             #: the parameter where the branch turns
    amplitude_delta: float   #: max |delta| of the orbit there [rad]

    def as_dict(self) -> dict:
        return {'value': self.value, 'amplitude_delta': self.amplitude_delta}


@dataclass
class Branch:
    orbits: list                       #: [Orbit], in the order continued
    start: str                         #: 'hopf' or 'simulation'
    hopf: Optional[Hopf] = None
    folds: list = field(default_factory=list)   #: [Fold]
    end: str = ''                      #: why the continuation stopped

    def as_dict(self) -> dict:
        return {'start': self.start, 'hopf': self.hopf.as_dict() if self.hopf else None,
                'end': self.end, 'folds': [f.as_dict() for f in self.folds],
                'orbits': [o.as_dict() for o in self.orbits]}


#: continuation steps: the first (scaled), the bounds, the growth after an easy step
DS_FIRST, DS_MIN, DS_MAX, DS_GROW = 0.5, 1e-4, 3.0, 1.4
#: a branch has at most this many orbits
MAX_ORBITS = 400


def continue_branch(shoot: Shooting, first: Orbit, second: Orbit, lo: float, hi: float,
                    max_step: float, max_orbits: int = MAX_ORBITS) -> tuple:
    """
    Follow a branch of orbits from ``first`` and ``second`` (pseudo-arclength, secant).

    It stops past [lo, hi], where delta passes MAX_DELTA, back at the straight run, or where
    Newton no longer converges at the smallest step; no step moves the parameter by more than
    ``max_step``. Returns (the orbits from ``second`` on, why it stopped).
    """
    S = shoot.S
    prev, last = first.u, second.u
    ds = min(DS_MAX, max(DS_MIN, float(np.linalg.norm((last - prev) * S))))
    out, n = [], shoot.n
    while len(out) < max_orbits:
        tangent = (last - prev) * S
        tangent /= np.linalg.norm(tangent)
        res = shoot.solve(last + ds * tangent / S, shoot.arclength(last, tangent, ds))
        if res is None or abs(res[0][n + 1] - last[n + 1]) > max_step * 1.0001:
            ds /= 2.0
            if ds < DS_MIN:
                return out, 'no convergence at the smallest step'
            continue
        orbit = shoot.orbit(res)
        if not lo <= orbit.value <= hi:   # the last orbit: on the range's edge
            edge = shoot.solve(last, shoot.fixed_value(min(max(orbit.value, lo), hi)))
            out.append(shoot.orbit(edge) if edge is not None else orbit)
            return out, 'left the range'
        out.append(orbit)
        prev, last = last, res[0]
        if res[3] <= 3:
            ds = min(DS_MAX, ds * DS_GROW)
        if orbit.amplitude_delta > MAX_DELTA:
            return out, f'|delta| passed {MAX_DELTA} rad'
        if orbit.amplitude_delta < 0.5 * HOPF_AMPLITUDES[0]:
            return out, 'back at the straight run'
    return out, f'{max_orbits} orbits'


def folds(shoot: Shooting, orbits: list) -> list:
    """Where the branch's parameter turns: each fold, refined between its neighbours."""
    out = []
    for a, b, c in zip(orbits, orbits[1:], orbits[2:]):
        if (b.value - a.value) * (c.value - b.value) < 0:
            out.append(refine_fold(shoot, a, b, c))
    return out


#: golden-section steps that locate a fold (its bracket shrinks to 0.618^n)
FOLD_STEPS = 14


def refine_fold(shoot: Shooting, a: Orbit, b: Orbit, c: Orbit) -> Fold:
    """
    Locate the fold between a and c (b the turning orbit): the extreme parameter.

    Orbits at fixed amplitudes of delta between a's and c's, by golden section on the
    amplitude: it needs no smoothness, and the damper's saturation makes a fold a corner.
    """
    i = shoot.loop.i_delta
    sign = 1.0 if b.value > a.value else -1.0   # a maximum of the parameter, or a minimum
    known = [a, b, c]

    def mu_at(amp: float) -> float:
        near = min(known, key=lambda o: abs(o.x0[i] - amp))
        res = shoot.solve(near.u, shoot.fixed_amplitude(amp))
        if res is None:
            return -math.inf
        known.append(shoot.orbit(res))
        return sign * known[-1].value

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
    top = max(known, key=lambda o: sign * o.value)
    return Fold(top.value, top.amplitude_delta)


# ---------------------------------------------------------------------- orbits by simulation

#: where simulations look for orbits: this many values across the range, these kicks [rad]
SIMULATED_VALUES, KICKS = 7, (0.02, 0.1, 0.3)
#: how long each runs [s], and the step
SIMULATION_S, SIMULATION_DT = 30.0, 2e-3
#: a predicted orbit: runs from these multiples of the measured amplitude
PREDICTION_KICKS = (0.8, 1.0, 1.25)


@dataclass
class Settled:
    """Where a run from rest ended: near an orbit, not yet one (Newton makes it one)."""

    value: float             #: the free parameter of the run
    x0: np.ndarray           #: the state at its last maximum of delta
    period: float            #: the time between its last two maxima [s]
    amplitude_delta: float   #: max |delta| over its last window [rad]

    @property
    def u(self) -> np.ndarray:
        return np.concatenate([self.x0, [self.period, self.value]])


def simulated_runs(loop: Loop, lo: float, hi: float) -> list:
    """Simulate from rest at several kicks and values of the range: the runs that settle."""
    values = np.linspace(lo, hi, SIMULATED_VALUES)
    return settled_runs(loop, np.repeat(values, len(KICKS)), np.tile(KICKS, len(values)))


def settled_runs(loop: Loop, mus: np.ndarray, kicks: np.ndarray) -> list:
    """
    Simulate runs from rest, one per (mu, kick delta0), as one batch: [Settled].

    Each run that ends on a sustained oscillation gives the state at its last maximum of
    delta and the time between its last maxima.
    """
    p, lam, tl = loop.at(mus)
    p_batch = p if loop.param in ('lambda', 'torque_limit') else \
        batch.params_batch(loop.p, {loop.param: mus}, len(mus))
    res = batch.run(p_batch, lam, tl, batch.initial_states(loop.p, len(mus), kicks),
                    SIMULATION_S, SIMULATION_DT, window=2.0, keep_last=True)
    found = []
    for j in np.nonzero(res.shimmy & ~res.ran_away)[0]:
        guess = _orbit_guess(loop, res.last[:, :, j], res.dt)
        if guess is not None:
            found.append(Settled(float(mus[j]), guess[0], guess[1],
                                 float(res.amplitude_delta[j])))
    return found


def refined(shoot: Shooting, run: Settled) -> Optional[Orbit]:
    """Solve for the orbit a run settled near, by Newton at its value (None: no convergence)."""
    out = shoot.solve(run.u, shoot.fixed_value(run.value))
    return None if out is None else shoot.orbit(out)


def predicted_orbit(p: ShimmyParams, lam: float, torque_limit: float,
                    amplitude: float) -> Optional[Orbit]:
    """
    Find the stable orbit of the loop at these parameters nearest ``amplitude`` of delta [rad].

    Runs from rest at kicks about that amplitude, refined by Newton; None when none of them
    settles on a stable orbit (the straight run holds, or the shimmy grows without bound).
    """
    loop = Loop(p, lam, torque_limit, 'lambda')
    _, ev = loop.linear(lam)
    omega = max(float(np.max(np.abs(ev.imag))), 1.0)
    shoot = Shooting(loop, mu_scale=max(abs(lam), 1.0), period_scale=2 * math.pi / omega)
    kicks = np.minimum(amplitude * np.array(PREDICTION_KICKS), 0.5)
    runs = settled_runs(loop, np.full(len(kicks), float(lam)), kicks)
    # one Newton solve per distinct orbit the runs settled near
    distinct = [r for i, r in enumerate(runs)
                if all(abs(r.amplitude_delta - q.amplitude_delta) > 0.01 * r.amplitude_delta
                       for q in runs[:i])]
    stable = [o for o in (refined(shoot, r) for r in distinct) if o is not None and o.stable]
    if not stable:
        return None
    return min(stable, key=lambda o: abs(o.amplitude_delta - amplitude))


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


def on_branch(orbit, branch: Branch, tol: float = 0.02) -> bool:
    """Say if an orbit (or a Settled run) lies on a branch (same value, amplitude within tol)."""
    for a, b in zip(branch.orbits, branch.orbits[1:]):
        lo, hi = sorted((a.value, b.value))
        if lo <= orbit.value <= hi and hi > lo:
            w = (orbit.value - a.value) / (b.value - a.value)
            amp = a.amplitude_delta + w * (b.amplitude_delta - a.amplitude_delta)
            if abs(amp - orbit.amplitude_delta) <= tol * max(amp, orbit.amplitude_delta):
                return True
    return False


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

    def as_dict(self) -> dict:
        return {'parameter': self.param, 'range': [self.lo, self.hi],
                'hopf_points': [h.as_dict() for h in self.hopfs],
                'folds': [f.as_dict() for f in self.folds],
                'straight_run': [{'value': float(v), 'growth': float(g), 'stable': bool(g < 0)}
                                 for v, g in zip(self.values, self.growth)],
                'branches': [b.as_dict() for b in self.branches]}


def _both_ways(shoot: Shooting, orbit: Orbit, lo: float, hi: float, step: float) -> Branch:
    """Follow a branch through an orbit found by simulation to both sides of it."""
    sides = []
    for sign in (1.0, -1.0):
        mu = min(max(orbit.value + sign * min(step, 0.02 * (hi - lo) + 1e-12), lo), hi)
        if mu == orbit.value:   # found on the range's edge: nothing on this side
            sides.append([])
            continue
        res = shoot.solve(orbit.u + 0.0, shoot.fixed_value(mu))
        if res is None:
            sides.append([])
            continue
        nxt = shoot.orbit(res)
        more, _ = continue_branch(shoot, orbit, nxt, lo, hi, step)
        sides.append([nxt] + more)
    orbits = sides[1][::-1] + [orbit] + sides[0]
    return Branch(orbits=orbits, start='simulation', folds=folds(shoot, orbits),
                  end='both ways from a simulated orbit')


def diagram(loop: Loop, lo: float, hi: float, step: float) -> Diagram:
    """
    Every branch of orbits in [lo, hi]: from each Hopf point, then from simulations.

    ``step``: the most a continuation step moves the parameter (and the straight run's
    sampling).
    """
    hopfs = hopf_points(loop, lo, hi)
    _, ev = loop.linear(loop.value() if loop.param in NOT_LINEAR else hopfs[0].value
                        if hopfs else 0.5 * (lo + hi))
    omega = max([h.omega for h in hopfs] + [float(np.max(np.abs(ev.imag))), 1.0])
    shoot = Shooting(loop, mu_scale=max((hi - lo) / 20.0, 1e-12),
                     period_scale=2 * math.pi / omega)
    branches = []
    for h in hopfs:
        first = hopf_start(loop, shoot, h)
        if len(first) < 2:
            branches.append(Branch(orbits=first, start='hopf', hopf=h,
                                   end='no orbit converged next to it'))
            continue
        rest, why = continue_branch(shoot, first[0], first[1], lo, hi, step)
        orbits = first + rest
        h.kind = hopf_type(loop, h, first[0])
        branches.append(Branch(orbits=orbits, start='hopf', hopf=h, folds=folds(shoot, orbits),
                               end=why))
    for run in simulated_runs(loop, lo, hi):
        if any(on_branch(run, b) for b in branches):
            continue   # its orbit is one of a branch found already: no Newton for it
        orbit = refined(shoot, run)
        if orbit is not None and not any(on_branch(orbit, b) for b in branches):
            branches.append(_both_ways(shoot, orbit, lo, hi, step))
    values = np.linspace(lo, hi, max(2, int(round((hi - lo) / step)) + 1))
    return Diagram(param=loop.param, lo=lo, hi=hi, branches=branches, hopfs=hopfs,
                   values=values, growth=straight_run_growth(loop, values))


def hopf_type(loop: Loop, hopf: Hopf, first: Orbit) -> str:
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
