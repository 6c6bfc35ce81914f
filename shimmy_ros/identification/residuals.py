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
How far a least-squares fit's residuals can be trusted, and intervals that hold when not.

The textbook covariance of a least-squares estimate, ``s^2 (J^T J)^-1``, assumes residuals
that are independent from sample to sample. A rig's residuals seldom are: model error (a
tyre that is not quite the model's, an integrator that is not the rig's) is smooth in time.
:func:`ljung_box` tests the residuals' whiteness (Ljung and Box, 1978); where they fail it,
:func:`hac_covariance` gives the Newey-West covariance (heteroskedasticity and
autocorrelation consistent, Bartlett kernel; Newey and West, 1987) of the scores
prewhitened by AR(1) (Andrews and Monahan, 1992), its bandwidth by Andrews' (1991) AR(1)
plug-in rule. Pure numpy/scipy; no ROS.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Sequence

import numpy as np

#: residuals whose Ljung-Box p-value is below this are not white
WHITE_P = 0.01
#: the Ljung-Box test looks at this many lags (fewer for a short series)
LAGS = 20
#: the bandwidth is at most this share of the series (beyond it the scores, whose sum is
#: zero at a least-squares optimum, cancel and the covariance shrinks instead of growing)
MAX_BANDWIDTH_SHARE = 0.1


def autocorrelation(x: np.ndarray, lags: int) -> np.ndarray:
    """Return the sample autocorrelation of x at lags 1..lags."""
    x = np.asarray(x, dtype=float) - np.mean(x)
    denom = float(x @ x)
    if denom <= 0:
        return np.zeros(lags)
    return np.array([float(x[k:] @ x[:-k]) / denom for k in range(1, lags + 1)])


