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
The least-squares problem of a fit: a recorded stretch, its unknowns and residuals (no ROS).

Unknowns: the chosen parameters (as logarithms), the initial dynamic state, and a constant
offset in each signal. Residuals are ``delta`` and ``y`` scaled by their noise (from the
second differences), under a soft-L1 loss (a few outliers do not pull the fit). Several
stretches of one rig (:class:`JointProblem`) share the parameters.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Optional, Sequence

import numpy as np
from shimmy_ros.identification.models import (blocks, fitted_states, from_theta, held_mean,
                                              MAX_STEP, simulate_batch, to_theta)
from shimmy_ros.identification.residuals import Whiteness
from shimmy_ros.model.equations import (DELTA, DELTA_DOT, DYNAMIC_STATES, ETA1, STATE_SCALE, Y_DOT,
                                        Y_FORCE, Y_POS)
from shimmy_ros.model.parameters import ShimmyParams


#: the least noise assumed, relative to a signal's range: a noise-free recording (the
#: simulated rig's) is fitted to the integrators' agreement (RK4 here, the plant's ETD2RK
#: at 1 ms: ~3e-7 of the range), not to rounding
NOISE_FLOOR = 1e-5


#: forward-difference steps of the initial state, relative to the model's typical
#: magnitude of each component (model.STATE_SCALE)
X0_STEP = {Y_POS: 1e-5, Y_DOT: 1e-5, DELTA: 1e-5, DELTA_DOT: 1e-5, Y_FORCE: 1e-4, ETA1: 1e-4}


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


def _position_rows(tyre_model: str):
    order = DYNAMIC_STATES[tyre_model]
    return order.index(Y_POS), order.index(DELTA)   # y and delta in the dynamic state


class Problem:
    """Unknowns theta = [log params..., x0..., offset_y, offset_delta] and their residuals."""

    def __init__(self, rec: Stretch, names: Sequence[str], fixed: dict, tyre_model: str,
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
        #: the first column's model signals, kept for :meth:`JointProblem.fitted` at the optimum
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


class JointProblem:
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

    def params(self, theta: np.ndarray) -> ShimmyParams:
        return self.parts[0].params(theta)

    def residuals_batch(self, theta: np.ndarray) -> np.ndarray:
        return np.concatenate([q.residuals_batch(self._part(theta, i))
                               for i, q in enumerate(self.parts)])

    def theta0(self, values: dict) -> np.ndarray:
        return np.concatenate([self.parts[0].theta0(values)[:self.n_p]]
                              + [q.theta0(values)[self.n_p:] for q in self.parts])

    def steps(self, theta: np.ndarray) -> np.ndarray:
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

    def fitted(self, theta: np.ndarray) -> list:
        """(t, measured y, fitted y, measured delta, fitted delta), all parts in turn."""
        cols: list = [[], [], [], [], []]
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
