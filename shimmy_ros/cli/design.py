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
``shimmy design``: the damper safe over a box of starts, over a speed range, with tolerances.

The gain above the critical gain at every speed and rig, the least torque limit above
every fold of cycles of the Hopf branch and of every branch the global search finds in the
model's domain (+ ``--margin``), the worst speed; what the search finds outside the domain,
apart; then the answer's own check, a batch of simulations of the largest kicks at the
worst speed on every sampled rig, the box's corners and a start on every motion found
(:mod:`shimmy_ros.nonlinear.design`). Exit 0 when the check passes and no large motion is
left in the domain, 1 when not. Starts of the box that swing the wheel past the model's
range whatever the torque limit are named with the scope (a limit of the box, not of the
torque limit) and do not fail it.
"""
from __future__ import annotations

import math
import sys
import time

import numpy as np
from shimmy_ros.cli.analyze import common_options, model_and_damper, Parser
from shimmy_ros.cli.analyze_nonlinear import add_search_options, context, search_box
from shimmy_ros.cli.options import check_output, check_values, progress_bar, UsageError
from shimmy_ros.model import batch
from shimmy_ros.model.parameters import ShimmyParams
from shimmy_ros.nonlinear import across, design, large_motions
from shimmy_ros.nonlinear.large_motions import needed, RIG_PARAMETERS
from shimmy_ros.study.spec import parse_assignment, parse_distribution, StudyError
from shimmy_ros.table import range_values
from shimmy_ros.wire import strict_json

#: the global search's starts per speed, by default
SAMPLES = 64
#: the parameters --vary may vary: the rig's, not the damper being designed or the speed
VARIED = RIG_PARAMETERS


def _parser() -> Parser:
    ap = Parser(prog='shimmy design', parents=[common_options()],
                description=__doc__.split('\n')[1])
    ap.add_argument('--speeds', default='4:20:2', metavar='START:STOP:STEP',
                    help='the speed range v [m/s] (default 4:20:2)')
    ap.add_argument('--vary', nargs='+', default=[], metavar='NAME=DIST',
                    help='tolerances, as shimmy study takes them: k=normal:60000:5%% '
                         'C=uniform:38000:42000 ...')
    ap.add_argument('--samples', type=int, default=None,
                    help='rigs drawn from the tolerances, beside the nominal one (default 8)')
    ap.add_argument('--seed', type=int, default=None, help='of the draws (default 0)')
    ap.add_argument('--kick', type=float, default=0.05,
                    help='the largest kick the rig meets: delta0 [rad] (default 0.05)')
    ap.add_argument('--margin', type=float, default=design.MARGIN,
                    help='the torque limit above the worst fold (default 0.02: 2%%)')
    ap.add_argument('--check-torque-limit', type=float, metavar='T',
                    help='check this torque limit [N m] instead of the designed one')
    add_search_options(ap, on=True, samples=SAMPLES)
    return ap


def _rigs(a, p: ShimmyParams) -> list:
    """Return the nominal rig and ``--samples`` drawn from ``--vary`` (checked by the table)."""
    dists = []
    for text in a.vary:
        name, dist = parse_assignment(text, '--vary')
        if name not in VARIED:
            raise UsageError(f'--vary {name}: not a tolerance of the rig (one of '
                             f'{", ".join(VARIED)})')
        if name in (n for n, _ in dists):
            raise UsageError(f'--vary {name}: given twice')
        dists.append((name, parse_distribution(dist, name)))
    if not dists:
        if a.samples is not None or a.seed is not None:
            raise UsageError('--samples and --seed draw rigs from --vary: give --vary too')
        return [p]
    samples = 8 if a.samples is None else a.samples
    if not 1 <= samples <= 200:
        raise UsageError(f'--samples must be in [1, 200], got {samples}')
    if a.seed is not None and not 0 <= a.seed < 2 ** 32:
        raise UsageError(f'--seed must be a whole number in [0, 2^32), got {a.seed}')
    rng = np.random.default_rng(0 if a.seed is None else a.seed)
    draws = {name: d.of_uniform(rng.random(samples)) for name, d in dists}
    for name, values in draws.items():
        check_values(name, values)
    return [p] + [p.with_(**{n: float(v[i]) for n, v in draws.items()})
                  for i in range(samples)]


def _options(a) -> tuple:
    p, damper = model_and_damper(a)
    try:
        speeds = range_values(a.speeds)
    except ValueError as exc:
        raise UsageError(f'--speeds {a.speeds}: {exc}') from None
    check_values('v', speeds)
    if a.check_torque_limit is not None:
        if not (math.isfinite(a.check_torque_limit) and a.check_torque_limit > 0):
            raise UsageError('--check-torque-limit must be a finite torque > 0 N m, got '
                             f'{a.check_torque_limit:g}')
        check_values('torque_limit', [a.check_torque_limit])
    if len(speeds) > 200:
        raise UsageError(f'--speeds {a.speeds}: {len(speeds)} speeds; at most 200')
    if not 0 < a.kick <= 0.5:
        raise UsageError(f'--kick must be in (0, 0.5] rad, got {a.kick:g}')
    if not 0 <= a.margin <= 1:
        raise UsageError(f'--margin must be in [0, 1], got {a.margin:g}')
    if np.any(np.asarray(damper.delay) > 0):
        raise UsageError('design does not take a loop delay: its orbits and folds have no '
                         'buffer of torques (analyze margin gives the delay a gain survives)')
    if p.tyre_model == 'brush':
        raise UsageError("design does not take the brush tyre yet: its orbits need the patch's "
                         'memory of the road in the shooting solver (not built)')
    if p.tyre_model != 'magic_formula':
        raise UsageError(f'the {p.tyre_model} tyre has no limit cycle to size a damper '
                         'against: --tyre-model magic_formula')
    check_output(a.plot)
    return p, damper, speeds, _rigs(a, p)


def _text(d: design.Design, check: design.Check, where: str, seconds: float, rigs: int,
          checked: float) -> str:
    lines = [f'design ({where}; {rigs} rig(s), speeds {d.speeds[0]:g} to {d.speeds[-1]:g} m/s; '
             f'{seconds:.1f} s):',
             f'  lambda       = {d.lam:.6g} N m s/rad (any gain above {d.lam_min:.6g} keeps the '
             'straight run stable at every speed and rig)',
             f'  torque_limit = {d.torque_limit:.6g} N m (where the last stable motion found '
             f'ends, {d.worst_fold:.6g} N m, +{100 * d.margin:.1f}%)',
             f'  worst speed  = {d.worst_speed:g} m/s']
    lines += _search_lines(d)
    lines += ["  needed torque limit [N m] by speed (the Hopf branch's fold; worst over the "
              'rigs):',
              '    ' + ' '.join(f'{v:>8g}' for v in d.speeds),
              '    ' + ' '.join(_needed(col) for col in d.needed.T)]
    lines.append(_check_line(check, checked))
    return '\n'.join(lines)


def _needed(column: np.ndarray) -> str:
    """Say the worst fold over the rigs at a speed, or that there is none."""
    return f'{np.nanmax(column):8.4g}' if np.any(np.isfinite(column)) else f'{"none":>8}'


def _search_lines(d: design.Design) -> list:
    """Say what the torque limit is safe over: the search's box, what it left, what is out."""
    if d.box is None:
        return ["  scope: the Hopf branch's folds only (--no-search): large motions on other "
                'branches were not looked for']
    where = f'{d.box.text()} at every speed on every one of the {d.rigs} rig(s)' + \
        (f', and from {d.carried} start(s) on the motions found carried to every speed and rig'
         if d.carried else '')
    if d.rounds and d.rounds[-1][0] != d.torque_limit:
        lines = [f'  scope: NOT searched at this torque limit (below); {where}']
    elif d.left_in_domain:
        lines = [f'  scope: NOT the box: large motions in the domain are left (below); {where}']
    elif d.too_big:
        count = sum(m.motion.starts for m in d.too_big)
        lines = [f'  scope: no large motion found in the domain from {where}, but {count} '
                 'starts that swing the wheel past the range (below)']
    else:
        lines = [f'  scope: no large motion found in the domain from {where}']
    if not np.isfinite(d.hopf_torque_limit):
        lines.append('  (the Hopf branch has no fold of cycles in torque_limit at any speed: '
                     "the search's motions size it)")
    elif d.torque_limit > d.hopf_torque_limit:
        lines.append(f"  (the Hopf branch alone needs {d.hopf_torque_limit:.6g} N m; the search's "
                     'branches need more)')
    removed = [m for m in d.motions if m.in_domain and m not in d.final and
               m.removed_at is not None and m.removed_at <= d.torque_limit]
    for m in removed:
        lines.append(f'  removed by this torque limit: {m.text()}')
    for m in d.left_in_domain:
        lines.append(f'  LEFT IN THE DOMAIN: {m.text()}')
    if d.slow:
        lines.append(f'  not motions: {len(d.slow)} run(s) still swinging after the search, '
                     'with no periodic orbit, that decayed when run on '
                     f'{across.DECAY_S:g} s more (slow decays)')
    if d.rounds and d.rounds[-1][0] != d.torque_limit:
        lines.append(f'  verdict unknown: the search was not made again at {d.torque_limit:.6g} '
                     f'N m (its {len(d.rounds)} rounds each raised the torque limit)')
    if d.too_big:
        lines.append('  WARNING: past the range in the domain: ' + _past_range(d.too_big))
    out = d.outside
    if out:
        need = needed(out, False)
        what = f'{need:.4g} N m' if np.isfinite(need) else 'none up to the largest searched'
        lines.append(f"  outside the model's domain (the contact point moves backwards; the "
                     f"model's, not the rig's; the torque limit that removes these too: {what}):")
        past = [m for m in out if m.motion.kind == 'left the range']
        lines += [f'    {m.text()}' for m in out if m not in past]
        if past:
            lines.append('    ' + _past_range(past))
    return lines


