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
Tuning the damper for a delay: the largest delay margin, the fastest decay at a delay (numpy).

- :func:`tune_max_delay_margin`: the gain whose loop survives the longest delay from 0 (the
  delay margin of :func:`shimmy_ros.linear.loop_delay.delay_margin`), over a range of gains
  from the critical gain up. Where no gain is critical and the loop is stable at every gain,
  every gain below ``1 / max |G(j omega)|`` keeps the loop gain below 1 at every frequency:
  no delay destabilises it, and the answer says so.
- :func:`tune_for_delay`: the gain whose rightmost root with that delay lies furthest left,
  each root counted (:func:`shimmy_ros.linear.delay_roots.rightmost_roots`). A gain is
  recommended only where its loop is stable with the delay by a count that agreed; where the
  best is unstable, no gain in the range survives that delay, and the answer gives the
  longest delay margin any gain has instead.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Callable, Optional

import numpy as np
from shimmy_ros.linear import delay_roots as dr
from shimmy_ros.linear import loop_delay as ld
from shimmy_ros.linear.gain_margin import gain_margin
from shimmy_ros.model.parameters import ShimmyParams

#: the gains looked over, as multiples of the critical gain (or of 1 / max |G|)
TUNE_FROM, TUNE_TO, TUNE_SAMPLES = 1.02, 200.0, 60
#: the longest delay a margin is looked for over while tuning [s]
TUNE_TAU_MAX = 0.5


@dataclass
class DelayTuning:
    """A gain tuned for a delay, or why none is recommended."""

    criterion: str                       #: what was maximised, in words
    lam: Optional[float]                 #: the gain found [N m s/rad]; None: none recommended
    searched: tuple                      #: (lam_lo, lam_hi) [N m s/rad]
    scale: str                           #: what the range is a multiple of, in words
    margin: Optional[ld.DelayMargin] = None   #: the delay margin at lam
    roots: Optional[dr.DelayRoots] = None     #: the rightmost roots at lam with the delay
    tau: float = 0.0                     #: the delay tuned for [s] (0: the margin's)
    longest: Optional['DelayTuning'] = None   #: where no gain survives tau: the best margin
    note: str = ''                       #: why no gain is recommended, where none is
    at_end: str = ''                     #: 'low' or 'high' where the best is at an end

    @property
    def recommended(self) -> bool:
        """Say whether the gain is an answer: stable with its delay by a count that agreed."""
        return self.lam is not None and self.roots is not None and \
            self.roots.verdict == 'stable'

    def lines(self) -> list:
        """Say the answer in lines."""
        lo, hi = self.searched
        out = []
        if self.note and not self.recommended:
            out.append(self.note)
        if self.lam is not None:
            best = '' if self.recommended or self.longest is None else 'the best: '
            out.append(f'{best}lambda = {self.lam:.6g} N m s/rad ({self.criterion}, over '
                       f'{lo:.6g} to {hi:.6g} N m s/rad: {self.scale})')
        if self.note and self.recommended:
            out.append(self.note)
        if self.at_end:
            out.append(f'(at the {self.at_end} end of the range searched: a gain past it may do '
                       'better)')
        if self.margin is not None:
            out.append(self.margin.text())
        if self.roots is not None:
            with_delay = f' with the delay of {1e3 * self.tau:g} ms' if self.tau else ''
            out.append(f'rightmost root{with_delay}: {self.roots.verdict_text()}')
        if self.longest is not None:
            out += ['instead, ' + line for line in self.longest.lines()[:1]] + \
                self.longest.lines()[1:2]
        if self.recommended and self.tau > 0 and self.margin is not None and \
                self.margin.margin < self.tau:
            out.append(f'note: stable with {1e3 * self.tau:g} ms but not with every shorter '
                       f'delay: its delay margin is {1e3 * self.margin.margin:.4g} ms')
        if self.recommended:
            out.append(f'set it live: shimmy param set /controller lambda {self.lam:.6g}')
        return out

    def as_dict(self) -> dict:
        z = self.roots.rightmost if self.roots is not None else None
        return {'lambda': self.lam, 'criterion': self.criterion, 'recommended': self.recommended,
                **({} if self.recommended else {'reason': self.note or 'no verdict'}),
                'searched': list(self.searched), 'loop_delay': self.tau,
                'delay_margin': None if self.margin is None else
                ld.finite_or_none(self.margin.margin),
                'rightmost': [] if z is None else [{'re': z.real, 'im': z.imag}],
                'verdict': None if self.roots is None else self.roots.verdict,
                'longest_delay_margin': None if self.longest is None else
                self.longest.as_dict()}


