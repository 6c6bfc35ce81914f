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
Periodic orbits of the rig's closed loop by multiple shooting (numpy/scipy; no ROS).

The system is the loop the rig runs: the plant's own equations
(:func:`shimmy_ros.model.equations.dynamic_derivatives`) closed by the damper
(:class:`shimmy_ros.model.control.Damper`, its saturation a kink, not smoothed), with one
or two of its parameters free (:class:`Loop`).

An orbit of period T is M states ``X_0 .. X_{M-1}`` along it (a mesh), the period and the
free parameters, solving ``phi(X_j, T / M) = X_{j+1}`` (``X_M = X_0``) and the phase
condition ``delta_dot(X_0) = 0`` (X_0 at a turning point of the fork angle), where phi is a
fixed-step RK4 flow. Every segment, and every finite-difference column of its Jacobian, is
integrated at once, numpy over all of them (:meth:`Shooting.evaluate`): no segment is longer
than T / M, so a poor guess cannot blow up over a whole period, and an integration that
overflows is a failed trial, never an exception. The product of the segments' Jacobians is
the monodromy matrix; its eigenvalues are the Floquet multipliers.

This is AUTO-07p's and MatCont's problem (their collocation and this shooting solve the same
boundary-value problem); here the checks are long simulations by other integrators.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Callable, Optional, Sequence

import numpy as np
from shimmy_ros.linear.linearise import linearise
from shimmy_ros.model import control, parameters
from shimmy_ros.model.control import Damper, value_of, with_value
from shimmy_ros.model.equations import (DELTA, DELTA_DOT, dynamic_derivatives, DYNAMIC_STATES,
                                        STATE_NAMES, STATE_SCALE, Y_POS)
from shimmy_ros.model.parameters import ShimmyParams

#: the parameters an orbit can be continued in: the model's and the damper's
FREE = parameters.NUMERIC + control.LAW   # no loop delay: no buffer in the shooting
#: fewest RK4 steps a period, and the largest h |lambda| of the stiffest linear mode (RK4 is
#: stable to 2.78 on the real axis; at 1 a decaying mode is still followed to 2%)
MIN_STEPS, MAX_H_LAMBDA = 160, 1.0
#: RK4 steps a segment when the mesh is made (it keeps them below twice that while the
#: period and the stiffness change along a branch)
SEGMENT_STEPS = 6
#: fewest segments, and the most (a loop stiffer than that costs more steps a segment)
MIN_SEGMENTS, MAX_SEGMENTS = 24, 6000
#: Newton: iterations, and the scaled step below which it has converged: the step itself is
#: taken, and the error after it is about its square (the finite-difference Jacobian's
#: error, 1e-7 of the step, adds 1e-12)
NEWTON_ITERATIONS, NEWTON_TOL = 12, 1e-5
#: a multiplier counts as on the unit circle (stability undecided) within this
UNIT_TOL = 1e-6
#: linear systems with more unknowns than this are solved sparse
DENSE_MAX = 700


