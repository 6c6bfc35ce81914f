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
How many roots a characteristic function has in a box: the argument principle (numpy).

The roots of a delay equation are found from an approximation (a pseudospectral model) and
settled by Newton on the exact equation; what says that none was missed is a second method
that shares nothing with the first: the winding number of the exact function ``f(s)``
(``det M(s)``, entire) around a rectangle counts its zeros inside, with their multiplicity.
The contour is sampled adaptively: an edge is bisected wherever the argument turns by more
than :data:`TURN` between two samples, so no turn of the argument is skipped.

:func:`strip_bound` gives the box's height: for ``M(s) = s I - K(s)`` with ``K`` bounded on
a right half plane, no root lies there with ``|s|`` beyond the bound, so the rectangle up to
it holds every root right of its left edge.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
import math
from typing import Callable, Optional

import numpy as np

#: the most the argument may turn between two samples of the contour [rad]
TURN = 0.3
#: samples an edge starts with, and the most the whole contour may take
START_SAMPLES, MOST_SAMPLES = 256, 400_000


class CountFailed(ValueError):
    """The contour could not be resolved (a root on it, or too many samples needed)."""


@dataclass(frozen=True)
class RootCount:
    """The zeros of f in the box ``left < Re s < right``, ``|Im s| < top``."""

    zeros: int          #: counted with their multiplicity
    left: float         #: [1/s]
    right: float        #: [1/s]
    top: float          #: [rad/s]
    samples: int        #: points of the contour evaluated

    def says(self) -> str:
        """Say the count and its box, in words."""
        return (f'the argument principle on the exact equation counts {self.zeros} in '
                f'{self.left:.4g} < Re s < {self.right:.4g} 1/s, |Im s| < {self.top:.4g} rad/s')


def count_zeros(f: Callable[[np.ndarray], np.ndarray], left: float, right: float,
                top: float, delay: float = 0.0) -> RootCount:
    """
    Count the zeros of an entire function ``f`` (vectorised over s) inside the rectangle.

    ``delay`` [s]: the longest delay in ``f`` (its terms ``exp(-s tau)`` turn by ``tau`` per
    unit of Im s): the first samples are close enough that no such turn falls between two
    of them, so the bisection never misses a turn by aliasing. The rectangle is walked
    anticlockwise; raises :class:`CountFailed` when a zero lies on the contour or the
    argument cannot be followed within :data:`MOST_SAMPLES`.
    """
    corners = [complex(left, -top), complex(right, -top), complex(right, top),
               complex(left, top), complex(left, -top)]
    total, samples = 0.0, 0
    for a, b in zip(corners[:-1], corners[1:]):
        first = max(START_SAMPLES, int(abs(b - a) * delay / (TURN / 2)) + 1)
        if first > MOST_SAMPLES - samples:
            raise CountFailed(f'the box is too large to follow its delay of {delay:.3g} s '
                              f'within {MOST_SAMPLES} samples')
        turn, n = _turn_along(f, a, b, first, MOST_SAMPLES - samples)
        total += turn
        samples += n
    return _whole_winding(total, 0.05, RootCount(zeros=0, left=left, right=right, top=top,
                                                 samples=samples))


def _whole_winding(total: float, tolerance: float, box: 'RootCount') -> 'RootCount':
    """Return ``box`` with the zeros the argument's total change counts (a whole number)."""
    winding = total / (2 * math.pi)
    if abs(winding - round(winding)) > tolerance:
        raise CountFailed(f'the winding number {winding:.6g} is not a whole number')
    return replace(box, zeros=int(round(winding)))


def _turn_along(f: Callable, a: complex, b: complex, first: int, budget: int) -> tuple:
    """Return the argument's change along the segment a -> b, and the samples it took."""
    t = np.linspace(0.0, 1.0, first + 1)
    values = _values(f, a + (b - a) * t)
    while True:
        step = np.angle(values[1:] / values[:-1])
        coarse = np.abs(step) > TURN
        if not coarse.any():
            return float(np.sum(step)), len(t)
        if len(t) + int(coarse.sum()) > budget:
            raise CountFailed(f'the argument of the characteristic function turns too fast '
                              f'to follow within {MOST_SAMPLES} samples (a root on the '
                              'contour?)')
        mid = (t[:-1][coarse] + t[1:][coarse]) / 2
        if np.min(np.diff(t)[coarse]) < 1e-15:
            raise CountFailed('a root lies on the contour')
        t_new = np.concatenate([t, mid])
        v_new = np.concatenate([values, _values(f, a + (b - a) * mid)])
        order = np.argsort(t_new, kind='stable')
        t, values = t_new[order], v_new[order]


