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
The string tyre's straight run, exactly: a linear system with a distributed delay (numpy).

About the straight run the patch's memory is the lateral road position ``p`` of the points
laid over the last ``tau = 2 a / v`` seconds: the point laid ``theta`` ago sits at ``xi = a -
v theta``. With ``u = (y, y_dot, delta, delta_dot, eta1)``::

    u' = A_u u + b_Y Y + b_M M_z + B T,       p = c_p . u  (the touchdown point's lateral)
    Y, M_z from (I0, I1, eta1, eta2):  I0 = v int_0^tau p(t - theta) dtheta + (pose terms)
                                       I1 = v int_0^tau (a - v theta) p(t - theta) dtheta + ...
                                       eta2 = p(t - tau) + ...

Every coefficient is the numerical Jacobian of the plant's own functions
(:func:`~shimmy_ros.physics.model.string_fork_derivatives`, :func:`.string_tyre.patch_forces`,
:func:`.string_tyre.touchdown`, :func:`.string_tyre.wheel_frame`) at the straight run; the
equations are not typed a second time. Two views of the same system:

* :func:`characteristic_matrix`: exact, in the Laplace domain (the integrals in closed form
  in ``exp(-s tau)``): its determinant's zeros are the roots, infinitely many;
* :func:`linearise`: a pseudospectral model (the history of ``p`` on ``n`` Chebyshev nodes
  over ``[0, tau]``, Breda-Maset-Vermiglio), a matrix whose rightmost eigenvalues converge
  spectrally to the rightmost roots.

:func:`eigenvalues` takes the pseudospectral model's rightmost eigenvalues and refines each by
Newton's method on the exact determinant; :func:`convergence` compares them with those of a
model twice as fine (a root the coarse one missed shows there as a mismatch).
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any

import numpy as np
from shimmy_ros.physics.arrays import Real
from shimmy_ros.physics.model import (DELTA, DELTA_DOT, ETA1, jacobian, LinearModel, STATE_SCALE,
                                      string_fork_derivatives, Y_DOT, Y_POS)
from shimmy_ros.physics.parameters import NUMERIC, ShimmyParams
from shimmy_ros.physics.root_count import count_zeros, CountFailed, strip_bound
from shimmy_ros.physics.string_tyre import patch_forces, touchdown, wheel_frame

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
#: |Im s| above which a root is one of a conjugate pair [rad/s]
PAIR_IM = 1e-6
#: two models' roots agree when |difference| / (1 + |s|) is below this
AGREE = 1e-8
#: the boxes the argument principle tries, each one root's real part further right
COUNT_TRIES = 4
U_STATES = (Y_POS, Y_DOT, DELTA, DELTA_DOT, ETA1)
U_NAMES = ('y', 'y_dot', 'delta', 'delta_dot', 'eta1')


def _shape(p: ShimmyParams) -> tuple:
    return np.broadcast_shapes(*(np.shape(getattr(p, n)) for n in NUMERIC))


@dataclass
class DelaySystem:
    """
    The straight run's linear delay system, its coefficients batched (..., ).

    ``A`` (..., 5, 5), ``B``, ``bY``, ``bM`` (..., 5): the fork and the leading edge;
    ``rY``, ``rM`` (..., 4, 5): how Y and M_z take (I0, I1, eta1, eta2) (rows are
    d/d(I0, I1, eta1, eta2), so ``force = k . (I0, I1, eta1, eta2)``); ``cp`` (..., 5) the
    touchdown's lateral; ``pose0``, ``pose1`` (..., 5): the pose terms of I0 and I1,
    ``rear`` (..., 5) of eta2; ``kY``, ``kM`` (..., 4).
    """

    A: np.ndarray
    B: np.ndarray
    bY: np.ndarray
    bM: np.ndarray
    kY: np.ndarray
    kM: np.ndarray
    cp: np.ndarray
    pose0: np.ndarray
    pose1: np.ndarray
    rear: np.ndarray
    v: np.ndarray
    a: np.ndarray
    tau: np.ndarray


