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
The stretched-string tyre: a contact patch that remembers the road (numpy; no ROS).

Von Schlippe's and Pacejka's string model, as Takacs and Stepan use it for shimmy. In the
wheel frame (``xi`` forward along e_r from the contact centre P, the deflection ``eta`` along
e_theta), the patch is ``-a <= xi <= a`` (``a``: ``tyre_contact_half_length``) and the
string outside it decays over the relaxation length sigma. The leading edge's deflection
``eta1`` obeys (:func:`leading_edge_rate`)::

    d(eta1)/dt = -v_lat - a delta_dot - v_long eta1 / sigma

and the touchdown point, ``P + a e_r + eta1 e_theta``, is laid on the road and stays there.
Each point laid earlier is where the road holds it: its wheel-frame ``(xi, eta)`` follows from
its road position and the fork's pose now (:func:`wheel_frame`). The side force on the wheel
and the aligning moment about P are (:func:`patch_forces`), with ``c_c = C / (2 (sigma +
a)^2)`` so that the steady force at small slip is ``C`` times the slip::

    Y   = c_c [ integral of eta dxi      + sigma (eta1 + eta2) ]
    M_z = c_c [ integral of xi eta dxi   + sigma (sigma + a) (eta1 - eta2) ]

``eta2`` is the deflection at the rear edge ``xi = -a``. ``M_z`` adds to the torque on the
fork as the damper's torque does.

:class:`Patch` keeps the laid points: a buffer of ``PATCH_SEGMENTS + SPARE`` road points
spaced ``2 a / PATCH_SEGMENTS`` apart along the road, laid by interpolating the touchdown
point's path over each step (so the memory is bounded whatever the speed, and its spacing
does not depend on the step). The integrals are exact for the piecewise-linear string
through the points (trapezoids), cut at ``xi = +-a``. Every array may carry a batch of runs
after its first axis.
"""
from __future__ import annotations

from collections import deque
import math
from typing import Any

import numpy as np
from shimmy_ros.model.arrays import Real
from shimmy_ros.model.brush_tyre import (BRUSH, brush_integrals, brush_integrals_of_one,
                                         limit, limit_scale, slide_many)
from shimmy_ros.model.geometry import contact_point
from shimmy_ros.model.parameters import ShimmyParams

#: the contact patch is resolved by this many road points' spacings
PATCH_SEGMENTS = 32
#: the brush tyre's patch (as fine as the string's: its integrals are exact in the steady state)
BRUSH_SEGMENTS = 32
#: points kept beyond the patch's length (the one behind the rear edge, and slack)
SPARE = 4


def segments(p: ShimmyParams) -> int:
    """Return the number of road points' spacings over the patch of ``p.tyre_model``."""
    return BRUSH_SEGMENTS if p.tyre_model == BRUSH else PATCH_SEGMENTS


def string_sigma(p: ShimmyParams) -> Real:
    """Return sigma [m] of the string outside the patch: the brush tyre's is 0 (none there)."""
    return 0.0 if p.tyre_model == BRUSH else p.sigma


def string_stiffness(p: ShimmyParams) -> Real:
    """c_c [N/m^2]: the string's lateral stiffness per length, C / (2 (sigma + a)^2)."""
    return p.C / (2.0 * (string_sigma(p) + p.tyre_contact_half_length) ** 2)


def patch_forces(I0: Any, I1: Any, eta1: Any, eta2: Any, p: ShimmyParams) -> tuple:
    """
    Return (Y [N], M_z [N m]) from the deflection's integrals over the patch.

    ``I0`` = integral of eta dxi [m^2], ``I1`` = integral of xi eta dxi [m^3], ``eta1`` and
    ``eta2`` the deflections at the leading and the rear edge [m].
    """
    c_c, sigma = string_stiffness(p), string_sigma(p)
    Y = c_c * (I0 + sigma * (eta1 + eta2))
    Mz = c_c * (I1 + sigma * (sigma + p.tyre_contact_half_length) * (eta1 - eta2))
    return Y, Mz


def leading_edge_rate(v_lat: Any, v_long: Any, delta_dot: Any, eta1: Any,
                      p: ShimmyParams) -> Any:
    """
    d(eta1)/dt [m/s]: the leading edge follows the wheel's lateral motion over sigma.

    The brush tyre's (sigma -> 0) is 0: its bristles enter undeflected, eta1 = 0.
    """
    if p.tyre_model == BRUSH:
        return 0.0 * v_lat
    return -v_lat - p.tyre_contact_half_length * delta_dot - v_long * eta1 / p.sigma