def _values(f: Callable, s: np.ndarray) -> np.ndarray:
    values = np.asarray(f(s), dtype=complex)
    if not np.all(np.isfinite(values)) or np.any(values == 0):
        raise CountFailed('the characteristic function is zero or not finite on the contour')
    return values


def strip_bound(K_abs: np.ndarray) -> float:
    """
    |s| past which ``s I - K(s)`` is regular, from ``K_abs`` >= |K(s)| entrywise.

    ``K_abs`` bounds every entry's modulus over the half plane considered. ``s I - K(s)`` is
    singular only where s is an eigenvalue of K(s), so where ``|s| <= rho(K(s))``; and the
    spectral radius of a matrix is at most that of any nonnegative matrix dominating it
    entrywise (Perron-Frobenius): ``rho(K(s)) <= rho(K_abs)``, the bound returned.
    """
    return float(np.max(np.abs(np.linalg.eigvals(np.asarray(K_abs, dtype=float)))))


#: the samples an edge starts with when the derivative bounds the step
BOUNDED_START = 64


def count_zeros_bounded(f: Callable[[np.ndarray], np.ndarray],
                        slope: Callable[[np.ndarray, np.ndarray], np.ndarray],
                        left: float, right: float, top: float,
                        most: int = MOST_SAMPLES, bottom: Optional[float] = None) -> RootCount:
    """
    Count the zeros of an entire ``f`` in the rectangle, no turn of its argument skipped.

    ``slope(a, b)`` bounds ``|f'|`` on each segment ``a -> b`` (arrays). Where ``|f|`` at
    an end of a segment of length h exceeds ``slope * h``, f stays in a disc about that value
    that holds no zero, so the argument turns by less than pi/2 along the segment and its
    principal value is its turn: a segment is bisected until that holds for it. Provable,
    not a heuristic of the step (:func:`count_zeros`), up to the rounding of f. The box is
    ``bottom < Im s < top`` where ``bottom`` is given (by default ``-top``).
    """
    low = -top if bottom is None else bottom
    corners = [complex(left, low), complex(right, low), complex(right, top),
               complex(left, top), complex(left, low)]
    total, samples = 0.0, 0
    for a, b in zip(corners[:-1], corners[1:]):
        turn, n = _turn_bounded(f, slope, a, b, most - samples)
        total += turn
        samples += n
    return _whole_winding(total, 1e-6, RootCount(zeros=0, left=left, right=right, top=top,
                                                 samples=samples))


def _turn_bounded(f: Callable, slope: Callable, a: complex, b: complex, budget: int) -> tuple:
    """Return the argument's change along a -> b, each step proved below pi/2, and samples."""
    t = np.linspace(0.0, 1.0, BOUNDED_START + 1)
    values = _values(f, a + (b - a) * t)
    length = abs(b - a)
    while True:
        s = a + (b - a) * t
        reach = slope(s[:-1], s[1:]) * length * np.diff(t)
        near = np.maximum(np.abs(values[:-1]), np.abs(values[1:]))
        coarse = ~(reach < 0.9 * near)
        if not coarse.any():
            return float(np.sum(np.angle(values[1:] / values[:-1]))), len(t)
        if len(t) + int(coarse.sum()) > budget:
            raise CountFailed(f'the argument of the characteristic function cannot be '
                              f'followed within {MOST_SAMPLES} samples (a root on the contour?)')
        if np.min(np.diff(t)[coarse]) < 1e-14:
            raise CountFailed('a root lies on the contour')
        mid = (t[:-1][coarse] + t[1:][coarse]) / 2
        t_new = np.concatenate([t, mid])
        v_new = np.concatenate([values, _values(f, a + (b - a) * mid)])
        order = np.argsort(t_new, kind='stable')
        t, values = t_new[order], v_new[order]
