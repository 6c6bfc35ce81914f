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
The rightmost roots of the delayed loop, and the check that none is missed (numpy).

``chi(s) = P(s) + lambda exp(-s tau) Q(s)`` (:class:`shimmy_ros.linear.loop_delay.DelayedLoop`).

1. Candidates: a pseudospectral model of the delay equation (Breda, Maset and Vermiglio: the
   history on Chebyshev nodes); Newton on ``chi`` settles them, and only those that settle
   (``|chi|`` below :data:`SETTLED` of the moduli of its terms) are listed.
2. The check, which shares nothing with the candidates: a root with ``Re s >= left`` has
   ``|P(s)| = |lambda| |exp(-s tau)| |Q(s)| <= |lambda| exp(-left tau) |Q(s)|``, and with P
   monic that fails for ``|s|`` past the positive root ``R`` of ``r^n - sum_i (|p_i| +
   |lambda| exp(-left tau) |q_i|) r^(n-i)`` (a Cauchy bound). So every root right of
   ``left`` lies in the box ``left < Re s < R``, ``|Im s| < R``, and the argument principle
   counts them there, each step of the argument proved below pi/2 from a bound of ``|chi'|``
   (:func:`shimmy_ros.linear.root_count.count_zeros_bounded`).
3. Where the count exceeds the roots listed in the box, the box is split and each part
   counted until the parts that hold the missing roots are small enough for Newton from
   their corners (:func:`fill`); where the count still does not agree, the result says so
   and carries no verdict.

The verdict (:attr:`DelayRoots.verdict`) is the sign of the rightmost root, and is given only
when the count agreed: then no root lies right of the ones listed.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Optional

import numpy as np
from shimmy_ros.linear.loop_delay import delayed_loop, DelayedLoop
from shimmy_ros.linear.root_count import count_zeros_bounded, CountFailed
from shimmy_ros.model.parameters import ShimmyParams

#: rightmost roots listed (conjugates counted twice)
ROOTS = 8
#: Chebyshev nodes of the history in the pseudospectral model, the least
NODES = 48
#: a root settled when |chi| is this small against the moduli of its terms
SETTLED = 1e-10
NEWTON_STEPS = 40
#: the chain's candidates reach as high as a root right of -CHAIN_LEFT / tau could lie
CHAIN_LEFT = 5.0
#: how often the roots the count saw and the list missed are looked for; off the middle
FILLS, SPLIT = 4, 0.0137
#: a root this close to the axis (relative to |s|) gives no verdict of either sign
ON_AXIS = 1e-9


@dataclass
class DelayRoots:
    """The rightmost roots of a delayed loop, and how we know none is missed."""

    roots: np.ndarray        #: settled on chi, by descending real part [1/s]
    residuals: np.ndarray    #: |chi(root)| over the moduli of its terms, each root
    count: Optional[int]     #: the argument principle's count in the box (None: not made)
    box: tuple               #: (left, right, top) [1/s, 1/s, rad/s]
    listed_in_box: int       #: of the roots listed, how many lie in the box
    tau: float = 0.0         #: the delay [s]
    nodes: int = 0           #: the Chebyshev nodes of the model that gave the candidates
    note: str = ''           #: why the count was not made, where it was not

    @property
    def none_missed(self) -> bool:
        """Say whether the count was made and equals the roots listed in its box."""
        return self.count is not None and self.count == self.listed_in_box and \
            len(self.roots) > 0

    @property
    def rightmost(self) -> complex:
        """Return the rightmost root listed [1/s] (nan where none settled)."""
        return complex(self.roots[0]) if len(self.roots) else complex('nan')

    @property
    def verdict(self) -> Optional[str]:
        """Return 'stable', 'unstable' or 'on the stability limit'; None: no check passed."""
        if not self.none_missed:
            return None
        z = self.rightmost
        if abs(z.real) <= ON_AXIS * max(1.0, abs(z)):
            return 'on the stability limit'
        return 'stable' if z.real < 0 else 'unstable'

    @property
    def unknown_reason(self) -> str:
        """Say why no verdict is given ('' where one is)."""
        if self.count is None:
            return f'the count could not be made ({self.note})'
        if not len(self.roots):
            return 'no root settled on the characteristic function'
        if self.count != self.listed_in_box:
            return (f'the argument principle counts {self.count} roots in the box and '
                    f'{self.listed_in_box} are listed there, so roots may be missed')
        return ''

    def says(self) -> str:
        """Say the check in words."""
        left, right, top = self.box
        if self.count is None:
            return f'not counted: {self.note}'
        agree = 'none missed' if self.none_missed else \
            f'they do not agree with the {self.listed_in_box} listed there'
        return (f'the argument principle on the exact equation counts {self.count} in '
                f'{left:.4g} < Re s < {right:.4g} 1/s, |Im s| < {top:.4g} rad/s (every root '
                f'right of {left:.4g} 1/s lies in it): {agree}')

    def verdict_text(self) -> str:
        """Say the verdict with what it was checked over, or that it is unknown and why."""
        if self.verdict is None:
            return f'verdict unknown: {self.unknown_reason}'
        z = self.rightmost
        return (f'{self.verdict}: the rightmost root of all is {z.real:+.6g} '
                f'{z.imag:+.6g}i 1/s (checked by the count over every root right of '
                f'{self.box[0]:.4g} 1/s)')

    def as_dict(self) -> dict:
        return {'roots': [{'re': float(z.real), 'im': float(z.imag)} for z in self.roots],
                'residuals': [float(r) for r in self.residuals], 'count': self.count,
                'box': {'left': self.box[0], 'right': self.box[1], 'top': self.box[2]},
                'listed_in_box': self.listed_in_box, 'none_missed': self.none_missed,
                'check': self.says(), 'verdict': self.verdict,
                **({} if self.verdict else {'verdict_unknown': self.unknown_reason}),
                'nodes': self.nodes}