def contact_centre(travel: Any, y: Any, delta: Any, p: ShimmyParams) -> tuple:
    """Road position (X, L) [m] of the contact centre P = K - e e_r; K = (travel, y)."""
    x, lateral = contact_point(y, delta, p.e)   # in the frame moving with the king pin
    return travel + x, lateral


def touchdown(travel: Any, y: Any, delta: Any, eta1: Any, p: ShimmyParams) -> tuple:
    """Road position (X, L) [m] of the point being laid: P + a e_r + eta1 e_theta."""
    c, s = np.cos(delta), np.sin(delta)
    Px, Py = contact_centre(travel, y, delta, p)
    a = p.tyre_contact_half_length
    return Px + a * c - eta1 * s, Py + a * s + eta1 * c


def wheel_frame(X: Any, L: Any, travel: Any, y: Any, delta: Any, p: ShimmyParams) -> tuple:
    """(xi, eta) [m] in the wheel frame of road points (X, L), for the fork's pose."""
    c, s = np.cos(delta), np.sin(delta)
    Px, Py = contact_centre(travel, y, delta, p)
    dX, dL = X - Px, L - Py
    return dX * c + dL * s, dL * c - dX * s


def _between(xi_a, eta_a, xi_b, eta_b, xi):
    """Deflection at ``xi`` on the straight piece from (xi_a, eta_a) to (xi_b, eta_b)."""
    span = xi_a - xi_b
    safe = np.where(span > 0, span, 1.0)
    t = np.where(span > 0, (xi_a - xi) / safe, 0.0)
    return eta_a + t * (eta_b - eta_a)


def patch_integrals(xi: np.ndarray, eta: np.ndarray, a: Any) -> tuple:
    """
    (I0, I1, eta2) of the piecewise-linear string through (xi, eta), cut to -a <= xi <= a.

    ``xi``, ``eta``: the front node (at xi = a) first, then the laid points newest first
    (axis 0), each behind the one before. The string behind the oldest point, if the patch
    reaches past it, keeps its deflection.
    """
    xa, xb = xi[:-1], xi[1:]
    ea, eb = eta[:-1], eta[1:]
    lo = np.maximum(xb, -a)                     # each piece cut at the rear edge
    width = np.maximum(xa - lo, 0.0)
    span = xa - xb
    # the deflection at lo: eb on the pieces inside, the rear edge's on the one across it
    e_lo = eb + np.divide(lo - xb, span, out=np.zeros_like(span), where=span > 0) * (ea - eb)
    I0 = np.einsum('i...,i...->...', width, ea + e_lo) / 2.0
    I1 = np.einsum('i...,i...->...', width, xa * (ea + ea + e_lo) + lo * (ea + e_lo + e_lo)) / 6.0
    across = (xb < -a) & (xa >= -a)
    eta2 = np.einsum('i...,i...->...', across, e_lo)
    short = xi[-1] > -a
    if np.any(short):   # the patch reaches past the oldest point (just after its length grew)
        tail = np.maximum(xi[-1] + a, 0.0)
        I0 = I0 + np.where(short, tail * eta[-1], 0.0)
        I1 = I1 + np.where(short, eta[-1] * (xi[-1] ** 2 - a * a) / 2.0, 0.0)
        eta2 = np.where(short, eta[-1], eta2)
    return I0, I1, eta2


def patch_integrals_of_one(a: float, eta1: float, X: Any, L: Any, c: float, s: float,
                           Px: float, Py: float) -> tuple:
    """
    :func:`patch_integrals` of one run, in plain floats: (I0, I1, eta2).

    ``X``, ``L``: the laid points' road positions, newest first, behind the front node
    (a, eta1); ``c``, ``s`` the cosine and sine of delta and (Px, Py) the contact centre. The
    same trapezoids, cut at the rear edge, in a loop that stops there (the real-time plant's
    step: several times faster than numpy on a few dozen points).
    """
    I0 = I1 = 0.0
    xa, ea = a, eta1
    for Xi, Li in zip(X, L):
        dX, dL = Xi - Px, Li - Py
        xb = dX * c + dL * s
        if xb >= xa:          # not behind the last node (a point just laid): no width
            continue
        eb = dL * c - dX * s
        if xb >= -a:
            w = xa - xb
            I0 += w * (ea + eb)
            I1 += w * (xa * (ea + ea + eb) + xb * (ea + eb + eb))
            xa, ea = xb, eb
            continue
        el = ea + (xa + a) / (xa - xb) * (eb - ea)   # the rear edge, on this piece
        w = xa + a
        I0 += w * (ea + el)
        I1 += w * (xa * (ea + ea + el) - a * (ea + el + el))
        return I0 * 0.5, I1 / 6.0, el
    # the patch reaches past the oldest point (just after its length grew): a straight tail
    w = xa + a
    I0 += 2.0 * w * ea
    I1 += 3.0 * ea * (xa * xa - a * a)
    return I0 * 0.5, I1 / 6.0, ea


