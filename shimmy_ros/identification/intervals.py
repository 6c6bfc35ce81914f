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
What follows from a fit, with its interval: eigenvalues, the critical gain, any figure (no ROS).

A figure of the identified parameters carries their covariance through its gradient (central
differences of the figure in each parameter's logarithm), as a 95% interval.
"""
from __future__ import annotations

import math
from typing import Any, Callable, Sequence

import numpy as np
from shimmy_ros.identification.models import from_theta, to_theta
from shimmy_ros.linear.linearise import eigenvalues
from shimmy_ros.linear.stability import crossings, margin, NO_DAMPER, search_range
from shimmy_ros.model import parameters
from shimmy_ros.model.parameters import ShimmyParams


Z95 = 1.959963984540054


def derived(p: ShimmyParams, names: Sequence[str], cov_log: np.ndarray) -> dict:
    """
    Return what follows from the identified model, each with a 95% interval.

    Its eigenvalues (open loop), ``lambda_critical`` (gain margin), and the critical ``k``
    and ``sigma`` (where the shimmy mode crosses into instability or out of it, open
    loop), the intervals carried from the log-parameters' covariance by the gradient.
    """
    ev = eigenvalues(p)
    out: dict[str, Any] = {'eigenvalues': eigenvalue_intervals(p, ev, names, cov_log)}

    def lam_crit(q):
        try:
            return margin(q).lambda_critical
        except ValueError:
            return math.nan

    def first_crossing(param):
        def at(q):
            lo, hi = search_range(param)
            found = crossings(q, NO_DAMPER, param, lo, hi, n=801)
            return found[0].value if found else math.nan
        return at
    figures = {'lambda_critical': lam_crit, 'k_critical': first_crossing('k')}
    if 'sigma' not in parameters.unused_by(p.tyre_model):
        figures['sigma_critical'] = first_crossing('sigma')
    for key, fun in figures.items():
        out[key] = with_interval(fun, p, names, cov_log)
    return out


def _moved(name: str, value: float, h: float) -> float:
    """Return a parameter value moved by h in the fit's coordinate (its logarithm, or itself)."""
    return float(from_theta(name, to_theta(name, value) + h))


def eigenvalue_intervals(p: ShimmyParams, ev: np.ndarray, names: Sequence[str],
                         cov_log: np.ndarray) -> list:
    """Each eigenvalue's real and imaginary part [1/s] with its 95% interval."""
    h = 1e-4
    grads = []
    for name in names:
        moved = eigenvalues(p.with_(**{name: _moved(name, getattr(p, name), h)}))
        # each eigenvalue follows to its nearest neighbour after the small step
        grads.append([(moved[np.argmin(np.abs(moved - e))] - e) / h for e in ev])
    G = np.array(grads, dtype=complex).reshape(len(names), len(ev))
    out = []
    for i, e in enumerate(ev):
        row: dict[str, Any] = {'re': float(e.real), 'im': float(e.imag)}
        for part, g in (('re', G[:, i].real), ('im', G[:, i].imag)):
            se = float(math.sqrt(max(g @ cov_log @ g, 0.0))) if len(g) else 0.0
            value = row[part]
            row[f'{part}_ci95'] = [value - Z95 * se, value + Z95 * se]
        out.append(row)
    return out


def with_interval(fun: Callable[[ShimmyParams], float], p: ShimmyParams, names: Sequence[str],
                  cov_log: np.ndarray) -> dict:
    """fun(p) with its standard error and 95% interval from the log-parameters' covariance."""
    value = fun(p)
    grad = []
    for name in names:
        h = 1e-4
        grad.append((fun(p.with_(**{name: _moved(name, getattr(p, name), h)})) - value) / h)
    g = np.array(grad)
    se = float(math.sqrt(max(g @ cov_log @ g, 0.0))) if len(g) and np.all(np.isfinite(g)) \
        else (0.0 if not len(g) else math.nan)
    return {'value': value, 'stderr': se, 'ci95': [value - Z95 * se, value + Z95 * se]}