def delay_system(p: ShimmyParams) -> DelaySystem:
    """Build the linear delay system about the straight run from the plant's own functions."""
    shape = _shape(p)
    # the fork and the leading edge: d/d(u, Y, M_z) and d/dT of string_fork_derivatives
    scales = [STATE_SCALE[i] for i in U_STATES] + [1e2, 1e1]
    J, B = jacobian(lambda x, T: string_fork_derivatives(x[:5], T, x[5], x[6], p, np),
                    [0.0] * 7, 0.0, scales)
    J = np.broadcast_to(J, shape + (5, 7))
    B = np.broadcast_to(B, shape + (5,))
    A, bY, bM = J[..., :5], J[..., 5], J[..., 6]
    # the force law is linear in (I0, I1, eta1, eta2): its coefficients exactly
    unit = [patch_forces(*np.eye(4)[i], p=p) for i in range(4)]   # type: ignore[misc]
    kY = np.stack([np.broadcast_to(f[0], shape) for f in unit], -1)
    kM = np.stack([np.broadcast_to(f[1], shape) for f in unit], -1)
    a = np.broadcast_to(np.asarray(p.tyre_contact_half_length, dtype=float), shape)
    v = np.broadcast_to(np.asarray(p.v, dtype=float), shape)
    cp, pose0, pose1, rear = _kinematics(p, shape, a)
    return DelaySystem(A=A, B=B, bY=bY, bM=bM, kY=kY, kM=kM, cp=cp, pose0=pose0,
                       pose1=pose1, rear=rear, v=v, a=a, tau=2 * a / v)


def _kinematics(p: ShimmyParams, shape: tuple, a: np.ndarray) -> tuple:
    """
    Linearise the patch's geometry: the touchdown's lateral and the deflection's pose terms.

    Derivatives (central differences) of :func:`touchdown` and :func:`wheel_frame` at the
    straight run in (y, delta, eta1); the deflection of a road point at ``xi`` takes the pose
    as ``g_y y + g_delta(xi) delta`` (g_delta linear in xi: a rigid turn).
    """
    h = 1e-7

    def d(fun, i):
        z = [0.0, 0.0, 0.0]
        zp, zm = list(z), list(z)
        zp[i], zm[i] = h, -h
        return np.broadcast_to((fun(*zp) - fun(*zm)) / (2 * h), shape)

    def lateral(y, delta, eta1):
        return touchdown(0.0, y, delta, eta1, p)[1]

    def eta_at(xi):
        X = -p.e + xi   # the road point at xi behind the straight run's contact centre
        return lambda y, delta, eta1: wheel_frame(X, 0.0, 0.0, y, delta, p)[1]

    zero = np.zeros(shape)
    # u = (y, y_dot, delta, delta_dot, eta1)
    cp = np.stack([d(lateral, 0), zero, d(lateral, 1), zero, d(lateral, 2)], -1)
    gy = d(eta_at(0.0), 0)
    g_front, g_rear = d(eta_at(a), 1), d(eta_at(-a), 1)
    pose0 = np.stack([2 * a * gy, zero, a * (g_front + g_rear), zero, zero], -1)
    slope = (g_front - g_rear) / (2 * a)
    pose1 = np.stack([zero, zero, 2 * a ** 3 / 3 * slope, zero, zero], -1)
    rear = np.stack([gy, zero, g_rear, zero, zero], -1)
    return cp, pose0, pose1, rear


def _kernels(s: np.ndarray, tau: np.ndarray, a: np.ndarray, v: np.ndarray) -> tuple:
    """
    Return E0, E1 and e^{-s tau}: the history's integrals in closed form.

    E0 = int_0^tau e^{-s theta} dtheta, E1 = int_0^tau (a - v theta) e^{-s theta} dtheta.

    Written with expm1 and a series near s tau = 0, where the closed forms cancel.
    """
    z = s * tau
    small = np.abs(z) < 1e-3
    zs = np.where(small, 1.0, z)
    ez = np.exp(-z)
    e0 = np.where(small, 1 - z / 2 + z * z / 6, -np.expm1(-zs) / zs)          # E0 / tau
    h = np.where(small, 0.5 - z / 3 + z * z / 8, (1 - ez * (1 + zs)) / (zs * zs))  # / tau^2
    E0 = tau * e0
    E1 = a * E0 - v * tau * tau * h
    return E0, E1, ez


