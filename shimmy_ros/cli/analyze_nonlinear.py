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
``shimmy analyze orbits`` and ``shimmy analyze basin``: the nonlinear study.

``orbits PARAM START:STOP:STEP``: the periodic orbits of the closed loop the rig runs (plant
and ``T = -sat(lambda * delta_dot, torque_limit)``), continued from each Hopf point and from
orbits found by simulation (:mod:`shimmy_ros.nonlinear.orbits`), with their stability, folds
and the Hopf points' types. ``basin``: the smallest kick that ends in shimmy, or a map over
two of (a parameter, delta0, delta_dot0) (:mod:`shimmy_ros.nonlinear.basin`).
"""
from __future__ import annotations

from dataclasses import replace
import functools
import time
from typing import Optional

import numpy as np
from shimmy_ros import table
from shimmy_ros.cli.options import (acting, add_engine_options, by_rows, check_output,
                                    check_values, parse_range, parse_span, progress_bar, unit,
                                    UsageError)
from shimmy_ros.model import batch, control
from shimmy_ros.model.control import value_of
from shimmy_ros.model.simulator import simulate
from shimmy_ros.model.start import DEFAULT_START, START, unused_start
from shimmy_ros.nonlinear import basin, diagram, orbits, shooting
from shimmy_ros.nonlinear.search import SAMPLES, SearchBox

#: the most STEPs one range of ``orbits`` may hold (a branch has room for four times that)
MAX_RANGE_STEPS = 50_000
#: the largest kick the threshold is looked for up to, by default [rad]
MAX_KICK = 0.5


def add_commands(sub, common) -> None:
    p = sub.add_parser('orbits', parents=[common], help='periodic orbits continued in PARAM: '
                       'their amplitude, period, stability; Hopf points and folds')
    p.add_argument('param', metavar='PARAM', help=f'one of {", ".join(shooting.FREE)}')
    p.add_argument('range', metavar='START:STOP:STEP', help='STEP: the most a continuation step '
                   'moves PARAM')
    add_search_options(p)
    p = sub.add_parser('basin', parents=[common], help='the smallest kick delta0 that ends in '
                       'shimmy; or a map over two of a parameter, delta0, delta_dot0')
    p.add_argument('--x', metavar='NAME=START:STOP:STEP', help='an axis of a map')
    p.add_argument('--y', metavar='NAME=START:STOP:STEP', help='the other axis')
    p.add_argument('--duration', type=float, default=basin.DURATION,
                   help=f'of each run [s] (default {basin.DURATION:g})')
    add_engine_options(p)
    p.add_argument('--delta0', type=float, default=0.01,
                   help='kick of a map whose axes do not include it [rad] (default 0.01)')
    p.add_argument('--delta-dot0', type=float, default=0.0,
                   help='initial delta_dot [rad/s] (default 0)')
    p.add_argument('--y0', type=float, default=0.0, help='initial y [m] (default 0)')
    p.add_argument('--y-dot0', type=float, default=0.0, help='initial y_dot [m/s] (default 0)')
    p.add_argument('--Y0', type=float, default=0.0, help='initial side force Y [N] (default 0)')
    p.add_argument('--max-kick', type=float, default=MAX_KICK,
                   help='the largest delta0 the threshold is looked for up to [rad] '
                        '(default 0.5)')


# ---------------------------------------------------------------------- orbits

def add_search_options(p, on: bool = False, samples: int = SAMPLES) -> None:
    """Add the global search's options (``on``: it runs unless --no-search; its samples)."""
    if on:
        p.add_argument('--no-search', dest='search', action='store_false',
                       help='no global search: only the branches from the Hopf points and '
                            'from runs started at rest (its claims then say so)')
    else:
        p.add_argument('--search', action='store_true', help='also the global search: runs '
                       'from a box of starting states at a few values, each motion that does '
                       'not die away converged and continued (the box: --search-box)')
    p.add_argument('--search-box', metavar='NAME=HALF,...', default='',
                   help='the search box: half-widths y [m], y_dot [m/s], delta [rad], '
                        'and samples, seconds, seed (default: |y| <= 0.6 e, |y_dot| <= v/10, '
                        f'|delta| <= 1; {samples} starts of 10 s)')
    p.set_defaults(search_samples=samples, search_on=on)


def search_box(a, p) -> Optional[SearchBox]:
    """Return the search box the options ask for (None: no search); refused in one line."""
    if getattr(a, 'search_on', False) and not a.search and a.search_box:
        raise UsageError('--no-search and --search-box: a box for a search not made; give '
                         'one of them')
    if not (getattr(a, 'search', False) or a.search_box):
        return None
    try:
        box = replace(SearchBox.default(p), samples=getattr(a, 'search_samples', SAMPLES))
        box = box.parsed(a.search_box)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    for name, half in (('y0', box.y), ('y_dot0', box.y_dot)):   # the start's own ranges
        reason = table.refusal(name, [half])
        if reason:
            raise UsageError(f'--search-box {name[:-1]}: {reason}')
    return box