def rightmost_roots(p: ShimmyParams, lam: float, tau: float, count: int = ROOTS) -> DelayRoots:
    """Return the ``count`` rightmost roots of the loop closed by lam with a delay tau [s]."""
    return rightmost_of(delayed_loop(p, lam, tau), count)


def rightmost_of(loop: DelayedLoop, count: int = ROOTS) -> DelayRoots:
    """
    Return the ``count`` rightmost roots of any delayed loop (its A and A1 given), checked.

    The model starts with enough nodes to resolve roots up to ``|s| tau`` of about 50, the
    chain's candidates (:func:`chain`) reach as high as a root right of ``-CHAIN_LEFT / tau``
    can lie; while the count finds more roots than were listed, :func:`fill` finds them.
    """
    nodes = max(NODES, int(24 + 40 * loop.tau))
    top = reach(loop, -CHAIN_LEFT / loop.tau) if loop.tau > 0 else 0.0
    if loop.tau <= 0:
        return _attempt(loop, count, nodes, np.linalg.eigvals(loop.A + loop.A1))
    candidates = np.concatenate([pseudospectral(loop, nodes), chain(loop, top)])
    for _ in range(FILLS):
        found = _attempt(loop, count, nodes, candidates)
        if found.none_missed or found.count is None or found.count < found.listed_in_box:
            return found
        more = fill(loop, found)     # the count saw roots the candidates missed: find them
        if not len(more):
            return found
        candidates = np.concatenate([found.roots, more, candidates])
    return found


def _attempt(loop: DelayedLoop, count: int, nodes: int, candidates: np.ndarray) -> DelayRoots:
    """List the rightmost roots settled from the candidates, and count them."""
    settled = settle(loop, candidates, keep=count + 40)
    while count < len(settled) and abs(settled[count].real - settled[count - 1].real) <= \
            1e-7 * max(1.0, abs(settled[count])):
        count += 1   # not a pair cut in two, nor two roots of one real part parted
    return _checked(loop, settled[:count], settled[count:], nodes)


def pseudospectral(loop: DelayedLoop, nodes: int) -> np.ndarray:
    """Return the eigenvalues of the loop's history on Chebyshev nodes over [-tau, 0]."""
    from shimmy_ros.linear.string_roots import chebyshev
    n = loop.A.shape[0]
    x, D, _ = chebyshev(nodes)
    D = D * (2.0 / loop.tau)            # theta = tau (x - 1) / 2: d/dtheta = (2 / tau) d/dx
    size = n * (nodes + 1)
    M = np.zeros((size, size))
    M[:n, :n] = loop.A                  # x'(t) = A x(t) + A1 x(t - tau): node 0 is theta = 0
    M[:n, n * nodes:] = loop.A1         # node N is theta = -tau
    M[n:, :] = np.kron(D[1:, :], np.eye(n))   # the history moves: dq/dt = dq/dtheta
    ev = np.linalg.eigvals(M)
    keep = np.abs(ev) * loop.tau < 0.6 * nodes   # the resolved ones
    ev = ev[keep]
    return ev[np.argsort(-ev.real)]


