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
The rightmost roots of the string tyre's characteristic equation (numpy).

:func:`linearise` is a pseudospectral model of the delay equations
(:mod:`shimmy_ros.linear.string_delay`): the history of ``p`` on ``n`` Chebyshev nodes over
``[0, tau]`` (Breda-Maset-Vermiglio), a matrix whose rightmost eigenvalues converge
spectrally to the rightmost roots. :func:`eigenvalues` takes those it resolves and refines
each by Newton's method on the exact determinant; only those that settle are listed.
:mod:`shimmy_ros.linear.string_check` says how we know none is missed.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from shimmy_ros.linear.state_space import LinearModel
from shimmy_ros.linear.string_delay import (broadcast_system, characteristic_matrix, delay_system,
                                            DelaySystem, take_system, U_NAMES, U_STATES)
from shimmy_ros.model.arrays import Real
from shimmy_ros.model.equations import DELTA_DOT
from shimmy_ros.model.parameters import NUMERIC, ShimmyParams


#: the rightmost roots given (conjugate pairs counted twice), and the pseudospectral model's
#: eigenvalues each is chosen from (the model's fastest ones are artefacts of its nodes: Newton
#: does not settle from them, and they are dropped)
ROOTS, CANDIDATES = 10, 16


#: a root settled when the exact M(s) is this near singular (smallest / largest singular value)
SETTLED = 1e-12


#: the fewest and most Chebyshev nodes of the delay's history (a multiple of NODES_STEP)
NODES_MIN, NODES_MAX, NODES_STEP = 16, 160, 8


#: the motion [rad/s] the history's nodes resolve well enough to start Newton's method from
#: (the fork's modes lie below; Newton makes the roots exact)
OMEGA_RESOLVED = 40.0


NEWTON_STEPS = 12


#: the pseudospectral model resolves its eigenvalues with |s| tau below this many per node;
#: beyond, its artefacts sit (at |s| tau of 1.7-2 per node), and Newton does not start there
RESOLVED_PER_NODE = 1.0


#: where the brush tyre's held eta1 puts its (decoupled) eigenvalue of the model [1/s]
HELD_POLE = 1e12


#: |Im s| above which a root is one of a conjugate pair [rad/s]
PAIR_IM = 1e-6


