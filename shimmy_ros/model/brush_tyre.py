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
The brush tyre's friction limit: bristles that stick to the road and slide at the limit.

The brush tyre is the stretched string of :mod:`shimmy_ros.model.string_tyre` with sigma -> 0
(no string outside the patch: the leading edge's bristle enters undeflected, ``eta1 = 0``,
and ``c_c = C / (2 a^2)`` is the bristle stiffness per length ``c_p``), plus the friction
limit of a parabolic pressure over ``-a <= xi <= a``: with the friction limit
``mu F_z = tyre_peak_force`` [N], a bristle's deflection is at most (:func:`limit`)::

    3 mu F_z (1 - xi^2 / a^2) / (4 a c_p)  =  q (1 - xi^2 / a^2),   q = 3 mu F_z a / (2 C)

Where the road would hold a bristle further out, it slides, holding the limit. The patch's
road points are the string's (laid by the touchdown point, ``2 a / BRUSH_SEGMENTS`` apart);
a point past the limit is moved across the wheel onto it after each step (:func:`slide_one`,
:func:`slide_many`: sliding is that projection), and the force integrals clamp the nodes to
it and integrate the limit's parabola exactly on a piece whose two ends both slide
(:func:`brush_integrals_of_one`, :func:`brush_integrals`). Pure numpy; no ROS.
"""
from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np
from shimmy_ros.model.parameters import ShimmyParams

#: the tyre model's name
BRUSH = 'brush'
#: a node within this share of q of the limit is on it (a slid point's deflection, moved onto
#: the limit and read back through the wheel frame, differs from it by rounding)
TOUCH = 1e-9


def limit_scale(p: ShimmyParams) -> Any:
    """Return q [m], the largest deflection a bristle holds (at the centre): 3 mu F_z a / (2 C)."""
    return 1.5 * p.tyre_peak_force * p.tyre_contact_half_length / p.C


def limit(xi: Any, p: ShimmyParams) -> Any:
    """Return the deflection [m] a bristle at ``xi`` [m] holds before it slides (0 outside)."""
    a = p.tyre_contact_half_length
    return np.maximum(limit_scale(p) * (1.0 - (xi / a) ** 2), 0.0)


def slide_one(X: Any, L: Any, c: float, s: float, Px: float, Py: float, a: float,
              q: float, spacing: float) -> None:
    """
    Move the laid points (deques X, L, newest first) past the limit onto it, in place.

    ``c``, ``s``: cos and sin of delta; (Px, Py) the contact centre [m]. Each point keeps its
    ``xi`` and moves along e_theta. Stops at the rear zone (the last ``spacing`` [m] before
    the rear edge, where :func:`brush_integrals` holds the road's line within the limit).
    """
    k = q / (a * a)
    zone = spacing - a
    for i, (Xi, Li) in enumerate(zip(X, L)):
        dX, dL = Xi - Px, Li - Py
        xi = dX * c + dL * s
        if xi < zone:
            return
        if xi > a:
            continue
        eta = dL * c - dX * s
        lim = q - k * xi * xi
        d = (lim - eta) if eta > lim else (-lim - eta) if eta < -lim else 0.0
        if d:
            X[i] = Xi - d * s
            L[i] = Li + d * c


def slide_many(X: np.ndarray, L: np.ndarray, c: Any, s: Any, Px: Any, Py: Any,
               p: ShimmyParams, spacing: Any) -> None:
    """:func:`slide_one` of a batch: arrays (points, *batch), in place."""
    dX, dL = X - Px, L - Py
    xi = dX * c + dL * s
    eta = dL * c - dX * s
    a = p.tyre_contact_half_length
    lim = np.where((xi <= a) & (xi >= -a + spacing), limit(xi, p), np.inf)
    d = np.clip(eta, -lim, lim) - eta
    X -= d * s
    L += d * c


def positive_part(k: Any, m: Any, c: Any, lo: Any, hi: Any, xp: Any = np) -> tuple:
    """
    Return (int max(g, 0) dx, int x max(g, 0) dx) over [lo, hi], g = k x^2 + m x + c, k > 0.

    In closed form: the whole integral less the part between g's roots. ``xp``: numpy
    (arrays) or :mod:`math` (plain floats, the real-time plant).
    """
    def G(x):
        x2 = x * x
        return (k * x2 * x / 3.0 + m * x2 / 2.0 + c * x,
                k * x2 * x2 / 4.0 + m * x2 * x / 3.0 + c * x2 / 2.0)

    (h0, h1), (l0, l1) = G(hi), G(lo)
    disc = m * m - 4.0 * k * c
    if xp is np:
        root = np.sqrt(np.maximum(disc, 0.0))
        r1 = np.clip((-m - root) / (2.0 * k), lo, hi)
        r2 = np.clip((-m + root) / (2.0 * k), lo, hi)
    else:
        if disc <= 0.0:
            return h0 - l0, h1 - l1
        root = disc ** 0.5
        r1 = min(max((-m - root) / (2.0 * k), lo), hi)
        r2 = min(max((-m + root) / (2.0 * k), lo), hi)
    (a0, a1), (b0, b1) = G(r2), G(r1)
    return h0 - l0 - (a0 - b0), h1 - l1 - (a1 - b1)


def clipped_line(xa: Any, ea: Any, xb: Any, eb: Any, lo: Any, a: Any, q: Any,
                 xp: Any = np) -> tuple:
    """
    Return (int eta dxi, int xi eta dxi) over [lo, xa] of a line held within the limit.

    The line through (xa, ea), (xb, eb) (``xb < xa``, ``lo >= -a``), held within
    +-q (1 - xi^2 / a^2), exactly.

    ``clip(e, -l, l) = e - max(e - l, 0) + max(-l - e, 0)``, each a convex quadratic's
    positive part (:func:`positive_part`).
    """
    k = q / (a * a)
    m = (ea - eb) / (xa - xb)
    c = ea - m * xa
    line0 = m * (xa * xa - lo * lo) / 2.0 + c * (xa - lo)
    line1 = m * (xa ** 3 - lo ** 3) / 3.0 + c * (xa * xa - lo * lo) / 2.0
    over0, over1 = positive_part(k, m, c - q, lo, xa, xp)
    under0, under1 = positive_part(k, -m, -c - q, lo, xa, xp)
    return line0 - over0 + under0, line1 - over1 + under1


def clipped_line_of_one(xa: float, ea: float, xb: float, eb: float, lo: float, a: float,
                        q: float) -> tuple:
    """:func:`clipped_line` in plain floats, its quadratics' roots inlined (the plant's step)."""
    k = q / (a * a)
    m = (ea - eb) / (xa - xb)
    c = ea - m * xa
    xa2, lo2 = xa * xa, lo * lo
    r0 = m * (xa2 - lo2) / 2.0 + c * (xa - lo)
    r1 = m * (xa2 * xa - lo2 * lo) / 3.0 + c * (xa2 - lo2) / 2.0
    for sign in (1.0, -1.0):     # g = sign e - l = k x^2 + mm x + cc: its positive part off
        mm, cc = sign * m, sign * c - q
        disc = mm * mm - 4.0 * k * cc
        if disc > 0.0:
            root = disc ** 0.5
            parts: tuple = ((lo, min((-mm - root) / (2.0 * k), xa)),
                            (max((-mm + root) / (2.0 * k), lo), xa))
        else:
            parts = ((lo, xa),)
        for u, w in parts:
            if w <= u:
                continue
            u2, w2 = u * u, w * w
            r0 -= sign * (k * (w2 * w - u2 * u) / 3.0 + mm * (w2 - u2) / 2.0 + cc * (w - u))
            r1 -= sign * (k * (w2 * w2 - u2 * u2) / 4.0 + mm * (w2 * w - u2 * u) / 3.0
                          + cc * (w2 - u2) / 2.0)
    return r0, r1


def limit_integrals(lo: Any, hi: Any, a: Any, q: Any) -> tuple:
    """Return (int l dxi, int xi l dxi) over [lo, hi] of the limit l = q (1 - xi^2 / a^2)."""
    a2 = a * a
    return (q * ((hi - lo) - (hi ** 3 - lo ** 3) / (3.0 * a2)),
            q * ((hi * hi - lo * lo) / 2.0 - (hi ** 4 - lo ** 4) / (4.0 * a2)))


def over_length(xa: Any, ea: Any, xb: Any, eb: Any, lo: Any, a: Any, q: Any) -> Any:
    """Return the length [m] of [lo, xa] where the line of :func:`clipped_line` is on the limit."""
    k = q / (a * a)
    m = (ea - eb) / (xa - xb)
    c = ea - m * xa
    out = 0.0
    for mm, cc in ((m, c - q), (-m, -c - q)):      # e - l > 0, -e - l > 0: convex quadratics
        root = np.sqrt(np.maximum(mm * mm - 4.0 * k * cc, 0.0))
        r1 = np.clip((-mm - root) / (2.0 * k), lo, xa)
        r2 = np.clip((-mm + root) / (2.0 * k), lo, xa)
        out = out + (xa - lo) - (r2 - r1)
    return out


def brush_integrals(xi: np.ndarray, eta: np.ndarray, p: ShimmyParams, spacing: Any,
                    share: bool = False) -> tuple:
    """
    Return (I0, I1, eta2) of the brush's patch through the nodes (xi, eta).

    The front node first, then the laid points newest first (axis 0; a batch after it),
    ``spacing`` [m] apart on the road.

    A node in the patch is clamped to the limit, and a piece whose two ends slide on the
    same side follows the limit's parabola (its area above the chord added exactly); in the
    rear zone, the last ``spacing`` before ``xi = -a`` where the limit falls to 0, the road's
    line between the nodes is held within the limit exactly (:func:`clipped_line`): a node's
    clamp there would cost the profile a spacing's worth of area. ``share``: also return the
    share of the patch's length on the limit (the same profile's).
    """
    n = _nodes(xi, eta, p, spacing)
    I0, I1 = _patch_pieces(n)
    r0, r1 = _rear_zone(n, p)
    I0, I1 = I0 + r0, I1 + r1
    short = xi[-1] > -n.a   # the patch reaches past the oldest point: a straight tail, held
    if np.any(short):
        t0, t1 = clipped_line(xi[-1], n.val[-1], xi[-1] - 1.0, n.val[-1],
                              -n.a + 0.0 * xi[-1], n.a, n.q)
        I0, I1 = I0 + np.where(short, t0, 0.0), I1 + np.where(short, t1, 0.0)
    if not share:
        return I0, I1, np.zeros_like(I0)
    return I0, I1, np.zeros_like(I0), _sliding_length(n) / (2.0 * n.a)


def _nodes(xi: np.ndarray, eta: np.ndarray, p: ShimmyParams, spacing: Any) -> SimpleNamespace:
    """Classify the nodes: clamped values, which are on the limit and on which side."""
    a, q = p.tyre_contact_half_length, limit_scale(p)
    rear = xi < -a + spacing
    inside = (np.abs(xi) <= a) & ~rear
    lim = np.where(inside, limit(xi, p), np.inf)
    val = np.clip(eta, -lim, lim)
    on = inside & (np.abs(eta) >= lim - TOUCH * q)
    side = np.sign(val)
    for _ in range(2):   # a node at the front (limit 0, as the front node (a, 0)) is on the
        side[:-1] = np.where(side[:-1] == 0, side[1:], side[:-1])   # limit either way
    on[0] = True
    xa, xb, ea, eb = xi[:-1], xi[1:], val[:-1], val[1:]
    ahead = xb < xa
    plain = ahead & ~rear[1:]
    return SimpleNamespace(a=a, q=q, val=val, on=on, side=side, xa=xa, xb=xb, ea=ea, eb=eb,
                           ahead=ahead, plain=plain, rear=rear,
                           w=np.where(plain, xa - xb, 0.0))


def _patch_pieces(n: SimpleNamespace) -> tuple:
    """(I0, I1) of the pieces before the rear zone: sticking, sliding, where sliding starts."""
    a, q, xa, xb, ea, eb, w = n.a, n.q, n.xa, n.xb, n.ea, n.eb, n.w
    I0 = np.sum(w * (ea + eb), axis=0) / 2.0
    I1 = np.sum(w * (xa * (2 * ea + eb) + xb * (ea + 2 * eb)), axis=0) / 6.0
    # a piece from a sticking node to a sliding one behind it: the sticking line (the piece
    # in front's) runs on until it meets the limit (exact in the steady state)
    n.slope = np.zeros_like(xa)
    n.slope[1:] = (ea[:-1] - ea[1:]) / np.where(n.ahead[:-1], xa[:-1] - xa[1:], 1.0)
    led = np.zeros_like(n.ahead)
    led[1:] = n.ahead[:-1]
    n.onset = n.plain & ~n.on[:-1] & n.on[1:] & led & (n.slope != 0)
    t0, t1 = clipped_line(xa, ea, xa - 1.0, ea - n.slope, np.where(n.onset, xb, xa), a, q)
    tw = np.where(n.onset, w, 0.0)
    I0 = I0 + np.sum(np.where(n.onset, t0, 0.0) - tw * (ea + eb) / 2.0, axis=0)
    I1 = I1 + np.sum(np.where(n.onset, t1, 0.0)
                     - tw * (xa * (2 * ea + eb) + xb * (ea + 2 * eb)) / 6.0, axis=0)
    side = n.side
    n.both = n.plain & n.on[:-1] & n.on[1:] & (side[:-1] == side[1:]) & (side[1:] != 0)
    bump = np.where(n.both, side[:-1] * q / (a * a) * w ** 3 / 6.0, 0.0)
    return I0 + np.sum(bump, axis=0), I1 + np.sum(bump * (xa + xb) / 2.0, axis=0)


def _rear_zone(n: SimpleNamespace, p: ShimmyParams) -> tuple:
    """(I0, I1) of the rear zone: the road's line held within the limit, or sliding whole."""
    a, q, xa, xb, ea, eb, side = n.a, n.q, n.xa, n.xb, n.ea, n.eb, n.side
    zone = n.zone = n.ahead & n.rear[1:] & (xa > -a)
    lo = n.lo = np.maximum(xb, -a)
    r0, r1 = clipped_line(xa, ea, np.where(zone, xb, xa - 1.0), eb, np.where(zone, lo, xa),
                          a, q)
    # a zone piece from a sliding node to one the road holds past the limit slides whole
    full = zone & n.on[:-1] & (side[:-1] * eb >= limit(lo, p))
    rows = np.nonzero(np.any(zone.reshape(len(xa), -1), axis=1))[0]
    for i in rows[rows > 0]:   # and so on along the zone (its nodes are not clamped)
        full[i] |= zone[i] & full[i - 1] & (side[i] * eb[i] >= limit(lo[i], p))
        side[i] = np.where(full[i - 1], side[i - 1], side[i])
    n.full = full
    f0, f1 = limit_integrals(lo, np.where(zone, xa, lo), a, q)
    r0, r1 = np.where(full, side[:-1] * f0, r0), np.where(full, side[:-1] * f1, r1)
    return np.sum(np.where(zone, r0, 0.0), axis=0), np.sum(np.where(zone, r1, 0.0), axis=0)


