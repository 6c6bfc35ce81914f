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
Stability analysis of the linearised shimmy model (pure numpy/scipy; no ROS).

Everything here comes from :func:`shimmy_ros.linear.linearise.linearise`, the Jacobian of the very
equations the plant integrates, and is vectorised over parameter values: a sweep is one
batched eigenvalue call. What the seed does with ``linmod`` + ``eig`` loops, ``margin``
and ``nyquist`` (sections 6-10), and more: exact crossings by root finding, stability charts
over a plane of two parameters, and tuning of the damping gain.

The loop is a plant (:class:`ShimmyParams`) and a damper (:class:`Damper`): what its
linearisation sees of the damper is its gain (:attr:`Damper.linear_gain`). A swept or searched
"parameter" is any the linearisation sees, the model's or the damper's, set by
:func:`shimmy_ros.model.control.with_value`.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Optional

import numpy as np
from shimmy_ros.linear import string_delay
from shimmy_ros.linear.brackets import bracketed_root
from shimmy_ros.linear.linearise import eigenvalues, linearise
from shimmy_ros.model import control, parameters
from shimmy_ros.model.arrays import Values
from shimmy_ros.model.control import Damper, with_value
from shimmy_ros.model.parameters import ShimmyParams

#: parameters that can be swept or searched: the model's numeric ones and the damper's the
#: linearisation sees (its gain)
SWEEPABLE = parameters.NUMERIC + control.LINEAR
OSC = 1e-6  #: |Im| above this counts as oscillatory [rad/s]
#: the open loop: no damper at all
NO_DAMPER = Damper(0.0)


def brentq(*args: Any, **kwargs: Any) -> float:
    """Find a root with scipy's brentq, imported when first needed (0.15 s to import)."""
    from scipy.optimize import brentq as scipy_brentq
    return scipy_brentq(*args, **kwargs)


def batch_eigenvalues(p: ShimmyParams, damper: Damper = NO_DAMPER, param: Optional[str] = None,
                      values: Optional[Values | float] = None) -> np.ndarray:
    """
    Eigenvalues (N, n) of the loop's linear model for N values of ``param``.

    Sorted by descending real part in each row; one row when ``param`` is None.
    """
    values = np.atleast_1d(np.asarray(0.0 if param is None else values, dtype=float))
    return _eigenvalues_at(p, damper, {param: values} if param else {}, values.shape)


def _eigenvalues_at(p: ShimmyParams, damper: Damper, arrays: dict, shape) -> np.ndarray:
    """:func:`model.eigenvalues` of the loop with some of its parameters given as arrays."""
    for name, values in arrays.items():
        p, damper = with_value(p, damper, name, values)
    gain = np.broadcast_to(np.asarray(damper.linear_gain, dtype=float), shape)
    ev = eigenvalues(p, gain)
    return np.broadcast_to(ev, shape + ev.shape[-1:])


def describe(ev: complex) -> dict:
    """One eigenvalue with frequency [Hz], period [s] and damping ratio."""
    re, im = float(ev.real), float(ev.imag)
    mag = math.hypot(re, im)
    osc = abs(im) > OSC
    return {'re': re, 'im': im,
            'freq_hz': abs(im) / (2 * math.pi) if osc else 0.0,
            'period_s': 2 * math.pi / abs(im) if osc else None,
            'zeta': -re / mag if mag > 0 else None}


def eig_table(p: ShimmyParams, damper: Damper = NO_DAMPER) -> list:
    """Return the loop's eigenvalues, each as :func:`describe` says it (roots found only)."""
    return [describe(z) for z in batch_eigenvalues(p, damper)[0] if np.isfinite(z)]


def growth_rate(p: ShimmyParams, damper: Damper = NO_DAMPER, param: Optional[str] = None,
                values: Optional[Values | float] = None) -> np.ndarray:
    """Real part of the least-damped eigenvalue [1/s] for each value (> 0: unstable)."""
    return batch_eigenvalues(p, damper, param, values)[..., 0].real


