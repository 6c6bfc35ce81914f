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
Measuring modes from recorded signals (pure numpy; no ROS).

:func:`measure_shimmy` fits the fork angle delta(t) with a sum of damped exponentials
(matrix-pencil method) and returns the least-damped oscillatory mode: its growth rate
(real part, 1/s) and angular frequency (rad/s), which is what the model's eigenvalue predicts.
Unlike fitting peaks, it separates the shimmy mode from the other decaying modes that
dominate the first few hundred milliseconds.

Its cost grows linearly with the signal, whatever its length: non-finite samples are dropped
(and counted), a gap in the time stamps splits the signal into pieces instead of being
interpolated across, and each piece is fitted in windows of at most :data:`WINDOW_S` with a
pencil of at most :data:`MAX_PENCIL` columns; a long single-mode signal gives the mean of
its windows, weighted by their energy. :func:`measure` also says why there is no measurement
when there is none.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional

import numpy as np

#: a fit below this quality is not one decaying or growing mode (see :func:`fit_quality`)
GOOD_FIT = 0.95
#: the longest stretch one pencil fits [s]; a longer piece is fitted window by window
WINDOW_S = 10.0
#: the most columns of the pencil (its Hankel matrix is (n - L) x (L + 1)): enough for the
#: model's modes at 200 Hz, and the SVD's cost stays linear in n
MAX_PENCIL = 200
#: a step between samples longer than this many times the typical one is a gap
GAP_FACTOR = 20.0


@dataclass
class Mode:
    growth: float      #: real part [1/s]; > 0 grows
    omega: float       #: angular frequency [rad/s]
    amplitude: float   #: initial amplitude of this mode in the signal
    quality: float = float('nan')   #: R^2 of this one mode against the signal (fit_quality)
    windows: int = 1   #: windows fitted (weighted by their energy, when more than one)
    dropped: int = 0   #: non-finite samples left out
    energy: float = 0.0   #: mean square of the fitted signal about its mean

    @property
    def ok(self) -> bool:
        """Say if the signal is this one mode (quality >= GOOD_FIT): its growth can be trusted."""
        return bool(self.quality >= GOOD_FIT)

    @property
    def period(self) -> float:
        return 2 * np.pi / self.omega if self.omega > 0 else float('inf')