def _sliding_length(n: SimpleNamespace) -> Any:
    """Return the length [m] of the profile on the limit (the integrals' profile)."""
    a, q, xa, xb, ea, eb = n.a, n.q, n.xa, n.xb, n.ea, n.eb
    length = np.sum(np.where(n.both, n.w, 0.0), axis=0)
    length = length + np.sum(np.where(n.onset, over_length(
        xa, ea, xa - 1.0, ea - n.slope, np.where(n.onset, xb, xa), a, q), 0.0), axis=0)
    length = length + np.sum(np.where(n.zone & ~n.full, over_length(
        xa, ea, np.where(n.zone, xb, xa - 1.0), eb, np.where(n.zone, n.lo, xa), a, q), 0.0),
        axis=0)
    return length + np.sum(np.where(n.full, xa - n.lo, 0.0), axis=0)


def _zone_piece(xa: float, ea: float, xb: float, eb: float, slid: int, a: float,
                q: float) -> tuple:
    """(I0, I1, slid) of a rear-zone piece of one run: sliding whole, or the line held."""
    lo = xb if xb > -a else -a
    if slid and slid != 2 and slid * eb >= q * (1.0 - lo * lo / (a * a)):
        r0, r1 = limit_integrals(lo, xa, a, q)     # from a sliding node: it all slides
        return slid * r0, slid * r1, slid
    r0, r1 = clipped_line_of_one(xa, ea, xb, eb, lo, a, q)
    return r0, r1, 0


