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
The loop's effective delay, from a recording: the lag that best explains the torque (numpy).

A damper's torque answers the fork rate: ``T(t) = -g delta_dot(t - L)``. Given the two sampled
alike (the rig's joint_states carry both: the fork's velocity, and as its effort the torque
the plant applied in the step that led to the state), the lag is the shift ``L`` (whole
samples, then between them by a parabola through the least squares' profile) for which a
least-squares fit of ``T`` on the shifted rate leaves the least residual. Its 95% interval is
where the profile stays within the chi-square bound of one parameter (3.84 times the residual
variance) of its least. The saturated damper is left out: only samples below the torque's
largest tenth are used, where the law is linear.

The profile over every lag at once is a set of correlations, taken by FFT
(:func:`residual_profile`), and settled on direct fits at its least (:func:`fit_at`). Samples
come in pieces (a segment each, parted again at gaps and non-finite samples): a sample is
paired only within its piece, each piece has its own gain.

With the plant's own recording the lag is the loop's delay plus the plant's one step (the
answer to state k is applied from state k to k + 1, and shows in state k + 1's effort):
``loop_delay = L - dt``, never below 0 (:meth:`LoopLag.delay`). Where the lag explains the
torque poorly (R^2 at most :data:`MIN_R2`: jitter, lost answers) no delay is read from it
(:attr:`LoopLag.explains`: the one rule the report and ``shimmy identify`` share).
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional

import numpy as np

#: the longest lag looked for [s], and the fewest samples a fit takes
MAX_LAG_S, MIN_SAMPLES = 0.5, 200
#: the share of the largest |T| above which a sample may be saturated (left out)
LINEAR_SHARE = 0.9
#: the least R^2 at which the lag is said to explain the torque: below it (jitter, lost
#: answers, another law than T = -g delta_dot) no delay is read from the data
MIN_R2 = 0.9
#: a step between two samples longer than this many of their interval parts the pieces
GAP_SAMPLES = 1.5
#: a piece with fewer samples than this is left out (a file with a bad sample every few)
MIN_PIECE = 20


@dataclass(frozen=True)
class LoopLag:
    """The lag of the torque behind the fork rate it answers, with its interval."""

    lag: float               #: [s]
    low: float               #: its 95% interval [s]
    high: float
    gain: float              #: the fitted g of T = -g delta_dot(t - L) [N m s/rad]
    r2: float                #: of the fit at the lag
    dt: float                #: the samples' interval [s]
    samples: int

    @property
    def explains(self) -> bool:
        """Say if the lag explains the torque well enough to read a delay from (R^2 > MIN_R2)."""
        return bool(self.r2 > MIN_R2)

    def why_not(self) -> str:
        """Say why no delay is read from it ('' where one is)."""
        if self.explains:
            return ''
        return (f'the best lag ({1e3 * self.lag:.3f} ms) explains the torque poorly (R^2 '
                f'{self.r2:.4f}, at most {MIN_R2:g}): the torque is not one delayed answer to '
                'the fork rate (jitter, lost answers, another law)')

    def text(self) -> str:
        return (f'the torque lags the fork rate it answers by {1e3 * self.lag:.3f} ms (95% '
                f'{1e3 * self.low:.3f} to {1e3 * self.high:.3f} ms; gain {self.gain:.5g} N m '
                f's/rad, R^2 {self.r2:.4f}, {self.samples} samples)')

    def delay(self, step: float) -> 'LoopDelay':
        """
        Return the loop's delay: the lag less the plant's ``step`` [s], at least 0.

        The plant applies each answer a step after the state it answers, so a lag under a
        step is no delay at all: the value and the interval are clipped at 0 (and say so).
        """
        value, low, high = self.lag - step, self.low - step, self.high - step
        return LoopDelay(value=max(0.0, value), low=max(0.0, low), high=max(0.0, high),
                         step=step, clipped=min(value, low, high) < 0)

    def as_dict(self) -> dict:
        return {'lag': self.lag, 'interval': [self.low, self.high], 'gain': self.gain,
                'r2': self.r2, 'dt': self.dt, 'samples': self.samples}


@dataclass(frozen=True)
class LoopDelay:
    """The loop's delay read from a lag: the lag less the plant's step, clipped at 0."""

    value: float             #: [s]
    low: float               #: its 95% interval [s]
    high: float
    step: float              #: the plant's step taken off [s]
    clipped: bool            #: the value or the interval fell below 0 and was clipped

    def text(self) -> str:
        said = (f'a loop delay of {1e3 * self.value:.3f} ms (95% {1e3 * self.low:.3f} to '
                f'{1e3 * self.high:.3f} ms)')
        if self.clipped:
            said += (f'; clipped at 0: the lag less the step ({1e3 * self.step:g} ms) went below '
                     '0, and an answer is never applied before its state')
        return said


def loop_lag(t: np.ndarray, rate: np.ndarray, torque: np.ndarray,
             max_lag: float = MAX_LAG_S, pieces: Optional[np.ndarray] = None
             ) -> Optional[LoopLag]:
    """
    Return the lag of ``torque`` behind ``rate`` (sampled alike at ``t``), or None.

    ``pieces``: a label per sample (default one piece): a sample is paired only with one of
    its own piece, each piece has its own gain and offset (another segment's lambda), and
    the lag is shared. Non-finite samples and gaps in ``t`` part the pieces too.
    """
    t, rate, torque = (np.asarray(x, dtype=float) for x in (t, rate, torque))
    ok = np.isfinite(t) & np.isfinite(rate) & np.isfinite(torque)
    label = _labels(t, ok, pieces)
    if np.count_nonzero(ok) < MIN_SAMPLES:
        return None
    dt = float(np.median(np.diff(t[ok])))
    peak = float(np.max(np.abs(torque[ok])))
    if not dt > 0 or not peak > 0:
        return None
    use = ok & (np.abs(np.where(ok, torque, 0.0)) < LINEAR_SHARE * peak)
    use &= np.bincount(label)[label] >= MIN_PIECE   # crumbs between bad samples: left out
    rate, torque = np.where(ok, rate, 0.0), np.where(ok, torque, 0.0)
    lags = np.arange(0, min(int(max_lag / dt), len(t) // 2) + 1)
    msr = residual_profile(rate, torque, use, label, int(lags[-1]))
    if not np.any(np.isfinite(msr)):
        return None
    k, fits = _settled(msr, lambda j: fit_at(rate, torque, use, label, j))
    frac = _vertex(msr, k)
    sse, gain, n, total, dof = fits[k]
    if not dof >= 1:
        return None
    var = sse / dof
    # the chi-square bound on the sum, 3.84 var, is 3.84 var / dof on the variance
    inside = lags[msr <= msr[k] + 3.84 * var / dof]
    return LoopLag(lag=(k + frac) * dt, low=max(0.0, (inside.min() - 0.5) * dt),
                   high=(inside.max() + 0.5) * dt, gain=gain,
                   r2=1.0 - sse / total if total > 0 else math.nan, dt=dt, samples=n)


def _settled(msr: np.ndarray, fit) -> tuple:
    """
    Return (the lag of least residual, {lag: its direct fit}), ``msr`` corrected in place.

    The profile's least, then the direct fits at it and its neighbours (the profile is
    summed by FFT, to rounding of its largest terms), walked downhill on those.
    """
    k = int(np.nanargmin(msr))
    fits: dict = {}
    for _ in range(len(msr)):
        for j in (k - 1, k, k + 1):
            if 0 <= j < len(msr) and j not in fits:
                fits[j] = fit(j)
                msr[j] = fits[j][0] / fits[j][4] if fits[j][4] >= 1 else math.inf
        best = min((j for j in fits if abs(j - k) <= 1), key=lambda j: msr[j])
        if best == k:
            return k, fits
        k = best
    return k, fits


def _labels(t: np.ndarray, ok: np.ndarray, pieces: Optional[np.ndarray]) -> np.ndarray:
    """Return each sample's piece: the given label, parted again at bad samples and gaps."""
    given = np.zeros(len(t), dtype=int) if pieces is None else np.asarray(pieces)
    step = np.diff(t)
    dt = float(np.median(step[np.isfinite(step)])) if np.any(np.isfinite(step)) else 0.0
    with np.errstate(invalid='ignore'):
        gap = ~(step <= GAP_SAMPLES * dt) if dt > 0 else np.zeros(len(step), dtype=bool)
    new = np.concatenate(([True], (given[1:] != given[:-1]) | gap | ~ok[1:] | ~ok[:-1]))
    return np.cumsum(new)


def residual_profile(rate: np.ndarray, torque: np.ndarray, use: np.ndarray,
                     label: np.ndarray, most: int) -> np.ndarray:
    """
    Return the residual variance of :func:`fit_at` at every lag 0 to ``most``.

    Its sum over the degrees of freedom left (the pairs less two for each piece's gain and
    offset), not the sum: a longer lag has fewer pairs in each piece, and so a smaller sum,
    that does not fit better (the more so with many short pieces).

    All lags at once: each piece's sums over its pairs (i, i - k) are correlations, taken by
    FFT (a 10-minute recording's 500 lags in a fraction of a second, not a minute).
    """
    out = np.zeros(most + 1)
    dof = np.zeros(most + 1)   # pairs less two (gain, offset) for each piece counted
    starts = np.concatenate(([0], np.nonzero(np.diff(label))[0] + 1, [len(label)]))
    for a, b in zip(starts[:-1], starts[1:]):
        m = b - a
        top = min(most, m - 1)
        if not use[a:b].any():
            continue
        u = use[a:b].astype(float)
        r, T = rate[a:b], torque[a:b] * u
        size = 1 << int(m + top).bit_length()
        Fr, Fr2 = np.fft.rfft(r, size), np.fft.rfft(r * r, size)
        Fu, FT = np.fft.rfft(u, size), np.fft.rfft(T, size)

        def corr(F: np.ndarray, G: np.ndarray) -> np.ndarray:   # sum_i f_i g_(i-k)
            return np.fft.irfft(F * np.conj(G), size)[:top + 1]
        n = np.cumsum(u[::-1])[::-1][:top + 1]
        sy = np.cumsum(T[::-1])[::-1][:top + 1]
        syy = np.cumsum((T * T)[::-1])[::-1][:top + 1]
        sx, sxx, sxy = corr(Fu, Fr), corr(Fu, Fr2), corr(FT, Fr)
        with np.errstate(invalid='ignore', divide='ignore'):
            cxx = np.where(n > 0, sxx - sx * sx / n, 0.0)
            cxy = np.where(n > 0, sxy - sx * sy / n, 0.0)
            cyy = np.where(n > 0, syy - sy * sy / n, 0.0)
            sse = np.where(cxx > 1e-12 * np.maximum(sxx, 1e-300), cyy - cxy * cxy / cxx, cyy)
        counted = np.round(n) >= 3   # 2 pairs or fewer fit its gain and offset exactly
        out[:top + 1] += np.where(counted, np.maximum(sse, 0.0), 0.0)
        dof[:top + 1] += np.where(counted, np.round(n) - 2, 0.0)
    with np.errstate(invalid='ignore', divide='ignore'):
        out = out / dof
    out[dof < 1] = math.inf
    return out


def fit_at(rate: np.ndarray, torque: np.ndarray, use: np.ndarray, label: np.ndarray,
           k: int) -> tuple:
    """
    Return (residual sum of squares, g, pairs, total, dof) of T[i] = -g_j rate[i - k] + b_j.

    Each piece j its own g_j and b_j (g: the mean over the pieces, by pairs); only pairs
    within a piece, and only pieces with 3 pairs or more; ``total``: the sum of squares of T
    about each piece's mean; ``dof``: the pairs less two for each piece.
    """
    n = len(rate)
    pair = use[k:] & (label[k:] == label[:n - k])
    T, r, j = torque[k:][pair], rate[:n - k][pair], label[k:][pair]
    keep = np.bincount(j)[j] >= 3
    T, r, j = T[keep], r[keep], j[keep]
    pieces = len(np.unique(j))
    if len(T) - 2 * pieces < 1:
        return math.inf, math.nan, len(T), 0.0, 0
    w = np.bincount(j).astype(float)   # the labels count from 1: a piece's index is its own
    w[w == 0] = np.inf                 # (no pair in it: no weight)
    mr, mT = np.bincount(j, r) / w, np.bincount(j, T) / w
    w[np.isinf(w)] = 0.0
    dr, dT = r - mr[j], T - mT[j]
    sxx, sxy, syy = (np.bincount(j, a * b) for a, b in ((dr, dr), (dr, dT), (dT, dT)))
    slope = np.divide(sxy, sxx, out=np.zeros_like(sxy), where=sxx > 0)
    sse = float(np.sum(syy - slope * sxy))
    return (max(sse, 0.0), float(-np.sum(w * slope) / np.sum(w)), len(T), float(np.sum(syy)),
            len(T) - 2 * pieces)


def _vertex(msr: np.ndarray, k: int) -> float:
    """Return the parabola's vertex through (k-1, k, k+1), in samples from k (0 at an end)."""
    if k == 0 or k == len(msr) - 1 or not np.all(np.isfinite(msr[k - 1:k + 2])):
        return 0.0
    a, b, c = msr[k - 1], msr[k], msr[k + 1]
    den = a - 2 * b + c
    return float(np.clip(0.5 * (a - c) / den, -0.5, 0.5)) if den > 0 else 0.0
