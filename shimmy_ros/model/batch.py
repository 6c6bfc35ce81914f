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
Many runs of the rig's closed loop at once: numpy over the batch, no Python loop per run.

The equations are the plant's (:func:`shimmy_ros.model.equations.dynamic_derivatives`), the
damper's law the controller's (:func:`shimmy_ros.model.control.damping_torque`, applied
from each step's state and held over the step, as the rig applies its answer), and the
integrator the plant's ETD2RK (:class:`shimmy_ros.model.integrator.Integrator`) with one set of
matrices per distinct parameter set in the batch. Each run is reduced to figures as it goes
(the amplitudes of its last two windows, its peaks): the memory does not grow with the
duration. A run whose fork angle passes MAX_DELTA or turns non-finite (the unbounded linear
tyre) is stopped there and counted as shimmy.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Optional

import numpy as np
from shimmy_ros.model.arrays import Real
from shimmy_ros.model.control import Damper
from shimmy_ros.model.domain import outside
from shimmy_ros.model.equations import (DELTA, DELTA_DOT, dynamic_derivatives, DYNAMIC_STATES,
                                        ETA1, longitudinal_speed, nonholonomic_solution,
                                        string_fork_derivatives, TRAVEL, Y_DOT, Y_FORCE, Y_POS)
from shimmy_ros.model.integrator import integration_matrix
from shimmy_ros.model.parameters import NUMERIC, ShimmyParams, STEP, STRING_TYRES
from shimmy_ros.model.string_tyre import Patch

#: a fork angle past this [rad] is a run out of the model's range (counted as shimmy)
MAX_DELTA = 1.2
#: a run ends in shimmy when the fork angle still swings by this much at the end [rad] and its
#: last window's swing is at least this share of the one before (not dying away: one that
#: lingers by an unstable orbit fades by a few percent a second)
SHIMMY_AMPLITUDE, SUSTAINED = 1e-3, 0.99
#: a last window's swing this much larger than the one before is growing (any amplitude)
GROWING = 1e-6
#: the windows [s] whose swings are compared: a run is judged by its last two
WINDOW = 1.0
#: a run shorter than its two windows cannot be judged [s]
MIN_DURATION = 2 * WINDOW


#: the string tyre's rows of eta1 and the travel in its dynamic state
ETA1_ROW, TRAVEL_ROW = DYNAMIC_STATES['stretched_string'].index(ETA1), \
    DYNAMIC_STATES['stretched_string'].index(TRAVEL)


def _sized(value, size: int) -> np.ndarray:
    return np.broadcast_to(np.asarray(value, dtype=float), (size,)).copy()


class BatchIntegrator:
    """
    The plant's ETD2RK step for a batch of runs, each with its own parameters.

    The string tyre's runs each have their patch of road points (:attr:`patch`, made at the
    first step from its states: the patch deflected as the leading edge is, all along).
    """

    def __init__(self, p: ShimmyParams, dt: float, size: int):
        self.p, self.dt, self.size = p, float(dt), size
        self.idx = DYNAMIC_STATES[p.tyre_model]
        n = self.n = len(self.idx)
        self.string = p.tyre_model in STRING_TYRES
        self.patch: Any = None   #: a Patch of the batch (the string tyre), from the first step
        #: the side force [N] at the start of the last step (the string tyre's: from its patch)
        self.last_Y: Optional[np.ndarray] = None
        A = np.broadcast_to(integration_matrix(p), (size, n, n)).reshape(size, n * n)
        unique, inverse = np.unique(A, axis=0, return_inverse=True)
        M1, G1, G2 = self._matrices(unique.reshape(-1, n, n))
        inverse = np.ravel(inverse)
        self.single = len(unique) == 1
        # one run's matrix each, laid out (i, j, run): einsum runs along the batch's own
        # axis, three times faster than over (run, i, j) (a third of a study's step)
        pick = (lambda M: M[0]) if self.single else \
            (lambda M: np.ascontiguousarray(M[inverse].transpose(1, 2, 0)))
        self.M1, self.G1, self.G2 = pick(M1), pick(G1), pick(G2)

    def _matrices(self, A: np.ndarray) -> tuple:
        """Return h phi1, G1 = h phi1 - h phi2 E, G2 = h phi2 of each A (as Integrator does)."""
        u, n = A.shape[0], self.n
        block = np.zeros((u, 3 * n, 3 * n))
        block[:, :n, :n] = self.dt * A
        block[:, :n, n:2 * n] = np.eye(n)
        block[:, n:2 * n, 2 * n:] = np.eye(n)
        # scipy here, not at the top: the report (and every rig's summary, every `shimmy
        # report`) imports this module through cycles and never integrates a batch
        from scipy.linalg import expm
        ex = expm(block)
        E, phi1, phi2 = ex[:, :n, :n], ex[:, :n, n:2 * n], ex[:, :n, 2 * n:]
        h = self.dt
        return h * phi1, h * phi1 - h * phi2 @ E, h * phi2

    def _apply(self, M: np.ndarray, v: np.ndarray) -> np.ndarray:
        return M @ v if self.single else np.einsum('ijb,jb->ib', M, v)

    def derivatives(self, X: np.ndarray, T: np.ndarray) -> np.ndarray:
        if self.string:   # its side force kept: the run's figures take it
            Y, Mz = self.patch.forces(X[TRAVEL_ROW], X[Y_POS], X[DELTA], X[ETA1_ROW], self.p)
            self.last_Y = Y
            d = string_fork_derivatives(X[:5], T, Y, Mz, self.p, np) + (self.p.v,)
        else:
            d = dynamic_derivatives(X, T, self.p, np)
        out = np.empty_like(X)
        for i, c in enumerate(d):
            out[i] = c
        return out

    def step(self, X: np.ndarray, T: np.ndarray) -> np.ndarray:
        """One step of dt from the dynamic states X (n, B), torques T (B,) held."""
        if self.string and self.patch is None:
            self.patch = Patch(self.p, X[TRAVEL_ROW], X[Y_POS], X[DELTA], (self.size,),
                               eta1=X[ETA1_ROW])
        fx = self.derivatives(X, T)
        Y = self.last_Y
        a = X + self._apply(self.M1, fx)
        fa = self.derivatives(a, T)
        self.last_Y = Y
        new = X + self._apply(self.G1, fx) + self._apply(self.G2, fa)
        if self.string:
            self.patch.lay(new[TRAVEL_ROW], new[Y_POS], new[DELTA], new[ETA1_ROW], self.p)
        return new


@dataclass
class BatchResult:
    amplitude_delta: np.ndarray      #: max |delta| over the last window [rad] (inf: ran away)
    amplitude_y: np.ndarray          #: max |y| over the last window [m]
    previous_delta: np.ndarray       #: max |delta| over the window before [rad]
    peak_torque: np.ndarray          #: max |T| over the run [N m]
    peak_tyre_force: np.ndarray      #: max |Y| over the run [N]
    ran_away: np.ndarray             #: passed MAX_DELTA or turned non-finite
    final: np.ndarray                #: dynamic states at the end (n, B)
    #: the least longitudinal speed of the contact point over the run [m/s]
    #: (:mod:`shimmy_ros.model.domain`: at or below 0 the run left the model's domain)
    least_v_long: Optional[np.ndarray] = None
    #: when each run first left the domain [s] (NaN: it never did)
    domain_exit_s: Optional[np.ndarray] = None
    last: Optional[np.ndarray] = None   #: (steps, n, B) over the last window, if kept
    dt: float = 0.0
    #: runs whose state turned non-finite (NaN or inf; among ran_away): a failed run, never
    #: "outside the domain"
    nonfinite: Optional[np.ndarray] = None

    @property
    def left_domain(self) -> np.ndarray:
        """Say which runs left the model's domain: the contact point stood or went back."""
        if self.domain_exit_s is None:
            return np.zeros(len(self.amplitude_delta), dtype=bool)
        return np.isfinite(self.domain_exit_s)

    @property
    def shimmy(self) -> np.ndarray:
        """
        Each run ends on a sustained oscillation (or ran away), not at the straight run.

        A swing still growing at the end counts however small it is: it is leaving the
        straight run (a small kick where the straight run is unstable takes longer than a
        run to grow past SHIMMY_AMPLITUDE).
        """
        amp, prev = self.amplitude_delta, self.previous_delta
        sustained = (amp > SHIMMY_AMPLITUDE) & (amp >= SUSTAINED * prev)
        growing = (amp > 0) & (amp > (1.0 + GROWING) * prev)
        return self.ran_away | sustained | growing


def ends_in_shimmy(simulated: np.ndarray, linear_growth: np.ndarray) -> np.ndarray:
    """
    Return which runs end in shimmy: as simulated, and every run whose straight run is unstable.

    No run ends at a linearly unstable straight run, however its last seconds look (a
    kick's decaying modes still outweighing the growing one, a large swing still settling
    onto its orbit by more than SUSTAINED a second); where it is stable the simulation
    (``BatchResult.shimmy``) alone decides.
    """
    return np.asarray(simulated, dtype=bool) | (np.asarray(linear_growth) > 0)


def initial_states(p: ShimmyParams, size: int, delta0: Real = 0.0, delta_dot0: Real = 0.0,
                   y0: Real = 0.0, y_dot0: Real = 0.0, Y0: Real = 0.0) -> np.ndarray:
    """
    Return the dynamic states (n, B) of runs that start at (y0, y_dot0, delta0, delta_dot0, Y0).

    Any full state (:mod:`shimmy_ros.model.start`); the no-slip tyre's y_dot and Y follow from
    its constraint, and the string tyre's patch starts undeformed (its Y0 is not a state).
    """
    idx = DYNAMIC_STATES[p.tyre_model]
    # every full state (the no-slip tyre has 4 dynamic ones); the string's eta1, travel at 0
    full = np.zeros((max(max(idx), Y_FORCE) + 1, size))
    full[Y_POS], full[DELTA], full[DELTA_DOT] = _sized(y0, size), _sized(delta0, size), \
        _sized(delta_dot0, size)
    full[Y_DOT], full[Y_FORCE] = _sized(y_dot0, size), _sized(Y0, size)
    if p.tyre_model in STRING_TYRES:
        full[Y_FORCE] = 0.0
    if len(idx) < 5:   # no side slip: y_dot and Y follow from the constraint
        y_dot, _, _, Y = nonholonomic_solution(full[Y_POS], full[DELTA], full[DELTA_DOT],
                                               np.zeros(size), p, np)
        full[Y_DOT], full[Y_FORCE] = y_dot, Y
    return full[list(idx)]


def run(p: ShimmyParams, damper: Damper, x0: np.ndarray, duration: float,
        dt: float = STEP, window: float = WINDOW, keep_last: bool = False,
        seed: int = 0) -> BatchResult:
    """
    Simulate every run of the batch for ``duration`` [s]: the plant's equations, the damper's law.

    The damper's loop delay, its jitter and lost answers as the plant applies them
    (:class:`_TorqueLine`; ``seed`` draws the faults).

    ``p``'s numeric fields and the damper's are scalars or arrays (B,); ``x0`` the dynamic
    states (n, B). The amplitudes are those of the last ``window`` seconds and the
    one before.
    """
    size = x0.shape[1]
    integ = BatchIntegrator(p, dt, size)
    i_delta, i_rate = integ.idx.index(DELTA), integ.idx.index(DELTA_DOT)
    i_y = integ.idx.index(Y_POS)
    torque = Damper(_sized(damper.lam, size), _sized(damper.torque_limit, size)).torque
    line = _TorqueLine(damper.delay_steps(dt), size, damper.jitter_steps(dt), damper.loss, seed)
    steps = int(round(duration / dt))
    w = max(1, min(steps // 2, int(round(window / dt))))
    X = np.array(x0, dtype=float)
    domain = _DomainWatch(p, integ.idx, size)
    domain.watch(X, 0.0)
    amp, amp_y, prev = np.zeros(size), np.zeros(size), np.zeros(size)
    peak_T, peak_Y = np.zeros(size), np.zeros(size)
    away = np.zeros(size, dtype=bool)
    nonfinite = np.zeros(size, dtype=bool)
    last = np.empty((w, integ.n, size)) if keep_last else None
    with np.errstate(all='ignore'):
        for k in range(steps):
            T = line.push(torque(X[i_rate]))
            X = integ.step(X, T)
            domain.watch(X, (k + 1) * dt)
            ad = np.abs(X[i_delta])
            peak_T = np.maximum(peak_T, np.abs(T))
            if integ.last_Y is not None:
                peak_Y = np.maximum(peak_Y, np.abs(integ.last_Y))
            elif len(integ.idx) == 5:
                peak_Y = np.maximum(peak_Y, np.abs(X[integ.idx.index(Y_FORCE)]))
            if k >= steps - 2 * w:
                if k >= steps - w:
                    amp = np.maximum(amp, ad)
                    amp_y = np.maximum(amp_y, np.abs(X[i_y]))
                    if last is not None:
                        last[k - (steps - w)] = X
                else:
                    prev = np.maximum(prev, ad)
            if k % 64 == 0 or k == steps - 1:
                bad = ~(ad <= MAX_DELTA)   # also NaN
                if bad.any():
                    nonfinite |= bad & ~np.all(np.isfinite(X), axis=0)
                    away |= bad
                    X[:, bad] = 0.0   # stopped: out of the model's range
    amp[away] = np.inf
    return BatchResult(amplitude_delta=amp, amplitude_y=amp_y, previous_delta=prev,
                       peak_torque=peak_T, peak_tyre_force=peak_Y, ran_away=away, final=X,
                       last=last, dt=dt, least_v_long=domain.least,
                       domain_exit_s=domain.first, nonfinite=nonfinite)


class _TorqueLine:
    """
    The loop's delay of a batch: each run's answers held its own number of steps (numpy).

    As :class:`shimmy_ros.model.control.DelayLine` for each column: what comes out at step k
    is what went in at step k - d (0 N m before the loop had answered that often); with
    ``jitter`` steps each read moves up to that many either way, and ``loss`` drops that
    share of the answers (the last one held), drawn from ``seed``.
    """

    def __init__(self, steps: np.ndarray, size: int, jitter: Any = 0, loss: Any = 0.0,
                 seed: int = 0):
        self.d = np.broadcast_to(np.asarray(steps, dtype=int), (size,))
        self.j = np.broadcast_to(np.asarray(jitter, dtype=int), (size,))
        self.loss = np.broadcast_to(np.asarray(loss, dtype=float), (size,))
        self.faults = bool(np.any(self.j > 0) or np.any(self.loss > 0))
        self.n = int(np.max(self.d + self.j)) + 1 if size else 1
        self.ring = np.zeros((self.n, size))
        self.k = 0
        self.cols = np.arange(size)
        self.rng = np.random.default_rng(seed)

    def push(self, T: np.ndarray) -> np.ndarray:
        if self.n == 1 and not self.faults:
            return T
        if self.faults:
            return self._faulty(T)
        self.ring[self.k % self.n] = T
        out = self.ring[(self.k - self.d) % self.n, self.cols]
        self.k += 1
        return out

    def _faulty(self, T: np.ndarray) -> np.ndarray:
        k, n = self.k, self.n
        if k:
            lost = self.rng.random(len(T)) < self.loss
            T = np.where(lost, self.ring[(k - 1) % n], T)
        self.ring[k % n] = T
        depth = np.maximum(0, self.d + self.rng.integers(-self.j, self.j + 1))
        out = np.where(depth <= k, self.ring[(k - depth) % n, self.cols], 0.0)
        self.k += 1
        return out


class _DomainWatch:
    """The least v_long of each run of a batch, and when it first left the domain."""

    def __init__(self, p: ShimmyParams, idx: tuple, size: int):
        self.p, self.idx = p, idx
        self.least = np.full(size, np.inf)
        self.first = np.full(size, np.nan)
        self.i_delta = idx.index(DELTA)
        self.i_y_dot = idx.index(Y_DOT) if Y_DOT in idx else None
        self.i_rate = idx.index(DELTA_DOT)

    def watch(self, X: np.ndarray, t: float) -> None:
        delta = X[self.i_delta]
        if self.i_y_dot is not None:
            y_dot = X[self.i_y_dot]
        else:   # no side slip: y_dot from the constraint v_lat = 0 (eq. 29)
            y_dot = (self.p.v * np.sin(delta) + self.p.e * X[self.i_rate]) / np.cos(delta)
        v_long = longitudinal_speed(y_dot, delta, self.p, np)
        self.least = np.fmin(self.least, v_long)
        new = outside(v_long) & np.isnan(self.first)
        if new.any():
            self.first[new] = t


def params_batch(p: ShimmyParams, values: dict, size: int) -> ShimmyParams:
    """Return p with some numeric fields given per run ({name: array (B,)}); the rest shared."""
    unknown = set(values) - set(NUMERIC)
    if unknown:
        raise ValueError(f'not numeric model parameters: {", ".join(sorted(unknown))}')
    return p.with_(**{k: _sized(v, size) for k, v in values.items()})


def seconds_per_run_step(size: int) -> float:
    """Rough cost estimate [s] of one step of a batch of ``size`` runs (for messages)."""
    return 2e-5 + 3e-8 * size * math.log(size + 2)
