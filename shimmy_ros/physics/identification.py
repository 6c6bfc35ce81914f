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
Identifying the rig's model parameters from a recorded run (pure numpy/scipy; no ROS).

The model is the plant's own: :func:`shimmy_ros.physics.model.dynamic_derivatives`, integrated
over the recorded time base with the recorded torque as input (held over each interval, as
the plant applies it), by a fixed-step RK4 batched over parameter sets (one batch gives a
residual and its whole Jacobian). Unknowns: the chosen parameters (as logarithms: positive,
and scaled alike), the initial dynamic state, and a constant offset in each signal.
Residuals are ``delta`` and ``y`` scaled by their noise (from the second differences),
under a soft-L1 loss (a few outliers do not pull the fit). Starts: the linear model's
shimmy eigenvalue matched to the mode measured in the data over a grid from half to twice
the defaults (a plain start from the defaults can lock onto a wrong frequency), compared
with coarse steps and plain least squares; the best refined with the robust loss, then
polished with the fine steps, weighted by that loss. Uncertainty: the covariance from the
Jacobian at the optimum, scaled by the residual; derived figures carry it through their
gradient. Several stretches of one rig (:class:`_Joint`) share the parameters.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import itertools
import math
from typing import Any, Callable, Optional, Sequence

import numpy as np
from shimmy_ros.physics import parameters
from shimmy_ros.physics.arrays import Real
from shimmy_ros.physics.batch import BatchIntegrator
from shimmy_ros.physics.model import (DELTA, DELTA_DOT, dynamic_derivatives, DYNAMIC_STATES,
                                      eigenvalues, ETA1, ShimmyParams, STATE_SCALE, TRAVEL, Y_DOT,
                                      Y_FORCE, Y_POS)
from shimmy_ros.physics.modes import measure_shimmy
from shimmy_ros.physics.residuals import covariance, Whiteness
from shimmy_ros.physics.stability import crossings, margin, NO_DAMPER, search_range

#: parameters that can be identified: every numeric one of the model
IDENTIFIABLE = parameters.NUMERIC
#: those the fit moves as logarithms (positive ones, within BOUNDS x the default); the others
#: (the Magic Formula's curvature E) move as themselves, within the table's range
LOGARITHMIC = tuple(n for n in parameters.NUMERIC if getattr(parameters.DEFAULTS, n) > 0)
#: longest RK4 step [s]: with k, sigma and C anywhere within BOUNDS of their defaults the
#: fastest mode is below 200 1/s (h |lambda| < 1, well inside RK4's stability region); a fit
#: that also frees v can reach 800 1/s, where RK4 blows up: the residuals' NaN guard then
#: turns the search away from there
MAX_STEP = 5e-3
#: a batch of at most this many models is integrated one model at a time in floats (a fit's
#: Jacobian: one column an unknown); a larger one by numpy over the batch (bench_identify)
BY_COLUMN = 16
#: the relative standard error above which a parameter counts as not separated
SEPARABLE_RSE = 0.05
#: function evaluations from each start, and to refine the best one
COARSE_NFEV, REFINE_NFEV = 12, 40
#: and of the quick fits that compare tyre models
QUICK_NFEV = 20
#: the least noise assumed, relative to a signal's range: a noise-free recording (the
#: simulated rig's) is fitted to the integrators' agreement (RK4 here, the plant's ETD2RK
#: at 1 ms: ~3e-7 of the range), not to rounding
NOISE_FLOOR = 1e-5
#: forward-difference steps of the initial state, relative to the model's typical
#: magnitude of each component (model.STATE_SCALE)
X0_STEP = {Y_POS: 1e-5, Y_DOT: 1e-5, DELTA: 1e-5, DELTA_DOT: 1e-5, Y_FORCE: 1e-4, ETA1: 1e-4}

#: RK4 step [s] while the starts are compared
COARSE_STEP = 0.01
#: the range searched, relative to each parameter's default (Table 1)
BOUNDS = (0.25, 4.0)
#: mean squared scaled residual below which a fit has found the noise floor, and below
#: which a coarse one (biased by its longer steps) is near the optimum
GOOD_CHI2, COARSE_GOOD_CHI2 = 4.0, 50.0
#: residual (in noise units) beyond which the soft-L1 loss treats it as an outlier
F_SCALE = 3.0
#: searches that end this close (relative, in the fit's coordinates) ended at one minimum
SAME_END = 1e-4
#: a median residual this many times F_SCALE: the robust loss sees only outliers
ALL_OUTLIERS = 10.0
#: relative cost change that ends the polish with the fine steps
POLISH_FTOL = 1e-6
#: the last polish, with the plant's own integrator: Gauss-Newton steps (from the RK4
#: optimum, within 1e-5 of it, one step reaches rounding and the next confirms it)
EXACT_STEPS = 3
Z95 = 1.959963984540054


def fitted_states(tyre_model: str) -> tuple:
    """Return the dynamic states whose start a fit finds (not the string tyre's travel)."""
    return tuple(s for s in DYNAMIC_STATES[tyre_model] if s != TRAVEL)


@dataclass
class Stretch:
    """One stretch of a run: samples of y [m] and delta [rad], and the torque input [N m]."""

    t: np.ndarray            #: sample times [s]
    y: np.ndarray
    delta: np.ndarray
    torque: np.ndarray       #: torque applied over the interval ending at each sample [N m]


@dataclass
class Estimate:
    value: float
    stderr: float
    ci95: tuple