def _past_range(motions: list) -> str:
    """Say in a line the starts that swung the wheel past the model's range, over speeds."""
    speeds = ', '.join(f'{v:g}' for v in sorted({m.speed for m in motions}))
    rigs = len({tuple(m.motion.values[2:]) for m in motions})
    starts = sum(m.motion.starts for m in motions)
    bounds = [m.removed_at for m in motions]
    gone = ('the named start of some still does so at every torque limit tried' if None in bounds
            else f'the named start of each dies away from torque_limit {max(bounds):.4g} N m on')
    o = motions[0].motion.origin
    first = ', '.join(f'{k} {o[k]:.3g}' for k in ('y0', 'y_dot0', 'delta0', 'Y0') if k in o)
    return (f'{starts} starts at v = {speeds} m/s on {rigs} rig(s) swing the wheel past '
            f'{batch.MAX_DELTA:g} rad (across the road) at torque_limit '
            f'{motions[0].torque_limit:.6g} N m (one from {first or "a motion found"}); {gone} '
            '(run again at larger ones)')


def _check_line(check: design.Check, checked: float) -> str:
    verdict = ('PASSED: every run in the domain decays' + (
        ' but those no torque limit holds (below)' if check.past_any_torque else '')) \
        if check.passed else \
        f'FAILED: {check.shimmy} of {check.runs} runs end in shimmy in the domain' + \
        (f' ({check.nonfinite} of them turned non-finite)' if check.nonfinite else '') + \
        (f' ({check.past_range} of them swing the wheel past {batch.MAX_DELTA:g} rad)'
         if check.past_range else '')
    length = f'{check.seconds:g} s' if check.settled_after is None else \
        f'up to {check.seconds:g} s (all settled at the straight run by {check.settled_after:g} s)'
    extra = ''
    if check.edges or check.on_orbits:
        extra = (f", {check.edges} kicks to the search box's faces over the speeds and "
                 f'{check.on_orbits} starts on the motions found')
    apart = '' if not check.past_any_torque else \
        (f'; {check.past_any_torque} runs in the domain swing the wheel past '
         f'{batch.MAX_DELTA:g} rad at every torque limit up to {large_motions.TORQUE_MAX:g} N m '
         "too (this gain's and these kicks', not the torque limit's: counted apart)")
    outside = apart + ('' if not check.outside else
                       (f'; {check.outside} runs left the domain ({check.outside_shimmy} of '
                        "them did not decay: the model's, counted apart)"))
    return (f'self-check of torque_limit {checked:.6g} N m: {check.runs} runs of {length} '
            f'(at v = {check.speed:g} m/s kicks delta0 {check.kicks[0]:g} and '
            f'{check.kicks[1]:g} rad, delta_dot0 {check.kicks[2]:.3g} rad/s on {check.rigs} '
            f'rig(s){extra}): {verdict}{outside}')


