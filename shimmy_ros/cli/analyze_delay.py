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

import numpy as np
from shimmy_ros.cli.options import unit, UsageError
from shimmy_ros.linear import delay_check
from shimmy_ros.linear import delay_crossings as dc
from shimmy_ros.linear import delay_roots as dr
from shimmy_ros.linear import delay_tuning as tuning
from shimmy_ros.linear import loop_delay as ld
from shimmy_ros.linear import sampled_loop as sl
from shimmy_ros.linear import stability as st
from shimmy_ros.model.parameters import STEP, STRING_TYRES


def _roots_rows(roots) -> list:
    return [{'re': float(z.real), 'im': float(z.imag)} for z in roots]


def _sampled_rows(sampled) -> list:
    """Return the sampled loop's roots in s, null with the reason where z = 0 (s = -inf)."""
    rows = []
    for s, z in zip(sampled.s, sampled.z):
        if z == 0:
            rows.append({'re': None, 'im': None, 'reason': 'z = 0: an answer in flight that '
                         'nothing feeds back, s = -infinity'})
        else:
            rows.append({'re': float(s.real), 'im': float(s.imag)})
    return rows


def eig(a, p, d) -> dict | None:
    """Print the delayed loop's rightmost roots, and the sampled loop's beside them."""
    if p.tyre_model in STRING_TYRES:
        raise UsageError('eig --loop-delay: the stretched_string tyre with a loop delay has two '
                         'delays, and its roots are not found here (its delay margin is: '
                         'analyze margin)')
    found = dr.rightmost_roots(p, d.linear_gain, float(d.delay))
    steps = d.delay_steps(STEP)
    sampled = sl.sampled_roots(p, d.linear_gain, steps, STEP)
    if a.plot:
        from shimmy_ros.views.figures import plot_eig
        plot_eig([st.describe(z) for z in found.roots], a.plot,
                 f'k={p.k:g} N/m, v={p.v:g} m/s, sigma={p.sigma:g} m, lambda={d.lam:g} N m s/rad, '
                 f'loop delay {1e3 * d.delay:g} ms')
    if a.json:
        return {'loop_delay': float(d.delay), **found.as_dict(),
                'sampled': {'steps': steps, 'dt': STEP, 'roots': _sampled_rows(sampled),
                            'z': _roots_rows(sampled.z)}}
    print(f'roots of the loop with a delay of {1e3 * d.delay:g} ms (lambda = {d.lam:g} N m s/rad; '
          f'{p.tyre_model} tyre; k={p.k:g} N/m, v={p.v:g} m/s, sigma={p.sigma:g} m), by real '
          'part, each settled on the exact characteristic function:')
    print(f'{"re [1/s]":>12} {"im [rad/s]":>13}    the rig at {1 / STEP:g} Hz, {steps} steps '
          f'of delay, the torque held over a step (the nearest root):')
    for z, rig in sl.paired(found.roots, sampled.s[sampled.z != 0]):
        exact = f'{z.real:+12.5f} {z.imag:+12.5f}i' if z is not None else ' ' * 26
        beside = f'{rig.real:+12.5f} {rig.imag:+12.5f}i' if rig is not None else ''
        print(f'{exact}    {beside}'.rstrip())
    print(found.says())
    print(found.verdict_text())
    return None


def margin_part(p, d) -> tuple:
    """Return (the delay margin's lines, its dict) at the damper's gain (none without gain)."""
    if not d.linear_gain > 0:
        return [], None
    check = delay_check.checked_margin(p, d.linear_gain)
    lines = check.lines()
    out = {**check.margin.as_dict(), 'check': check.as_dict()}
    if not check.note and not check.agrees:
        out['delay_margin'] = None
        out['delay_margin_reason'] = lines[0]
    if p.tyre_model not in STRING_TYRES:
        rig = sl.sampled_stability(p, d.linear_gain, STEP)
        lines.append(rig.text())
        out['sampled'] = rig.as_dict()
    return lines, out


def critical(a, p, d, lo: float, hi: float) -> dict | None:
    """Every crossing in loop_delay over [lo, hi] at the damper's gain."""
    if not d.linear_gain > 0:
        raise UsageError('critical loop_delay: needs a gain (--lambda): without one the loop '
                         'has no delay')
    if a.plot:
        raise UsageError('critical loop_delay draws nothing: chart --lambda START:STOP:STEP '
                         '--loop-delay START:STOP:STEP draws the gain-delay chart')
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