class Loop:
    """The closed loop (plant and damper) with the parameters ``free`` (one or two) free."""

    def __init__(self, p: ShimmyParams, damper: Damper, free: Sequence[str]):
        self.free = tuple(free)
        bad = [name for name in self.free if name not in FREE]
        if bad:
            raise ValueError(f'{bad[0]!r} cannot be continued in (one of {", ".join(FREE)})')
        self.p, self.damper = p, damper
        self.idx = DYNAMIC_STATES[p.tyre_model]
        self.n = len(self.idx)
        self.i_delta, self.i_rate = self.idx.index(DELTA), self.idx.index(DELTA_DOT)
        self.i_y = self.idx.index(Y_POS)
        self.scale = np.array([STATE_SCALE[i] for i in self.idx])
        self.state_names = tuple(STATE_NAMES[i] for i in self.idx)
        self._fastest: dict = {}   #: rounded values -> the fastest linear mode [1/s]

    def at(self, mus: Sequence) -> tuple:
        """(ShimmyParams, Damper) with the free parameters at ``mus`` (floats or arrays)."""
        p, d = self.p, self.damper
        for name, mu in zip(self.free, mus):
            p, d = with_value(p, d, name, mu)
        return p, d

    def values(self) -> tuple:
        """Return the free parameters' values in the loop as given."""
        return tuple(float(value_of(self.p, self.damper, n)) for n in self.free)

    def field(self, mus: Sequence) -> Callable:
        """Return the field x -> dx/dt of one state (a list of floats) at ``mus``."""
        p, d = self.at([float(m) for m in mus])
        i_rate = self.i_rate

        def f(x):
            return dynamic_derivatives(x, d.torque(x[i_rate]), p, math)
        return f

    def batch_field(self, mus: Sequence) -> Callable:
        """Return the field X -> dX/dt of states X (n, C), the free parameters per column."""
        p, d = self.at(mus)
        i_rate = self.i_rate

        def F(X):
            return np.array(dynamic_derivatives(X, d.torque(X[i_rate]), p, np))
        return F

    def linear(self, mus: Sequence) -> tuple:
        """Return the straight run's linear model at mus: (closed-loop A, its eigenvalues)."""
        p, d = self.at([float(m) for m in mus])
        A = linearise(p).closed_loop(d.linear_gain)
        return A, np.linalg.eigvals(A)

    def fastest(self, mus: Sequence) -> float:
        """
        Return |eigenvalue| [1/s] of the straight run's fastest linear mode at mus.

        Kept for values equal to two figures (it changes smoothly), 10% above the figure
        at the value that first asked (the RK4 steps have room for the rest).
        """
        key = tuple(float(f'{float(m):.2g}') for m in mus)
        if key not in self._fastest:
            self._fastest[key] = 1.1 * float(np.max(np.abs(self.linear(mus)[1])))
        return self._fastest[key]


def period_steps(period: float, rate: float) -> int:
    """RK4 steps for one period [s] of a loop whose fastest mode is ``rate`` [1/s]."""
    return max(MIN_STEPS, int(math.ceil(period * rate / MAX_H_LAMBDA)))


def rk4_floats(f: Callable, x: list, h: float, steps: int) -> list:
    """RK4 on a list of floats, ``steps`` steps of h; the end state (overflow: inf or nan)."""
    h2, h6 = 0.5 * h, h / 6.0
    for _ in range(steps):
        k1 = f(x)
        k2 = f([a + h2 * b for a, b in zip(x, k1)])
        k3 = f([a + h2 * b for a, b in zip(x, k2)])
        k4 = f([a + h * b for a, b in zip(x, k3)])
        x = [a + h6 * (b + 2.0 * c + 2.0 * d + e) for a, b, c, d, e in zip(x, k1, k2, k3, k4)]
    return x


def batch_rk4(F: Callable, X: np.ndarray, h: float, steps: int, track: int,
              rows: tuple) -> tuple:
    """
    RK4 of every column of X (n, C) at once: the ends, and ``rows`` of the first ``track``.

    Returns (X at the end, the tracked rows at every step: (steps, len(rows), track)).
    """
    h2, h6 = 0.5 * h, h / 6.0
    path = np.empty((steps, len(rows), track))
    sel = list(rows)
    for s in range(steps):
        k1 = F(X)
        k2 = F(X + h2 * k1)
        k3 = F(X + h2 * k2)
        k4 = F(X + h * k3)
        X = X + h6 * (k1 + 2.0 * (k2 + k3) + k4)
        path[s] = X[sel, :track]
    return X, path


def peak(x: np.ndarray) -> float:
    """Return max |x| of a periodic sampled signal, refined by a parabola through its top."""
    a = np.abs(x)
    i = int(np.argmax(a))
    y0, y1, y2 = a[i - 1], a[i], a[(i + 1) % len(a)]
    curvature = y0 - 2.0 * y1 + y2
    if curvature < 0:
        return float(y1 - (y0 - y2) ** 2 / (8.0 * curvature))
    return float(y1)