@dataclass
class Fit:
    tyre_model: str
    estimates: dict                      #: {name: Estimate}
    fixed: dict                          #: {name: value} not estimated
    correlation: np.ndarray
    names: list
    rms_residual: dict                   #: {'delta': rad, 'y': m}
    cost: float
    params: ShimmyParams                 #: the model at the estimate
    n_residuals: int                     #: compared values (delta and y)
    n_unknowns: int                      #: parameters, initial state and offsets
    x0: list                             #: estimated initial dynamic state
    covariance: np.ndarray               #: of the log-parameters
    warnings: list = field(default_factory=list)
    derived: dict = field(default_factory=dict)
    t: Optional[np.ndarray] = None       #: the compared samples, and the fit at them
    fitted_y: Optional[np.ndarray] = None
    fitted_delta: Optional[np.ndarray] = None
    measured_y: Optional[np.ndarray] = None
    measured_delta: Optional[np.ndarray] = None
    whiteness: Optional[Whiteness] = None   #: the residuals' test and the intervals' method
    exact: bool = False                     #: polished with the plant's own integrator


def noise_sd(x: np.ndarray) -> float:
    """Estimate white noise's standard deviation from second differences (robust, MAD)."""
    if len(x) < 5:
        return float(np.std(x)) or 1.0
    d2 = np.diff(x, 2)
    return float(np.median(np.abs(d2 - np.median(d2))) / 0.6745 / math.sqrt(6.0))


