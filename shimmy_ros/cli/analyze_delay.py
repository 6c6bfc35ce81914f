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
``shimmy analyze`` with the loop's delay: eig, margin, critical, chart and tune.

The exact analysis of :mod:`shimmy_ros.linear.loop_delay`: ``eig --loop-delay TAU`` lists
the rightmost roots of the delayed loop (settled on its characteristic function, counted by
the argument principle) beside the roots of the loop as the rig runs it (the plant's step,
the torque held over a step, the delay in whole steps); ``margin`` adds the delay margin and
every interval of delay where the loop is stable; ``critical loop_delay`` every crossing in
its range; ``chart --lambda RANGE --loop-delay RANGE`` the gain-delay stability chart;
``tune --max-delay-margin`` the gain with the largest delay margin, ``tune --for-delay TAU``
the one whose loop decays fastest with that delay.
"""
from __future__ import annotations

import math

import numpy as np
from shimmy_ros.cli.options import UsageError
from shimmy_ros.linear import loop_delay as ld
from shimmy_ros.linear import sampled_loop as sl
from shimmy_ros.linear import stability as st
from shimmy_ros.model.parameters import STEP, STRING_TYRES

#: the gains ``tune`` looks over, as multiples of the critical gain
TUNE_FROM, TUNE_TO, TUNE_SAMPLES = 1.02, 200.0, 60


def _roots_rows(roots) -> list:
    return [{'re': float(z.real), 'im': float(z.imag)} for z in roots]


def eig(a, p, d) -> dict | None:
    """Print the delayed loop's rightmost roots, and the sampled loop's beside them."""
    found = ld.rightmost_roots(p, d.linear_gain, float(d.delay))
    steps = d.delay_steps(STEP)
    sampled = sl.sampled_roots(p, d.linear_gain, steps, STEP)
    if a.json:
        return {'loop_delay': float(d.delay), 'roots': _roots_rows(found.roots),
                'none_missed': found.none_missed, 'check': found.says(),
                'sampled': {'steps': steps, 'dt': STEP, 'roots': _roots_rows(sampled.s),
                            'z': _roots_rows(sampled.z)}}
    print(f'roots of the loop with a delay of {1e3 * d.delay:g} ms (lambda = {d.lam:g} N m s/rad; '
          f'{p.tyre_model} tyre; k={p.k:g} N/m, v={p.v:g} m/s, sigma={p.sigma:g} m), by real '
          'part, each settled on the exact characteristic function:')
    print(f'{"re [1/s]":>12} {"im [rad/s]":>13}    the rig at {1 / STEP:g} Hz, {steps} steps '
          f'of delay, the torque held over a step:')
    for i, z in enumerate(found.roots):
        rig = sampled.s[i] if i < len(sampled.s) else None
        beside = f'{rig.real:+12.5f} {rig.imag:+12.5f}i' if rig is not None else ''
        print(f'{z.real:+12.5f} {z.imag:+12.5f}i    {beside}')
    print(found.says())
    g = found.roots[0].real if len(found.roots) else math.nan
    print('stable' if g < 0 else 'unstable' if g > 0 else 'marginally stable')
    return None


def margin_part(p, d) -> tuple:
    """Return (the delay margin's lines, its dict) at the damper's gain (none without gain)."""
    if not d.linear_gain > 0:
        return [], None
    m = ld.delay_margin(p, d.linear_gain)
    lines = [m.text()]
    out = m.as_dict()
    if p.tyre_model not in STRING_TYRES:
        steps = sl.sampled_margin(p, d.linear_gain, STEP)
        if steps is not None:
            lines.append(f'the rig as it runs (steps of {1e3 * STEP:g} ms, the torque held over '
                         f'a step): stable up to {steps} whole steps of delay '
                         f'({1e3 * steps * STEP:g} ms)')
        out['sampled'] = {'dt': STEP, 'most_steps': steps}
    return lines, out


def critical(a, p, d, lo: float, hi: float) -> dict | None:
    """Every crossing in loop_delay over [lo, hi] at the damper's gain."""
    if not d.linear_gain > 0:
        raise UsageError('critical loop_delay: needs a gain (--lambda): without one the loop '
                         'has no delay')
    m = ld.delay_margin(p, d.linear_gain, tau_max=hi)
    cross = [c for c in m.crossings if lo <= c.tau <= hi]
    if a.json:
        return {'parameter': 'loop_delay', 'range': [lo, hi], 'lambda': d.lam,
                'crossings': [{'value': c.tau, 'omega': c.omega,
                               'direction': 'unstable' if c.direction > 0 else 'stable'}
                              for c in cross],
                'stable_intervals': [[x, ld.finite_or_none(y)] for x, y in m.stable_intervals]}
    print(f'searching loop_delay in [{lo:g}, {hi:g}] s at lambda = {d.lam:g} N m s/rad')
    if not cross:
        print('no crossing of the imaginary axis: the stability does not change with '
              'loop_delay in this range')
    for c in cross:
        way = 'a pair of roots goes unstable' if c.direction > 0 else 'a pair comes back'
        print(f'crossing at loop_delay = {c.tau:.9g} s ({1e3 * c.tau:.6g} ms), omega = '
              f'{c.omega:.6g} rad/s ({way})')
    print(m.text())
    return None


def chart(a, p, d, lams: np.ndarray, taus: np.ndarray) -> dict | None:
    """Map the gain-delay chart: stable where the delay lies in one of the gain's intervals."""
    stable = np.zeros((len(taus), len(lams)), dtype=bool)
    lobes = []
    for i, lam in enumerate(lams):
        if not lam > 0:
            stable[:, i] = bool(np.all(np.asarray(ld.eigenvalues(p, 0.0)).real < 0))
            continue
        m = ld.delay_margin(p, float(lam), tau_max=float(taus[-1]))
        for x, y in m.stable_intervals:
            stable[:, i] |= (taus >= x) & (taus < y)
        lobes += [(float(lam), c.tau) for c in m.crossings]
    if a.plot:
        from shimmy_ros.views.delay_figures import plot_delay_chart
        plot_delay_chart(lams, taus, stable, lobes, a.plot, p)
    if a.json:
        return {'x': {'name': 'lambda', 'values': lams.tolist()},
                'y': {'name': 'loop_delay', 'values': taus.tolist()},
                'stable': stable.tolist(),
                'boundary': [{'x': x, 'y': y} for x, y in lobes]}
    print(f'gain-delay chart over lambda x loop_delay: {len(lams)} x {len(taus)} points, '
          f'{100 * float(np.mean(stable)):.1f}% stable; {len(lobes)} exact boundary points '
          '(where a pair of roots crosses the axis)')
    return None


def tune(a, p, d) -> dict | None:
    """Find the gain with the largest delay margin, or with the fastest decay at a delay."""
    crit = st.margin(p).lambda_critical
    lams = np.geomspace(TUNE_FROM * crit, TUNE_TO * crit, TUNE_SAMPLES)
    if a.for_delay is not None:
        if not 0 <= a.for_delay <= 1:
            raise UsageError(f'--for-delay must be in [0, 1] s, got {a.for_delay:g}')

        def score(lam):
            return -float(ld.rightmost_roots(p, lam, a.for_delay, 2).roots[0].real)
        how = f'the fastest decay with a loop delay of {1e3 * a.for_delay:g} ms'
    else:

        def score(lam):
            return ld.delay_margin(p, lam, tau_max=0.5).margin
        how = 'the largest delay margin'
    values = [score(float(lam)) for lam in lams]
    i = int(np.argmax(values))
    lo, hi = lams[max(i - 1, 0)], lams[min(i + 1, len(lams) - 1)]
    from scipy.optimize import minimize_scalar   # here: every analyze command imports this
    best = minimize_scalar(lambda x: -score(math.exp(x)), bounds=(math.log(lo), math.log(hi)),
                           method='bounded', options={'xatol': 1e-6})
    lam = float(math.exp(best.x))
    m = ld.delay_margin(p, lam)
    roots = ld.rightmost_roots(p, lam, a.for_delay or 0.0, 2).roots
    if a.json:
        return {'lambda': lam, 'criterion': how, 'delay_margin': ld.finite_or_none(m.margin),
                'rightmost': _roots_rows(roots[:1])}
    print(f'lambda = {lam:.6g} N m s/rad ({how}, over {TUNE_FROM:g} to {TUNE_TO:g} x the '
          f'critical gain {crit:.6g})')
    print(m.text())
    print(f'rightmost root{" with the delay" if a.for_delay else ""}: {roots[0].real:+.4f} '
          f'{roots[0].imag:+.4f}i 1/s')
    print(f'set it live: shimmy param set /controller lambda {lam:.6g}')
    return None
