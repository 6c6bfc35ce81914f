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
Crossings and charts of the loop with its delay, in any parameter of the loop (numpy).

What :func:`shimmy_ros.linear.stability.crossings` and :func:`~shimmy_ros.linear.stability.chart`
do for the loop without delay, for ``T(t) = -lambda delta_dot(t - tau)`` with the damper's
delay ``tau`` held: the loop's characteristic function is the quasi-polynomial of
:mod:`shimmy_ros.linear.loop_delay`, with infinitely many roots, and two methods that share
nothing but the linearisation decide the stability:

- the verdict, stable or not at the delay ``tau``, comes from the delay margin
  (:func:`shimmy_ros.linear.loop_delay.delay_margin`): the loop gain's crossover frequencies,
  the ladders of delays where a pair crosses, the count of unstable roots from ``tau = 0``;
  a crossing in the parameter is where that verdict changes, found on a grid and refined by
  bisection on the verdict;
- each crossing is then checked on the rightmost roots of the exact equation
  (:func:`shimmy_ros.linear.delay_roots.rightmost_roots`: pseudospectral candidates settled
  by Newton on ``chi``): one of them must lie on the imaginary axis at the crossover
  frequency. A chart's growth rate is that rightmost root's real part, and its sign is
  checked against the verdict at every point.

The finite-state tyres only: the string tyre's roots with a loop delay are not found here.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Optional

import numpy as np
from shimmy_ros.linear import delay_roots as dr
from shimmy_ros.linear import loop_delay as ld
from shimmy_ros.linear.stability import search_grid
from shimmy_ros.model.arrays import Values
from shimmy_ros.model.control import Damper, with_value
from shimmy_ros.model.parameters import ShimmyParams, STRING_TYRES

#: grid points a crossing search in a parameter looks over (each a delay margin, ~3 ms)
GRID = 401
#: bisection steps refining a crossing (a grid cell / 2^BISECT: 1e-12 of the range)
BISECT = 40
#: a root of the exact equation is on the axis at the crossover when this near (relative)
ON_AXIS = 1e-6
#: the most points of a chart with a delay (each its rightmost roots, ~20 ms)
MAX_CHART_POINTS = 2500


def refuse_string(p: ShimmyParams, what: str) -> None:
    """Raise ValueError for the string tyre: its roots with a loop delay are not found here."""
    if p.tyre_model in STRING_TYRES:
        raise ValueError(f'{what} with a loop delay: not for the {p.tyre_model} tyre (its '
                         'roots with a loop delay are not found here; margin and critical '
                         'loop_delay take it)')


def stable_at(p: ShimmyParams, damper: Damper) -> bool:
    """Say if the loop is stable with the damper's delay, from its delay margin's intervals."""
    tau, lam = float(damper.delay), float(damper.linear_gain)
    m = ld.delay_margin(p, lam, tau_max=2.0 * tau + 0.1)
    return any(a <= tau < b for a, b in m.stable_intervals)


def rightmost(p: ShimmyParams, damper: Damper, count: int = 2) -> dr.DelayRoots:
    """
    Return the rightmost roots of the loop with the damper's delay (checked, as listed).

    Without a gain the delay delays nothing: the open loop's eigenvalues. ValueError where no
    root settles.
    """
    gain = float(damper.linear_gain)
    found = dr.rightmost_roots(p, gain, float(damper.delay) if gain > 0 else 0.0, count)
    if not len(found.roots):
        raise ValueError(f'no root of the delayed loop settled at lambda {gain:g}, delay '
                         f'{float(damper.delay):g} s ({found.note})')
    return found


@dataclass(frozen=True)
class DelayedCrossing:
    """A value of a parameter where a pair of roots of the delayed loop crosses the axis."""

    value: float       #: the parameter's value at the crossing
    omega: float       #: the crossover frequency [rad/s]
    direction: str     #: 'destabilising' (unstable above) | 'stabilising' (stable above)
    root: complex      #: the root of the exact equation found on the axis there [1/s]

    def as_dict(self) -> dict:
        return {'value': self.value, 'omega': self.omega, 'direction': self.direction,
                'root_on_axis': {'re': self.root.real, 'im': self.root.imag}}


def _verdict(p: ShimmyParams, damper: Damper, param: str):
    def stable(x: float) -> bool:
        return stable_at(*with_value(p, damper, param, float(x)))
    return stable