def search_range(param: str) -> tuple:
    """Return the default range [lo, hi] of a crossing search in ``param`` (wide)."""
    info = control.INFO[param] if param in control.INFO else parameters.INFO[param]
    return info.search if info.search is not None else (info.min, info.max)


def search_grid(lo: float, hi: float, n: int = 4001) -> np.ndarray:
    if lo > 0 and hi / lo > 20:
        return np.geomspace(lo, hi, n)
    return np.linspace(lo, hi, n)


@dataclass
class Crossing:
    value: float       #: parameter value at the crossing
    omega: float       #: crossing frequency [rad/s] (0 for a real eigenvalue through 0)
    direction: str     #: 'destabilising' (unstable above) | 'stabilising' (stable above)


def _scalar_growth(p, damper, param):
    def g(x):
        return float(growth_rate(p, damper, param, [x])[0])
    return g


def crossings(p: ShimmyParams, damper: Damper, param: str, lo: float, hi: float,
              n: int = 4001) -> list:
    """
    Every value of ``param`` in [lo, hi] where an eigenvalue crosses the imaginary axis.

    A batched grid finds the sign changes of the largest real part; each is refined by
    regula falsi (:func:`bracketed_root`, no scipy.optimize to import on a sweep's path) to
    ~1e-14 relative, far beyond the six significant figures promised.
    """
    grid = search_grid(lo, hi, n)
    g = growth_rate(p, damper, param, grid)
    f = _scalar_growth(p, damper, param)
    out = []
    for i in np.nonzero(np.sign(g[:-1]) * np.sign(g[1:]) < 0)[0]:
        a, b = grid[i], grid[i + 1]
        ends = f(a), f(b)
        if not ends[0] * ends[1] < 0:   # the batch and a single set disagree: say so
            raise ValueError(
                f'the growth rate changes sign between {param} = {a:.6g} and {b:.6g} in the '
                f'batch ({g[i]:+.4g}, {g[i + 1]:+.4g} 1/s) but not when each is solved alone '
                f'({ends[0]:+.4g}, {ends[1]:+.4g} 1/s): the rightmost root is not resolved '
                'there')
        x = bracketed_root(f, float(a), float(b), xtol=1e-14 * max(abs(a), 1.0))
        ev = batch_eigenvalues(p, damper, param, [x])[0]
        k = int(np.nanargmin(np.abs(ev.real)))
        out.append(Crossing(value=float(x), omega=float(abs(ev[k].imag)),
                            direction='destabilising' if g[i + 1] > g[i] else 'stabilising'))
    return out


# --------------------------------------------------------------------------------------------
# Open loop T -> delta_dot: Nyquist and gain margin (section 10)
# --------------------------------------------------------------------------------------------

def open_loop_response(p: ShimmyParams, omega: Values | float) -> np.ndarray:
    """
    G(j omega) of the open loop from torque T [N m] to delta_dot [rad/s].

    The string tyre's exactly, from its characteristic matrix (its delay in closed form).
    """
    if p.tyre_model in parameters.STRING_TYRES:
        return string_delay.open_loop_response(p, omega)
    lin = linearise(p)
    omega = np.atleast_1d(np.asarray(omega, dtype=float))
    n = lin.A.shape[-1]
    M = 1j * omega[:, None, None] * np.eye(n) - lin.A
    x = np.linalg.solve(M, np.broadcast_to(lin.B, omega.shape + (n,))[..., None])[..., 0]
    return x @ lin.c


@dataclass
class Margin:
    lambda_critical: float
    omega_crossover: float
    real_axis_crossing: float       #: G(j omega_crossover), real and negative [rad/(N m s)]
    closed_loop_poles: np.ndarray
    phase_crossovers: list          #: every (omega, Re G) with Im G = 0, Re G < 0


