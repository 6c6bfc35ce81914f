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
The loop's delay, exactly: the straight run with ``T(t) = -lambda delta_dot(t - tau)`` (numpy).

The torque the plant applies answers an earlier state. About the straight run the loop is
``x' = A x + B T``, ``T(t) = -lambda c x(t - tau)``, and since the damper acts through one
input its characteristic function is a quasi-polynomial::

    chi(s) = P(s) + lambda exp(-s tau) Q(s),   P = det(s I - A),   Q = det(s I - A + B c) - P

(the matrix determinant lemma; ``Q / P = G``, the open loop from T to delta_dot of the seed's
section 10). ``A``, ``B`` are the Jacobians of the plant's own equations
(:func:`shimmy_ros.linear.linearise.linearise`): nothing is typed twice.

- :func:`delay_margin`: on the imaginary axis ``chi`` vanishes where ``|lambda G(j w)| = 1``
  (the loop gain's crossover frequencies) and ``-w tau + arg(lambda G) = pi (mod 2 pi)``;
  each crossover gives a ladder of delays where a pair of roots crosses, always in the same
  direction. Counting the unstable roots from ``tau = 0`` (the closed loop's eigenvalues)
  through every crossing gives each interval of delay where the loop is stable: the delay
  margin is the end of the first, and a loop can regain stability at longer delays. Any
  tyre: the open loop of the string tyre is exact too.
- :class:`DelayedLoop`: ``chi`` itself; its rightmost roots, checked by the argument
  principle, are :mod:`shimmy_ros.linear.delay_roots`'.
- the rig as it runs, stepped at ``dt`` with the delay in whole steps:
  :mod:`shimmy_ros.linear.sampled_loop`.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Any, Callable, Optional, Sequence

import numpy as np
from shimmy_ros.linear import stability
from shimmy_ros.linear.brackets import bracketed_root
from shimmy_ros.linear.linearise import eigenvalues, linearise
from shimmy_ros.model.parameters import ShimmyParams, STRING_TYRES

#: the crossover frequencies are looked for over [W_LO, W_HI] rad/s
W_LO, W_HI, W_SAMPLES = 1e-2, 1e4, 20001
#: the longest delay whose stability intervals are listed, by default [s]
TAU_MAX = 1.0


@dataclass(frozen=True)
class Crossing:
    """A delay at which a pair of roots crosses the imaginary axis."""

    tau: float               #: [s]
    omega: float             #: the crossover frequency [rad/s]
    direction: int           #: +1: into the right half plane as tau grows, -1: out of it


@dataclass
class DelayMargin:
    """The delays a loop survives: every interval of stability up to ``tau_max``."""

    lam: float                       #: the gain [N m s/rad]
    margin: float                    #: the longest delay from 0 that keeps it stable [s]
    omega: float                     #: the crossover frequency where it is lost [rad/s]
    stable_intervals: list           #: [(tau_from, tau_to)] [s], the first from 0
    crossings: list                  #: [Crossing] up to tau_max, in order
    crossovers: list                 #: the loop gain's crossover frequencies [rad/s]
    unstable_at_zero: int            #: roots right of the axis without delay
    tau_max: float = TAU_MAX

    def text(self) -> str:
        """Say the margin and the intervals in words."""
        if self.unstable_at_zero:
            head = (f'the loop is unstable without delay ({self.unstable_at_zero} roots right '
                    f'of the axis at lambda {self.lam:g})')
        elif math.isinf(self.margin):
            head = (f'no delay up to {self.tau_max:g} s destabilises it: the loop gain stays '
                    'below 1 at every frequency')
        else:
            head = (f'delay margin {1e3 * self.margin:.4g} ms at lambda {self.lam:g} (the loop '
                    f'gain crosses 1 at {self.omega:.4g} rad/s, {self.omega / 2 / math.pi:.4g} '
                    'Hz)')
        later = [iv for iv in self.stable_intervals if iv[0] > 0]
        if later:
            head += '; stable again for ' + ', '.join(
                f'{1e3 * a:.4g} to {1e3 * b:.4g} ms' if b < self.tau_max else
                f'{1e3 * a:.4g} ms to past {1e3 * b:.4g} ms (the end of the range)'
                for a, b in later)
        return head

    def as_dict(self) -> dict:
        return {'lambda': self.lam, 'delay_margin': finite_or_none(self.margin),
                'omega_crossover': finite_or_none(self.omega),
                'stable_intervals': [[a, finite_or_none(b)] for a, b in self.stable_intervals],
                'crossings': [{'tau': c.tau, 'omega': c.omega, 'direction': c.direction}
                              for c in self.crossings],
                'crossover_frequencies': self.crossovers,
                'unstable_at_zero_delay': self.unstable_at_zero, 'tau_max': self.tau_max}


def finite_or_none(x: float) -> Optional[float]:
    """Return x as a float, or None where it is not finite (for JSON, which has no inf)."""
    return None if not math.isfinite(x) else float(x)


def open_loop(p: ShimmyParams, omega: Any) -> np.ndarray:
    """Return G(j omega), T -> delta_dot (any tyre; the string tyre's exactly)."""
    return stability.open_loop_response(p, np.asarray(omega, dtype=float))


def open_loop_of(p: ShimmyParams) -> Callable:
    """
    Return G: omega [rad/s] (array) -> G(j omega), made once for ``p``.

    The finite-state tyres' G = Q / P from their polynomials (one linearisation); the string
    tyre's from its exact characteristic matrix at each call.
    """
    if p.tyre_model in STRING_TYRES:
        return lambda w: open_loop(p, w)
    loop = delayed_loop(p, 0.0, 0.0)
    P, Q = loop.P, loop.Q

    def G(w: Any) -> np.ndarray:
        s = 1j * np.asarray(w, dtype=float)
        return np.polyval(Q, s) / np.polyval(P, s)
    return G


def crossover_frequencies(G: Callable, lam: float, w_lo: float = W_LO,
                          w_hi: float = W_HI) -> list:
    """Return every omega [rad/s] in [w_lo, w_hi] where |lambda G(j omega)| = 1, ascending."""
    w = np.geomspace(w_lo, w_hi, W_SAMPLES)
    g = np.log(lam * np.abs(G(w)))
    out = []
    for i in np.nonzero(np.sign(g[:-1]) * np.sign(g[1:]) < 0)[0]:
        out.append(bracketed_root(lambda x: math.log(lam * abs(G(np.array([x]))[0])),
                                  float(w[i]), float(w[i + 1]), 1e-13 * w[i]))
    return out


def polynomial_crossovers(loop: 'DelayedLoop', G: Callable) -> list:
    """
    Return every omega > 0 [rad/s] where |lambda G(j omega)| = 1, exactly, ascending.

    ``|P(j w)|^2 - lambda^2 |Q(j w)|^2`` is the polynomial ``E(s) = P(s) P(-s) - lambda^2
    Q(s) Q(-s)`` at ``s = j w``, even in s: its roots in ``u = s^2`` that are real and
    negative are the crossovers ``w = sqrt(-u)``, every one (no grid to fall between, however
    narrow a resonance). Each is polished on ``log |lambda G|`` where it changes sign; a root
    where it only touches 1 (no crossing) is left out.
    """
    lam = loop.lam

    def mirrored(c: np.ndarray) -> np.ndarray:   # c(-s), highest power first
        return c * (-1.0) ** np.arange(len(c) - 1, -1, -1)
    E = np.polysub(np.polymul(loop.P, mirrored(loop.P)),
                   lam * lam * np.polymul(loop.Q, mirrored(loop.Q)))
    even = np.trim_zeros(E[::-1][::2][::-1], 'f')   # E's terms in s^0, s^2, ...: in u
    out = []
    for u in np.roots(even) if len(even) > 1 else []:
        if u.real >= 0 or abs(u.imag) > 1e-6 * abs(u):
            continue
        w = math.sqrt(-u.real)

        def g(x: float) -> float:
            return math.log(lam * abs(G(np.array([x]))[0]))
        for width in (1e-7, 1e-5, 1e-3):
            a, b = w * (1 - width), w * (1 + width)
            if g(a) * g(b) < 0:
                out.append(bracketed_root(g, a, b, 1e-15 * w))
                break
    return sorted(out)


def _unstable_at_zero(p: ShimmyParams, lam: float) -> int:
    """Count the roots right of the axis without delay."""
    if p.tyre_model in STRING_TYRES:
        return int(np.sum(np.asarray(eigenvalues(p, lam)).real > 0))
    loop = delayed_loop(p, lam, 0.0)
    return int(np.sum(np.linalg.eigvals(loop.A + loop.A1).real > 0))


def delay_margin(p: ShimmyParams, lam: float, tau_max: float = TAU_MAX) -> DelayMargin:
    """
    Return the delay margin of the loop closed by ``lam`` and every stable interval of delay.

    The crossings in delay come from the crossover frequencies; which way each pair goes
    comes from the sign of Re(ds/dtau) on the axis (:func:`_direction`), and the count of
    roots right of the axis at ``tau = 0`` from the closed loop's eigenvalues.
    """
    lam = float(lam)
    unstable = _unstable_at_zero(p, max(lam, 0.0))
    G = open_loop_of(p)
    if lam <= 0:
        omegas: list = []
    elif p.tyre_model in STRING_TYRES:
        omegas = crossover_frequencies(G, lam)
    else:
        omegas = polynomial_crossovers(delayed_loop(p, lam, 0.0), G)
    crossings, firsts = [], []
    for w in omegas:
        phase = float(np.angle(lam * G(np.array([w]))[0]))
        first = ((phase - math.pi) % (2 * math.pi)) / w
        firsts.append(first)
        direction = _direction(G, lam, w, first)
        k = 0
        while first + 2 * math.pi * k / w <= tau_max:
            crossings.append(Crossing(first + 2 * math.pi * k / w, w, direction))
            k += 1
    crossings.sort(key=lambda c: c.tau)
    intervals, count, start = [], unstable, 0.0 if unstable == 0 else None
    for c in crossings:
        count += 2 * c.direction
        if count > 0 and start is not None:
            intervals.append((start, c.tau))
            start = None
        elif count <= 0 and start is None:
            start = c.tau
    if start is not None:   # stable on past tau_max (for ever, with no crossover at all)
        intervals.append((start, tau_max if omegas else math.inf))
    # stable at 0, the first crossing of all is the one that loses it (none goes below 0)
    margin = 0.0 if unstable else (min(firsts) if firsts else math.inf)
    lost = omegas[int(np.argmin(firsts))] if firsts and not unstable else math.nan
    return DelayMargin(lam=lam, margin=margin, omega=lost, stable_intervals=intervals,
                       crossings=crossings, crossovers=omegas, unstable_at_zero=unstable,
                       tau_max=tau_max)


def _direction(G: Callable, lam: float, omega: float, tau: float) -> int:
    """
    Return which way the pair on the axis at j omega goes as the delay grows (+1: right).

    ``chi(s, tau) = 1 + lambda exp(-s tau) G(s)`` divided through by P: ``ds/dtau =
    -(d chi/d tau) / (d chi/d s)``, with dG/ds by a central difference along the axis (G is
    analytic there).
    """
    s = 1j * omega
    h = 1e-6 * max(1.0, omega)
    g, above, below = G(np.array([omega, omega + h, omega - h]))
    dG = (above - below) / (2j * h)
    e = np.exp(-s * tau)
    dchi_dtau = -lam * s * e * g
    dchi_ds = lam * e * (dG - tau * g)
    rate = -dchi_dtau / dchi_ds
    return 1 if rate.real > 0 else -1


# ---------------------------------------------------------------- the quasi-polynomial

@dataclass
class DelayedLoop:
    """``chi(s) = P(s) + lambda exp(-s tau) Q(s)`` of a loop with a finite-state tyre."""

    P: np.ndarray            #: det(s I - A), highest power first
    Q: np.ndarray            #: det(s I - A + B c) - P, the same length
    lam: float
    tau: float
    A: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 0)))
    A1: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 0)))

    def __call__(self, s: Any) -> Any:
        s = np.asarray(s, dtype=complex)
        return np.polyval(self.P, s) + self.lam * np.exp(-s * self.tau) * np.polyval(self.Q, s)

    def derivative(self, s: Any) -> Any:
        s = np.asarray(s, dtype=complex)
        dP, dQ = np.polyder(self.P), np.polyder(self.Q)
        e = np.exp(-s * self.tau)
        return np.polyval(dP, s) + self.lam * e * (np.polyval(dQ, s) -
                                                   self.tau * np.polyval(self.Q, s))

    def size(self, s: Any) -> Any:
        """Return the sum of the moduli of chi's terms at s: what |chi| is small against."""
        s = np.asarray(s, dtype=complex)
        r, e = np.abs(s), np.exp(-s.real * self.tau)
        return np.polyval(np.abs(self.P), r) + abs(self.lam) * e * np.polyval(
            np.abs(self.Q), r) + 1e-300


def delayed_loop(p: ShimmyParams, lam: float, tau: float) -> DelayedLoop:
    """Return the loop's quasi-polynomial (the relaxed, no-slip and Magic Formula tyres)."""
    if p.tyre_model in STRING_TYRES:
        raise ValueError(f'the {p.tyre_model} tyre with a loop delay: its roots are not '
                         'found here (its delay margin is: analyze margin)')
    lin = linearise(p)
    A, B, c = np.asarray(lin.A, float), np.asarray(lin.B, float), np.asarray(lin.c, float)
    P = np.real(np.poly(A))
    Q = np.real(np.poly(A - np.outer(B, c))) - P
    Q[np.abs(Q) < 1e-12 * np.max(np.abs(Q))] = 0.0
    return DelayedLoop(P=P, Q=Q, lam=float(lam), tau=float(tau), A=A,
                       A1=-float(lam) * np.outer(B, c))


def margins_over(p: ShimmyParams, lam: float, name: str, values: Sequence[float]) -> list:
    """Return the delay margin [s] at each value of a model parameter (inf: none lost)."""
    return [delay_margin(p.with_(**{name: float(v)}), lam).margin for v in values]