def held_mean(t: np.ndarray, torque: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """
    Mean of a held input over each interval between consecutive ``edges``.

    ``torque[j]`` holds over (t[j-1], t[j]] (the first one also before t[0]).
    """
    span = np.diff(t)
    F = np.concatenate([[0.0], np.cumsum(torque[1:] * span)])   # integral up to t[j]

    def integral(x):
        j = np.clip(np.searchsorted(t, x, side='left'), 1, len(t) - 1)
        return F[j - 1] + torque[j] * (x - t[j - 1])
    lo, hi = edges[:-1], edges[1:]
    width = np.where(hi > lo, hi - lo, 1.0)
    return (integral(hi) - integral(lo)) / width


def blocks(t: np.ndarray, max_step: Optional[float] = None) -> np.ndarray:
    """
    Start indices of consecutive blocks of samples, each spanning less than ~max_step.

    The fit compares the model with each block's mean (at its mean time): every sample
    counts, and a 1 kHz recording costs no more RK4 steps than a 200 Hz one.
    """
    max_step = MAX_STEP if max_step is None else max_step
    starts = [0]
    for i in range(1, len(t)):
        if t[i] - t[starts[-1]] >= max_step * 0.999:
            starts.append(i)
    return np.array(starts)


def to_theta(name: str, value: Real) -> Real:
    """Return the fit's coordinate of a parameter value: its logarithm, or itself."""
    return np.log(value) if name in LOGARITHMIC else value


def from_theta(name: str, theta: Real) -> Real:
    """Return the parameter value of the fit's coordinate ``theta``."""
    return np.exp(theta) if name in LOGARITHMIC else theta


def simulate_batch(p: ShimmyParams, x0: np.ndarray, t: np.ndarray, torque: np.ndarray,
                   max_step: Optional[float] = None,
                   plant_dt: Optional[float] = None) -> np.ndarray:
    """
    Integrate a batch of models (array fields of ``p``) over the times ``t``.

    ``x0``: (n_dyn, N) initial dynamic states at t[0]; ``torque[i]``: held over (t[i-1],
    t[i]]. Returns the dynamic states (n_dyn, N, len(t)); NaN where a run blew up. RK4 in
    steps of at most ``max_step`` (up to BY_COLUMN models one at a time, in floats), or
    with ``plant_dt`` the plant's own integrator at its own step
    (:class:`shimmy_ros.physics.batch.BatchIntegrator`): what the plant itself computed.
    """
    max_step = MAX_STEP if max_step is None else max_step
    X = np.array(x0, dtype=float)
    if p.tyre_model in parameters.STRING_TYRES:
        # no RK4 over a memory of the road: the plant's integrator, its patch, at the step
        X = np.concatenate([X, np.zeros((1,) + X.shape[1:])])   # travel, last, from 0
        plant_dt = plant_dt or max_step
    out = np.empty(X.shape + (len(t),))
    out[..., 0] = X
    if plant_dt:
        return _plant_steps(p, X, out, t, torque, plant_dt)
    if X.shape[1] <= BY_COLUMN:
        return _rk4_by_column(p, out, t, torque, max_step)

    def f(x, T):
        return np.array(dynamic_derivatives(x, T, p, np))
    with np.errstate(all='ignore'):
        for i, h, n in _substeps(t, max_step):
            T = torque[i]
            for _ in range(n):
                k1 = f(X, T)
                k2 = f(X + 0.5 * h * k1, T)
                k3 = f(X + 0.5 * h * k2, T)
                k4 = f(X + h * k3, T)
                X = X + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            out[..., i] = X
    return out


def _substeps(t: np.ndarray, max_step: float) -> list:
    """Return (index, step h [s], steps) of each interval of ``t``: steps of at most max_step."""
    spans = np.diff(t)
    counts = np.maximum(1, np.ceil(spans / max_step - 1e-9)).astype(int)
    return [(i + 1, float(span / n), int(n)) for i, (span, n) in enumerate(zip(spans, counts))]


def _column(p: ShimmyParams, j: int, size: int) -> ShimmyParams:
    """Return the j-th of a batch of ``size`` models (array fields of ``p``) in floats."""
    return p.with_(**{name: float(np.broadcast_to(getattr(p, name), (size,))[j])
                      for name in parameters.NUMERIC if np.ndim(getattr(p, name))})


def _rk4_by_column(p: ShimmyParams, out: np.ndarray, t: np.ndarray, torque: np.ndarray,
                   max_step: float) -> np.ndarray:
    """
    Fill ``out`` (n_dyn, N, len(t)) by RK4, each model of a small batch in floats in turn.

    The same equations and steps as the batched RK4 of :func:`simulate_batch`, with
    ``math`` for ``np``: at a few columns numpy's fixed cost an operation outweighs the
    arithmetic (a fit's Jacobian has one column an unknown). bench_identify measured one
    pass at 1 model 15 times faster, at 8 models twice, even at about 18. A model that
    overflows or leaves the equations' domain is NaN from there on, as the batch's are.
    """
    plan = _substeps(t, max_step)
    n_dyn, N = out.shape[0], out.shape[1]
    step = {5: _rk4_step_5, 3: _rk4_step_3}.get(n_dyn, _rk4_step)
    for j in range(N):
        pj = _column(p, j, N)
        x = [float(c) for c in out[:, j, 0]]
        rows = []
        try:
            for i, h, n in plan:
                T = float(torque[i])
                for _ in range(n):
                    x = step(x, T, h, pj)
                rows.append(x)
        except (ArithmeticError, ValueError):   # overflow, a division by zero, sin(inf)
            rows.extend([[math.nan] * n_dyn] * (len(t) - 1 - len(rows)))
        if rows:
            out[:, j, 1:] = np.array(rows).T
    return out


def _rk4_step(x, T: float, h: float, p: ShimmyParams):
    """One classical RK4 step of h [s] of one model's dynamic state x (floats), T held."""
    k1 = dynamic_derivatives(x, T, p, math)
    k2 = dynamic_derivatives([a + 0.5 * h * b for a, b in zip(x, k1)], T, p, math)
    k3 = dynamic_derivatives([a + 0.5 * h * b for a, b in zip(x, k2)], T, p, math)
    k4 = dynamic_derivatives([a + h * b for a, b in zip(x, k3)], T, p, math)
    h6 = h / 6.0
    return [a + h6 * (b + 2.0 * c + 2.0 * d + e) for a, b, c, d, e in zip(x, k1, k2, k3, k4)]


# The two RK4 steps below are _rk4_step's arithmetic written out for the relaxed tyres' five
# states and the no-slip model's three, in the same order (the same rounding): a fit's time
# goes here, and the loops over zip() above were 40% of it (a step 8.7 us against 5.5).

def _rk4_step_5(x, T: float, h: float, p: ShimmyParams) -> tuple:
    """_rk4_step of a five-component state (y, y_dot, delta, delta_dot, Y [N])."""
    f = dynamic_derivatives
    x0, x1, x2, x3, x4 = x
    g = 0.5 * h
    a0, a1, a2, a3, a4 = f(x, T, p, math)
    b0, b1, b2, b3, b4 = f((x0 + g * a0, x1 + g * a1, x2 + g * a2, x3 + g * a3, x4 + g * a4),
                           T, p, math)
    c0, c1, c2, c3, c4 = f((x0 + g * b0, x1 + g * b1, x2 + g * b2, x3 + g * b3, x4 + g * b4),
                           T, p, math)
    d0, d1, d2, d3, d4 = f((x0 + h * c0, x1 + h * c1, x2 + h * c2, x3 + h * c3, x4 + h * c4),
                           T, p, math)
    h6 = h / 6.0
    return (x0 + h6 * (a0 + 2.0 * b0 + 2.0 * c0 + d0), x1 + h6 * (a1 + 2.0 * b1 + 2.0 * c1 + d1),
            x2 + h6 * (a2 + 2.0 * b2 + 2.0 * c2 + d2), x3 + h6 * (a3 + 2.0 * b3 + 2.0 * c3 + d3),
            x4 + h6 * (a4 + 2.0 * b4 + 2.0 * c4 + d4))


def _rk4_step_3(x, T: float, h: float, p: ShimmyParams) -> tuple:
    """_rk4_step of a three-component state (y, delta, delta_dot)."""
    f = dynamic_derivatives
    x0, x1, x2 = x
    g = 0.5 * h
    a0, a1, a2 = f(x, T, p, math)
    b0, b1, b2 = f((x0 + g * a0, x1 + g * a1, x2 + g * a2), T, p, math)
    c0, c1, c2 = f((x0 + g * b0, x1 + g * b1, x2 + g * b2), T, p, math)
    d0, d1, d2 = f((x0 + h * c0, x1 + h * c1, x2 + h * c2), T, p, math)
    h6 = h / 6.0
    return (x0 + h6 * (a0 + 2.0 * b0 + 2.0 * c0 + d0), x1 + h6 * (a1 + 2.0 * b1 + 2.0 * c1 + d1),
            x2 + h6 * (a2 + 2.0 * b2 + 2.0 * c2 + d2))


def _plant_steps(p, X, out, t, torque, dt: float) -> np.ndarray:
    """Fill ``out`` with the plant's ETD2RK steps of ``dt`` between the samples."""
    integ = BatchIntegrator(p, dt, X.shape[1])
    with np.errstate(all='ignore'):
        for i in range(1, len(t)):
            T = np.full(X.shape[1], torque[i])
            for _ in range(max(1, int(round((t[i] - t[i - 1]) / dt)))):
                X = integ.step(X, T)
            out[..., i] = X
    return out


def on_plant_grid(t: np.ndarray, dt: float) -> bool:
    """Say if the samples ``t`` [s] fall on the steps of a plant stepping at ``dt`` [s]."""
    steps = np.diff(t) / dt
    return len(t) > 1 and bool(np.all(np.abs(steps - np.round(steps)) < 1e-3)) and \
        bool(np.all(np.round(steps) >= 1))


def _position_rows(tyre_model: str):
    order = DYNAMIC_STATES[tyre_model]
    return order.index(Y_POS), order.index(DELTA)   # y and delta in the dynamic state


class _Problem:
    """Unknowns theta = [log params..., x0..., offset_y, offset_delta] and their residuals."""

    def __init__(self, rec: Stretch, names, fixed: dict, tyre_model: str,
                 max_step: Optional[float] = None, plant_dt: Optional[float] = None):
        #: with the plant's own integrator (plant_dt), each sample is its own block
        self.plant_dt = plant_dt
        self.max_step = (0.5 * float(np.min(np.diff(rec.t))) if plant_dt else
                         MAX_STEP if max_step is None else max_step)
        self.names = list(names)
        self.fixed = dict(fixed)
        self.tyre_model = tyre_model
        start = blocks(rec.t, self.max_step)
        n = np.diff(np.append(start, len(rec.t)))

        def mean(x):
            return np.add.reduceat(x, start) / n
        self.t0 = float(rec.t[0])
        self.t = mean(rec.t) - self.t0
        # the spread of each block's times: a block's mean of a curved signal is its value
        # at the mean time plus var(t) / 2 times its curvature (a limit cycle's amplitude
        # would otherwise come out short by (omega h)^2 / 24 and bias what sets it)
        self.t_var = np.maximum(mean((rec.t - self.t0) ** 2) - self.t ** 2, 0.0)
        self.y, self.delta = mean(rec.y), mean(rec.delta)
        # the torque between block means: each sample's torque holds over the interval that
        # ends at it (as the plant applies it), so its mean over (t_c[i-1], t_c[i]] is exact
        self.torque = np.concatenate([[rec.torque[0]],
                                      held_mean(rec.t, rec.torque, mean(rec.t))])
        # residuals in units of the noise of a block mean
        self.w = np.sqrt(n)
        self.sd_y = max(noise_sd(rec.y), NOISE_FLOOR * np.ptp(rec.y), 1e-12)
        self.sd_delta = max(noise_sd(rec.delta), NOISE_FLOOR * np.ptp(rec.delta), 1e-12)
        #: the scaled residual of noise at the floor assumed (delta's, y's): at most 1
        self.floors = (NOISE_FLOOR * np.ptp(rec.delta) / self.sd_delta,
                       NOISE_FLOOR * np.ptp(rec.y) / self.sd_y)
        self.n_dyn = len(fitted_states(tyre_model))
        self.rows = _position_rows(tyre_model)
        self.n_p = len(self.names)

    def params(self, theta: np.ndarray) -> ShimmyParams:
        """Make the batch of models for theta of shape (n_theta, N)."""
        values = dict(self.fixed)
        for i, name in enumerate(self.names):
            values[name] = from_theta(name, theta[i])
        return ShimmyParams(**{**values, 'tyre_model': self.tyre_model})

    def residuals_batch(self, theta: np.ndarray) -> np.ndarray:
        """(m, N) scaled residuals for N unknown vectors (columns of theta)."""
        p = self.params(theta)
        x0 = theta[self.n_p:self.n_p + self.n_dyn]
        off_y, off_d = theta[-2], theta[-1]
        X = simulate_batch(p, x0, self.t, self.torque, self.max_step, self.plant_dt)
        y, d = (self.block_means(X[row]) for row in self.rows)
        #: the first column's model signals, kept for :meth:`_Joint.fitted` at the optimum
        self.first = (np.ascontiguousarray(theta[:, 0]).tobytes(), y[0], d[0])
        ry = (y + off_y[:, None] - self.y[None, :]) * (self.w / self.sd_y)
        rd = (d + off_d[:, None] - self.delta[None, :]) * (self.w / self.sd_delta)
        r = np.concatenate([rd, ry], axis=1).T
        return np.where(np.isfinite(r), r, 1e6)

    def block_means(self, x: np.ndarray) -> np.ndarray:
        """Give the blocks' means of a model signal x (N, blocks) known at their mean times."""
        if len(self.t) < 3 or not self.t_var.any():
            return x
        curvature = np.gradient(np.gradient(x, self.t, axis=-1), self.t, axis=-1)
        return x + 0.5 * self.t_var * curvature

    def theta0(self, values: dict) -> np.ndarray:
        x0 = np.zeros(self.n_dyn)
        order = fitted_states(self.tyre_model)
        k = min(len(self.t), 5)
        vy = np.polyfit(self.t[:k], self.y[:k], 1)[0] if k >= 2 else 0.0
        vd = np.polyfit(self.t[:k], self.delta[:k], 1)[0] if k >= 2 else 0.0
        # the tyre force as if settled (sigma -> 0: Y = -C v_lat / v), so a run that starts
        # mid-oscillation starts near its real Y
        p = {**self.fixed, **values}
        v_lat = -p['v'] * math.sin(self.delta[0]) - p['e'] * vd + vy * math.cos(self.delta[0])
        Y0 = -p['C'] * v_lat / max(abs(p['v']), 1e-6)
        # the string tyre's leading edge deflected as a uniform string with that force is
        eta1 = Y0 * (p['sigma'] + p['tyre_contact_half_length']) / p['C']
        start = {Y_POS: self.y[0], Y_DOT: vy, DELTA: self.delta[0], DELTA_DOT: vd, Y_FORCE: Y0,
                 ETA1: eta1}
        for j, s in enumerate(order):
            x0[j] = start[s]
        logs = [float(to_theta(n, values[n])) for n in self.names]
        return np.concatenate([logs, x0, [0.0, 0.0]])

    def steps(self, theta: np.ndarray) -> np.ndarray:
        """Forward-difference steps for each unknown."""
        h = np.empty_like(theta)
        h[:self.n_p] = 1e-6
        order = fitted_states(self.tyre_model)
        h[self.n_p:self.n_p + self.n_dyn] = [STATE_SCALE[s] * X0_STEP[s] for s in order]
        h[-2:] = [1e-7, 1e-7]
        return h


class _Joint:
    """
    Several stretches of one rig fitted together.

    The parameters are shared, and each stretch has its own initial state and offsets:
    theta = [log params..., (x0..., offset_y, offset_delta) per part].
    """

    def __init__(self, parts: list):
        self.parts = parts
        first = parts[0]
        self.names, self.n_p, self.n_dyn, self.rows = first.names, first.n_p, first.n_dyn, \
            first.rows
        self.per = self.n_dyn + 2
        self.n_theta = self.n_p + len(parts) * self.per
        self.m = 2 * sum(len(q.t) for q in parts)
        #: (theta bytes, residuals, Jacobian) of the last evaluation
        self._last: Optional[tuple] = None

    def _part(self, theta, i):
        own = slice(self.n_p + i * self.per, self.n_p + (i + 1) * self.per)
        return np.concatenate([theta[:self.n_p], theta[own]])

    def params(self, theta):
        return self.parts[0].params(theta)

    def residuals_batch(self, theta):
        return np.concatenate([q.residuals_batch(self._part(theta, i))
                               for i, q in enumerate(self.parts)])

    def theta0(self, values: dict) -> np.ndarray:
        return np.concatenate([self.parts[0].theta0(values)[:self.n_p]]
                              + [q.theta0(values)[self.n_p:] for q in self.parts])

    def steps(self, theta):
        return np.concatenate([self.parts[0].steps(self._part(theta, 0))[:self.n_p]]
                              + [q.steps(self._part(theta, i))[self.n_p:]
                                 for i, q in enumerate(self.parts)])

    def residuals_and_jacobian(self, theta: np.ndarray) -> tuple:
        """
        (residuals, forward-difference Jacobian) at theta: one batched integration.

        The last answer is kept: the solver asks for the residuals and then the Jacobian at
        the same point.
        """
        key = theta.tobytes()
        if self._last is None or self._last[0] != key:
            h = self.steps(theta)
            cols = np.column_stack([theta] + [theta + h[j] * np.eye(len(theta))[j]
                                              for j in range(len(theta))])
            R = self.residuals_batch(cols)
            self._last = (key, R[:, 0], (R[:, 1:] - R[:, :1]) / h[None, :])
        return self._last[1], self._last[2]

    def fitted(self, theta):
        """(t, measured y, fitted y, measured delta, fitted delta), all parts in turn."""
        cols = [[], [], [], [], []]
        for i, q in enumerate(self.parts):
            th = self._part(theta, i)
            if getattr(q, 'first', (None,))[0] == np.ascontiguousarray(th).tobytes():
                y, d = q.first[1], q.first[2]      # the last evaluation's: the same model
            else:
                X = simulate_batch(q.params(th[:, None]), th[q.n_p:q.n_p + q.n_dyn, None],
                                   q.t, q.torque, q.max_step, q.plant_dt)
                y, d = (q.block_means(X[row])[0] for row in q.rows)
            for c, v in zip(cols, (q.t + q.t0, q.y, y + th[-2], q.delta, d + th[-1])):
                c.append(v)
        return [np.concatenate(c) for c in cols]


def _starts(prob: _Problem, defaults: dict, rec: Stretch, n_best: int = 3,
            lam: float = 0.0) -> list:
    """Parameter values to start from: the linear model's mode matched to the measured one."""
    mode = measure_shimmy(rec.t - rec.t[0], rec.delta)
    factors = np.geomspace(0.5, 2.0, 7)
    combos = list(itertools.product(factors, repeat=len(prob.names)))
    if len(combos) > 400:
        rng = np.random.default_rng(0)
        combos = [tuple(rng.choice(factors, len(prob.names))) for _ in range(400)]
    cands = [{n: defaults[n] * f for n, f in zip(prob.names, c)} for c in combos]
    if mode is None or not prob.names:
        return [dict(defaults)]
    target = complex(mode.growth, mode.omega)
    scored = []
    for c in cands:
        values = {**prob.fixed, **c, 'tyre_model': prob.tyre_model}
        try:
            ev = eigenvalues(ShimmyParams(**values), lam)
        except (ValueError, np.linalg.LinAlgError):
            continue
        osc = [e for e in ev if e.imag > 1.0]
        if not osc:
            continue
        best = min(osc, key=lambda e: abs(e - target))
        scored.append((abs(best - target) / abs(target), c))
    scored.sort(key=lambda s: s[0])
    return [c for _, c in scored[:n_best]] or [dict(defaults)]


class _Solver:
    """Least squares on one problem, the parameters kept within BOUNDS x their defaults."""

    def __init__(self, problem: _Joint, lo: np.ndarray, hi: np.ndarray):
        self.problem, self.lo, self.hi = problem, lo, hi

    def solve(self, theta0, max_nfev: int, loss: str = 'soft_l1', ftol: float = 1e-8, w=1.0):
        # scipy.optimize here, not at the top: its import is most of a second, and every
        # `shimmy identify` that stops at its input (a missing file, a bad option) paid it
        from scipy.optimize import least_squares
        rj = self.problem.residuals_and_jacobian
        theta0 = np.clip(theta0, self.lo + 1e-9, self.hi - 1e-9)
        with np.errstate(over='ignore', invalid='ignore'):
            return least_squares(lambda th: w * rj(th)[0], theta0,
                                 jac=lambda th: np.atleast_2d(w).T * rj(th)[1],
                                 loss=loss, f_scale=F_SCALE, x_scale='jac', max_nfev=max_nfev,
                                 method='trf', bounds=(self.lo, self.hi), ftol=ftol)

    def gauss_newton(self, theta0, w, steps: int):
        """
        Gauss-Newton from near the optimum, weighted by w: at most ``steps`` steps.

        Each step is one evaluation (residuals and Jacobian together); it stops after a step
        that moved no unknown by more than 1e-9 of its scale. Returns what least_squares
        does (x, cost, fun) at the end.
        """
        from scipy.optimize import OptimizeResult
        theta = np.clip(np.asarray(theta0, dtype=float), self.lo, self.hi)
        for _ in range(steps):
            r, J = self.problem.residuals_and_jacobian(theta)
            r, J = w * r, np.atleast_2d(w).T * J
            step = np.linalg.lstsq(J, -r, rcond=None)[0]
            moved = np.clip(theta + step, self.lo, self.hi)
            small = np.all(np.abs(moved - theta) <= 1e-9 * (1.0 + np.abs(theta)))
            theta = moved
            if small:   # at rounding: the last step's error is its square
                break
        r = w * self.problem.residuals_and_jacobian(theta)[0]
        return OptimizeResult(x=theta, cost=0.5 * float(r @ r), fun=r)

    def robust_weights(self, theta) -> np.ndarray:
        """sqrt(rho'(z)) of the soft-L1 loss at theta: an outlier's weight is small."""
        r0 = self.problem.residuals_and_jacobian(theta)[0]
        return (1.0 + (r0 / F_SCALE) ** 2) ** -0.25


def _bounds(names, defaults: dict, n_theta: int) -> tuple:
    """
    Bounds of the unknowns: each parameter within BOUNDS x its default, the rest free.

    Outside them no rig is meant, and RK4 at these steps stops being stable (sigma -> 0 makes
    the tyre lag stiff).
    """
    lo, hi = np.full(n_theta, -np.inf), np.full(n_theta, np.inf)
    for i, name in enumerate(names):
        if name in LOGARITHMIC:
            lo[i] = math.log(defaults[name] * BOUNDS[0])
            hi[i] = math.log(defaults[name] * BOUNDS[1])
        else:
            lo[i], hi[i] = parameters.INFO[name].min, parameters.INFO[name].max
    return lo, hi


def _search_starts(coarse: _Solver, starts: list) -> list:
    """
    Plain least squares from each start, with the coarse steps: the results, best last found.

    Plain, not robust: far from the optimum a robust loss treats every residual as an outlier
    and crawls. A start that lands near the optimum (only the coarse steps' bias left) ends
    the search.
    """
    tried = []
    for start in starts:
        res = coarse.solve(coarse.problem.theta0(start), COARSE_NFEV, 'linear')
        tried.append(res)
        if 2.0 * res.cost / len(res.fun) < COARSE_GOOD_CHI2:
            break
    return tried


def _refine(tried: list, coarse: _Solver, fine: _Solver, nfev: int = REFINE_NFEV,
            tries: int = 0) -> tuple:
    """
    Refine the best start, converged with the coarse steps and then polished with the fine.

    If its residuals are still far above the noise (a wrong minimum), the others too; the
    lowest is kept. The polish is least squares weighted by the robust loss's weights where it
    starts (one reweighting step: a robust loss itself crawls here, 23 evaluations against
    4); from near the optimum a cost change of 1e-6 is a parameter change of well under a
    tenth of its standard error. ``nfev``: evaluations of each solve; ``tries``: at most
    this many starts refined (0: all). Returns (result, weights).
    """
    best: Optional[tuple] = None
    refined: list = []   # the search's ends already refined: one refinement a minimum
    for res in sorted(tried, key=lambda r: r.cost)[:tries or None]:
        if any(np.all(np.abs(res.x - x) <= SAME_END * (1.0 + np.abs(x))) for x in refined):
            continue
        refined.append(res.x)
        near = res if coarse.problem is fine.problem or _all_outliers(res) else \
            coarse.solve(res.x, nfev)
        w = fine.robust_weights(near.x)
        final = fine.solve(near.x, nfev, 'linear', POLISH_FTOL, w)
        if best is None or final.cost < best[0].cost:
            best = (final, w)
        if 2.0 * best[0].cost / len(best[0].fun) < GOOD_CHI2:
            break
    assert best is not None, 'no start to refine'   # every fit has a start
    return best


def _all_outliers(res) -> bool:
    """
    Say if a converged search's residuals are nearly all far past the robust loss's scale.

    There (a noise-free recording: the noise floor is far below the coarse steps' bias) the
    robust loss takes every residual for an outlier and crawls (40 evaluations, no better
    fit): the coarse robust refinement is skipped; the fine polish still reweights.
    """
    return res.status > 0 and float(np.median(np.abs(res.fun))) > ALL_OUTLIERS * F_SCALE


def _covariance(problem: _Joint, theta, w) -> tuple:
    """
    (covariance of the unknowns, Whiteness) at the optimum, weighted as the fit was.

    The Jacobian's covariance where the residuals are white, Newey-West's where they are
    not (:func:`shimmy_ros.physics.residuals.covariance`), each stretch's delta and y
    residuals two channels on one time base.
    """
    r, J = problem.residuals_and_jacobian(theta)
    r, J = w * r, np.atleast_2d(w).T * J
    stretches, start = [], 0
    for q in problem.parts:
        nb = len(q.t)
        d, y = slice(start, start + nb), slice(start + nb, start + 2 * nb)
        stretches.append([(r[d], J[d], q.floors[0]), (r[y], J[y], q.floors[1])])
        start += 2 * nb
    try:
        return covariance(stretches, problem.n_p)
    except np.linalg.LinAlgError:
        n = J.shape[1]
        return np.full((n, n), np.nan), Whiteness(math.nan, 0, False, 'none')


def _estimates(names, theta, cp: np.ndarray) -> tuple:
    """({name: Estimate}, warnings, correlation) from the log-parameters and their covariance."""
    sd = np.sqrt(np.maximum(np.diag(cp), 0.0))
    with np.errstate(invalid='ignore', divide='ignore'):
        corr = cp / np.outer(sd, sd)
    estimates, warnings = {}, []
    for i, name in enumerate(names):
        value = float(from_theta(name, theta[i]))
        se = value * sd[i] if name in LOGARITHMIC else sd[i]   # d(exp u) = exp(u) du
        estimates[name] = Estimate(value, se, (value - Z95 * se, value + Z95 * se))
        rse = sd[i] if name in LOGARITHMIC else se / max(abs(value), 1.0)
        if not (rse <= SEPARABLE_RSE):
            warnings.append(f'{name}: relative standard error {100 * rse:.1f}% '
                            f'(> {100 * SEPARABLE_RSE:g}%): the data do not pin it down')
    if warnings and len(names) > 1:
        warnings.append('parameters this correlated are told apart by a second run at '
                        'another speed v (or another k), fitted together')
    return estimates, warnings, corr


def _check_moved(problem: _Joint, best, starts: list) -> None:
    """
    Refuse a fit that never left its start: its figures would be the start, with no error.

    That is a fit whose residuals do not depend on a parameter at all (its Jacobian column is
    zero: no finite residual moves with it), or that ended exactly at one of ``starts`` (the
    fit's own guesses; not a start given as an earlier fit's estimate).
    """
    r, J = problem.residuals_and_jacobian(best.x)
    n_p = problem.n_p
    dead = [problem.names[i] for i in range(n_p) if not np.any(J[:, i])]
    if dead or not np.all(np.isfinite(r)):
        raise ValueError(f'the fit cannot move from its start: the residuals do not depend on '
                         f'{", ".join(dead) or "the parameters"} (no finite sample to fit?)')
    if n_p and any(np.array_equal(best.x[:n_p], problem.theta0(s)[:n_p]) for s in starts):
        raise ValueError('the fit did not move from its start: no estimate')


def _result(problem: _Joint, best, w, names, fixed: dict, tyre_model: str,
            derive: bool = True) -> Fit:
    """Make the Fit at the optimum: estimates with their intervals, residuals, what follows."""
    theta = best.x
    cov, whiteness = _covariance(problem, theta, w)
    cp = cov[:problem.n_p, :problem.n_p]
    estimates, warnings, corr = _estimates(names, theta, cp)
    p = problem.params(theta[:, None])
    values: dict[str, Any] = {k: (float(np.ravel(v)[0]) if k != 'tyre_model' else v)
                              for k, v in p.as_dict().items()}
    point = ShimmyParams(**values)
    t_all, my, fy, md, fd = problem.fitted(theta)
    out = Fit(tyre_model=tyre_model, estimates=estimates, fixed=fixed, correlation=corr,
              names=names, rms_residual={'delta': float(np.sqrt(np.mean((fd - md) ** 2))),
                                         'y': float(np.sqrt(np.mean((fy - my) ** 2)))},
              cost=float(best.cost), params=point, n_residuals=len(best.fun),
              n_unknowns=problem.n_theta, x0=list(theta[problem.n_p:problem.n_p + problem.n_dyn]),
              covariance=cp, warnings=warnings, t=t_all, fitted_y=fy,
              fitted_delta=fd, measured_y=my, measured_delta=md)
    out.derived = derived(point, names, cp) if derive else {}
    out.whiteness = whiteness
    return out


def fit(rec: Stretch | Sequence[Stretch], names: Sequence[str], fixed: dict,
        tyre_model: str = 'relaxed',
        starts: Optional[list] = None, lam: float = 0.0,
        plant_dt: Optional[float] = None, derive: bool = True, quick: bool = False) -> Fit:
    """
    Least-squares estimate of ``names`` (the rest from ``fixed``) from a recording.

    ``rec``: a :class:`Stretch`, or a list of them (stretches of one rig, fitted together:
    the parameters shared, each stretch with its own initial state and offsets). ``lam``: the
    damping gain the (first) recorded torque came from (0: open loop), for matching the
    starts' linear model to the measured mode; the fit itself uses the recorded torque.
    ``plant_dt``: the rig's physics step [s] where the recording says it; samples on its
    grid are then fitted last with the plant's own integrator at that step (the model the
    rig ran, to the last digit), not RK4's approximation of it. ``derive``: work out what
    follows from the estimate (eigenvalues, critical gains, with intervals: a second or so).
    ``starts``: [{name: value}] to search from (an earlier fit's estimate; default: the
    fit's own guesses from the measured mode). ``quick``: a fit for comparing models (one
    start refined, QUICK_NFEV evaluations a solve): a model that fits clearly better shows
    it already, and a wrong one costs little.
    """
    recs = [rec] if isinstance(rec, Stretch) else list(rec)
    names = list(names)
    defaults = ShimmyParams().as_dict()
    fixed = {k: v for k, v in {**defaults, **fixed}.items()
             if k not in names and k != 'tyre_model'}
    fine = _Joint([_Problem(r, names, fixed, tyre_model) for r in recs])
    if fine.m < 6 * fine.n_theta:
        raise ValueError(f'{fine.m // 2} samples (at most one per {MAX_STEP * 1e3:g} ms) are '
                         f'too few to fit {fine.n_theta} unknowns')
    # the starts are told apart with coarser steps (a quarter of the cost, a bias of ~2%
    # that the refinement removes)
    coarse = _Joint([_Problem(r, names, fixed, tyre_model, COARSE_STEP) for r in recs])
    if coarse.m < 6 * coarse.n_theta:
        coarse = fine
    lo, hi = _bounds(names, defaults, fine.n_theta)
    longest = max(range(len(recs)), key=lambda i: recs[i].t[-1] - recs[i].t[0])
    # a start given is an earlier fit's estimate (identify's auto: the quick fit of the
    # chosen tyre); one that is already the optimum is the answer, not a fit that never moved
    own_starts = not starts
    starts = starts or _starts(fine.parts[longest], {**defaults, **fixed}, recs[longest],
                               lam=lam)
    starts = [{**defaults, **s} for s in starts]
    tried = _search_starts(_Solver(coarse, lo, hi), starts)
    best, w = _refine(tried, _Solver(coarse, lo, hi), _Solver(fine, lo, hi),
                      QUICK_NFEV if quick else REFINE_NFEV, 1 if quick else 0)
    _check_moved(fine, best, starts if own_starts else [])
    if plant_dt and all(on_plant_grid(r.t, plant_dt) for r in recs):
        exact = _Joint([_Problem(r, names, fixed, tyre_model, plant_dt=plant_dt)
                        for r in recs])
        solver = _Solver(exact, lo, hi)
        w = solver.robust_weights(best.x)
        best = solver.gauss_newton(best.x, w, EXACT_STEPS)
        out = _result(exact, best, w, names, fixed, tyre_model, derive)
        out.exact = True
        return out
    return _result(fine, best, w, names, fixed, tyre_model, derive)


def bic(f: Fit) -> float:
    """Bayesian information criterion of a fit: lower is better, fewer unknowns preferred."""
    return 2.0 * f.cost + f.n_unknowns * math.log(max(2, f.n_residuals))


def derived(p: ShimmyParams, names: Sequence[str], cov_log: np.ndarray) -> dict:
    """
    Return what follows from the identified model, each with a 95% interval.

    Its eigenvalues (open loop), ``lambda_critical`` (gain margin), and the critical ``k``
    and ``sigma`` (where the shimmy mode crosses into instability or out of it, open
    loop), the intervals carried from the log-parameters' covariance by the gradient.
    """
    ev = eigenvalues(p)
    out: dict[str, Any] = {'eigenvalues': eigenvalue_intervals(p, ev, names, cov_log)}

    def lam_crit(q):
        try:
            return margin(q).lambda_critical
        except ValueError:
            return math.nan

    def first_crossing(param):
        def at(q):
            lo, hi = search_range(param)
            found = crossings(q, NO_DAMPER, param, lo, hi, n=801)
            return found[0].value if found else math.nan
        return at
    figures = {'lambda_critical': lam_crit, 'k_critical': first_crossing('k')}
    if 'sigma' not in parameters.unused_by(p.tyre_model):
        figures['sigma_critical'] = first_crossing('sigma')
    for key, fun in figures.items():
        out[key] = with_interval(fun, p, names, cov_log)
    return out


def _moved(name: str, value: float, h: float) -> float:
    """Return a parameter value moved by h in the fit's coordinate (its logarithm, or itself)."""
    return float(from_theta(name, to_theta(name, value) + h))


def eigenvalue_intervals(p: ShimmyParams, ev: np.ndarray, names: Sequence[str],
                         cov_log: np.ndarray) -> list:
    """Each eigenvalue's real and imaginary part [1/s] with its 95% interval."""
    h = 1e-4
    grads = []
    for name in names:
        moved = eigenvalues(p.with_(**{name: _moved(name, getattr(p, name), h)}))
        # each eigenvalue follows to its nearest neighbour after the small step
        grads.append([(moved[np.argmin(np.abs(moved - e))] - e) / h for e in ev])
    G = np.array(grads, dtype=complex).reshape(len(names), len(ev))
    out = []
    for i, e in enumerate(ev):
        row: dict[str, Any] = {'re': float(e.real), 'im': float(e.imag)}
        for part, g in (('re', G[:, i].real), ('im', G[:, i].imag)):
            se = float(math.sqrt(max(g @ cov_log @ g, 0.0))) if len(g) else 0.0
            value = row[part]
            row[f'{part}_ci95'] = [value - Z95 * se, value + Z95 * se]
        out.append(row)
    return out


def with_interval(fun: Callable[[ShimmyParams], float], p: ShimmyParams, names: Sequence[str],
                  cov_log: np.ndarray) -> dict:
    """fun(p) with its standard error and 95% interval from the log-parameters' covariance."""
    value = fun(p)
    grad = []
    for name in names:
        h = 1e-4
        grad.append((fun(p.with_(**{name: _moved(name, getattr(p, name), h)})) - value) / h)
    g = np.array(grad)
    se = float(math.sqrt(max(g @ cov_log @ g, 0.0))) if len(g) and np.all(np.isfinite(g)) \
        else (0.0 if not len(g) else math.nan)
    return {'value': value, 'stderr': se, 'ci95': [value - Z95 * se, value + Z95 * se]}
