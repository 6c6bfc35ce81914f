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
#: the most whole steps of delay a margin tries, each in turn
MOST_STEPS = 300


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
    with np.errstate(divide='ignore', invalid='ignore'):   # z = 0: s = -infinity
        s = np.where(z == 0, complex(-math.inf, 0.0), np.log(z.astype(complex)) / dt)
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
                   most: int = MOST_STEPS) -> Optional[int]:
    """
    Return the most whole steps of delay the sampled loop survives (None: not even 0).

    Every number of steps from 0 is tried in turn, up to the first unstable (at most
    ``most``): a loop can be stable again at longer delays, so no step may be skipped.
    """
    model = _step_model(p, dt)   # the same step at every delay tried
    for steps in range(most + 1):
        if not abs(_roots(model, lam, steps, dt, 1).z[0]) < 1:
            return steps - 1 if steps else None
    return most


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


def paired(exact: Any, sampled: Any) -> list:
    """
    Pair two lists of roots, each with its nearest in the other: [(exact, sampled)].

    Greedy on the distance (the closest pair first); a root with no partner within a
    quarter of its modulus (and 5 1/s) is paired with None. In the exact list's order, the
    sampled roots left unpaired after them.
    """
    exact, sampled = list(exact), list(sampled)
    pairs = sorted(((abs(x - y), i, j) for i, x in enumerate(exact)
                    for j, y in enumerate(sampled)), key=lambda t: t[0])
    mate: dict = {}
    taken: set = set()
    for dist, i, j in pairs:
        if i in mate or j in taken or dist > max(5.0, 0.25 * abs(exact[i])):
            continue
        mate[i] = j
        taken.add(j)
    out = [(x, sampled[mate[i]] if i in mate else None) for i, x in enumerate(exact)]
    return out + [(None, y) for j, y in enumerate(sampled) if j not in taken]


@dataclass
class SampledMargin:
    """The most whole steps of delay the rig's sampled loop survives, or why it survives none."""

    lam: float               #: [N m s/rad]
    dt: float                #: [s]
    most_steps: Optional[int]   #: None: unstable with no delay at all
    at_zero: complex         #: the sampled loop's rightmost root with no delay [1/s]
    every_delay: bool = False   #: stable with no delay and |lambda G(z)| < 1 on |z| = 1

    def text(self) -> str:
        head = f'the rig as it runs (steps of {1e3 * self.dt:g} ms, the torque held over a step)'
        if self.every_delay:
            return (f'{head}: stable with any whole number of steps of delay (stable with '
                    'none, and its loop gain stays below 1 on the unit circle)')
        if self.most_steps is None:
            z = self.at_zero
            return (f'{head}: UNSTABLE with no delay at lambda {self.lam:g}: its rightmost root '
                    f'is {z.real:+.4g} {z.imag:+.4g}i 1/s (the step and its hold alone '
                    'destabilise a gain this high; the continuous margin does not hold for '
                    'the rig)')
        most = 'at least ' if self.most_steps >= MOST_STEPS else ''
        return (f'{head}: stable up to {most}{self.most_steps} whole steps of delay '
                f'({1e3 * self.most_steps * self.dt:g} ms{", the most tried" if most else ""})')

    def as_dict(self) -> dict:
        z = self.at_zero
        return {'dt': self.dt, 'most_steps': self.most_steps, 'every_delay': self.every_delay,
                'rightmost_at_zero_delay': {'re': z.real, 'im': z.imag},
                **({'most_steps_reason': 'the sampled loop is unstable with no delay'}
                   if self.most_steps is None and not self.every_delay else {}),
                **({'most_steps_reason': 'stable with every delay'} if self.every_delay
                   else {})}


def sampled_stability(p: ShimmyParams, lam: float, dt: float = STEP) -> SampledMargin:
    """Return the sampled loop's margin in whole steps, with its rightmost root at no delay."""
    model = _step_model(p, dt)
    z = _roots(model, lam, 0, dt, 1).s[0]
    if z.real < 0 and below_one(model, lam, dt):
        return SampledMargin(lam=float(lam), dt=float(dt), most_steps=None, at_zero=complex(z),
                             every_delay=True)
    return SampledMargin(lam=float(lam), dt=float(dt), most_steps=sampled_margin(p, lam, dt),
                         at_zero=complex(z))


def below_one(model: StepModel, lam: float, dt: float, samples: int = 20001) -> bool:
    """
    Say whether the sampled loop gain ``|lambda c (z I - Phi)^-1 Gamma|`` is below 1 on |z| = 1.

    Then no whole number of steps of delay (``z^-d``, of modulus 1 there) can put a root on
    the unit circle: a loop stable with no delay is stable with every delay (small gain).
    The grid holds the angle of each pole of ``Phi`` and a fine band about it, where a
    lightly damped pole's peak lies (far narrower than the grid's spacing near the
    stability limit of the open loop).
    """
    poles = np.linalg.eigvals(model.Phi)
    width = np.maximum(np.abs(1.0 - np.abs(poles)), 1e-12)
    band = np.concatenate([np.linspace(-1.0, 1.0, 201) * 50 * h + math.atan2(abs(z.imag), z.real)
                           for z, h in zip(poles, width)])
    w = np.concatenate([np.linspace(0.0, math.pi, samples), np.clip(band, 0.0, math.pi)])
    z = np.exp(1j * w)
    samples, n = len(w), len(model.c)
    M = z[:, None, None] * np.eye(n) - model.Phi[None, :, :]
    g = np.linalg.solve(M, np.broadcast_to(model.Gamma, (samples, n))[..., None])[..., 0]
    return bool(np.max(np.abs(lam * (g @ model.c))) < 1.0)