class Patch:
    """
    The road points the patch holds, newest first: X, L [m] (road distance and lateral).

    One run (``batch=()``): two deques of floats, stepped in plain Python as the real-time
    plant needs. A batch: arrays of shape (points, *batch), numpy over the batch. Made
    with the string deflected as its leading edge is (``eta1``; 0: undeformed, every point on
    the wheel's centre line behind the touchdown point); :meth:`lay` adds the points the
    touchdown point passed over a step.
    """

    def __init__(self, p: ShimmyParams, travel: Any, y: Any, delta: Any,
                 batch: tuple = (), eta1: Any = 0.0) -> None:
        self.size = segments(p) + SPARE
        #: the brush tyre's last slid pose (travel, y, delta, p) and its integrals (one run)
        self._slid: Any = None
        self.batch = tuple(batch)
        self.X: Any
        self.L: Any
        self.front: Any
        spacing = self.spacing(p)
        X0, L0 = touchdown(travel, y, delta, eta1, p)
        steps = np.arange(self.size, dtype=float).reshape((-1,) + (1,) * len(self.batch))
        c, s = np.cos(delta), np.sin(delta)
        shape = (self.size,) + self.batch
        X = np.broadcast_to(X0 - steps * spacing * c, shape)
        L = np.broadcast_to(L0 - steps * spacing * s, shape)
        if self.batch:
            self.X, self.L = X.copy(), L.copy()
            self._nodes = (np.empty((self.size + 1,) + self.batch),
                           np.empty((self.size + 1,) + self.batch))
            self.front = (np.broadcast_to(X0, self.batch).copy(),
                          np.broadcast_to(L0, self.batch).copy())
        else:
            self.X = deque(map(float, X), maxlen=self.size)
            self.L = deque(map(float, L), maxlen=self.size)
            #: the touchdown point at the end of the last step (where the next laying starts)
            self.front = (float(X0), float(L0))

    @staticmethod
    def spacing(p: ShimmyParams) -> Any:
        """Return the road distance between laid points [m]: 2 a / segments(p)."""
        return 2.0 * p.tyre_contact_half_length / segments(p)

    def forces(self, travel: Any, y: Any, delta: Any, eta1: Any, p: ShimmyParams) -> tuple:
        """(Y, M_z) with the fork at (travel, y, delta) and the leading edge at eta1."""
        a = p.tyre_contact_half_length
        if not self.batch:
            I0, I1, _, eta2 = self.integrals(travel, y, delta, eta1, p)
            return patch_forces(I0, I1, eta1, eta2, p)
        c, s = np.cos(delta), np.sin(delta)
        dX = self.X - (travel - p.e * c)
        dL = self.L - (y - p.e * s)
        xi, eta = self._nodes
        xi[0], eta[0] = a, eta1            # the front node, then the laid points
        np.multiply(dX, c, out=xi[1:])
        xi[1:] += dL * s
        np.multiply(dL, c, out=eta[1:])
        eta[1:] -= dX * s
        if p.tyre_model == BRUSH:
            I0, I1, eta2 = brush_integrals(xi, eta, p, self.spacing(p))
        else:
            I0, I1, eta2 = patch_integrals(xi, eta, a)
        return patch_forces(I0, I1, eta1, eta2, p)

    def integrals(self, travel: float, y: float, delta: float, eta1: float,
                  p: ShimmyParams) -> tuple:
        """(I0, I1, eta1, eta2) of one run, in plain floats."""
        c, s = math.cos(delta), math.sin(delta)
        if p.tyre_model == BRUSH:
            if self._slid is not None and self._slid[0] == (travel, y, delta, p):
                return self._slid[1]      # the pose just slid at (Patch.lay)
            I0, I1, eta2 = brush_integrals_of_one(
                p.tyre_contact_half_length, limit_scale(p), self.spacing(p), self.X, self.L,
                c, s, travel - p.e * c, y - p.e * s)
            return I0, I1, eta1, eta2
        I0, I1, eta2 = patch_integrals_of_one(p.tyre_contact_half_length, eta1, self.X,
                                              self.L, c, s, travel - p.e * c, y - p.e * s)
        return I0, I1, eta1, eta2

    def shape(self, travel: float, y: float, delta: float, eta1: float,
              p: ShimmyParams) -> tuple:
        """Return the string in the patch: (xi, eta) [m] of its nodes, front to rear (one run)."""
        xi, eta = wheel_frame(np.asarray(self.X), np.asarray(self.L), travel, y, delta, p)
        a = p.tyre_contact_half_length
        xi = np.concatenate([[a], np.ravel(xi)])
        eta = np.concatenate([[eta1], np.ravel(eta)])
        if p.tyre_model == BRUSH:   # as its forces take it: held within the friction limit
            lim = limit(np.clip(xi, -a, a), p)
            eta = np.clip(eta, -lim, lim)
        inside = xi >= -a
        if inside.all():
            return np.concatenate([xi, [-a]]), np.concatenate([eta, [eta[-1]]])
        last = int(np.argmin(inside))
        rear = float(_between(xi[last - 1], eta[last - 1], xi[last], eta[last], -a))
        return np.concatenate([xi[:last], [-a]]), np.concatenate([eta[:last], [rear]])

    def lay(self, travel: Any, y: Any, delta: Any, eta1: Any, p: ShimmyParams) -> None:
        """
        Lay the points the touchdown point passed since the last call (at the spacing).

        The brush tyre's points past the friction limit then slide onto it.
        """
        if not self.batch:   # plain floats (numpy's scalars would slow every later step)
            X1, L1 = touchdown(travel, y, delta, eta1, p)
            self._lay_one(float(X1), float(L1), float(self.spacing(p)))
            if p.tyre_model == BRUSH:   # slide, and keep the integrals of the same pass
                c, s = math.cos(delta), math.sin(delta)
                I0, I1, eta2 = brush_integrals_of_one(
                    p.tyre_contact_half_length, limit_scale(p), self.spacing(p), self.X,
                    self.L, c, s, travel - p.e * c, y - p.e * s, slide=True)
                self._slid = ((travel, y, delta, p), (I0, I1, 0.0, eta2))
            return
        self._lay_many(travel, y, delta, eta1, p)
        if p.tyre_model == BRUSH:
            c, s = np.cos(delta), np.sin(delta)
            slide_many(self.X, self.L, c, s, travel - p.e * c, y - p.e * s, p,
                       self.spacing(p))

    def _lay_many(self, travel: Any, y: Any, delta: Any, eta1: Any, p: ShimmyParams) -> None:
        X1, L1 = touchdown(travel, y, delta, eta1, p)
        X0, L0 = self.front
        spacing = np.broadcast_to(np.asarray(self.spacing(p), dtype=float), self.batch)
        run = X1 - X0
        count = np.floor((X1 - self.X[0]) / spacing)
        count = np.where(np.isfinite(count), np.clip(count, 0, self.size), 0).astype(int)
        most = int(np.max(count)) if count.size else 0
        safe = np.where(run > 0, run, 1.0)
        if most and np.all(count == most):   # the usual batch: every run lays as many
            Xj = self.X[0] + spacing * np.arange(most, 0, -1).reshape((-1,) + (1,) * len(
                self.batch))
            Lj = L0 + np.where(run > 0, (Xj - X0) / safe, 1.0) * (L1 - L0)
            self.X[most:] = self.X[:-most].copy()
            self.L[most:] = self.L[:-most].copy()
            self.X[:most], self.L[:most] = Xj, Lj
            most = 0
        for j in range(1, most + 1):
            due = count >= j
            Xj = self.X[0] + spacing   # the next point's road distance, on the path X0 -> X1
            Lj = L0 + np.where(run > 0, (Xj - X0) / safe, 1.0) * (L1 - L0)
            self.X[1:, due] = self.X[:-1, due]
            self.L[1:, due] = self.L[:-1, due]
            self.X[0, due] = Xj[due]
            self.L[0, due] = Lj[due]
        self.front = (np.broadcast_to(X1, self.batch).copy(),
                      np.broadcast_to(L1, self.batch).copy())

    def _lay_one(self, X1: float, L1: float, spacing: float) -> None:
        X0, L0 = self.front
        self.front = (X1, L1)
        ahead = (X1 - self.X[0]) / spacing
        if not ahead >= 1.0:     # also NaN: nothing to lay
            return
        count = int(ahead)
        base = self.X[0] + max(count - self.size, 0) * spacing   # only the last size count
        run = X1 - X0
        for j in range(1, min(count, self.size) + 1):
            Xj = base + j * spacing
            self.X.appendleft(Xj)
            self.L.appendleft(L0 + (Xj - X0) / run * (L1 - L0) if run > 0 else L1)