def chebyshev(n: int) -> tuple:
    """Nodes x_j = cos(j pi / n), the differentiation matrix and Clenshaw-Curtis weights."""
    j = np.arange(n + 1)
    x = np.cos(np.pi * j / n)
    c = np.where((j == 0) | (j == n), 2.0, 1.0) * (-1.0) ** j
    X = x[:, None] - x[None, :]
    D = np.outer(c, 1 / c) / (X + np.eye(n + 1))
    D -= np.diag(D.sum(axis=1))
    # Clenshaw-Curtis weights (Trefethen, Spectral Methods in MATLAB, clencurt)
    theta = np.pi * j / n
    w = np.zeros(n + 1)
    inner = np.arange(1, n)
    vv = np.ones(n - 1)
    if n % 2 == 0:
        w[0] = w[n] = 1.0 / (n * n - 1)
        for k in range(1, n // 2):
            vv -= 2 * np.cos(2 * k * theta[inner]) / (4 * k * k - 1)
        vv -= np.cos(n * theta[inner]) / (n * n - 1)
    else:
        w[0] = w[n] = 1.0 / (n * n)
        for k in range(1, (n - 1) // 2 + 1):
            vv -= 2 * np.cos(2 * k * theta[inner]) / (4 * k * k - 1)
    w[inner] = 2 * vv / n
    return x, D, w


def nodes_for(tau: Any) -> Any:
    """Chebyshev nodes enough for the history of a delay ``tau`` [s] (each of a batch)."""
    want = np.ceil((12 + OMEGA_RESOLVED * np.asarray(tau, dtype=float)) / NODES_STEP)
    return np.clip(want * NODES_STEP, NODES_MIN, NODES_MAX).astype(int)


def linearise(p: ShimmyParams, nodes: int | None = None,
              sys: DelaySystem | None = None) -> LinearModel:
    """
    Return the pseudospectral model: state (u, p at the nodes theta_1..theta_n), size 5 + n.

    The history q(theta) = p(t - theta) is carried by transport, dq/dt = -dq/dtheta, on the
    Chebyshev nodes of [0, tau]; q(0) is the touchdown's lateral c_p . u; the integrals are
    Clenshaw-Curtis sums. ``sys``: :func:`delay_system` of ``p``, when the caller has it.
    """
    sys = sys if sys is not None else delay_system(p)
    n = nodes or int(np.max(nodes_for(sys.tau)))
    x, D, w = chebyshev(n)
    tau = sys.tau[..., None]
    theta = tau * (1 - x) / 2                  # (..., n+1): theta_0 = 0 .. theta_n = tau
    Dt = -(2 / tau[..., None]) * D             # d/dtheta on the nodes
    wt = tau * w / 2
    v, a = sys.v[..., None], sys.a[..., None]
    shape = sys.v.shape
    size = 5 + n
    M = np.zeros(shape + (size, size))
    # rows over the full state z = (u, q_1..q_n): q_0 = cp . u
    def over_z(q_coeffs, u_coeffs):           # noqa: E306 - a row on z from q_0..q_n and u
        row = np.zeros(shape + (size,))
        row[..., :5] = u_coeffs + q_coeffs[..., :1] * sys.cp
        row[..., 5:] = q_coeffs[..., 1:]
        return row
    zero_q = np.zeros(shape + (n + 1,))
    last = np.zeros(n + 1)
    last[n] = 1.0
    I0 = over_z(v * wt, sys.pose0)
    I1 = over_z(v * wt * (a - v * theta), sys.pose1)
    e1 = np.zeros(5)
    e1[4] = 1.0
    eta1 = over_z(zero_q, np.broadcast_to(e1, shape + (5,)))
    eta2 = over_z(zero_q + last, sys.rear)
    R = np.stack([I0, I1, eta1, eta2], -2)              # (..., 4, size)
    rY = np.einsum('...i,...ij->...j', sys.kY, R)
    rM = np.einsum('...i,...ij->...j', sys.kM, R)
    M[..., :5, :5] = sys.A
    M[..., :5, :] += sys.bY[..., :, None] * rY[..., None, :] + sys.bM[..., :, None] * \
        rM[..., None, :]
    # transport: dq_j/dt = -sum_k Dt_jk q_k, j >= 1 (q_0 through u)
    M[..., 5:, 5:] = -Dt[..., 1:, 1:]
    M[..., 5:, :5] = -Dt[..., 1:, :1] * sys.cp[..., None, :]
    # the brush tyre's eta1, held at 0: its eigenvalue sent past every one the nodes resolve
    M[..., 4, 4] = np.where(sys.held, -HELD_POLE, M[..., 4, 4])
    Bz = np.zeros(shape + (size,))
    Bz[..., :5] = sys.B
    c = np.zeros(size)
    c[U_STATES.index(DELTA_DOT)] = 1.0
    names = U_NAMES + tuple(f'p(t-theta_{j})' for j in range(1, n + 1))
    return LinearModel(A=M, B=Bz, c=c, state_names=names)


def refine(roots: np.ndarray, sys: DelaySystem, gain: Any = 0.0) -> np.ndarray:
    """
    Newton's method on det M(s) (the step 1 / trace(M^-1 M')) from each of ``roots`` (..., K).

    A root that does not settle keeps its start (the pseudospectral value). ``sys`` holds
    the batch's systems (shape ``roots.shape[:-1]``); a candidate stops once its step is
    below 1e-13 of it, and a set whose candidates all stopped is not computed again.
    """
    s = np.array(roots, dtype=complex)
    shape = s.shape[:-1]
    gain = np.broadcast_to(np.asarray(gain, dtype=float), shape)
    done = ~np.isfinite(s)
    with np.errstate(all='ignore'):
        for _ in range(NEWTON_STEPS):
            rows = ~np.all(done, axis=-1)
            if not np.any(rows):
                break
            if shape:
                sub_sys, sub_gain, sub, sub_done = (take_system(sys, shape, rows), gain[rows],
                                                    s[rows], done[rows])
            else:
                sub_sys, sub_gain, sub, sub_done = sys, gain, s, done
            # M' by a forward difference: Newton needs its direction, not its last digits
            h = 1e-7 * (1.0 + np.abs(sub))
            M = characteristic_matrix(sub, sub_sys, sub_gain)
            dM = (characteristic_matrix(sub + h, sub_sys, sub_gain) - M) / h[..., None, None]
            tr = _newton_trace(M, dM)
            step = np.where(np.isfinite(tr) & (tr != 0), 1.0 / tr, 0.0)
            step = np.where((np.abs(step) < 0.1 * (1.0 + np.abs(sub))) & ~sub_done, step, 0.0)
            new = sub - step
            stopped = sub_done | (np.abs(step) <= 1e-13 * (1.0 + np.abs(new)))
            if shape:
                s[rows], done[rows] = new, stopped
            else:
                s, done = new, stopped
    return np.where(np.isfinite(s), s, roots)


def _newton_trace(M: np.ndarray, dM: np.ndarray) -> np.ndarray:
    """
    trace(M^-1 M') of each matrix of a batch (..., n, n); inf where M is singular.

    A matrix exactly singular sits at a root already (Newton's step 1 / trace is 0 there); it
    must not end the steps of the rest of the batch, so a batch that numpy cannot solve at
    once is solved one matrix at a time.
    """
    try:
        return np.trace(np.linalg.solve(M, dM), axis1=-2, axis2=-1)
    except np.linalg.LinAlgError:
        pass
    # LAPACK refuses a batch with an exactly zero pivot: its determinant is exactly 0
    ok = np.isfinite(M).all(axis=(-2, -1)) & (np.linalg.det(M) != 0)
    tr = np.full(M.shape[:-2], np.inf, dtype=complex)
    tr[ok] = np.trace(np.linalg.solve(M[ok], dM[ok]), axis1=-2, axis2=-1)
    return tr


def _rightmost(ev: np.ndarray, count: int) -> np.ndarray:
    order = np.argsort(-ev.real - 1e-9 * ev.imag, axis=-1)
    return np.take_along_axis(ev, order, -1)[..., :count]


def eigenvalues(p: ShimmyParams, lam: Real = 0.0, nodes: int | None = None,
                count: int = ROOTS) -> np.ndarray:
    """
    Return the ``count`` rightmost roots [1/s] of the characteristic equation.

    The loop is closed by T = -lam delta_dot. Every root given settled on the exact
    equation (:data:`SETTLED`); a conjugate pair is given whole or not at all. Where fewer
    settled, the rest of the row is NaN (a batch keeps its shape): nothing that is no root is
    listed. Sorted by descending real part (+Im first of a pair), batch shape (..., count).

    ``nodes``: the pseudospectral model's size; by default :func:`nodes_for` the delay.
    """
    return solve(p, lam, nodes, count)[0]


def solve(p: ShimmyParams, lam: Real = 0.0, nodes: int | None = None,
          count: int = ROOTS) -> tuple:
    """:func:`eigenvalues` and the nodes each parameter set took: (roots, nodes)."""
    sys = delay_system(p)
    lam_arr = np.asarray(lam, dtype=float)
    shape = np.broadcast_shapes(sys.v.shape, lam_arr.shape)
    sys = broadcast_system(sys, shape)
    gain = np.broadcast_to(lam_arr, shape)
    sizes = np.array(np.broadcast_to(nodes_for(sys.tau) if nodes is None else nodes, shape))
    roots = np.full(shape + (count,), np.nan, dtype=complex)
    todo = np.ones(shape, dtype=bool)
    for _ in range(2 if nodes is None else 1):
        finer = np.zeros(shape, dtype=bool)
        for n in np.unique(sizes[todo]):   # each size of model once
            pick = todo & (sizes == n)
            roots[pick], finer[pick] = _roots_of(p, shape, pick, sys, gain, int(n), count)
        # a list cut short by eigenvalues its nodes do not resolve: twice the nodes, once
        todo = finer & (sizes < NODES_MAX)
        if not np.any(todo):
            break
        sizes = np.where(todo, np.minimum(2 * sizes, NODES_MAX), sizes)
    return roots, sizes


def _roots_of(p: ShimmyParams, shape: tuple, pick: np.ndarray, sys: DelaySystem,
              gain: np.ndarray, n: int, count: int) -> tuple:
    """
    Settle the roots of the model of ``n`` nodes, for the sets where ``pick`` holds.

    Returns (roots, finer): ``finer`` where a set's list is short with an eigenvalue its nodes
    do not resolve right of its last root (more nodes would find more).
    """
    sub = _take(p, shape, pick)
    sub_sys = take_system(sys, shape, pick)
    sub_gain = gain[pick] if shape else gain
    lin = linearise(sub, n, sub_sys)
    ev = np.linalg.eigvals(lin.closed_loop(sub_gain))
    # the model's eigenvalues beyond what its nodes resolve are its artefacts: not a start
    resolved = np.abs(ev) * sub_sys.tau[..., None] <= RESOLVED_PER_NODE * n
    start = _rightmost(np.where(resolved & np.isfinite(ev), ev, np.nan), CANDIDATES)
    roots = _settled(refine(start, sub_sys, sub_gain), sub_sys, sub_gain, count)
    # short of count, with an unresolved eigenvalue right of its last root: more nodes
    last = np.min(np.where(np.isfinite(roots), roots.real, np.inf), axis=-1)
    unresolved = np.any(~resolved & (ev.real > np.where(np.isfinite(last), last, -np.inf)[
        ..., None]), axis=-1)
    short = np.sum(np.isfinite(roots), axis=-1) < count - 1
    return roots, short & unresolved


def _settled(roots: np.ndarray, sys: DelaySystem, gain: Any, count: int) -> np.ndarray:
    """
    Keep the roots that settled, rightmost first, no repeats, ``count`` of them (NaN after).

    A root whose conjugate would fall past ``count`` is dropped with it.
    """
    finite = np.isfinite(roots)
    safe = np.where(finite, roots, 0.0)
    with np.errstate(all='ignore'):
        sv = np.linalg.svd(characteristic_matrix(safe, sys, gain), compute_uv=False)
        settled = finite & (sv[..., -1] <= SETTLED * sv[..., 0])
    gap = np.abs(safe[..., :, None] - safe[..., None, :])
    near = gap <= 1e-7 * (1 + np.abs(safe[..., :, None]))
    earlier = np.tril(np.ones(roots.shape[-1:] * 2, dtype=bool), -1)
    repeat = np.any(near & earlier & settled[..., None, :], axis=-1)
    good = settled & ~repeat
    key = np.where(good, -safe.real - 1e-9 * safe.imag, np.inf)
    order = np.argsort(key, axis=-1, kind='stable')
    out = np.where(np.take_along_axis(good, order, -1), np.take_along_axis(safe, order, -1),
                   np.nan)
    width = roots.shape[-1]
    if width < count:
        out = np.concatenate([out, np.full(out.shape[:-1] + (count - width,), np.nan)], -1)
    out = out[..., :count].copy()
    # a pair split at the end: its +Im half is last, its conjugate was not kept
    last = out[..., -1]
    split = (last.imag > PAIR_IM) & np.isfinite(last)
    if count > 0:
        out[..., -1] = np.where(split, np.nan, last)
    return out


def _take(p: ShimmyParams, shape: tuple, pick: np.ndarray) -> ShimmyParams:
    """Return the parameter sets of a batch where ``pick`` holds (one run: itself)."""
    if not shape:
        return p
    return p.with_(**{n: np.broadcast_to(np.asarray(getattr(p, n), dtype=float), shape)[pick]
                      for n in NUMERIC})