def string_refused(p, what: str) -> None:
    """Refuse the string tyre with a loop delay where its roots are needed (a usage error)."""
    try:
        dc.refuse_string(p, what)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def critical_in(a, p, d, lo: float, hi: float) -> dict | None:
    """Every crossing in a parameter of the loop (not the delay) with the damper's delay held."""
    string_refused(p, f'critical {a.param}')
    cross = dc.delayed_crossings(p, d, a.param, lo, hi)
    if a.plot:
        from shimmy_ros.views.figures import plot_critical
        grid = st.search_grid(lo, hi, 101)
        plot_critical(a.param, grid, dc.delayed_growth(p, d, a.param, grid), cross, a.plot)
    if a.json:
        return {'parameter': a.param, 'range': [lo, hi], 'loop_delay': float(d.delay),
                'grid': dc.GRID, 'crossings': [c.as_dict() for c in cross]}
    gain = '' if a.param == 'lambda' else f', lambda = {d.lam:g} N m s/rad'
    exact = ' and between each two gains with a root on the imaginary axis' \
        if a.param == 'lambda' else ''
    print(f'searching {a.param} in [{lo:g}, {hi:g}] {unit(a.param)} with a loop delay of '
          f'{1e3 * d.delay:g} ms{gain} (the verdict of its delay margin at {dc.GRID} '
          f'values{exact})')
    if not cross:
        print(f'no crossing of the imaginary axis: the stability does not change with '
              f'{a.param} in this range' + ('' if exact else f' (at the {dc.GRID} values: '
                                            'a change and back within one cell is not seen)'))
    for c in cross:
        print(f'crossing at {a.param} = {c.value:.9g} {unit(a.param)}, omega = {c.omega:.6g} '
              f'rad/s ({c.direction}; a root of the exact equation there: '
              f'{c.root.real:+.1e} {c.root.imag:+.6g}i 1/s)')
    return None


def chart_in(a, p, d, xn: str, xv: np.ndarray, yn: str, yv: np.ndarray) -> dict | None:
    """Map the delayed loop over two of its parameters (not the delay), each point checked."""
    string_refused(p, 'chart')
    if len(xv) * len(yv) > dc.MAX_CHART_POINTS:
        raise UsageError(f'{len(xv) * len(yv)} grid points is too many with a loop delay (at '
                         f'most {dc.MAX_CHART_POINTS}: each point is its rightmost roots)')
    c = dc.delayed_chart(p, d, xn, xv, yn, yv)
    if a.plot:
        from shimmy_ros.views.figures import plot_chart
        plot_chart(xn, xv, yn, yv, c.growth, c.boundary, a.plot)
    if a.json:
        return {'x': {'name': xn, 'values': xv.tolist()}, 'y': {'name': yn, 'values': yv.tolist()},
                'loop_delay': c.tau, 'growth': c.growth.tolist(), 'stable': c.stable.tolist(),
                'boundary': [{'x': x, 'y': y} for x, y in c.boundary],
                'disagree': [{'x': x, 'y': y} for x, y in c.disagree]}
    agreed = c.stable & (c.growth < 0)   # stable by both methods
    print(f'stability chart over {xn} x {yn} with a loop delay of {1e3 * c.tau:g} ms: '
          f'{len(xv)} x {len(yv)} points, {100 * float(np.mean(agreed)):.1f}% stable; growth '
          f'rate of the rightmost root from {c.growth.min():+.4f} to {c.growth.max():+.4f} '
          f'1/s; {len(c.boundary)} exact boundary points')
    if c.disagree:
        print(f'verdict unknown at {len(c.disagree)} points (counted neither stable nor '
              'unstable): the rightmost root and the delay margin disagree there')
    else:
        print('at every point the rightmost root of the exact equation and the delay margin '
              'agree')
    return None


def chart(a, p, d, lams: np.ndarray, taus: np.ndarray) -> dict | None:
    """Map the gain-delay chart: stable where the delay lies in one of the gain's intervals."""
    stable = np.zeros((len(taus), len(lams)), dtype=bool)
    lobes = []
    for i, lam in enumerate(lams):
        if not lam > 0:
            stable[:, i] = bool(np.all(np.asarray(ld.eigenvalues(p, 0.0)).real < 0))
            continue
        # looked at past the last row: an interval cut at tau_max would leave that row out
        m = ld.delay_margin(p, float(lam), tau_max=2.0 * float(taus[-1]) + 0.1)
        for x, y in m.stable_intervals:
            stable[:, i] |= (taus >= x) & (taus < y)
        lobes += [(float(lam), c.tau) for c in m.crossings if c.tau <= taus[-1]]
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
    if a.for_delay is not None:
        if not 0 <= a.for_delay <= 1:
            raise UsageError(f'--for-delay must be in [0, 1] s, got {a.for_delay:g}')
        found = tuning.tune_for_delay(p, float(a.for_delay))
    else:
        found = tuning.tune_max_delay_margin(p)
    if a.json:
        return found.as_dict()
    for line in found.lines():
        print(line)
    return None