def delayed_crossings(p: ShimmyParams, damper: Damper, param: str, lo: float, hi: float,
                      n: int = GRID) -> list:
    """
    Return every value of ``param`` in [lo, hi] where the delayed loop's stability changes.

    The verdict of the delay margin on a grid of ``n`` (a change within one cell and back is
    not seen), each change bisected to ~1e-12 of the range, then checked on the exact
    equation (:func:`check_on_axis`; ValueError where the two disagree).
    """
    refuse_string(p, f'critical {param}')
    grid = search_grid(lo, hi, n)
    if param == 'lambda':   # the gains with a root on the axis, exactly: the verdict changes
        # only there, so once between each two of them is enough (none missed between cells)
        ends = [lo] + gains_on_axis(p, float(damper.delay), lo, hi) + [hi]
        grid = np.union1d(grid, [0.5 * (a + b) for a, b in zip(ends[:-1], ends[1:])])
    stable = _verdict(p, damper, param)
    flags = [stable(x) for x in grid]
    out = []
    for i in range(len(grid) - 1):
        if flags[i] == flags[i + 1]:
            continue
        a, b = float(grid[i]), float(grid[i + 1])
        for _ in range(BISECT):
            mid = 0.5 * (a + b)
            if mid in (a, b):
                break
            if stable(mid) == flags[i]:
                a = mid
            else:
                b = mid
        x = 0.5 * (a + b)
        px, dx = with_value(p, damper, param, x)
        omega, root = check_on_axis(px, dx, param, x)
        out.append(DelayedCrossing(value=x, omega=omega, root=root,
                                   direction='stabilising' if flags[i + 1] else 'destabilising'))
    return out


def gains_on_axis(p: ShimmyParams, tau: float, lo: float, hi: float) -> list:
    """
    Return every gain lambda in [lo, hi] that puts a root of the delayed loop on the axis.

    ``tau`` [s]: the loop delay; there the stability can change; ascending.

    On the axis ``chi(j w) = P(j w) + lambda exp(-j w tau) Q(j w) = 0`` gives
    ``lambda = h(w) = -P(j w) exp(j w tau) / Q(j w)``: a gain where h is real and in [lo, hi]
    (at s = 0, ``-P(0) / Q(0)``). The sign changes of sin(arg h) are looked for on a grid
    fine against the phase's turn ``tau`` per rad/s and geometric near 0, up to the
    frequency past which ``|h|`` stays above ``hi``, then settled by bisection.
    """
    loop = ld.delayed_loop(p, 0.0, 0.0)
    P, Q = loop.P, loop.Q

    def h(w: Any) -> Any:
        jw = 1j * np.asarray(w, dtype=float)
        return -np.polyval(P, jw) * np.exp(jw * tau) / np.polyval(Q, jw)

    out = [-P[-1] / Q[-1]] if Q[-1] != 0 else []
    w = np.geomspace(ld.W_LO * 1e-2, ld.W_HI, ld.W_SAMPLES)
    with np.errstate(divide='ignore', invalid='ignore'):
        near = w[np.abs(h(w)) <= 4.0 * hi]
        top = min(ld.W_HI, 2.0 * float(near[-1])) if len(near) else 0.0
        step = min(0.005, 0.1 / max(tau, 1e-9))
        w = np.union1d(w[w <= top], np.arange(0.0, top, step)[1:])
        sin = np.sin(np.angle(h(w)))
    for i in np.nonzero(np.sign(sin[:-1]) * np.sign(sin[1:]) < 0)[0]:
        a, b = float(w[i]), float(w[i + 1])
        for _ in range(60):
            mid = 0.5 * (a + b)
            if np.sign(np.sin(np.angle(h(mid)))) == np.sign(sin[i]):
                a = mid
            else:
                b = mid
        out.append(float(np.real(h(0.5 * (a + b)))))
    return sorted(g for g in out if np.isfinite(g) and lo <= g <= hi)


