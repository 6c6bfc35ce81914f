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
The models a fit integrates: the plant's own equations over a recorded time base (no ROS).

:func:`simulate_batch` integrates :func:`shimmy_ros.model.equations.dynamic_derivatives`
over the recorded times with the recorded torque as input (held over each interval, as the
plant applies it), by a fixed-step RK4 batched over parameter sets: one batch gives a
residual and its whole Jacobian. A small batch is stepped model by model in plain floats
(RK4 steps of 5 and 3 states written out), a large one by numpy; a recording on the plant's
own grid takes the plant's own integrator. The parameters are fitted as logarithms
(:func:`to_theta`): positive, and scaled alike.
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np
from shimmy_ros.model import parameters
from shimmy_ros.model.arrays import Real
from shimmy_ros.model.batch import BatchIntegrator
from shimmy_ros.model.equations import dynamic_derivatives, DYNAMIC_STATES, TRAVEL
from shimmy_ros.model.parameters import ShimmyParams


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


#: the last polish, with the plant's own integrator: Gauss-Newton steps (from the RK4
#: optimum, within 1e-5 of it, one step reaches rounding and the next confirms it)
EXACT_STEPS = 3


def fitted_states(tyre_model: str) -> tuple:
    """Return the dynamic states whose start a fit finds (not the string tyre's travel)."""
    return tuple(s for s in DYNAMIC_STATES[tyre_model] if s != TRAVEL)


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
    (:class:`shimmy_ros.model.batch.BatchIntegrator`): what the plant itself computed.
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
