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
The fold-of-cycles condition on the shooting system: where a big orbit is born (no ROS).

At a fold of cycles in the parameter Y (a stable and an unstable orbit meet and vanish) the
branch of orbits in Y turns: its tangent has no Y component. That is the fold condition
``g = 0`` added to the shooting system of :mod:`shimmy_ros.nonlinear.shooting`, with X free
beside Y (AUTO-07p's and MatCont's LPC continuation, by shooting instead of collocation):

* the tangent of the Y-branch, ``B t = e`` with ``B = [dG/d(mesh, T, Y); c]`` (c picks the
  fork angle at the mesh's first state, which moves along a fold), and ``g = t_Y``;
* its gradient, ``dg/dz = -w^T (d/dz dG/d(mesh, T, Y)) t`` with ``B^T w = e_Y``: the Jacobian
  taken again at z +/- eps t (two more integrations of the mesh, not one per unknown);
* Newton on ``(G, g, X - x) = 0`` at a given X (:meth:`FoldSystem.correct`).

:mod:`shimmy_ros.nonlinear.folds` follows a fold over a range of X with it.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
import math
from typing import Optional

import numpy as np
from shimmy_ros.model.domain import outside
from shimmy_ros.nonlinear.orbits import Fold
from shimmy_ros.nonlinear.shooting import (Evaluation, Loop, multipliers, NEWTON_TOL, Shooting,
                                           solve_linear)


#: Newton iterations at each X (the fold condition's gradient is a difference: it converges
#: linearly near the end, so more than the orbits' 12)
ITERATIONS = 25


#: the steps along the branch's tangent for the fold condition's gradient (scaled units),
#: tried in turn: the damper's saturation is a kink the plant's fixed-step RK4 steps over,
#: so the Jacobian moves in small jumps, and a stencil across one gives a poor gradient
#: (the fold found does not depend on it: only Newton's way there)
EPS_TRIES = (3e-3, 1e-2, 3e-4)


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
    #: the contact point's least longitudinal speed over the orbit [m/s] (NaN: not looked
    #: at; at or below 0 the orbit leaves the model's domain, :mod:`shimmy_ros.model.domain`)
    least_v_long: float = math.nan

    @property
    def in_domain(self) -> Optional[bool]:
        """Say if the fold's orbit stays in the model's domain (None: not looked at)."""
        return None if math.isnan(self.least_v_long) else not bool(outside(self.least_v_long))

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
                'state_at_max_delta': dict(zip(self.state_names, map(float, self.x0))),
                'least_v_long': self.least_v_long, 'in_domain': self.in_domain}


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


def fold_start(loop: Loop, fold: Fold, x: float) -> tuple:
    """Return the fold system and mesh of the loop with (Y, X) free, from a one-parameter fold."""
    orbit = fold.orbit
    y = float(orbit.value)
    scales = [max(abs(y), 1e-3), max(abs(x), 1e-3)]
    shoot = Shooting(loop, (y, x), scales, orbit.period)
    return FoldSystem(loop, shoot), shoot.mesh(orbit.x0, orbit.period, [y, x])
