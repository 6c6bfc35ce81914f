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

With the plant's own recording the lag is the loop's delay plus the plant's one step (the
answer to state k is applied from state k to k + 1, and shows in state k + 1's effort):
``loop_delay = L - dt``.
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

    def text(self) -> str:
        return (f'the torque lags the fork rate it answers by {1e3 * self.lag:.3f} ms (95% '
                f'{1e3 * self.low:.3f} to {1e3 * self.high:.3f} ms; gain {self.gain:.5g} N m '
                f's/rad, R^2 {self.r2:.4f}, {self.samples} samples)')

    def as_dict(self) -> dict:
        return {'lag': self.lag, 'interval': [self.low, self.high], 'gain': self.gain,
                'r2': self.r2, 'dt': self.dt, 'samples': self.samples}


def loop_lag(t: np.ndarray, rate: np.ndarray, torque: np.ndarray,
             max_lag: float = MAX_LAG_S) -> Optional[LoopLag]:
    """Return the lag of ``torque`` behind ``rate`` (sampled alike at ``t``), or None."""
    t, rate, torque = (np.asarray(x, dtype=float) for x in (t, rate, torque))
    ok = np.isfinite(t) & np.isfinite(rate) & np.isfinite(torque)
    if np.count_nonzero(ok) < MIN_SAMPLES or not np.all(ok):
        ok_run = _longest_run(ok)
        t, rate, torque = t[ok_run], rate[ok_run], torque[ok_run]
    if len(t) < MIN_SAMPLES:
        return None
    dt = float(np.median(np.diff(t)))
    if not dt > 0 or not np.max(np.abs(torque)) > 0:
        return None
    lags = np.arange(0, min(int(max_lag / dt), len(t) // 2) + 1)
    linear = np.abs(torque) < LINEAR_SHARE * np.max(np.abs(torque))
    ssr = np.array([_fit(rate, torque, linear, int(k))[0] for k in lags])
    k = int(np.argmin(ssr))
    frac = _vertex(ssr, k)
    sse, gain, n = _fit(rate, torque, linear, k)
    var = sse / max(n - 2, 1)
    bound = ssr[k] + 3.84 * var
    inside = lags[ssr <= bound]
    total = float(np.sum((torque[k:][linear[k:]] - np.mean(torque[k:][linear[k:]])) ** 2))
    return LoopLag(lag=(k + frac) * dt, low=max(0.0, (inside.min() - 0.5) * dt),
                   high=(inside.max() + 0.5) * dt, gain=gain,
                   r2=1.0 - sse / total if total > 0 else math.nan, dt=dt, samples=n)


def _fit(rate: np.ndarray, torque: np.ndarray, linear: np.ndarray, k: int) -> tuple:
    """Return (residual sum of squares, g, samples) of T[i] = -g rate[i - k] + b."""
    T = torque[k:]
    r = rate[:len(rate) - k] if k else rate
    use = linear[k:]
    T, r = T[use], r[use]
    if len(T) < 3:
        return math.inf, math.nan, len(T)
    X = np.column_stack([-r, np.ones_like(r)])
    coef, *_ = np.linalg.lstsq(X, T, rcond=None)
    res = T - X @ coef
    return float(res @ res), float(coef[0]), len(T)


def _vertex(ssr: np.ndarray, k: int) -> float:
    """Return the parabola's vertex through (k-1, k, k+1), in samples from k (0 at an end)."""
    if k == 0 or k == len(ssr) - 1:
        return 0.0
    a, b, c = ssr[k - 1], ssr[k], ssr[k + 1]
    den = a - 2 * b + c
    return float(np.clip(0.5 * (a - c) / den, -0.5, 0.5)) if den > 0 else 0.0


def _longest_run(ok: np.ndarray) -> np.ndarray:
    """Return the indices of the longest stretch of True."""
    best, start, out = 0, None, np.zeros(0, dtype=int)
    for i, flag in enumerate(np.append(ok, False)):
        if flag and start is None:
            start = i
        elif not flag and start is not None:
            if i - start > best:
                best, out = i - start, np.arange(start, i)
            start = None
    return out
