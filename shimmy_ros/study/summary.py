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
A study's table reduced to what an engineer reads first.

- the share of runs that end in shimmy, with its 95% Wilson interval for random studies
  (Wilson 1927: it stays inside [0, 1] and holds for shares near 0 or 1), of the runs that
  stayed in the model's domain (those that left it are counted apart);
- which parameters matter most: Spearman's rank correlation of shimmy (0/1) and of the
  final amplitude with each swept or varied parameter (a rank correlation: any monotonic
  effect counts, whatever its shape);
- the final amplitude's quantiles, over all runs and over those that shimmy.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
from shimmy_ros.model.batch import MAX_DELTA
from shimmy_ros.study.spec import StudySpec

Z95 = 1.959963984540054
QUANTILES = (0.05, 0.5, 0.95)


def wilson(k: int, n: int, z: float = Z95) -> tuple:
    """Return the Wilson score interval (low, high) of a share k / n."""
    if n == 0:
        return 0.0, 1.0
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def _rank_correlation(x: np.ndarray, y: np.ndarray) -> float:
    if np.ptp(x) == 0 or np.ptp(y) == 0:
        return float('nan')
    # scipy.stats here, not at the top: its import is 1.3 s of every `shimmy study` start-up,
    # also of those refused at their options
    from scipy.stats import spearmanr
    return float(spearmanr(x, y).statistic)


def sensitivity(spec: StudySpec, cols: dict) -> list:
    """[{name, shimmy_rho, amplitude_rho}] of each swept name, most influential first."""
    shimmy = cols['shimmy'].astype(float)
    amp = np.where(np.isfinite(cols['amplitude_delta']), cols['amplitude_delta'], 10.0)
    rows = [{'name': n, 'shimmy_rho': _rank_correlation(cols[n], shimmy),
             'amplitude_rho': _rank_correlation(cols[n], amp)} for n in spec.swept]

    def weight(r):
        v = r['shimmy_rho'] if math.isfinite(r['shimmy_rho']) else r['amplitude_rho']
        return -abs(v) if math.isfinite(v) else 0.0
    return sorted(rows, key=weight)


def quantiles(values: np.ndarray) -> dict:
    finite = values[np.isfinite(values)]
    out = {f'q{int(q * 100):02d}': (float(np.quantile(finite, q)) if finite.size else None)
           for q in QUANTILES}
    out['left_the_model'] = int(np.sum(~np.isfinite(values)))
    return out


def summary(spec: StudySpec, cols: dict) -> dict:
    """
    Return the study's summary as a dict (the --json output's 'summary').

    A run that left the model's domain (``left_domain``) is counted apart: its shimmy or
    decay is the model's outside its domain, not a rig's, so the shimmy share is of the runs
    in the domain.
    """
    total = len(cols['shimmy'])
    left = np.asarray(cols.get('left_domain', np.zeros(total, dtype=bool)), dtype=bool)
    n, k = int(np.sum(~left)), int(np.sum(cols['shimmy'] & ~left))
    out: dict[str, Any] = {'runs': total, 'left_domain': int(np.sum(left)),
                           'runs_in_domain': n, 'shimmy': k,
                           'shimmy_share': k / n if n else float('nan')}
    if spec.vary:
        out['shimmy_share_95'] = list(wilson(k, n))
    out['sensitivity'] = sensitivity(spec, cols)
    out['amplitude_delta'] = quantiles(cols['amplitude_delta'])
    shimmying = cols['amplitude_delta'][cols['shimmy'] & ~left]
    out['amplitude_delta_of_shimmy'] = quantiles(shimmying)
    out['peak_torque_max'] = float(np.max(cols['peak_torque'])) if n else None
    return out


def _q(d: dict, unit: str) -> str:
    """Say the quantiles of the runs with a final amplitude, and how many ran away."""
    away = d['left_the_model']
    gone = f'ran away (past {MAX_DELTA:g} rad: no final amplitude)'
    if d['q50'] is None:
        return f'all {away} {gone}' if away else 'no runs'
    s = f"5% {d['q05']:.4g}, median {d['q50']:.4g}, 95% {d['q95']:.4g} {unit}"
    return s + (f'; {away} more {gone}' if away else '')


def _rho(value: float) -> str:
    return f'{value:+.3f}' if math.isfinite(value) else '-'


def summary_lines(spec: StudySpec, s: dict) -> list:
    """Return the printed summary, line by line."""
    share = f"{100 * s['shimmy_share']:.2f}%"
    if 'shimmy_share_95' in s:
        lo, hi = s['shimmy_share_95']
        share += f' (95% interval {100 * lo:.2f}% to {100 * hi:.2f}%, Wilson)'
    lines = [f"shimmy: {s['shimmy']} of {s['runs_in_domain']} runs, {share}"
             if s['runs_in_domain'] else "shimmy: no run stayed in the model's domain to tell"]
    if s.get('left_domain'):
        lines.append(f"left the model's domain: {s['left_domain']} of {s['runs']} runs (the "
                     'contact point stood or moved backwards: their shimmy or decay is the '
                     "model's, counted apart; the table's left_domain column)")
    for r in s['sensitivity']:
        rho, arho = r['shimmy_rho'], r['amplitude_rho']
        lines.append(f"  {r['name']:<18} rank correlation with shimmy {_rho(rho)}, "
                     f'with the final amplitude {_rho(arho)}')
    if s['sensitivity']:
        top = s['sensitivity'][0]
        if math.isfinite(top['shimmy_rho']):
            lines.append(f"matters most: {top['name']}")
        else:
            lines.append('shimmy is the same in every run: no parameter moves it here')
    lines.append(f"final max |delta|: {_q(s['amplitude_delta'], 'rad')}")
    if s['shimmy']:   # (none: the first line says so)
        lines.append(f"  of the {s['shimmy']} that shimmy in the domain: "
                     f"{_q(s['amplitude_delta_of_shimmy'], 'rad')}")
    return lines