def moduli(loop: DelayedLoop, s: Any) -> Any:
    """Return the sum of the moduli of chi's terms at s: what |chi| is small against."""
    s = np.asarray(s, dtype=complex)
    r = np.abs(s)
    e = np.exp(-s.real * loop.tau)
    return np.polyval(np.abs(loop.P), r) + abs(loop.lam) * e * np.polyval(np.abs(loop.Q), r) \
        + 1e-300


def residual(loop: DelayedLoop, s: Any) -> Any:
    """Return |chi(s)| over the moduli of its terms (about 1e-16 at a root, 1 far from one)."""
    return np.abs(loop(s)) / moduli(loop, s)


def settle(loop: DelayedLoop, candidates: np.ndarray, keep: int = 10 ** 9) -> np.ndarray:
    """
    Newton on chi from each candidate (all at once); those that settle, once each.

    Rightmost first, at most ``keep`` of them (the rightmost are those the count needs).
    """
    s = np.array(candidates, dtype=complex)
    with np.errstate(all='ignore'):
        for _ in range(NEWTON_STEPS):
            step = loop(s) / loop.derivative(s)
            step = np.where(np.isfinite(step), step, 0.0)
            s = s - step
            if np.all(np.abs(step) < 1e-14 * np.maximum(1.0, np.abs(s))):
                break
        s = s[np.isfinite(s)]
        s = s[residual(loop, s) <= SETTLED]
    s = np.where(np.abs(s.imag) < 1e-9 * np.maximum(1.0, np.abs(s)), s.real + 0j, s)
    s = s[np.argsort(-s.real - 1e-9 * s.imag)]
    out: list = []
    for z in s:
        tol = 1e-7 * max(1.0, abs(z))
        same = (r for r in reversed(out) if r.real - z.real <= tol)   # sorted: only these
        if not any(abs(z - r) < 1e-7 * max(1.0, abs(r)) for r in same):
            out.append(complex(z))
            if len(out) >= keep:
                break
    return np.array(out, dtype=complex)


def fill(loop: DelayedLoop, found: DelayRoots, most_boxes: int = 400) -> np.ndarray:
    """
    Return roots the count saw in the box and the list has not, found box by box.

    The upper half of the box (chi is real on the real axis: a root's conjugate is one) is
    split in four while a part counts more roots than are known in it; Newton from the
    centre and the corners of a part settles them. Each part's count is the argument
    principle's, as the box's; a part whose contour meets a root is given up.
    """
    left, right, top = found.box
    known = list(found.roots)
    out: list = []
    boxes = [(left, right, -SPLIT * (1 + abs(left)), top)]
    while boxes and most_boxes > 0:
        most_boxes -= 1
        a, b, lo, hi = boxes.pop()
        try:
            n = count_zeros_bounded(loop, lambda x, y: slope(loop, x, y), a, b, hi,
                                    most=20000, bottom=lo).zeros
        except CountFailed:
            continue
        inside = [z for z in known if a < z.real < b and lo < z.imag < hi]
        if n <= len(inside):
            continue
        starts = np.array([complex(x, y) for x in (a, 0.5 * (a + b), b)
                           for y in (lo, 0.5 * (lo + hi), hi)])
        for z in settle(loop, starts):
            if a < z.real < b and lo < z.imag < hi and \
                    not any(abs(z - r) < 1e-7 * max(1.0, abs(r)) for r in known):
                known += [z, z.conjugate()]
                out += [z, z.conjugate()]
        inside = [z for z in known if a < z.real < b and lo < z.imag < hi]
        if n > len(inside) and max(b - a, hi - lo) > 1e-9 * (1 + abs(b) + abs(hi)):
            xm, ym = a + (0.5 + SPLIT) * (b - a), lo + (0.5 + SPLIT) * (hi - lo)
            boxes += [(a, xm, lo, ym), (xm, b, lo, ym), (a, xm, ym, hi), (xm, b, ym, hi)]
    return np.array(out, dtype=complex)


def chain(loop: DelayedLoop, top: float, most: int = 20000) -> np.ndarray:
    """
    Return candidates on the chain of roots far from the origin, up to ``|Im s| < top``.

    There ``P ~ s^n`` and ``Q ~ q s^m`` (their leading terms), so ``s^d = -lambda q exp(-s
    tau)`` with ``d = n - m``: ``s = (d / tau) W_k(c tau / d)`` for each d-th root c of
    ``-lambda q`` and every branch k of Lambert's W (what a pseudospectral model of a given
    size cannot resolve: the roots high up the chain).
    """
    nz = np.nonzero(loop.Q)[0]
    if loop.tau <= 0 or loop.lam == 0 or not len(nz):
        return np.zeros(0, dtype=complex)
    from scipy.special import lambertw   # here: scipy.special takes a while to import
    d = int(nz[0])                       # Q's leading term is s^(n - d)
    q = complex(-loop.lam * loop.Q[nz[0]])
    K = min(most, int(top * loop.tau / (2 * math.pi * d)) + 3)
    out = []
    for j in range(d):
        c = abs(q) ** (1.0 / d) * np.exp(1j * (np.angle(q) + 2 * math.pi * j) / d)
        for k in range(-K, K + 1):
            out.append(d / loop.tau * complex(lambertw(c * loop.tau / d, k)))
    return np.array(out, dtype=complex)