def ljung_box(x: np.ndarray, lags: int = LAGS) -> tuple:
    """(Q, p-value, lags) of the Ljung-Box test of white noise on the series x."""
    # chi-squared's survival function from scipy.special (scipy.stats.chi2.sf calls it):
    # importing scipy.stats costs every `shimmy identify` half a second of start-up
    from scipy.special import chdtrc
    n = len(x)
    h = max(1, min(lags, n // 5))
    rho = autocorrelation(x, h)
    q = n * (n + 2) * float(np.sum(rho ** 2 / (n - np.arange(1, h + 1))))
    return q, float(chdtrc(h, q)), h


def andrews_bandwidth(scores: np.ndarray) -> int:
    """
    Return the Bartlett kernel's bandwidth [samples] by Andrews' AR(1) plug-in rule.

    ``scores`` (T, p): each unknown's score series. Capped at MAX_BANDWIDTH_SHARE of T.
    """
    T = len(scores)
    num = den = 0.0
    for g in np.asarray(scores, dtype=float).T:
        g = g - g.mean()
        if not np.any(g):
            continue
        rho = float(np.clip((g[1:] @ g[:-1]) / (g[:-1] @ g[:-1]), -0.99, 0.99))
        s2 = float(np.mean((g[1:] - rho * g[:-1]) ** 2))
        num += 4 * rho ** 2 * s2 ** 2 / ((1 - rho) ** 6 * (1 + rho) ** 2)
        den += s2 ** 2 / (1 - rho) ** 4
    alpha = num / den if den > 0 else 0.0
    L = 1.1447 * (alpha * T) ** (1.0 / 3.0)
    return int(max(1, min(math.ceil(L), MAX_BANDWIDTH_SHARE * T)))


def prewhitened_covariance(scores: np.ndarray) -> tuple:
    """
    (long-run covariance, bandwidth) of score series, prewhitened by AR(1) (Andrews-Monahan).

    Each component's AR(1) coefficient is taken out, the Bartlett sum is taken of what is
    left (with Andrews' bandwidth for it), and the AR(1) put back: strongly correlated
    residuals (coloured sensor noise) are covered at about the stated rate, where the plain
    Bartlett sum falls short.
    """
    g = np.asarray(scores, dtype=float)
    num = np.sum(g[1:] * g[:-1], axis=0)
    den = np.sum(g[:-1] * g[:-1], axis=0)
    rho = np.clip(np.divide(num, den, out=np.zeros_like(num), where=den > 0), -0.97, 0.97)
    e = g[1:] - g[:-1] * rho
    L = andrews_bandwidth(e)
    D = np.diag(1.0 / (1.0 - rho))
    return D @ long_run_covariance(e, L) @ D, L


def long_run_covariance(scores: np.ndarray, bandwidth: int) -> np.ndarray:
    """Return the Bartlett-weighted sum of the scores' autocovariances: S of the sandwich."""
    g = np.asarray(scores, dtype=float)
    S = g.T @ g
    for lag in range(1, bandwidth + 1):
        w = 1.0 - lag / (bandwidth + 1.0)
        G = g[lag:].T @ g[:-lag]
        S += w * (G + G.T)
    return S


@dataclass
class Whiteness:
    """What the residuals' test said, and which covariance the intervals come from."""

    p_value: float        #: the smallest Ljung-Box p-value over the residual channels
    lags: int
    white: bool
    method: str           #: 'jacobian' (white), 'newey-west' or 'noise floor'
    bandwidth: int = 0    #: [samples] of the Newey-West covariance
    widening: float = 1.0  #: its standard errors over the Jacobian's (geometric mean)
    floored: bool = False  #: the residuals are below the noise assumed: intervals at it

    def as_dict(self) -> dict:
        return {'ljung_box_p': self.p_value, 'lags': self.lags, 'white': self.white,
                'interval': self.method, 'bandwidth': self.bandwidth,
                'widening': self.widening, 'below_noise_floor': self.floored}

    def text(self) -> str:
        test = f'Ljung-Box p = {self.p_value:.2g} at {self.lags} lags'
        if self.floored:
            return (f'below the noise the fit assumes at least (1e-5 of the range; {test}): '
                    'intervals at that noise')
        if self.white:
            return f'white ({test}): intervals from the Jacobian'
        if self.method == 'jacobian':
            return f'not white ({test}), but Newey-West is no wider: intervals from the Jacobian'
        return (f'not white ({test}): intervals by Newey-West (HAC, AR(1)-prewhitened, '
                f'bandwidth {self.bandwidth} samples), {self.widening:.2g}x the white-noise ones')


def covariance(stretches: Sequence[list], n_params: int) -> tuple:
    """
    (covariance of the unknowns, Whiteness) of a least-squares fit at its optimum.

    ``stretches``: for each stretch of the fit (independent of each other), a list of its
    residual channels ``(r, J, floor)`` that share its time base: r (T,), their Jacobian J
    (T, n), and the residual the least noise the fit assumes would give (in r's units).

    * Every channel's residuals below its floor (a noise-free recording): the covariance
      that noise would give, never narrower.
    * White residuals: the Jacobian's ``s^2 (J^T J)^-1``.
    * Otherwise Newey-West's sandwich ``H^-1 S H^-1`` (never narrower than the Jacobian's),
      the scores each sample's ``sum of J_c r_c`` over the channels.
    """
    channels = [c for stretch in stretches for c in stretch]
    J = np.vstack([Jc for _, Jc, _ in channels])
    r = np.concatenate([rc for rc, _, _ in channels])
    m, n = J.shape
    tests = [ljung_box(rc) for rc, _, _ in channels if len(rc) > 10]
    p = min((t[1] for t in tests), default=1.0)
    lags = max((t[2] for t in tests), default=0)
    if all(np.sqrt(np.mean(rc ** 2)) < fc for rc, _, fc in channels):
        H = sum(Jc.T @ Jc / fc ** 2 for _, Jc, fc in channels)
        return np.linalg.pinv(H), Whiteness(p, lags, p >= WHITE_P, 'noise floor', floored=True)
    H_inv = np.linalg.pinv(J.T @ J)
    classic = H_inv * float(r @ r) / max(1, m - n)
    if p >= WHITE_P:
        return classic, Whiteness(p, lags, True, 'jacobian')
    S = np.zeros((n, n))
    bandwidth = 0
    for stretch in stretches:
        g = np.sum([Jc * rc[:, None] for rc, Jc, _ in stretch], axis=0)
        S_part, L = prewhitened_covariance(g)
        bandwidth = max(bandwidth, L)
        S += S_part
    hac = H_inv @ S @ H_inv * m / max(1, m - n)
    with np.errstate(invalid='ignore', divide='ignore'):
        ratio = np.sqrt(np.diag(hac)[:n_params] / np.diag(classic)[:n_params])
    ratio = ratio[np.isfinite(ratio) & (ratio > 0)]
    widening = float(np.exp(np.mean(np.log(ratio)))) if len(ratio) else 1.0
    if widening < 1.0:   # the Jacobian's is the wider: keep it (an interval never shrinks)
        return classic, Whiteness(p, lags, False, 'jacobian', bandwidth, 1.0)
    return hac, Whiteness(p, lags, False, 'newey-west', bandwidth, widening)
