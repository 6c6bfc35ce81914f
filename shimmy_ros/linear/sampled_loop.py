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
The rig's loop as it runs: steps of ``dt``, the torque held over a step, the delay in steps.

The plant steps at ``dt`` and holds each torque over a step; a delay of ``d`` whole steps
makes the loop ``x[k+1] = Phi x[k] + Gamma T[k]``, ``T[k] = -lambda c x[k - d]``, with
``Phi``, ``Gamma`` the Jacobians of the plant's own step (its ETD2RK integrator,
:class:`shimmy_ros.model.batch.BatchIntegrator`: exact for the linearised loop). Its roots
are those of ``z^d P_Phi(z) + lambda Q_Phi(z)``, exactly, taken as the eigenvalues of the
loop's step on (x, the answers in flight); ``s = log(z) / dt``. The continuous loop
(:mod:`shimmy_ros.linear.loop_delay`) lies within half a step of delay of it: the hold over
a step is worth half a step.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, NamedTuple, Optional

import numpy as np
from shimmy_ros.linear.linearise import linearise
from shimmy_ros.model.batch import BatchIntegrator
from shimmy_ros.model.control import whole_steps
from shimmy_ros.model.equations import DYNAMIC_STATES
from shimmy_ros.model.parameters import NUMERIC, ShimmyParams, STEP, STRING_TYRES

#: the roots listed (conjugates counted twice)
ROOTS = 8


def step_jacobians(p: ShimmyParams, dt: float = STEP) -> tuple:
    """Return (Phi, Gamma): the plant's one step, linearised at the straight run (central)."""
    n = len(DYNAMIC_STATES[p.tyre_model])
    eps = 1e-6
    X = np.zeros((n, 2 * (n + 1)))
    T = np.zeros(2 * (n + 1))
    for i in range(n):
        X[i, 2 * i], X[i, 2 * i + 1] = eps, -eps
    T[2 * n], T[2 * n + 1] = eps, -eps
    out = BatchIntegrator(p, dt, 2 * (n + 1)).step(X, T)
    J = (out[:, 0::2] - out[:, 1::2]) / (2 * eps)
    return J[:, :n], J[:, n]


@dataclass
class SampledRoots:
    """The roots of the loop as the rig runs it: steps of dt, the delay in whole steps."""

    steps: int               #: the delay in steps
    dt: float                #: [s]
    z: np.ndarray            #: the roots in z, by descending |z|
    s: np.ndarray            #: log(z) / dt [1/s], the same order

    @property
    def shimmy(self) -> complex:
        """Return the least damped oscillatory root in s (Im > 0) [1/s]."""
        osc = self.s[self.s.imag > 1e-6]
        return complex(osc[np.argmax(osc.real)]) if len(osc) else complex('nan')


def sampled_roots(p: ShimmyParams, lam: float, steps: int, dt: float = STEP,
                  count: int = ROOTS) -> SampledRoots:
    """Return the rightmost roots of the sampled loop with ``steps`` steps of delay."""
    return _roots(_step_model(p, dt), lam, steps, dt, count)


class StepModel(NamedTuple):
    """The sampled loop's plant: x[k+1] = Phi x[k] + Gamma T[k], fed back by delta_dot = c x."""

    Phi: np.ndarray
    Gamma: np.ndarray
    c: np.ndarray


def _step_model(p: ShimmyParams, dt: float) -> StepModel:
    """Return the plant's step, linearised, and the rate it feeds back."""
    if p.tyre_model in STRING_TYRES:
        raise ValueError(f'the {p.tyre_model} tyre: its sampled loop is not made here')
    Phi, Gamma = step_jacobians(p, dt)
    return StepModel(Phi, Gamma, np.asarray(linearise(p).c, dtype=float))


def _roots(model: StepModel, lam: float, steps: int, dt: float, count: int) -> SampledRoots:
    """Return the ``count`` roots of largest |z| of the step ``model`` closed with a delay."""
    z = np.linalg.eigvals(_sampled_matrix(model.Phi, model.Gamma, model.c, float(lam),
                                          int(steps)))
    z = z[np.argsort(-np.abs(z) - 1e-12 * z.imag)][:count]
    s = np.log(z.astype(complex)) / dt
    return SampledRoots(steps=int(steps), dt=float(dt), z=z, s=s)


def _sampled_matrix(Phi: np.ndarray, Gamma: np.ndarray, c: np.ndarray, lam: float,
                    d: int) -> np.ndarray:
    """
    Return the sampled loop's step on (x[k], T[k-1], ..., T[k-d]): size n + d.

    ``x[k+1] = Phi x[k] + Gamma T[k-d]``, ``T[k] = -lam c x[k]``; its eigenvalues are the
    roots of ``z^d P_Phi(z) + lam Q_Phi(z)`` (taken so, not from that polynomial: its roots
    crowd near z = 1, where its coefficients lose them).
    """
    n = len(c)
    if d == 0:
        return Phi - lam * np.outer(Gamma, c)
    M = np.zeros((n + d, n + d))
    M[:n, :n] = Phi
    M[:n, n + d - 1] = Gamma            # the answer d steps old is applied
    M[n, :n] = -lam * c                 # the newest answer
    M[n + 1:, n:n + d - 1] = np.eye(d - 1)   # the older ones move down the line
    return M


def sampled_margin(p: ShimmyParams, lam: float, dt: float = STEP,
                   most: int = 2000) -> Optional[int]:
    """Return the most whole steps of delay the sampled loop survives (None: not even 0)."""
    model = _step_model(p, dt)   # the same step at every delay tried

    def stable(steps: int) -> bool:
        return bool(abs(_roots(model, lam, steps, dt, 1).z[0]) < 1)
    if not stable(0):
        return None
    lo, hi = 0, 1
    while hi <= most and stable(hi):
        lo, hi = hi, hi * 2
    hi = min(hi, most + 1)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if stable(mid):
            lo = mid
        else:
            hi = mid
    return lo


def batch_shimmy_growth(p: ShimmyParams, lam: Any, tau: Any, size: int,
                        dt: float = STEP) -> np.ndarray:
    """
    Return the shimmy mode's growth [1/s] of each run of a batch, its own delay each.

    The loop as the batch runs it: steps of ``dt``, the torque held over a step, the delay
    in whole steps (:func:`sampled_roots`, exact for the batch's linearised step; the
    continuous loop's root lies within half a step of delay of it). NaN for the string tyre.
    """
    lam = np.broadcast_to(np.asarray(lam, dtype=float), (size,))
    tau = np.broadcast_to(np.asarray(tau, dtype=float), (size,))
    columns = {n: np.broadcast_to(np.asarray(getattr(p, n), dtype=float), (size,))
               for n in NUMERIC}
    out = np.empty(size)
    seen: dict = {}
    for i in range(size):
        key = tuple(float(columns[n][i]) for n in NUMERIC) + (float(lam[i]), float(tau[i]))
        if key not in seen:
            one = p.with_(**{n: float(columns[n][i]) for n in NUMERIC})
            steps = whole_steps(float(tau[i]), dt)
            seen[key] = math.nan if p.tyre_model in STRING_TYRES else \
                sampled_roots(one, float(lam[i]), steps, dt, count=12).shimmy.real
        out[i] = seen[key]
    return out