def _checked(loop: DelayedLoop, roots: np.ndarray, beyond: np.ndarray,
             nodes: int) -> DelayRoots:
    """
    Count the zeros of chi right of the last root listed: every root there lies in the box.

    The box's left edge lies halfway to the next root found (``beyond``, not listed), or a
    little left of the last listed where none was found; its right edge and height are the
    bound on |s| of every root right of the left edge (:func:`reach`).
    """
    if not len(roots):
        return DelayRoots(roots=roots, residuals=np.zeros(0), count=None,
                          box=(0.0, 0.0, 0.0), listed_in_box=0, tau=loop.tau, nodes=nodes,
                          note='no root settled on the characteristic function')
    last = float(roots.real.min())
    nxt = float(beyond.real.max()) if len(beyond) else -math.inf
    left = 0.5 * (last + nxt) if nxt > -math.inf else last - 0.05 * (1.0 + abs(last))
    top = reach(loop, left)
    right = top
    inside = int(np.sum((roots.real > left) & (roots.real < right) & (np.abs(roots.imag) < top)))
    common = {'roots': roots, 'residuals': residual(loop, roots), 'box': (left, right, top),
              'listed_in_box': inside, 'tau': loop.tau, 'nodes': nodes}
    try:
        got = count_zeros_bounded(loop, lambda a, b: slope(loop, a, b), left, right, top)
    except CountFailed as exc:
        return DelayRoots(count=None, note=str(exc), **common)
    return DelayRoots(count=got.zeros, **common)


def reach(loop: DelayedLoop, left: float) -> float:
    """
    Return R [1/s]: no zero of chi with ``Re s >= left`` has ``|s| >= R`` (a Cauchy bound).

    A zero has ``|P(s)| = |lambda| |exp(-s tau)| |Q(s)|`` and ``|exp(-s tau)| <= exp(-left
    tau)``; with P monic of degree n, ``|s|^n <= sum_i (|p_i| + |lambda| e |q_i|)
    |s|^(n-i)`` holds only below the one positive root of the polynomial of those moduli.
    """
    e = math.exp(min(-left * loop.tau, 700.0))
    coeffs = np.abs(loop.P[1:]) + abs(loop.lam) * e * np.abs(loop.Q[1:])
    bound = np.concatenate(([1.0], -coeffs))
    radius = float(np.max(np.abs(np.roots(bound)))) if len(coeffs) else 0.0
    return 1.05 * radius + 1.0


def slope(loop: DelayedLoop, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """
    Bound |chi'| on each segment a -> b.

    ``chi' = P' + lambda exp(-s tau) (Q' - tau Q)``; on the segment ``|s| <= max(|a|, |b|)``
    (a disc is convex) and ``|exp(-s tau)| <= exp(-tau min(Re a, Re b))``, and a polynomial is
    bounded by the polynomial of its coefficients' moduli at that radius.
    """
    r = np.maximum(np.abs(a), np.abs(b))
    e = np.exp(-loop.tau * np.minimum(a.real, b.real))
    dP, dQ = np.abs(np.polyder(loop.P)), np.abs(np.polyder(loop.Q))
    Q = np.abs(loop.Q)
    delayed = np.polyval(dQ, r) + loop.tau * np.polyval(Q, r)
    return np.polyval(dP, r) + abs(loop.lam) * e * delayed


def shimmy_growth(p: ShimmyParams, lam: float, tau: float, nodes: int = 24) -> complex:
    """
    Return the delayed loop's least damped oscillatory root [1/s] (its shimmy mode).

    The pseudospectral candidates settled by Newton on chi, without the argument principle's
    count (what a study's column takes, run by run; :func:`rightmost_roots` checks).
    """
    loop = delayed_loop(p, lam, tau)
    if tau <= 0:
        ev = np.linalg.eigvals(loop.A + loop.A1)
    else:
        ev = settle(loop, pseudospectral(loop, max(nodes, int(8 + 3 * 40 * tau)))[:8])
    osc = ev[ev.imag > 1e-6]
    return complex(osc[np.argmax(osc.real)]) if len(osc) else complex('nan')