@dataclass
class Evaluation:
    """
    The shooting residuals at one point z of the mesh, and their Jacobian by blocks.

    Segment j's residual ``phi(X_j) - X_{j+1}`` has the derivatives Phi_j (by X_j), -I (by
    X_{j+1}) and the columns C_j (by the period and each free parameter); the phase
    condition is delta_dot of X_0.
    """

    G: np.ndarray             #: segment residuals (M n) and the phase condition
    Phi: np.ndarray           #: each segment's Jacobian (M, n, n)
    C: np.ndarray             #: each segment's derivatives by T and the free parameters
    i_rate: int               #: the phase condition's component of X_0
    amplitude_delta: float    #: max |delta| over the orbit [rad]
    amplitude_y: float        #: max |y| [m]

    def monodromy(self) -> np.ndarray:
        """Return the product of the segments' Jacobians: the monodromy matrix."""
        P = self.Phi[0]
        for Phi in self.Phi[1:]:
            P = Phi @ P
        return P

    def solve(self, rows: Sequence[np.ndarray], rhs: np.ndarray) -> Optional[np.ndarray]:
        """
        Solve [dG/dz; rows] x = rhs, one more row for each free parameter (square).

        By condensation, as multiple shooting does: each segment's states follow from the
        first's and the period's and parameters' steps, so the system shrinks to n + 1 + k
        unknowns, O(M) small products; the full sparse system where that is singular or
        loses accuracy. None where the system is singular or not finite.
        """
        M, n, _ = self.Phi.shape
        q = self.C.shape[2]                         # the period and the free parameters
        N = M * n
        E = np.zeros((1 + len(rows), M, n))
        E[0, 0, self.i_rate] = 1.0
        E_p = np.zeros((1 + len(rows), q))
        for i, row in enumerate(rows, 1):
            E[i] = np.asarray(row[:N]).reshape(M, n)
            E_p[i] = row[N:]
        r = rhs[:N].reshape(M, n)
        Z = self._condensed(r)
        # A, B, c: sum over j of E[:, j] @ (P_j, Q_j, s_j), all segments in one product
        ABc = np.einsum('kjn,jnm->km', E, Z[:M])
        P, Q, s_ = Z[M, :, :n], Z[M, :, n:n + q], Z[M, :, n + q]
        K = np.block([[P - np.eye(n), Q], [ABc[:, :n], E_p + ABc[:, n:n + q]]])
        b = np.concatenate([-s_, rhs[N:] - ABc[:, n + q]])
        try:
            with np.errstate(all='ignore'):
                head = np.linalg.solve(K, b)
        except np.linalg.LinAlgError:
            return self._solve_full(rows, rhs)
        # each segment's state step: dX_j = P_j dX_0 + Q_j (dT, dmu) + s_j
        with np.errstate(all='ignore'):
            dX = Z @ np.concatenate([head, [1.0]])
        x = np.empty(N + q)
        x[:N] = dX[:M].ravel()
        x[N:] = head[n:]
        if not np.all(np.isfinite(x)):   # the condensed system lost it: the full one
            return self._solve_full(rows, rhs)
        if not np.allclose(dX[M], head[:n], rtol=1e-6, atol=1e-9 * (1 + np.abs(x).max())):
            return self._solve_full(rows, rhs)
        return x

    def _condensed(self, r: np.ndarray) -> np.ndarray:
        """
        Return Z (M + 1, n, n + q + 1): Z_j = [P_j | Q_j | s_j], how X_j's step follows.

        P_j = Phi_{j-1} .. Phi_0, Q_j the period's and parameters' columns carried along,
        s_j the residuals ``r`` carried along: Z_0 = [I | 0 | 0], Z_{j+1} = Phi_j Z_j +
        [0 | C_j | -r_j]. One product a segment (this loop is most of a Newton step's time).
        """
        M, n, _ = self.Phi.shape
        q = self.C.shape[2]
        D = np.zeros((M, n, n + q + 1))
        D[:, :, n:n + q] = self.C
        D[:, :, n + q] = -r
        Z = np.empty((M + 1, n, n + q + 1))
        Z[0] = 0.0
        Z[0, :, :n] = np.eye(n)
        with np.errstate(all='ignore'):
            for j in range(M):
                np.matmul(self.Phi[j], Z[j], out=Z[j + 1])
                Z[j + 1] += D[j]
        return Z

    def matrix(self) -> np.ndarray:
        """Return dG/dz as a matrix: dense up to DENSE_MAX unknowns, else sparse (CSR)."""
        M, n, _ = self.Phi.shape
        values = np.concatenate([self.Phi.ravel(), np.full(M * n, -1.0)]
                                + [self.C[:, :, c].ravel() for c in range(self.C.shape[2])]
                                + [[1.0]])
        return _pattern(M, n, self.C.shape[2] - 1, self.i_rate).matrix(values)

    def _solve_full(self, rows, rhs) -> Optional[np.ndarray]:
        return solve_linear(self.matrix(), rows, rhs)