def run(a) -> int:
    p, damper, speeds, rigs = _options(a)
    t0 = time.perf_counter()
    box = search_box(a, p.with_(v=float(np.max(speeds))))
    with progress_bar('design: folds over speed', 'rigs', total=len(rigs)) as bar:
        lam = damper.lam if damper.lam > 0 else None
        d = design.design(rigs, speeds, lam, a.margin,
                          gains=() if lam else (1.5 * design.critical_gain(rigs, speeds),),
                          progress=lambda rig: bar.update_to(len(rigs)),
                          searching=box is not None)
    if box is not None:
        design.searched(d, rigs, box, a.margin)
    checked = a.check_torque_limit if a.check_torque_limit is not None else d.torque_limit
    check = design.self_check(rigs, d.lam, checked, d.worst_speed, a.kick, box=box,
                              speeds=speeds, motions=d.motions)
    d.check = check
    seconds = time.perf_counter() - t0
    if a.plot:
        from shimmy_ros.views.figures import plot_design
        plot_design(d, a.plot, context(damper, p, ('lambda', 'torque_limit', 'v')))
    if a.json:
        print(strict_json.dumps({**d.as_dict(), 'checked_torque_limit': checked,
                                 'seconds': seconds}, indent=1))
    else:
        print(_text(d, check, context(damper, p, ('lambda', 'torque_limit', 'v')), seconds,
                    len(rigs), checked))
        if a.plot:
            print(f'figure written to {a.plot}')
    unsearched = bool(d.rounds) and d.rounds[-1][0] != d.torque_limit
    return 0 if check.passed and not d.left_in_domain and not unsearched else 1


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    a = _parser().parse_args(argv)
    try:
        return run(a)
    except (UsageError, StudyError, design.NeedsGain) as exc:
        print(f'shimmy design: error: {exc}', file=sys.stderr)
        return 2
    except ValueError as exc:
        print(f'shimmy design: {exc}', file=sys.stderr)
        return 1


if __name__ == '__main__':
    sys.exit(main())