def uniform(t: np.ndarray, x: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Resample (t, x) on a uniform grid of step dt (linear interpolation over gaps)."""
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    grid = np.arange(t[0], t[-1] + 0.5 * dt, dt)
    grid = grid[grid <= t[-1] + 1e-12]
    return grid, np.interp(grid, t, x)


#: the largest log |z|^k kept: z^k of the window's samples k stays a finite float
LOG_MAX_POWER = 700.0


def _representable(z: np.ndarray, n: int) -> np.ndarray:
    """
    Return the poles z whose powers up to z^(n-1) are finite floats (and not ~0).

    A spurious pole far outside the unit circle makes z^k overflow to inf, and LAPACK's
    least squares over such a matrix did not return (a test of the Foxglove bridge hung in
    it for minutes in CI): no mode of a window's own samples grows past the float range.
    """
    z = z[np.isfinite(z)]
    z = z[np.abs(z) > 1e-12]
    return z[np.log(np.abs(z)) * max(n - 1, 1) < LOG_MAX_POWER]


def matrix_pencil(x: np.ndarray, dt: float, max_order: int = 10,
                  rel_tol: float = 1e-7) -> tuple[np.ndarray, np.ndarray]:
    """Continuous-time poles s_i [1/s] and complex amplitudes of x[n] ~ sum a_i exp(s_i n dt)."""
    x = np.asarray(x, dtype=float)
    n = len(x)
    L = min(n // 3, MAX_PENCIL)
    H = np.lib.stride_tricks.sliding_window_view(x, L + 1)  # (n-L, L+1) Hankel
    # only the singular values and right vectors are needed: those of H's triangular factor
    # R (H = QR) are H's, and the SVD of the small (L+1)^2 R costs a fifth of H's
    _, sv, Vh = np.linalg.svd(np.linalg.qr(H, mode='r'))
    order = int(np.sum(sv > rel_tol * sv[0]))
    order = max(1, min(order, max_order))
    V = Vh[:order].conj().T
    V1, V2 = V[:-1], V[1:]
    z = _representable(np.linalg.eigvals(np.linalg.pinv(V1) @ V2), n)
    s = np.log(z.astype(complex)) / dt
    Z = np.power.outer(z, np.arange(n)).T  # (n, order)
    amps, *_ = np.linalg.lstsq(Z, x.astype(complex), rcond=None)
    return s, amps


def pieces(t: np.ndarray, gap_factor: float = GAP_FACTOR) -> list:
    """Slices of ``t`` between its gaps (a step over gap_factor x the median step)."""
    if len(t) < 3:
        return [slice(0, len(t))]
    steps = np.diff(t)
    typical = float(np.median(steps))
    cuts = np.nonzero(steps > gap_factor * max(typical, 1e-9))[0] + 1
    bounds = [0, *cuts.tolist(), len(t)]
    return [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:])]


def windows(t: np.ndarray, length: float = WINDOW_S) -> list:
    """Slices of ``t`` (one piece, sorted) into equal windows of at most ``length`` seconds."""
    span = t[-1] - t[0]
    n = max(1, int(math.ceil(span / length - 1e-9)))
    edges = np.searchsorted(t, t[0] + span * np.arange(1, n) / n)
    bounds = [0, *edges.tolist(), len(t)]
    return [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]


def _fit_window(t, delta, fit_rate_hz, min_omega, min_rel_amplitude, min_periods):
    """(Mode, '') of one window, or (None, why not)."""
    if len(t) < 20 or t[-1] - t[0] <= 0:
        return None, f'{len(t)} samples over {t[-1] - t[0] if len(t) else 0:.3f} s: too few'
    dt = 1.0 / fit_rate_hz
    tu, xu = uniform(t, delta, dt)
    if len(tu) < 20:
        return None, f'{t[-1] - t[0]:.3f} s is too short to fit'
    if np.max(np.abs(xu)) == 0:
        return None, 'the fork angle is flat (all zero)'
    s, a = matrix_pencil(xu, dt)
    osc = (s.imag > min_omega)
    if not np.any(osc):
        return None, 'no oscillation in the fork angle'
    # a conjugate pair carries twice the amplitude of one pole
    mag = np.abs(a) * 2
    s, mag = s[osc], mag[osc]
    significant = mag >= min_rel_amplitude * mag.max()
    s, mag = s[significant], mag[significant]
    i = int(np.argmax(s.real))
    mode = Mode(growth=float(s[i].real), omega=float(s[i].imag), amplitude=float(mag[i]))
    mode.energy = float(np.mean((xu - xu.mean()) ** 2))
    if (t[-1] - t[0]) < min_periods * mode.period:
        return None, (f'{t[-1] - t[0]:.2f} s is under {min_periods:g} periods of the mode '
                      f'({mode.period:.2f} s)')
    mode.quality = fit_quality(tu, xu, complex(s[i]))
    return mode, ''


def _combined(modes: list) -> Mode:
    """
    Make one Mode of a signal's windows: the good ones (else all), weighted by their energy.

    Where a mode decays, its later windows hold little of it and much of anything else;
    where it grows, its earlier ones: the windows with the most signal speak for it.
    """
    if len(modes) == 1:
        return modes[0]
    good = [m for m in modes if m.ok] or modes
    w = np.array([m.energy for m in good])
    w = w / w.sum() if w.sum() > 0 else np.full(len(good), 1.0 / len(good))
    return Mode(growth=float(w @ [m.growth for m in good]),
                omega=float(w @ [m.omega for m in good]), amplitude=modes[0].amplitude,
                quality=float(w @ [m.quality for m in good]), windows=len(modes))


def measure(t: np.ndarray, delta: np.ndarray, min_periods: float = 1.5, fit_rate_hz: float = 200.0,
            skip: float = 0.0, min_omega: float = 1.0,
            min_rel_amplitude: float = 0.05) -> tuple:
    """
    (Mode, '') of the least-damped oscillatory mode of delta(t), or (None, why there is none).

    ``t`` [s] and ``delta`` [rad] may be unevenly sampled (small gaps are interpolated, large
    ones split the signal); they are resampled at ``fit_rate_hz`` for the fit. ``skip`` [s]
    drops the start of the signal. Modes whose initial amplitude is below
    ``min_rel_amplitude`` of the largest oscillatory one are ignored (fit noise).
    """
    t = np.asarray(t, dtype=float)
    delta = np.asarray(delta, dtype=float)
    finite = np.isfinite(t) & np.isfinite(delta)
    dropped = int(np.size(t) - np.count_nonzero(finite))
    t, delta = t[finite], delta[finite]
    if len(t) and skip:
        keep = t >= t[0] + skip
        t, delta = t[keep], delta[keep]
    if len(t) < 20:
        return None, f'{len(t)} finite samples: too few to fit' + \
            (f' ({dropped} non-finite left out)' if dropped else '')
    order = np.argsort(t, kind='stable')
    t, delta = t[order], delta[order]
    modes, why = [], ''
    for piece in pieces(t):
        tp, dp = t[piece], delta[piece]
        for w in windows(tp):
            mode, why_not = _fit_window(tp[w], dp[w], fit_rate_hz, min_omega,
                                        min_rel_amplitude, min_periods)
            if mode is None:
                why = why or why_not
            else:
                modes.append(mode)
    if not modes:
        return None, why
    out = _combined(modes)
    out.dropped = dropped
    return out, ''


def measure_shimmy(t: np.ndarray, delta: np.ndarray, **options: float) -> Optional[Mode]:
    """Least-damped oscillatory mode of delta(t), or None (:func:`measure` says why)."""
    return measure(t, delta, **options)[0]


def fit_quality(t: np.ndarray, x: np.ndarray, s: complex, settle: float = 0.15) -> float:
    """
    R^2 of the best single mode ``Re(c e^{s t}) + offset`` against x(t) after ``settle`` s.

    ``settle`` skips the start, where the model's fast real modes die out (nothing is skipped when
    the signal is short). 1 = the signal is that mode; a segment in which the loop changed (a
    controller that stopped) or that is mostly noise scores far lower.
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if t[-1] - t[0] > 4 * settle:
        keep = t >= t[0] + settle
        t, x = t[keep], x[keep]
    tau = t - t[0]
    e = np.exp(s.real * tau)
    basis = np.column_stack([e * np.cos(s.imag * tau), e * np.sin(s.imag * tau),
                             np.ones_like(tau)])
    coef, *_ = np.linalg.lstsq(basis, x, rcond=None)
    resid = x - basis @ coef
    total = np.sum((x - x.mean()) ** 2)
    return float(1.0 - np.sum(resid ** 2) / total) if total > 0 else float('nan')


def envelope_amplitude(t: np.ndarray, x: np.ndarray, window: float) -> float:
    """Largest |x| over the last ``window`` seconds of the signal."""
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if len(t) == 0:
        return float('nan')
    sel = t >= t[-1] - window
    return float(np.max(np.abs(x[sel])))