def characteristic_matrix(s: Any, sys: DelaySystem, gain: Any = 0.0) -> np.ndarray:
    """
    M(s) (..., 5, 5) with M(s) U = 0 at a root s: the loop closed by T = -gain delta_dot.

    ``s`` broadcasts against the system's batch (a trailing axis of roots: shape (..., K)).
    """
    s = np.asarray(s, dtype=complex)
    extra = s.ndim - sys.v.ndim
    ex = (lambda x: x.reshape(x.shape[:sys.v.ndim] + (1,) * extra + x.shape[sys.v.ndim:]))
    tau, a, v = (ex(np.asarray(x)) for x in (sys.tau, sys.a, sys.v))
    E0, E1, ez = _kernels(s, tau, a, v)
    cp = ex(sys.cp)
    # (I0, I1, eta1, eta2) as rows over u
    I0 = (v * E0)[..., None] * cp + ex(sys.pose0)
    I1 = (v * E1)[..., None] * cp + ex(sys.pose1)
    e1 = np.zeros(5)
    e1[4] = 1.0
    eta1 = np.broadcast_to(e1, I0.shape)
    eta2 = ez[..., None] * cp + ex(sys.rear)
    R = np.stack([I0, I1, eta1, eta2], -2)                     # (..., 4, 5)
    rY = np.einsum('...i,...ij->...j', ex(sys.kY), R)
    rM = np.einsum('...i,...ij->...j', ex(sys.kM), R)
    gain = ex(np.broadcast_to(np.asarray(gain, dtype=float), sys.v.shape))
    A = ex(sys.A) - (gain[..., None, None] * ex(sys.B)[..., :, None]
                     * _pick(DELTA_DOT)[None, :])
    A = A + ex(sys.bY)[..., :, None] * rY[..., None, :] + ex(sys.bM)[..., :, None] * \
        rM[..., None, :]
    return s[..., None, None] * np.eye(5) - A


