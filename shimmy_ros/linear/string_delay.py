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
(:func:`~shimmy_ros.model.equations.string_fork_derivatives`,
:func:`~shimmy_ros.model.string_tyre.patch_forces`, :func:`.string_tyre.touchdown`,
:func:`.string_tyre.wheel_frame`) at the straight run; the equations are not typed a second
time. :func:`characteristic_matrix` is the system in the Laplace domain, exactly (the
integrals in closed form in ``exp(-s tau)``): its determinant's zeros are the roots,
infinitely many (:mod:`shimmy_ros.linear.string_roots` finds the rightmost).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from shimmy_ros.model.brush_tyre import BRUSH
from shimmy_ros.model.equations import (DELTA, DELTA_DOT, ETA1, jacobian, STATE_SCALE,
                                        string_fork_derivatives, Y_DOT, Y_POS)
from shimmy_ros.model.parameters import NUMERIC, ShimmyParams
from shimmy_ros.model.string_tyre import patch_forces, touchdown, wheel_frame


U_STATES = (Y_POS, Y_DOT, DELTA, DELTA_DOT, ETA1)


U_NAMES = ('y', 'y_dot', 'delta', 'delta_dot', 'eta1')


def batch_shape(p: ShimmyParams) -> tuple:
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
    #: the brush tyre (sigma -> 0): eta1 is held at 0, not a state (its row and column the
    #: identity's in M(s), so det M(s) is the 4 x 4 system's)
    held: np.ndarray


def delay_system(p: ShimmyParams) -> DelaySystem:
    """Build the linear delay system about the straight run from the plant's own functions."""
    shape = batch_shape(p)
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
    held = np.broadcast_to(np.asarray(p.tyre_model == BRUSH), shape)
    if p.tyre_model == BRUSH:   # the bristle enters undeflected: the touchdown has no eta1
        cp = cp.copy()
        cp[..., 4] = 0.0
    return DelaySystem(A=A, B=B, bY=bY, bM=bM, kY=kY, kM=kM, cp=cp, pose0=pose0,
                       pose1=pose1, rear=rear, v=v, a=a, tau=2 * a / v, held=held)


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


def kernels(s: np.ndarray, tau: np.ndarray, a: np.ndarray, v: np.ndarray) -> tuple:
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
    E0, E1, ez = kernels(s, tau, a, v)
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
                     * pick(DELTA_DOT)[None, :])
    A = A + ex(sys.bY)[..., :, None] * rY[..., None, :] + ex(sys.bM)[..., :, None] * \
        rM[..., None, :]
    M = s[..., None, None] * np.eye(5) - A
    if np.any(sys.held):   # eta1 held at 0: its row and column the identity's
        held = np.broadcast_to(ex(np.asarray(sys.held)), M.shape[:-2])[..., None, None]
        Mh = M.copy()
        Mh[..., 4, :] = 0.0
        Mh[..., :, 4] = 0.0
        Mh[..., 4, 4] = 1.0
        M = np.where(held, Mh, M)
    return M


def pick(state: int) -> np.ndarray:
    c = np.zeros(5)
    c[U_STATES.index(state)] = 1.0
    return c


def take_system(sys: DelaySystem, shape: tuple, pick: np.ndarray) -> DelaySystem:
    """Return the delay systems of a batch where ``pick`` holds (one run: itself)."""
    if not shape:
        return sys
    return DelaySystem(**{name: getattr(sys, name)[pick] for name in DelaySystem.__annotations__})


def broadcast_system(sys: DelaySystem, shape: tuple) -> DelaySystem:
    def b(x, tail):
        return np.broadcast_to(x, shape + x.shape[x.ndim - tail:])
    return DelaySystem(A=b(sys.A, 2), B=b(sys.B, 1), bY=b(sys.bY, 1), bM=b(sys.bM, 1),
                       kY=b(sys.kY, 1), kM=b(sys.kM, 1), cp=b(sys.cp, 1),
                       pose0=b(sys.pose0, 1), pose1=b(sys.pose1, 1), rear=b(sys.rear, 1),
                       v=b(sys.v, 0), a=b(sys.a, 0), tau=b(sys.tau, 0),
                       held=b(sys.held, 0))


def open_loop_response(p: ShimmyParams, omega: Any) -> np.ndarray:
    """G(j omega) from T [N m] to delta_dot [rad/s], exactly: c M(j omega)^-1 B."""
    sys = delay_system(p)
    omega = np.atleast_1d(np.asarray(omega, dtype=float))
    M = characteristic_matrix(1j * omega, sys)
    x = np.linalg.solve(M, np.broadcast_to(sys.B, M.shape[:-1]).astype(complex)[..., None])
    return x[..., 0] @ pick(DELTA_DOT)