def check_on_axis(p: ShimmyParams, damper: Damper, param: str = '', x: float = math.nan) -> tuple:
    """
    Return (omega, the root on the axis) at a crossing: the delay margin's and the roots' agree.

    The delay margin puts a crossing at the damper's delay with a crossover frequency omega;
    a root of the exact equation (pseudospectral, settled by Newton) must be at j omega.
    """
    tau, lam = float(damper.delay), float(damper.linear_gain)
    roots = rightmost(p, damper, 8).roots
    through_zero = roots[(roots.imag == 0) & (np.abs(roots) < ON_AXIS)]
    if len(through_zero):   # a real root through s = 0: chi(0) holds no delay
        return 0.0, complex(through_zero[0])
    if not lam > 0:   # no torque to delay: an eigenvalue of the open loop crosses
        z = complex(roots[int(np.argmin(np.abs(roots.real)))])
        if not abs(z.real) < ON_AXIS * (1.0 + abs(z)):
            raise ValueError(f'the stability changes at {param} = {x:.9g} but no eigenvalue '
                             f'is on the axis there (nearest {z:.6g})')
        return abs(z.imag), z
    m = ld.delay_margin(p, lam, tau_max=2.0 * tau + 0.1)
    if not m.crossings:
        raise ValueError(f'the stability with the loop delay changes at {param} = {x:.9g} but '
                         'its delay margin has no crossing there: no crossing is given')
    c = min(m.crossings, key=lambda c: abs(c.tau - tau))
    z = complex(roots[int(np.argmin(np.abs(roots - 1j * c.omega)))])
    if not abs(z - 1j * c.omega) < ON_AXIS * (1.0 + c.omega):
        raise ValueError(f'the stability with the loop delay changes at {param} = {x:.9g} by '
                         f'its delay margin (crossover {c.omega:.6g} rad/s) but no root of the '
                         f'exact equation is on the axis there (nearest {z:.6g}): the two '
                         'methods disagree, no crossing is given')
    return float(c.omega), z


def delayed_growth(p: ShimmyParams, damper: Damper, param: Optional[str] = None,
                   values: Optional[Values] = None) -> np.ndarray:
    """Return the real part of the delayed loop's rightmost root [1/s] at each value."""
    if param is None:
        return np.array([float(rightmost(p, damper).roots[0].real)])
    return np.array([float(rightmost(*with_value(p, damper, param, float(x))).roots[0].real)
                     for x in np.asarray(values, dtype=float)])


@dataclass
class DelayedChart:
    """A stability chart of the delayed loop over two parameters, each point checked."""

    growth: np.ndarray       #: (len(y), len(x)) the rightmost root's real part [1/s]
    stable: np.ndarray       #: (len(y), len(x)) the delay margin's verdict
    boundary: list           #: [(x, y)] exact crossings along the chart's grid lines
    disagree: list           #: [(x, y)] where the growth's sign and the verdict differ
    tau: float               #: the loop delay [s]


def delayed_chart(p: ShimmyParams, damper: Damper, x_param: str, x_values: Values,
                  y_param: str, y_values: Values, lines: int = 12, n: int = 61) -> DelayedChart:
    """
    Map the delayed loop's growth rate over x by y, with its verdict and exact boundary.

    The boundary is found along up to ``lines`` grid lines each way (``n`` points each); a
    point whose rightmost root's sign and delay margin's verdict differ is listed.
    """
    refuse_string(p, 'chart')
    xs, ys = np.asarray(x_values, float), np.asarray(y_values, float)
    growth = np.zeros((len(ys), len(xs)))
    stable = np.zeros((len(ys), len(xs)), dtype=bool)
    disagree = []
    for j, y in enumerate(ys):
        for i, x in enumerate(xs):
            q, d = with_value(p, damper, x_param, float(x))
            q, d = with_value(q, d, y_param, float(y))
            growth[j, i] = float(rightmost(q, d).roots[0].real)
            stable[j, i] = stable_at(q, d)
            if stable[j, i] != (growth[j, i] < 0):
                disagree.append((float(x), float(y)))
    return DelayedChart(growth=growth, stable=stable, disagree=disagree,
                        boundary=_boundary(p, damper, x_param, xs, y_param, ys, lines, n),
                        tau=float(damper.delay))


def _boundary(p: Any, damper: Any, xn: str, xs: np.ndarray, yn: str, ys: np.ndarray,
              lines: int, n: int) -> list:
    """Return the crossings along up to ``lines`` grid lines in each direction, sorted in x."""
    pts = set()
    for x in np.linspace(xs[0], xs[-1], min(len(xs), lines)):
        q, d = with_value(p, damper, xn, float(x))
        pts |= {(float(x), c.value) for c in delayed_crossings(q, d, yn, ys[0], ys[-1], n)}
    for y in np.linspace(ys[0], ys[-1], min(len(ys), lines)):
        q, d = with_value(p, damper, yn, float(y))
        pts |= {(c.value, float(y)) for c in delayed_crossings(q, d, xn, xs[0], xs[-1], n)}
    return sorted(pts)