@dataclass
class Solution:
    z: np.ndarray            #: the mesh states, the period, the free parameters
    evaluation: Evaluation   #: at the last iterate (within the tolerance of z)
    iterations: int


class Shooting:
    """Newton on the mesh z = (X_0 .. X_{M-1}, T, mu...) of one loop, with constraints."""

    def __init__(self, loop: Loop, mus: Sequence[float], mu_scales: Sequence[float],
                 period_scale: float):
        """
        Shooting for orbits of about ``period_scale`` [s] near the free parameters ``mus``.

        The mesh has SEGMENT_STEPS RK4 steps a segment there; where the loop is stiffer
        (:meth:`Loop.fastest`, at each orbit's own parameters) a segment takes more.
        """
        self.loop, self.n, self.k = loop, loop.n, len(loop.free)
        self.M = int(min(MAX_SEGMENTS, max(MIN_SEGMENTS, math.ceil(
            period_steps(1.5 * period_scale, loop.fastest(mus)) / SEGMENT_STEPS))))
        self.N = self.M * self.n               #: mesh unknowns
        self.i_T = self.N                      #: index of the period in z
        states = np.tile(1.0 / loop.scale, self.M)
        self.S = np.concatenate([states, [1.0 / period_scale],
                                 1.0 / np.asarray(mu_scales, dtype=float)])
        #: the arclength's weights: the mesh as a mean over its states
        self.W = self.S * np.concatenate([np.full(self.N, 1.0 / math.sqrt(self.M)),
                                          np.ones(1 + self.k)])

    # ------------------------------------------------------------------ the mesh
    def parts(self, z: np.ndarray) -> tuple:
        """(X (M, n), T, mus) of a mesh vector."""
        return z[:self.N].reshape(self.M, self.n), float(z[self.i_T]), z[self.i_T + 1:]

    def mesh(self, x0: Sequence | np.ndarray, period: float, mus: Sequence) -> np.ndarray:
        """Return the mesh vector of the orbit through x0: states by one integration from it."""
        f = self.loop.field(mus)
        steps = self._segment_steps(period, mus)
        h = period / (self.M * steps)
        X, x = [], [float(v) for v in x0]
        for _ in range(self.M):
            X.append(x)
            x = rk4_floats(f, x, h, steps)
        return np.concatenate([np.ravel(X), [period], np.asarray(mus, dtype=float)])

    def scaled(self, z: np.ndarray, other: np.ndarray) -> float:
        """Return the arclength distance between two mesh vectors."""
        return float(np.linalg.norm((z - other) * self.W))

    def _segment_steps(self, period: float, mus: Sequence) -> int:
        return max(1, int(math.ceil(period_steps(period, self.loop.fastest(mus)) / self.M)))

    def tangent(self, ev: Evaluation, row: np.ndarray) -> Optional[np.ndarray]:
        """
        Return the branch's direction at a solution: the Jacobian's null vector, row . t = 1.

        A unit vector in the arclength's norm; None where ``row`` is orthogonal to the branch.
        """
        rhs = np.zeros(self.N + 2)
        rhs[-1] = 1.0
        t = ev.solve([row], rhs) if self.k == 1 else None
        if t is None:
            return None
        w = t * self.W
        return w / np.linalg.norm(w)

    def unit(self, index: int) -> np.ndarray:
        """Return the row that picks the unknown ``index`` of z."""
        row = np.zeros(self.N + 1 + self.k)
        row[index] = 1.0
        return row

    # ------------------------------------------------------------------ residuals
    def evaluate(self, z: np.ndarray) -> Optional[Evaluation]:
        """Integrate the mesh z: residuals, Jacobian, amplitudes; None where it overflows."""
        X, T, mus = self.parts(z)
        if not (T > 0 and np.all(np.isfinite(z))):
            return None
        M, n, k = self.M, self.n, self.k
        hx = 1e-7 * (self.loop.scale[None, :] + np.abs(X))             # (M, n)
        hmu = 1e-7 * (np.abs(mus) + 1.0 / self.S[self.i_T + 1:])        # (k,)
        cols = np.tile(X.T, (1, 1 + n + k))                             # (n, (1+n+k) M)
        for i in range(n):
            cols[i, (1 + i) * M:(2 + i) * M] += hx[:, i]
        mu_cols = [np.full(cols.shape[1], m) for m in mus]
        for q in range(k):
            mu_cols[q][(1 + n + q) * M:(2 + n + q) * M] += hmu[q]
        steps = self._segment_steps(T, mus)
        with np.errstate(all='ignore'):
            ends, path = batch_rk4(self.loop.batch_field(mu_cols), cols, T / (M * steps), steps,
                                   M, (self.loop.i_delta, self.loop.i_y))
            base = ends[:, :M]                                          # (n, M)
            f_end = self.loop.batch_field(mus)(base)
        if not (np.all(np.isfinite(ends)) and np.all(np.isfinite(f_end))):
            return None
        Phi = np.stack([(ends[:, (1 + i) * M:(2 + i) * M] - base) / hx[:, i]
                        for i in range(n)], axis=-1).transpose(1, 0, 2)  # (M, n, n)
        dmu = [(ends[:, (1 + n + q) * M:(2 + n + q) * M] - base) / hmu[q] for q in range(k)]
        G = np.concatenate([(base.T - np.roll(X, -1, axis=0)).ravel(),
                            [X[0, self.loop.i_rate]]])
        C = np.stack([(f_end / M).T] + [d.T for d in dmu], axis=-1)    # (M, n, 1 + k)
        trail = np.concatenate([X[:1, [self.loop.i_delta, self.loop.i_y]],
                                path.transpose(2, 0, 1).reshape(-1, 2)])
        return Evaluation(G=G, Phi=Phi, C=C, i_rate=self.loop.i_rate,
                          amplitude_delta=peak(trail[:, 0]), amplitude_y=peak(trail[:, 1]))

    # ------------------------------------------------------------------ Newton
    def solve(self, z0: np.ndarray, constraints: Sequence[Callable],
              iterations: int = NEWTON_ITERATIONS) -> Optional[Solution]:
        """
        Newton from z0 with the equations ``constraint(z, evaluation) -> (value, row)``.

        As many constraints as free parameters. None where it does not converge (or the
        integration overflows, or the period turns negative).
        """
        z = np.array(z0, dtype=float)
        last = math.inf
        for it in range(1, iterations + 1):
            ev = self.evaluate(z)
            if ev is None:
                return None
            extra = [c(z, ev) for c in constraints]
            F = np.concatenate([ev.G, [e[0] for e in extra]])
            dz = ev.solve([e[1] for e in extra], -F)
            if dz is None:
                return None
            z = z + dz
            size = float(np.max(np.abs(dz * self.S)))
            if not z[self.i_T] > 0 or not math.isfinite(size):
                return None
            if size < NEWTON_TOL:
                return Solution(z, ev, it)
            if it >= 4 and size > last:     # not converging: a failed trial
                return None
            last = size
        return None

    # ------------------------------------------------------------------ constraints
    def fixed(self, q: int, value: float) -> Callable:
        """Hold free parameter q at ``value``."""
        row = np.zeros(self.N + 1 + self.k)
        row[self.i_T + 1 + q] = 1.0
        return lambda z, ev: (z[self.i_T + 1 + q] - value, row)

    def fixed_amplitude(self, amplitude: float) -> Callable:
        """Hold delta at the mesh's first state (a turning point) at ``amplitude`` [rad]."""
        row = np.zeros(self.N + 1 + self.k)
        row[self.loop.i_delta] = 1.0
        return lambda z, ev: (z[self.loop.i_delta] - amplitude, row)

    def arclength(self, z_prev: np.ndarray, tangent: np.ndarray, ds: float) -> Callable:
        """Step ``ds`` along ``tangent`` (a unit vector in the weighted norm) from z_prev."""
        row = tangent * self.W
        return lambda z, ev: (float(tangent @ ((z - z_prev) * self.W)) - ds, row)