def margin(p: ShimmyParams, w_lo: float = 1e-2, w_hi: float = 1e4) -> Margin:
    """
    Find the damping gain lambda that brings T = -lambda delta_dot to the stability limit.

    The closed loop's characteristic equation is 1 + lambda G(s) = 0: on the imaginary axis
    it holds where G(j omega) is real and negative, at lambda = -1 / G(j omega) (the seed's
    lambda = 1/a, which MATLAB's ``margin`` reports as the gain margin). Of those phase
    crossovers, the critical gain is the one at which the closed loop is on the limit
    (checked by its eigenvalues), the smallest such gain.
    """
    w = np.geomspace(w_lo, w_hi, 20001)
    G = open_loop_response(p, w)
    im = G.imag
    found = []
    for i in np.nonzero(np.sign(im[:-1]) * np.sign(im[1:]) < 0)[0]:
        wc = brentq(lambda x: open_loop_response(p, [x])[0].imag, w[i], w[i + 1],
                    xtol=1e-14 * w[i], rtol=1e-15, maxiter=200)
        re = open_loop_response(p, [wc])[0].real
        if re < 0:
            found.append((float(wc), float(re)))
    candidates = []
    for wc, re in found:
        lam = -1.0 / re
        poles = batch_eigenvalues(p, Damper(lam))[0]
        if abs(poles[0].real) < 1e-6 * max(1.0, abs(poles[0])):
            candidates.append((lam, wc, re, poles))
    if not candidates:
        raise ValueError('no gain puts the closed loop on the stability limit '
                         '(no phase crossover of T -> delta_dot on the negative real axis)')
    lam, wc, re, poles = min(candidates, key=lambda c: c[0])
    return Margin(lambda_critical=float(lam), omega_crossover=float(wc),
                  real_axis_crossing=float(re), closed_loop_poles=poles,
                  phase_crossovers=found)


def tune_factor(p: ShimmyParams, factor: float) -> float:
    """Return lambda = factor x the critical gain [N m s/rad]."""
    return factor * margin(p).lambda_critical


def shimmy_zeta(p: ShimmyParams, lam: Values | float) -> np.ndarray:
    """Damping ratio of the least-damped oscillatory mode for each lam."""
    ev = batch_eigenvalues(p, NO_DAMPER, control.LINEAR[0], lam)
    re = np.where(np.abs(ev.imag) > OSC, ev.real, -np.inf)
    i = np.argmax(re, axis=-1)
    z = np.take_along_axis(ev, i[..., None], -1)[..., 0]
    return -z.real / np.abs(z)


def tune_zeta(p: ShimmyParams, zeta: float, lam_max: float = 1e5) -> float:
    """Smallest lambda [N m s/rad] that gives the shimmy mode the damping ratio ``zeta``."""
    grid = np.concatenate([[0.0], np.geomspace(1e-3, lam_max, 4000)])
    z = shimmy_zeta(p, grid) - zeta
    idx = np.nonzero(np.sign(z[:-1]) * np.sign(z[1:]) <= 0)[0]
    if len(idx) == 0:
        raise ValueError(f'no lambda in [0, {lam_max:g}] gives the shimmy mode zeta = {zeta:g} '
                         f'(it reaches at most {np.max(z + zeta):.4f})')
    i = idx[0]
    return float(brentq(lambda x: float(shimmy_zeta(p, [x])[0]) - zeta, grid[i], grid[i + 1],
                        xtol=1e-12, maxiter=200))


# --------------------------------------------------------------------------------------------
# Stability chart over two parameters
# --------------------------------------------------------------------------------------------

def chart(p: ShimmyParams, damper: Damper, x_param: str, x_values: Values,
          y_param: str, y_values: Values) -> np.ndarray:
    """Growth rate [1/s] of the least-damped mode on the grid (len(y), len(x)), batched."""
    X, Yv = np.meshgrid(np.asarray(x_values, float), np.asarray(y_values, float))
    ev = _eigenvalues_at(p, damper, {x_param: X.ravel(), y_param: Yv.ravel()},
                         X.ravel().shape)
    return ev[..., 0].real.reshape(X.shape)


def _line_crossings(p, damper, fixed_param, fixed_value, free_param, lo, hi, n):
    px, dx = with_value(p, damper, fixed_param, float(fixed_value))
    return [c.value for c in crossings(px, dx, free_param, lo, hi, n=n)]


