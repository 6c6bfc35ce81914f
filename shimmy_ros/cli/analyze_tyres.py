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
``shimmy analyze compare-tyres``: the string tyre beside the relaxed tyre over speed.

Where the relaxed approximation (sigma, or sigma + a) and the string tyre disagree on the
straight run's stability (:func:`shimmy_ros.linear.stability.compare_tyres`).
"""
from __future__ import annotations

from shimmy_ros.cli.options import check_values, parse_range, UsageError
from shimmy_ros.linear import stability as st

COMPARE_SPEEDS = '0.5:20:0.1'
#: how each compared tyre is named in print
COMPARED_LABELS = {'stretched_string': 'string (a, sigma)', 'relaxed_sigma': 'relaxed (sigma)',
                   'relaxed_sigma_plus_a': 'relaxed (sigma + a)', 'brush': 'brush (a)',
                   'relaxed_a': 'relaxed (sigma = a)'}


def cmd_compare_tyres(a, p, d):
    speeds = parse_range(a.speeds, 'v')
    if len(speeds) < 2 or len(speeds) > 5000:
        raise UsageError(f'--speeds {a.speeds}: {len(speeds)} speeds; 2 to 5000')
    check_values('v', speeds)
    cmp = st.compare_tyres(p, d, speeds)
    title = (f'a = {p.tyre_contact_half_length:g} m, sigma = {p.sigma:g} m, k = {p.k:g} N/m, '
             f'lambda = {d.lam:g} N m s/rad')
    if a.plot:
        from shimmy_ros.views.figures import plot_compare_tyres
        plot_compare_tyres(cmp, COMPARED_LABELS, a.plot, title)
    if a.json:
        return {'speeds': cmp.speeds.tolist(),
                'growth': {k: v.tolist() for k, v in cmp.growth.items()},
                'omega': {k: v.tolist() for k, v in cmp.omega.items()},
                'crossings': {k: [c.__dict__ for c in v] for k, v in cmp.crossings.items()},
                'disagree': [{'v_min': lo, 'v_max': hi, 'stable': verdict}
                             for lo, hi, verdict in cmp.disagree]}
    _print_comparison(cmp, title)


def _print_comparison(cmp, title: str) -> None:
    names = tuple(cmp.growth)
    print(f'rightmost root, growth [1/s] ({title})')
    print(f'{"v [m/s]":>9} ' + ' '.join(f'{COMPARED_LABELS[n]:>22}' for n in names))
    step = max(1, len(cmp.speeds) // 30)
    for i in range(0, len(cmp.speeds), step):
        print(f'{cmp.speeds[i]:9.4g} ' + ' '.join(
            f'{cmp.growth[n][i]:+14.4f} {"stable" if cmp.growth[n][i] < 0 else "SHIMMY":>7}'
            for n in names))
    for n in names:
        where = ', '.join(f'{c.value:.5g}' for c in cmp.crossings[n]) or 'none'
        print(f'{COMPARED_LABELS[n]}: critical speeds {where} m/s')
    if not cmp.disagree:
        print('the three agree on stability at every speed in the range')
    for lo, hi, verdict in cmp.disagree:
        says = '; '.join(f'{COMPARED_LABELS[n]} {"stable" if verdict[n] else "shimmies"}'
                         for n in names)
        print(f'they disagree for v in [{lo:.5g}, {hi:.5g}] m/s: {says}')
