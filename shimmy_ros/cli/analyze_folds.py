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
``shimmy analyze folds`` and ``regions``: the fold-of-cycles curves, and the safe region.

``folds X START:STOP:STEP Y``: the fold-of-cycles curve in the (X, Y) plane.

For each X of the range, the Y where a stable and an unstable orbit meet
(:mod:`shimmy_ros.nonlinear.folds`: the fold itself continued in X, from the folds that
``orbits Y`` finds at X = START). ``folds lambda 150:1000:50 torque_limit`` is the torque
limit a damper of each gain needs before no orbit of that branch is left (``--search``: the
isolated branches' folds too). ``regions X RANGE Y RANGE``: the plane in kinds of region
(the straight run unstable; bistable; isolated or outside the domain, or safe over the
search's box), bounded by the Hopf curve and the fold curves
(:mod:`shimmy_ros.nonlinear.regions`).
"""
from __future__ import annotations

import time

from shimmy_ros.cli.analyze_nonlinear import (add_search_options, context, free_parameter,
                                              loop_range, search_box)
from shimmy_ros.cli.options import check_output, parse_span, progress_bar, unit, UsageError
from shimmy_ros.nonlinear import folds, regions, shooting
from shimmy_ros.table import range_values


def add_commands(sub, common) -> None:
    p = sub.add_parser('folds', parents=[common], help='the fold-of-cycles curve: for each X '
                       'of the range, the Y where a stable and an unstable orbit meet')
    p.add_argument('x', metavar='X', help=f'one of {", ".join(shooting.FREE)}')
    p.add_argument('range', metavar='START:STOP:STEP', help="X's values")
    p.add_argument('y', metavar='Y', help='the parameter the orbits fold in')
    p.add_argument('--y-range', metavar='LO:HI',
                   help="where to look for the folds in Y at X = START (default: Y's search "
                        'range in the parameter table)')
    add_search_options(p)
    p = sub.add_parser('regions', parents=[common], help='the (X, Y) plane in regions: '
                       'straight run unstable, bistable (shimmy after a big kick), isolated '
                       'or outside the domain (found by the global search), safe over its box')
    p.add_argument('x', metavar='X', help=f'one of {", ".join(shooting.FREE)}')
    p.add_argument('x_range', metavar='START:STOP:STEP', help="X's values")
    p.add_argument('y', metavar='Y', help='the other parameter')
    p.add_argument('y_range', metavar='START:STOP:STEP', help="Y's values")
    add_search_options(p, on=True, samples=regions.CELL_SAMPLES)


def _options(a, p) -> tuple:
    """(X's values, Y's range) of the command line, refused in one line where they are bad."""
    lo, hi, step = loop_range(a.x, a.range, p)
    free_parameter(a.y, p)
    if a.y == a.x:
        raise UsageError(f'folds: X and Y are both {a.x}: two parameters, please')
    xs = range_values(a.range)
    if len(xs) > 2000:
        raise UsageError(f'{a.x} {a.range}: {len(xs)} values; at most 2000 a fold curve')
    y_range = None
    if a.y_range:
        y_lo, y_hi, _ = parse_span(a.y_range + ':1', '--y-range')
        if not y_hi > y_lo:
            raise UsageError('--y-range: needs LO < HI')
        y_range = (y_lo, y_hi)
    return xs, y_range


def cmd_folds(a, p, damper):
    xs, y_range = _options(a, p)
    check_output(a.plot)
    t0 = time.perf_counter()
    with progress_bar(f'folds in {a.y} along {a.x}', 'folds', total=None) as bar:
        found = folds.all_fold_curves(p, damper, a.x, xs, a.y, y_range,
                                      progress=lambda pt: bar.update_to(pt.x),
                                      box=search_box(a, p))
    curves = found.curves
    seconds = time.perf_counter() - t0
    lo, hi = y_range or folds.search_range(a.y)
    if a.plot and curves:
        from shimmy_ros.views.figures import plot_fold_curves
        plot_fold_curves(curves, a.x, a.y, a.plot, context(damper, p, (a.x, a.y)))
    searched = [x for x, _ in found.starts]
    if a.json:
        box = search_box(a, p)
        return {'x': a.x, 'y': a.y, 'y_range': [lo, hi], 'seconds': seconds,
                'searched_at': searched, 'search_box': box.as_dict() if box else None,
                'points': [pt.as_dict(a.x, a.y) for c in curves for pt in c.points],
                'curves': [c.as_dict(a.x, a.y) for c in curves]}
    if not curves:
        print(f'no fold of cycles in {a.y} over [{lo:g}, {hi:g}] {unit(a.y)} at '
              f'{a.x} = {", ".join(f"{x:g}" for x in searched)} '
              f'({context(damper, p, (a.x, a.y))}): no stable and unstable orbit meet there '
              f'({seconds:.1f} s)')
        return None
    print(_text(a, found, seconds, context(damper, p, (a.x, a.y))))
    return None


def _text(a, found, seconds: float, where: str) -> str:
    curves = found.curves
    count = sum(len(c.points) for c in curves)
    lines = [f'folds of cycles in {a.y} along {a.x} ({where}); {count} folds on {len(curves)} '
             f'curve(s) in {seconds:.1f} s']
    empty = [x for x, diagram in found.starts if diagram is not None and not diagram.folds]
    if empty:
        lines.append(f'no fold in {a.y} at {a.x} = {", ".join(f"{x:g}" for x in empty)}: the '
                     'curves are followed from the first value with one, both ways')
    for i, c in enumerate(curves, 1):
        span = (f'{a.x} {min(pt.x for pt in c.points):g} to {max(pt.x for pt in c.points):g}, '
                f'|delta| {min(pt.amplitude_delta for pt in c.points):.3g} to '
                f'{max(pt.amplitude_delta for pt in c.points):.3g} rad')
        lines.append(f'curve {i}: {c.branch_text()}; {span}; {len(c.points)} folds')
        lines.append(f'  ends: {c.end}')
        lines.append(f'  domain: {c.domain_text()}')
        for b in c.crossings:
            lines.append(f"  {b.kind} of the fold's orbit: {a.x} = {b.value:.6g} (Floquet "
                         f'multiplier {b.multiplier.real:+.4f}{b.multiplier.imag:+.4f}i)' +
                         (': quasi-periodic shimmy beyond it' if b.kind == 'torus' else ''))
        lines.append(f'  {a.x:>12} {a.y:>14} {"|delta| [rad]":>14} {"|y| [m]":>10} '
                     f'{"period [s]":>11} {"v_long min":>11}')
        for pt in c.points:
            flag = '' if pt.in_domain is not False else '  OUTSIDE the domain'
            lines.append(f'  {pt.x:12.6g} {pt.y:14.8g} {pt.amplitude_delta:14.6g} '
                         f'{pt.amplitude_y:10.4g} {pt.period:11.6f} {pt.least_v_long:11.4g}'
                         f'{flag}')
    lines.append(f'each fold: on one side of it in {a.y} a stable and an unstable orbit, on the '
                 'other neither (of that branch: another branch may live there, see '
                 '--search)')
    return '\n'.join(lines)


# ---------------------------------------------------------------------- regions

def cmd_regions(a, p, damper):
    loop_range(a.x, a.x_range, p)
    loop_range(a.y, a.y_range, p)
    if a.y == a.x:
        raise UsageError(f'regions: X and Y are both {a.x}: two parameters, please')
    xs, ys = range_values(a.x_range), range_values(a.y_range)
    if len(xs) * len(ys) > 40_000 or len(xs) > 400:
        raise UsageError(f'regions: {len(xs)} x {len(ys)} cells is too many (at most 400 '
                         'values of X and 40,000 cells)')
    check_output(a.plot)
    r = regions.regions(p, damper, a.x, xs, a.y, ys, box=search_box(a, p))
    if a.plot:
        from shimmy_ros.views.figures import plot_regions
        plot_regions(r, a.plot, context(damper, p, (a.x, a.y)))
    if a.json:
        return r.as_dict()
    print(_regions_text(r, context(damper, p, (a.x, a.y))))
    return None


#: each kind of cell in the text's map
MARKS = {regions.SAFE: '.', regions.BISTABLE: 'b', regions.UNSTABLE: 'U',
         regions.ISOLATED: 'i', regions.OUTSIDE: 'o', regions.UNSEARCHED: '?'}


def _regions_text(r, where: str) -> str:
    cells = [k for row in r.region for k in row]
    share = {k: cells.count(k) / len(cells) for k in regions.KINDS if k in cells}
    lines = [f'regions over {r.x_name} x {r.y_name} ({len(r.x)} x {len(r.y)} cells; {where}) '
             f'in {r.seconds:.1f} s: '
             + ', '.join(f'{k} {100 * v:.0f}%' for k, v in share.items()),
             'unstable: the straight run is unstable (shimmy from any disturbance); bistable: '
             "stable, with the Hopf branch's big orbit beside it (shimmy after a kick above the "
             'threshold); isolated: a large motion no Hopf branch reaches (or a start that '
             'swings the wheel across the road); outside: all the search found there leaves '
             "the model's domain; " + _safe_text(r),
             f'Hopf curve: {len(r.hopf)} exact points; fold curves: {len(r.fold_curves)}'
             + ''.join(f' (ends {c.end})' for c in r.fold_curves)]
    out = sum(1 for row in r.domain for d in row if d is False)
    if out:
        lines.append(f"WARNING: at {out} cells a motion found leaves the model's domain (the "
                     "contact point moves backwards): what happens there is the model's, not "
                     "the rig's")
    for x, y, kick in r.thresholds:
        lines.append(f'  at {r.x_name} = {x:g}, {r.y_name} = {y:g}: shimmy after a kick of '
                     f'delta0 >= {kick:.4g} rad')
    lines += _named_lines(r)
    lines.append(f'  {r.y_name:>12} | ' + f'{r.x_name} from {r.x[0]:g} to {r.x[-1]:g} ('
                 + ', '.join(f'{MARKS[k]} {k}' for k in regions.KINDS if k in cells) + ')')
    every = max(1, len(r.y) // 20)
    for j in range(len(r.y) - 1, -1, -every):
        lines.append(f'  {r.y[j]:12.6g} | ' + ''.join(MARKS[k] for k in r.region[j]))
    return '\n'.join(lines)


def _safe_text(r) -> str:
    """Say what safe means here: what the search covered, or that it was not made."""
    if r.search is None:
        return ('unsearched: no orbit from the Hopf point, not searched further (a local '
                'claim: --search-box to search)')
    near = regions.safe_beside_motion(r)
    beside = (f'; {near} safe cell(s) border a cell where a motion persists: a branch found '
              'there may live on with a basin no start hit (not excluded)' if near else '')
    return (f'safe: every start tried died away ({r.search.starts_text()}; safe over those '
            f'starts only, not every start{beside})')


def _named_lines(r) -> list:
    """Name what the search found at the isolated and outside cells, one line a kind."""
    kinds: dict = {}
    for j, y in enumerate(r.y):
        for i, x in enumerate(r.x):
            if r.region[j][i] in (regions.ISOLATED, regions.OUTSIDE):
                for m in r.found_at(float(x), float(y))[:1]:
                    kinds.setdefault((m.kind, m.in_domain), []).append(m)
    lines = []
    for found in kinds.values():
        xs = [m.values[0] for m in found]
        ys = [m.values[1] for m in found]
        o = found[0].origin
        start = ', '.join(f'{k} {o[k]:.3g}' for k in ('y0', 'y_dot0', 'delta0', 'Y0') if k in o) \
            or 'a start on a motion found at another cell'
        lines.append(f'  found at {len(found)} cell(s), {r.x_name} {min(xs):g} to {max(xs):g}, '
                     f'{r.y_name} {min(ys):g} to {max(ys):g}; the first: '
                     f'{found[0].text(f"{r.x_name}, {r.y_name}")} (from {start})')
    return lines


COMMANDS = {'folds': cmd_folds, 'regions': cmd_regions}