def chart_boundary(p: ShimmyParams, damper: Damper, x_param: str, x_values: Values,
                   y_param: str, y_values: Values, n: int = 801) -> list:
    """
    Exact boundary points (x, y) of the stable region, found by root finding.

    Along every grid line in both directions (x fixed: crossings in y; y fixed: crossings
    in x), so that both steep and flat parts of the boundary are found. Sorted along x.
    """
    x_values = np.asarray(x_values, float)
    y_values = np.asarray(y_values, float)
    pts = set()
    for x in x_values:
        for y in _line_crossings(p, damper, x_param, x, y_param, y_values[0], y_values[-1], n):
            pts.add((float(x), float(y)))
    for y in y_values:
        for x in _line_crossings(p, damper, y_param, y, x_param, x_values[0], x_values[-1], n):
            pts.add((float(x), float(y)))
    return sorted(pts)


# --------------------------------------------------------------------------------------------
# Where the relaxed approximation of the string tyre fails
# --------------------------------------------------------------------------------------------

#: the three tyres compared: the string, and the relaxed tyre with sigma or with sigma + a
#: (Pacejka's usual match of the string's relaxation length)
COMPARED = ('stretched_string', 'relaxed_sigma', 'relaxed_sigma_plus_a')


@dataclass
class TyreComparison:
    speeds: np.ndarray        #: [m/s]
    growth: dict              #: {COMPARED name: growth rate of the rightmost root [1/s]}
    omega: dict               #: {COMPARED name: its frequency [rad/s]}
    crossings: dict           #: {COMPARED name: [Crossing in v]}
    disagree: list            #: [(v_lo, v_hi, {name: stable})] where the verdicts differ


#: with the brush tyre: it, the string (sigma) and the relaxed tyre with sigma = a (the
#: brush's relaxation length)
COMPARED_BRUSH = ('brush', 'stretched_string', 'relaxed_a')


def compared_tyres(p: ShimmyParams) -> dict:
    """Return the three models compared ({COMPARED name: ShimmyParams}), from ``p``'s a, sigma."""
    a = p.tyre_contact_half_length
    if p.tyre_model == 'brush':
        return {'brush': p, 'stretched_string': p.with_(tyre_model='stretched_string'),
                'relaxed_a': p.with_(tyre_model='relaxed', sigma=a)}
    return {'stretched_string': p.with_(tyre_model='stretched_string'),
            'relaxed_sigma': p.with_(tyre_model='relaxed'),
            'relaxed_sigma_plus_a': p.with_(tyre_model='relaxed', sigma=p.sigma + a)}


def compare_tyres(p: ShimmyParams, damper: Damper, speeds: Values) -> TyreComparison:
    """
    Set the string tyre's rightmost root beside the relaxed tyre's (sigma, sigma + a) over v.

    The stability boundaries are each model's exact crossings in v; ``disagree`` lists the
    speed intervals between consecutive boundaries where the three verdicts are not the same.
    """
    speeds = np.asarray(speeds, dtype=float)
    growth, omega, found = {}, {}, {}
    for name, q in compared_tyres(p).items():
        ev = batch_eigenvalues(q, damper, 'v', speeds)
        osc = np.where(np.abs(ev.imag) > OSC, ev.real, -np.inf)
        growth[name] = ev[:, 0].real
        top = np.take_along_axis(ev, np.argmax(osc, axis=-1)[:, None], -1)[:, 0]
        omega[name] = np.abs(top.imag)
        grid = max(4 * len(speeds), 401)
        found[name] = crossings(q, damper, 'v', speeds[0], speeds[-1], n=grid)
    edges = sorted({speeds[0], speeds[-1], *(c.value for cs in found.values() for c in cs)})
    disagree: list = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        mid = 0.5 * (lo + hi)
        verdict = {name: bool(growth_rate(q, damper, 'v', [mid])[0] < 0)
                   for name, q in compared_tyres(p).items()}
        if len(set(verdict.values())) > 1:
            if disagree and disagree[-1][1] == lo and disagree[-1][2] == verdict:
                disagree[-1] = (disagree[-1][0], hi, verdict)
            else:
                disagree.append((lo, hi, verdict))
    return TyreComparison(speeds=speeds, growth=growth, omega=omega, crossings=found,
                          disagree=disagree)