def multipliers(ev: Evaluation) -> np.ndarray:
    """Return the Floquet multipliers, the trivial one (nearest 1) left out, largest first."""
    mult = np.linalg.eigvals(ev.monodromy())
    trivial = int(np.argmin(np.abs(mult - 1.0)))
    rest = np.delete(mult, trivial)
    return rest[np.argsort(-np.abs(rest))]


class _Pattern:
    """Where the entries of a shooting Jacobian go, so each evaluation only fills values."""

    def __init__(self, rows: np.ndarray, cols: np.ndarray, shape: tuple):
        self.rows, self.cols, self.shape = rows, cols, shape

    def matrix(self, values: np.ndarray):
        if self.shape[1] <= DENSE_MAX:
            J = np.zeros(self.shape)
            np.add.at(J, (self.rows, self.cols), values)
            return J
        from scipy import sparse
        return sparse.csr_matrix((values, (self.rows, self.cols)), shape=self.shape)


def _pattern(M: int, n: int, k: int, i_rate: int) -> _Pattern:
    """
    Place a shooting Jacobian's entries: Phi_j at (j, j), -I at (j, j+1), T's and mus' columns.

    The value order is that of :meth:`Shooting.evaluate`: Phi (M, n, n) row-major, the -I
    diagonals, the period column (M, n), each mu's column (M, n), the phase condition's 1.
    """
    j, r, c = np.meshgrid(np.arange(M), np.arange(n), np.arange(n), indexing='ij')
    rows = [(j * n + r).ravel()]
    cols = [(j * n + c).ravel()]
    seg, comp = np.meshgrid(np.arange(M), np.arange(n), indexing='ij')
    rows.append((seg * n + comp).ravel())
    cols.append((((seg + 1) % M) * n + comp).ravel())
    for column in range(1 + k):   # the period, then each free parameter
        rows.append((seg * n + comp).ravel())
        cols.append(np.full(M * n, M * n + column))
    rows.append(np.array([M * n]))
    cols.append(np.array([i_rate]))
    return _Pattern(np.concatenate(rows), np.concatenate(cols), (M * n + 1, M * n + 1 + k))


def solve_linear(J: Any, extra_rows: Sequence[np.ndarray],
                 rhs: np.ndarray) -> Optional[np.ndarray]:
    """Solve [J; extra_rows] x = rhs (square); None where it is singular or not finite."""
    try:
        if isinstance(J, np.ndarray):
            x = np.linalg.solve(np.vstack([J] + list(extra_rows)), rhs)
        else:
            from scipy import sparse
            from scipy.sparse.linalg import spsolve
            K = sparse.vstack([J] + [sparse.csr_matrix(r) for r in extra_rows], format='csc')
            with np.errstate(all='ignore'):
                x = spsolve(K, rhs)
    except (np.linalg.LinAlgError, RuntimeError, ValueError):
        return None
    return x if np.all(np.isfinite(x)) else None