def _range(p: ShimmyParams) -> tuple:
    """Return (lam_lo, lam_hi, what they are multiples of, the gain margin)."""
    g = gain_margin(p)
    if g.margin is not None:
        crit = g.lambda_critical
        return TUNE_FROM * crit, TUNE_TO * crit, f'{TUNE_FROM:g} to {TUNE_TO:g} x the ' \
            f'critical gain {crit:.6g}', g
    small = small_gain(p)
    return small, TUNE_TO * small, f'1 to {TUNE_TO:g} x 1 / max |G| = {small:.6g} (no gain ' \
        'is critical)', g


def small_gain(p: ShimmyParams) -> float:
    """Return 1 / max |G(j omega)| [N m s/rad]: below it the loop gain is below 1 everywhere."""
    w = np.geomspace(ld.W_LO, ld.W_HI, ld.W_SAMPLES)
    return float(1.0 / np.max(np.abs(ld.open_loop_of(p)(w))))


def _best(score: Callable[[float], float], lo: float, hi: float) -> tuple:
    """Return (the gain in [lo, hi] of the highest score, 'low'/'high' where at an end)."""
    lams = np.geomspace(lo, hi, TUNE_SAMPLES)
    values = np.array([score(float(lam)) for lam in lams])
    values[~np.isfinite(values)] = -math.inf
    i = int(np.argmax(values))
    a, b = lams[max(i - 1, 0)], lams[min(i + 1, len(lams) - 1)]
    from scipy.optimize import minimize_scalar   # here: every analyze command imports this

    def cost(x: float) -> float:
        v = score(math.exp(x))
        return -v if math.isfinite(v) else math.inf
    best = minimize_scalar(cost, bounds=(math.log(a), math.log(b)), method='bounded',
                           options={'xatol': 1e-6})
    lam = float(math.exp(best.x)) if best.fun <= -values[i] else float(lams[i])
    end = 'low' if lam <= lo * (1 + 1e-5) else 'high' if lam >= hi * (1 - 1e-5) else ''
    return lam, end


def tune_max_delay_margin(p: ShimmyParams) -> DelayTuning:
    """Return the gain with the largest delay margin (see the module)."""
    lo, hi, scale, g = _range(p)
    how = 'the largest delay margin'
    if g.margin is None and g.every_gain != 'stable':
        return DelayTuning(criterion=how, lam=None, searched=(lo, hi), scale=scale,
                           note='no gain gives a delay margin: ' + ' '.join(g.text()))
    if g.margin is None:
        lam = lo * (1 - 1e-6)
        return DelayTuning(criterion=how, lam=lam, searched=(0.0, lo),
                           scale='every gain below 1 / max |G| (no gain is critical)',
                           margin=ld.delay_margin(p, lam), roots=dr.rightmost_roots(p, lam, 0.0),
                           note=f'every lambda below {lo:.6g} N m s/rad (1 / max |G|) keeps the '
                           'loop gain below 1 at every frequency: no delay destabilises it, '
                           'the delay margin is infinite (the rig is stable at every gain)')

    lam, end = _best(lambda x: ld.delay_margin(p, x, tau_max=TUNE_TAU_MAX).margin, lo, hi)
    return DelayTuning(criterion=how, lam=lam, searched=(lo, hi), scale=scale, at_end=end,
                       margin=ld.delay_margin(p, lam), roots=dr.rightmost_roots(p, lam, 0.0))


def tune_for_delay(p: ShimmyParams, tau: float) -> DelayTuning:
    """Return the gain whose loop decays fastest with a delay of ``tau`` [s] (see the module)."""
    lo, hi, scale, g = _range(p)
    how = f'the fastest decay with a loop delay of {1e3 * tau:g} ms'
    if g.margin is None and g.every_gain != 'stable':
        return DelayTuning(criterion=how, lam=None, searched=(lo, hi), scale=scale, tau=tau,
                           note='no gain stabilises the loop: ' + ' '.join(g.text()))
    if g.margin is None:   # stable without the damper: from well below the small gain
        lo, scale = lo / TUNE_TO, scale.replace('1 to', f'{1 / TUNE_TO:g} to', 1)

    def score(lam: float) -> float:
        roots = dr.rightmost_roots(p, lam, tau, 2)
        return -roots.rightmost.real if roots.verdict else math.nan
    lam, end = _best(score, lo, hi)
    roots = dr.rightmost_roots(p, lam, tau)
    found = DelayTuning(criterion=how, lam=lam, searched=(lo, hi), scale=scale, at_end=end,
                        margin=ld.delay_margin(p, lam), roots=roots, tau=tau)
    if roots.verdict == 'stable':
        return found
    if roots.verdict is None:
        found.note = f'no gain recommended: {roots.verdict_text()}'
        return found
    found.note = (f'NO gain over {lo:.6g} to {hi:.6g} N m s/rad survives a delay of '
                  f'{1e3 * tau:g} ms (each checked by its counted roots)')
    found.longest = tune_max_delay_margin(p)
    return found