def _pick(state: int) -> np.ndarray:
    c = np.zeros(5)
    c[U_STATES.index(state)] = 1.0
    return c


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
                sub_sys, sub_gain, sub, sub_done = (_take_system(sys, shape, rows), gain[rows],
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
    sys = _broadcast(sys, shape)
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
    sub_sys = _take_system(sys, shape, pick)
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


def _take_system(sys: DelaySystem, shape: tuple, pick: np.ndarray) -> DelaySystem:
    """Return the delay systems of a batch where ``pick`` holds (one run: itself)."""
    if not shape:
        return sys
    return DelaySystem(**{name: getattr(sys, name)[pick] for name in DelaySystem.__annotations__})


def _broadcast(sys: DelaySystem, shape: tuple) -> DelaySystem:
    def b(x, tail):
        return np.broadcast_to(x, shape + x.shape[x.ndim - tail:])
    return DelaySystem(A=b(sys.A, 2), B=b(sys.B, 1), bY=b(sys.bY, 1), bM=b(sys.bM, 1),
                       kY=b(sys.kY, 1), kM=b(sys.kM, 1), cp=b(sys.cp, 1),
                       pose0=b(sys.pose0, 1), pose1=b(sys.pose1, 1), rear=b(sys.rear, 1),
                       v=b(sys.v, 0), a=b(sys.a, 0), tau=b(sys.tau, 0))


def convergence(p: ShimmyParams, lam: float = 0.0) -> dict:
    """
    How we know no root is missed, by two methods that share nothing with the first answer.

    1. The roots from the model of n nodes (the one :func:`eigenvalues` took) and from one of
       2n, each settled on the exact equation, compared: ``agree`` is the largest
       |difference| / (1 + |s|) over every root listed (inf when the lists differ), and
       ``agreed`` how many of them, from the rightmost, agree to :data:`AGREE`.
    2. The argument principle on the exact ``det M(s)`` (:mod:`.root_count`): its zeros in
       the box from just left of the last root listed (``checked_above``) to the right, as
       high as no root can lie (:func:`strip_bound`), must be exactly the roots listed
       (``counted`` against ``roots_checked``; ``none_missed``).

    ``residual``: the largest smallest singular value of the exact M(s), relative to its
    largest, at the roots listed (0 at an exact root).
    """
    sys = delay_system(p)
    coarse_all, n_used = solve(p, lam)
    n = int(n_used)
    coarse = coarse_all[np.isfinite(coarse_all)]
    fine_all = eigenvalues(p, lam, 2 * n, ROOTS + 4)
    fine = fine_all[np.isfinite(fine_all)]
    same = fine[:len(coarse)]
    m = len(same)
    diff = np.abs(coarse[:m] - same) / (1.0 + np.abs(same))
    agree = float(np.max(diff, initial=0.0)) if m == len(coarse) else math.inf
    # how many of the list, from its right, the two models give alike
    agreed = int(np.argmax(diff > AGREE)) if np.any(diff > AGREE) else m
    sv = np.linalg.svd(characteristic_matrix(coarse, sys, lam), compute_uv=False)
    residual = float(np.max(sv[..., -1] / sv[..., 0], initial=0.0))
    out = {'nodes': n, 'nodes_fine': 2 * n, 'roots_checked': len(coarse), 'agree': agree,
           'agreed': agreed, 'residual': residual}
    out.update(_count_check(sys, lam, coarse, fine[len(coarse):]))
    return out


def _count_check(sys: DelaySystem, lam: float, listed: np.ndarray, beyond: np.ndarray) -> dict:
    """
    Count the zeros right of the roots ``listed`` by the argument principle; the verdict.

    The box's left edge goes midway between the last root listed and the next one (from
    ``beyond``); where the count there is not the number listed (or cannot be made), it moves
    right past one root's real part at a time (at most :data:`COUNT_TRIES` boxes), so the
    answer says how far down the list is complete: ``checked_above`` and ``counted``.
    """
    levels = np.unique(np.round(listed.real, 9))[::-1]      # distinct real parts, rightmost first
    if not len(levels):
        return {'checked_above': None, 'counted': None, 'none_missed': False,
                'complete_to': 0, 'count_note': 'no root settled'}
    further = beyond.real[beyond.real < levels[-1] - 1e-9]
    below = np.append(levels[1:], float(np.max(further)) if len(further) else levels[-1] - 1.0)
    note = ''
    for k in range(len(levels) - 1, max(len(levels) - 1 - COUNT_TRIES, -1), -1):
        left = float(levels[k] + below[k]) / 2
        expected = int(np.sum(listed.real > left))
        top = strip_bound(_K_bound(sys, lam, left)) + 1.0
        right = max(top, float(levels[0]) + 1.0)
        try:
            count = count_zeros(lambda z: np.linalg.det(characteristic_matrix(z, sys, lam)),
                                left, right, top, float(sys.tau))
        except CountFailed as exc:
            note = note or str(exc)
            continue
        if count.zeros == expected:
            return {'checked_above': left, 'counted': count.zeros, 'box_top': top,
                    'none_missed': expected == len(listed), 'complete_to': expected,
                    'count_note': count.says()}
        note = note or (f'{count.says()}, where {expected} are listed')
    return {'checked_above': None, 'counted': None, 'none_missed': False, 'complete_to': 0,
            'count_note': note}


def _K_bound(sys: DelaySystem, lam: float, left: float) -> np.ndarray:
    """
    Entrywise bound on |K(s)| for Re s >= ``left``, where M(s) = s I - K(s) (one system).

    Over that half plane |E0(s)| <= E0(left), |E1(s)| <= a E0(left) (|a - v theta| <= a on
    the patch) and |exp(-s tau)| <= exp(-left tau).
    """
    E0, _, ez = _kernels(np.asarray(left, dtype=complex), sys.tau, sys.a, sys.v)
    E0, ez = abs(complex(E0)), abs(complex(ez))
    cp = np.abs(sys.cp)
    e1 = np.zeros(5)
    e1[4] = 1.0
    R = np.stack([sys.v * E0 * cp + np.abs(sys.pose0), sys.v * sys.a * E0 * cp +
                  np.abs(sys.pose1), e1, ez * cp + np.abs(sys.rear)])
    rY, rM = np.abs(sys.kY) @ R, np.abs(sys.kM) @ R
    A = sys.A - lam * sys.B[:, None] * _pick(DELTA_DOT)[None, :]
    return np.abs(A) + np.abs(sys.bY)[:, None] * rY[None, :] + \
        np.abs(sys.bM)[:, None] * rM[None, :]


def open_loop_response(p: ShimmyParams, omega: Any) -> np.ndarray:
    """G(j omega) from T [N m] to delta_dot [rad/s], exactly: c M(j omega)^-1 B."""
    sys = delay_system(p)
    omega = np.atleast_1d(np.asarray(omega, dtype=float))
    M = characteristic_matrix(1j * omega, sys)
    x = np.linalg.solve(M, np.broadcast_to(sys.B, M.shape[:-1]).astype(complex)[..., None])
    return x[..., 0] @ _pick(DELTA_DOT)
