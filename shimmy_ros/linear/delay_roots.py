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
3. Where the count exceeds the roots listed in the box, the model is made finer (more nodes)
   and tried again; where it still does not agree, the result says so and carries no verdict.

The verdict (:attr:`DelayRoots.verdict`) is the sign of the rightmost root, and is given only
when the count agreed: then no root lies right of the ones listed.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Optional

import numpy as np
from shimmy_ros.linear.loop_delay import delay_margin, DelayMargin, DelayedLoop, delayed_loop, TAU_MAX
from shimmy_ros.linear.root_count import count_zeros_bounded, CountFailed
from shimmy_ros.model.parameters import ShimmyParams, STRING_TYRES

#: rightmost roots listed (conjugates counted twice)
ROOTS = 8
#: Chebyshev nodes of the history in the pseudospectral model, the least and the most tried
NODES, MOST_NODES = 48, 192
#: a root settled when |chi| is this small against the moduli of its terms
SETTLED = 1e-10
NEWTON_STEPS = 40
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
        """True where the count was made and equals the roots listed in its box."""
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

    The model starts with enough nodes to resolve roots up to ``|s| tau`` of about 50, and
    doubles them while the count finds more roots than were listed.
    """
    nodes = max(NODES, int(24 + 40 * loop.tau))
    while True:
        found = _attempt(loop, count, nodes)
        if found.none_missed or loop.tau <= 0 or 2 * nodes > MOST_NODES or \
                found.count is None or found.count < found.listed_in_box:
            return found
        nodes *= 2


def _attempt(loop: DelayedLoop, count: int, nodes: int) -> DelayRoots:
    """List the rightmost roots from one model of ``nodes`` nodes, and count them."""
    if loop.tau <= 0:
        candidates = np.linalg.eigvals(loop.A + loop.A1)
    else:
        candidates = pseudospectral(loop, nodes)
    settled = settle(loop, candidates)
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


def settle(loop: DelayedLoop, candidates: np.ndarray) -> np.ndarray:
    """Newton on chi from each candidate; keep those that settle, once each, rightmost first."""
    out: list = []
    for s0 in candidates:
        s = complex(s0)
        for _ in range(NEWTON_STEPS):
            step = complex(loop(s) / loop.derivative(s))
            if not np.isfinite(step):
                break
            s -= step
            if abs(step) < 1e-14 * max(1.0, abs(s)):
                break
        if not np.isfinite(s) or residual(loop, s) > SETTLED:
            continue
        if abs(s.imag) < 1e-9 * max(1.0, abs(s)):
            s = complex(s.real, 0.0)
        if not any(abs(s - r) < 1e-7 * max(1.0, abs(r)) for r in out):
            out.append(s)
    roots = np.array(out, dtype=complex)
    return roots[np.argsort(-roots.real - 1e-9 * roots.imag)] if len(roots) else roots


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
    common = dict(roots=roots, residuals=residual(loop, roots), box=(left, right, top),
                  listed_in_box=inside, tau=loop.tau, nodes=nodes)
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
    return np.polyval(dP, r) + abs(loop.lam) * e * (np.polyval(dQ, r) +
                                                     loop.tau * np.polyval(Q, r))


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


#: the margin is checked on the roots this far (relative) either side of it
EITHER_SIDE = 1e-3


@dataclass
class MarginCheck:
    """A delay margin checked on the roots: stable just before it, unstable just after."""

    margin: DelayMargin                  #: from the crossover frequencies
    before: Optional[DelayRoots] = None  #: the roots at (1 - EITHER_SIDE) x the margin
    after: Optional[DelayRoots] = None   #: at (1 + EITHER_SIDE) x it, or at tau_max
    note: str = ''                       #: why no check was made, where none was

    @property
    def agrees(self) -> bool:
        """True where the roots say what the margin says, each by a count that agreed."""
        m = self.margin
        if self.before is None and self.after is None:
            return False
        if m.unstable_at_zero:
            return self.after is not None and self.after.verdict == 'unstable'
        if math.isinf(m.margin):
            return self.after is not None and self.after.verdict == 'stable'
        return self.before is not None and self.after is not None and \
            self.before.verdict == 'stable' and self.after.verdict == 'unstable'

    def text(self) -> str:
        """Say what the roots say of the margin, in words."""
        if self.note:
            return f'not checked on the roots: {self.note}'
        parts, m = [], self.margin
        late = 'with no delay' if m.unstable_at_zero else \
            f'at {m.tau_max:g} s' if math.isinf(m.margin) else 'just after it'
        for name, r in (('just before it', self.before), (late, self.after)):
            if r is not None:
                z = r.rightmost
                parts.append(f'{name} ({1e3 * r.tau:.6g} ms) the rightmost root is '
                             f'{z.real:+.3g} {z.imag:+.5g}i 1/s: '
                             f'{r.verdict or "verdict unknown: " + r.unknown_reason}')
        how = 'checked on the roots' if self.agrees else 'the roots DISAGREE with it'
        return f'{how}: ' + '; '.join(parts)

    def as_dict(self) -> dict:
        return {'agrees': self.agrees, 'text': self.text(),
                'before': None if self.before is None else self.before.as_dict(),
                'after': None if self.after is None else self.after.as_dict()}


def checked_margin(p: ShimmyParams, lam: float, tau_max: float = TAU_MAX) -> MarginCheck:
    """
    Return the delay margin of the loop closed by ``lam``, checked on the delayed loop's roots.

    The margin comes from the crossover frequencies (:func:`delay_margin`); the check is the
    rightmost root, counted, just either side of it: the sign of its real part must change
    there. Where no delay up to ``tau_max`` destabilises, the roots at ``tau_max``; where the
    loop is unstable without delay, the roots at no delay.
    """
    m = delay_margin(p, lam, tau_max=tau_max)
    if p.tyre_model in STRING_TYRES:
        return MarginCheck(margin=m, note='the string tyre\'s roots with a loop delay are not '
                           'found here')
    if m.unstable_at_zero:
        return MarginCheck(margin=m, after=rightmost_roots(p, lam, 0.0))
    if math.isinf(m.margin):
        return MarginCheck(margin=m, after=rightmost_roots(p, lam, tau_max))
    return MarginCheck(margin=m, before=rightmost_roots(p, lam, m.margin * (1 - EITHER_SIDE)),
                       after=rightmost_roots(p, lam, m.margin * (1 + EITHER_SIDE)))