def cmd_orbits(a, p, damper):
    lo, hi, step = loop_range(a.param, a.range, p)
    check_output(a.plot)
    loop = shooting.Loop(p, damper, (a.param,))
    box = search_box(a, p)
    t0 = time.perf_counter()
    with progress_bar(f'orbits in {a.param}', 'orbits') as bar:
        d = diagram.diagram(loop, lo, hi, step, lambda o: bar.update_to(o.value), box=box)
    seconds = time.perf_counter() - t0
    if a.plot:
        from shimmy_ros.views.figures import plot_bifurcation
        plot_bifurcation(d, a.plot, context(damper, p, (a.param,)))
    if a.json:
        return {**d.as_dict(), 'seconds': seconds}
    print(_orbits_text(d, loop, seconds))


def free_parameter(name: str, p) -> None:
    """Refuse a parameter the loop does not have, or the tyre model does not use."""
    if name not in shooting.FREE:
        raise UsageError(f'{name!r} is not a parameter of the loop (one of '
                         f'{", ".join(shooting.FREE)})')
    acting(name, p)


def loop_range(name: str, text: str, p) -> tuple:
    """(lo, hi, step) of a range of a loop parameter: STOP is the end, as the table allows."""
    free_parameter(name, p)
    lo, hi, step = parse_span(text, name)
    if not hi > lo:
        raise UsageError(f'{name}: the range needs START < STOP')
    check_values(name, [lo, hi])
    if (hi - lo) / step > MAX_RANGE_STEPS:
        raise UsageError(f'{name} {text}: {(hi - lo) / step:.0f} steps of {step:g} '
                         f'{unit(name)}; at most {MAX_RANGE_STEPS} a range (a STEP of '
                         f'{(hi - lo) / MAX_RANGE_STEPS:.3g} or more)')
    return lo, hi, step


#: the parameters a figure's or a table's heading names, when they are not its axes
CONTEXT = control.LAW + ('k', 'v')   # the nonlinear tools refuse a loop delay


def context(damper, p, free=()) -> str:
    """Say the fixed parameters a figure or table names (not those in ``free``)."""
    return f'{p.tyre_model} tyre, ' + ', '.join(
        f'{n}={value_of(p, damper, n):g}' for n in CONTEXT if n not in free)