def brush_integrals_of_one(a: float, q: float, spacing: float, X: Any, L: Any, c: float,
                           s: float, Px: float, Py: float, slide: bool = False) -> tuple:
    """
    Return :func:`brush_integrals` of one run in plain floats: (I0, I1, eta2).

    The front node is (a, 0); the loop of
    :func:`shimmy_ros.model.string_tyre.patch_integrals_of_one` with each node clamped to
    the limit ``q (1 - xi^2 / a^2)``, the parabola's area on a sliding piece, and the rear
    zone's road line held within the limit. ``slide``: also move the points past the limit
    onto it (:func:`slide_one` in the same pass: the plant's step does both).
    """
    k, tq = q / (a * a), TOUCH * q
    I0 = I1 = B0 = B1 = R0 = R1 = 0.0    # trapezoids, parabolas' bumps, clipped pieces
    xa, ea, slid = a, 0.0, 2          # 2: the front node is on the limit on either side
    zone, m, i = spacing - a, 0.0, -1  # m: the slope of the last sticking piece
    for Xi, Li in zip(X, L):
        i += 1
        dX, dL = Xi - Px, Li - Py
        xb = dX * c + dL * s
        if xb >= xa:
            continue
        eb = dL * c - dX * s
        if xb < zone:                 # the rear zone: the line held within the limit
            r0, r1, slid = _zone_piece(xa, ea, xb, eb, slid, a, q)
            R0, R1 = R0 + r0, R1 + r1
            if xb <= -a:
                return I0 * 0.5 + B0 / 6.0 + R0, I1 / 6.0 + B1 / 12.0 + R1, 0.0
            xa, ea = xb, eb
            continue
        lim = q - k * xb * xb
        w = xa - xb
        on = 0 if -lim + tq < eb < lim - tq else 1 if eb > 0.0 else -1
        if on:                        # on the limit: slides
            if slide and xb <= a:
                X[i], L[i] = Xi - (on * lim - eb) * s, Li + (on * lim - eb) * c
            eb = on * lim
            if not slid and m:     # sliding starts: the sticking line runs on to the limit
                r0, r1 = clipped_line_of_one(xa, ea, xa - 1.0, ea - m, xb, a, q)
                R0, R1 = R0 + r0, R1 + r1
                xa, ea, slid = xb, eb, on
                continue
            if on == slid or slid == 2:
                bump = on * k * w * w * w
                B0, B1 = B0 + bump, B1 + bump * (xa + xb)
        m = (ea - eb) / w
        I0 += w * (ea + eb)
        I1 += w * (xa * (ea + ea + eb) + xb * (ea + eb + eb))
        xa, ea, slid = xb, eb, on
    r0, r1 = clipped_line_of_one(xa, ea, xa - 1.0, ea, -a, a, q)   # past the oldest point
    return I0 * 0.5 + B0 / 6.0 + R0 + r0, I1 / 6.0 + B1 / 12.0 + R1 + r1, 0.0