def _orbits_text(d, loop, seconds: float) -> str:
    u = unit(d.param)
    lines = [f'periodic orbits in {d.param} over [{d.lo:g}, {d.hi:g}] {u} '
             f'({context(loop.damper, loop.p, (d.param,))}); '
             f'{sum(len(b.orbits) for b in d.branches)} orbits in {seconds:.1f} s']
    for h in d.hopfs:
        lines.append(f'Hopf point: {d.param} = {h.value:.6g} {u}, omega {h.omega:.4f} rad/s '
                     f'({h.omega / (2 * np.pi):.3f} Hz): {h.kind}')
    if not d.hopfs:
        lines.append('no Hopf point of the straight run in the range')
    for b in d.branches:
        for f in b.folds:
            lines.append(f'fold of cycles: {d.param} = {f.value:.6g} {u} at |delta| '
                         f'{f.amplitude_delta:.5g} rad ({orbits.fold_meets(b, f)})')
    for c in d.crossings:
        lines.append(f'{c.kind}: {d.param} = {c.value:.6g} {u} at |delta| '
                     f'{c.amplitude_delta:.5g} rad (Floquet multiplier {c.multiplier.real:+.4f}'
                     f'{c.multiplier.imag:+.4f}i)' + (
                         ': the orbit changes stability here; a torus of quasi-periodic motion'
                         ' may branch off (not followed)' if c.kind == 'torus' else ''))
    for i, b in enumerate(d.branches, 1):
        origin = f'from the Hopf point at {b.hopf.value:.6g}' if b.hopf else \
            'from an orbit the global search found' if b.start == 'search' else \
            'from an orbit found by simulation'
        lines.append(f'branch {i} ({origin}; {b.end}): {len(b.orbits)} orbits; '
                     f'{b.domain_text()}')
        lines.append(f'  {d.param:>12} {"|delta| [rad]":>14} {"|y| [m]":>10} '
                     f'{"period [s]":>11} {"|multiplier|":>13}  stable')
        every = max(1, len(b.orbits) // 15)
        for o in b.orbits[::every] + ([b.orbits[-1]] if (len(b.orbits) - 1) % every else []):
            m = f'{abs(o.multipliers[0]):13.5f}' if len(o.multipliers) else f'{"-":>13}'
            lines.append(f'  {o.value:12.6g} {o.amplitude_delta:14.6g} {o.amplitude_y:10.4g} '
                         f'{o.period:11.6f} {m}  {"yes" if o.stable else "no"}')
    lines.extend(search_lines(d.search, d.param))
    unstable = orbits.unstable_intervals(loop, d.lo, d.hi)
    lines.append('straight run: ' + _straight_run_text(unstable, d, u))
    lines.append('|multiplier|: the largest Floquet multiplier but the trivial one (< 1: stable)')
    return '\n'.join(lines)


def search_lines(found, name: str) -> list:
    """Say what the global search covered and every motion it found (none: no lines)."""
    if found is None:
        return []
    lines = [f'global search ({found.seconds:.1f} s): {found.scope(name)}: '
             f'{len(found.motions)} kinds of motion that did not die away']
    lines += [f'  {m.text(name)}' for m in found.motions]
    return lines


def _straight_run_text(unstable: list, d, u: str) -> str:
    """Say where the straight run is unstable, from its exact crossings."""
    if not unstable:
        return 'stable over the whole range'
    if unstable == [(d.lo, d.hi)]:
        return 'unstable over the whole range'
    return 'unstable ' + ', '.join(f'from {a:.6g} to {b:.6g}' for a, b in unstable) + \
        f' {u}'.rstrip() + ', stable elsewhere in the range'


# ---------------------------------------------------------------------- basin

def check_basin_options(a) -> None:
    """Refuse runs too short to judge or too long, and kicks out of the model's range."""
    if not (batch.MIN_DURATION <= a.duration <= basin.MAX_DURATION):
        short = a.duration < batch.MIN_DURATION
        raise UsageError(f'--duration {a.duration:g} s ' + (
            f'is too short to tell shimmy from decay: a run is judged by its last two '
            f'{batch.WINDOW:g} s windows, so it needs at least {batch.MIN_DURATION:g} s'
            if short else f'is too long (at most {basin.MAX_DURATION:g} s)'))
    for name in START:   # the start state: the table's ranges
        check_values(name, [getattr(a, name)])
    if not 0 < a.max_kick <= 0.5:
        raise UsageError(f'--max-kick must be in (0, 0.5] rad, got {a.max_kick:g}')


def _axis(text: str, flag: str) -> tuple:
    name, eq, rng = (text or '').partition('=')
    if not eq:
        raise UsageError(f'{flag}: expected NAME=START:STOP:STEP, got {text!r}')
    if not basin.axis_ok(name):
        raise UsageError(f'{flag}: {name!r} is no axis (a model parameter, lambda, '
                         f'torque_limit, {", ".join(basin.KICK_AXES)})')
    values = parse_range(rng, name)
    check_values(name, values)
    if len(values) > 1000:
        raise UsageError(f'{flag}: {len(values)} values is too many (at most 1000)')
    return name, values


def _basin_map(a, p, damper, xn, xv, yn, yv) -> basin.BasinMap:
    """Run the map as one batch, or its rows on the engine the options ask for."""
    t0 = time.perf_counter()
    parts = by_rows(a, functools.partial(basin.basin_map, p, damper, xn, xv, yn,
                                         delta0=a.delta0, delta_dot0=a.delta_dot0,
                                         duration=a.duration,
                                         start={n: getattr(a, n) for n in START}),
                    np.asarray(yv))
    if len(parts) == 1:
        return parts[0]
    return basin.BasinMap(x_name=xn, x=parts[0].x, y_name=yn, y=np.asarray(yv, float),
                          amplitude=np.vstack([m.amplitude for m in parts]),
                          shimmy=np.vstack([m.shimmy for m in parts]),
                          growth=np.vstack([m.growth for m in parts]),
                          seconds=time.perf_counter() - t0,
                          left_domain=np.vstack([m.left_domain for m in parts]))


def cmd_basin(a, p, damper):
    check_basin_options(a)
    basin_mode_options(a)
    axes = [str(axis).partition('=')[0] for axis in (a.x, a.y) if axis]
    for name in unused_start(p.tyre_model):
        if getattr(a, name) != DEFAULT_START[name] or name in axes:
            raise UsageError(f'--{name.replace("_", "-")}: the {p.tyre_model} tyre does not '
                             f'take it (it follows from the rest of its start)')
    check_output(a.plot)
    if (a.x is None) != (a.y is None):
        raise UsageError('a map needs both --x and --y')
    if a.x is None:
        return _threshold(a, p, damper)
    (xn, xv), (yn, yv) = _axis(a.x, '--x'), _axis(a.y, '--y')
    if xn == yn:
        raise UsageError(f'--x and --y are both {xn}')
    if len(xv) * len(yv) > 250_000:
        raise UsageError(f'{len(xv) * len(yv)} runs is too many (at most 250,000)')
    m = _basin_map(a, p, damper, xn, xv, yn, yv)
    single = _single_runs(a, p, damper)
    if a.plot:
        from shimmy_ros.views.figures import plot_basin
        plot_basin(m, a.plot, context(damper, p, (xn, yn)))
    if a.json:
        return {**m.as_dict(), 'single_run_seconds': single}
    print(f'basin map over {xn} x {yn}: {len(xv)} x {len(yv)} runs of {a.duration:g} s as one '
          f'batch in {m.seconds:.1f} s; one single simulation (model.simulate) of the same '
          f'takes {single:.2f} s ({single * m.shimmy.size:.0f} s for the map one by one)')
    print(f'{100 * m.shimmy.mean():.1f}% of the runs end in shimmy; largest final |delta| '
          f'{np.max(np.where(np.isfinite(m.amplitude), m.amplitude, 0)):.4g} rad'
          + (f'; {int(np.sum(~np.isfinite(m.amplitude)))} left the model' if
             not np.all(np.isfinite(m.amplitude)) else ''))
    outside = int(np.sum(m.left_domain)) if m.left_domain is not None else 0
    if outside:
        print(f"WARNING: {outside} of the runs left the model's domain (the contact point stood "
              "or moved backwards): their cells are 'outside' (state in --json), their shimmy "
              "or decay the model's, not a rig's")


def _single_runs(a, p, damper, count: int = 2) -> float:
    """Time the baseline: seconds of one single simulation of a map's point (mean of ``count``)."""
    t0 = time.perf_counter()
    for _ in range(count):
        simulate(p, a.duration, delta0=a.delta0, damper=damper)
    return (time.perf_counter() - t0) / count


def basin_mode_options(a) -> None:
    """Refuse what the mode asked for does not take: a map's options, the threshold's."""
    if a.x is None:   # the threshold: it searches delta0, draws nothing, one batch a round
        for name, given in (('--delta0', a.delta0 != DEFAULT_START['delta0']),
                            ('--plot', a.plot), ('--workers', a.workers is not None),
                            ('--scheduler', a.scheduler is not None)):
            if given:
                raise UsageError(f'basin without --x/--y searches the smallest delta0: it '
                                 f'does not take {name} (a map does)')
        return
    if a.max_kick != MAX_KICK:
        raise UsageError('a basin map does not take --max-kick (the threshold does: no --x/--y)')
    for axis in (a.x, a.y):
        name = str(axis).partition('=')[0]
        if name in START and getattr(a, name) != DEFAULT_START[name]:
            raise UsageError(f'--{name.replace("_", "-")}: {name} is an axis of the map here '
                             '(its values are the range)')


def _threshold(a, p, damper):
    t0 = time.perf_counter()
    th = basin.kick_threshold(p, damper, a.delta_dot0, hi=a.max_kick, duration=a.duration,
                              start={n: getattr(a, n) for n in ('y0', 'y_dot0', 'Y0')})
    seconds = time.perf_counter() - t0
    if a.json:
        return {**th.as_dict(), 'duration': a.duration, 'seconds': seconds}
    runs = f'{len(th.tested)} runs of {a.duration:g} s in {seconds:.1f} s'
    if not th.known:
        print(f'verdict unknown ({runs}): {basin.unknown_reason(th)}')
    elif th.status == 'always':
        print(f'every kick from {th.bracket[0]:g} to {a.max_kick:g} rad ends in shimmy '
              f'({runs}): the straight run does not hold')
    elif th.status == 'never':
        print(f'none of the {len(th.tested)} kicks tried from {th.tested[0]:g} to '
              f'{a.max_kick:g} rad ({start_text(a)}) ends in shimmy ({runs}): over those kicks '
              'the damper holds (a window of kicks between them that ends in shimmy is not '
              'ruled out)')
    else:
        note = '; NOTE: a larger kick ended at the straight run again (the basin is not ' \
            'one interval)' if th.status == 'not monotone' else ''
        print(f'the smallest kick that ends in shimmy: delta0 = {th.value:.5g} rad '
              f'({start_text(a)}; between {th.bracket[0]:.6g} and {th.bracket[1]:.6g}; '
              f'{runs}){note}')
        if th.first_outside is not None:
            print(f'NOTE: {basin.unknown_reason(th)}; none below the threshold')


def start_text(a) -> str:
    """Say the rest of the threshold's start (from rest, or the parts given)."""
    parts = [f'{n} {getattr(a, n):g}' for n in ('y0', 'y_dot0', 'delta_dot0', 'Y0')
             if getattr(a, n)]
    return 'from rest' if not parts else 'with ' + ', '.join(parts)


COMMANDS = {'orbits': cmd_orbits, 'basin': cmd_basin}
