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
``shimmy analyze eig|sweep|critical|margin|chart|response|tune|orbits|basin|folds``: the study.

The seed's linear study (eig to tune) and the nonlinear one beyond it (orbits and basin,
:mod:`shimmy_ros.cli.analyze_nonlinear`).

All commands take the model parameters as options (defaults as the plant), ``--json`` for
machine-readable output on stdout and ``--plot FILE.png`` for a figure. Bad options give a
one-line error on stderr and exit code 2.
"""
from __future__ import annotations

import argparse
import functools
import math
import sys

import numpy as np
from shimmy_ros import table
from shimmy_ros.cli import analyze_delay, analyze_folds, analyze_tyre
from shimmy_ros.cli import analyze_nonlinear as nonlinear
from shimmy_ros.cli import analyze_tyres as tyres
from shimmy_ros.cli import taken
from shimmy_ros.cli.options import (acting, add_animation_options, add_engine_options, animate,
                                    animation_problem, by_rows, check_output, check_values,
                                    help_text, json_text, parse_range, Parser, unit, UsageError)
from shimmy_ros.cli.response_text import print_response
from shimmy_ros.linear import stability as st
from shimmy_ros.linear import string_check
from shimmy_ros.linear.gain_margin import gain_margin
from shimmy_ros.linear.linearise import shimmy_eigenvalue
from shimmy_ros.model import control, parameters
from shimmy_ros.model.control import Damper, value_of
from shimmy_ros.model.parameters import ShimmyParams
from shimmy_ros.nonlinear import response as nl_response

#: the faults' seed of the plant (``loop_seed``)
LOOP_SEED = table.BY_NODE[('plant', 'loop_seed')].default


class RangeArg(str):
    """A START:STOP:STEP given where a number may stand (the axes of `chart`)."""


def number(text: str):
    """Parse a float, or for k, v, sigma, lambda a START:STOP:STEP range (chart axes)."""
    if ':' in text:
        return RangeArg(text)
    return float(text)


AXES = ('k', 'v', 'sigma', 'lambda', 'loop_delay')


def common_options() -> argparse.ArgumentParser:
    """Return the options every analysis takes: the model's and the damper's, --json, --plot."""
    common = Parser(add_help=False)
    # one spelling listed, the dashed one (--tyre-peak-force), as argparse users expect; the
    # table's own (--tyre_peak_force) is taken too, unlisted
    for name in parameters.NUMERIC:
        _number_option(common, name, name, getattr(parameters.DEFAULTS, name))
    for name in control.NAMES:   # the damper's: --lambda, --torque-limit
        _number_option(common, name, control.FIELD[name], control.DEFAULT.value(name))
    common.add_argument('--tyre-model', default=parameters.DEFAULTS.tyre_model,
                        choices=parameters.TYRE_MODELS)
    common.add_argument('--json', action='store_true', help='machine-readable output on stdout')
    common.add_argument('--plot', metavar='FILE.png', help='write a figure')
    return common


def _number_option(parser: argparse.ArgumentParser, name: str, dest: str, default) -> None:
    """Add --NAME-WITH-DASHES (and, unlisted, --name_with_underscores) for a parameter."""
    kind = number if name in AXES else float
    parser.add_argument(f'--{name.replace("_", "-")}', dest=dest, type=kind, default=default,
                        metavar=name.upper(), help=help_text(name, default))
    if '_' in name:
        parser.add_argument(f'--{name}', dest=dest, type=kind, default=default,
                            help=argparse.SUPPRESS)


def _parser() -> argparse.ArgumentParser:
    common = common_options()
    ap = Parser(prog='shimmy analyze', description=__doc__.split('\n')[0])
    sub = ap.add_subparsers(dest='cmd', required=True, parser_class=Parser)
    _linear_commands(sub, common)
    nonlinear.add_commands(sub, common)
    analyze_folds.add_commands(sub, common)
    analyze_tyre.add_commands(sub)
    return ap


def _linear_commands(sub, common) -> None:
    """Add the linear study's commands (and the nonlinear response), as the seed does them."""
    sub.add_parser('eig', parents=[common], help='eigenvalues of the linearised model')
    p = sub.add_parser('sweep', parents=[common], help='eigenvalues over a range of PARAM')
    p.add_argument('param', choices=st.SWEEPABLE)
    p.add_argument('range', metavar='START:STOP:STEP')
    p = sub.add_parser('critical', parents=[common], help='exact stability crossings in PARAM')
    p.add_argument('param', choices=st.SWEEPABLE + ('loop_delay',))
    p.add_argument('--min', type=float)
    p.add_argument('--max', type=float)
    sub.add_parser('margin', parents=[common], help='gain margin of T -> delta_dot; Nyquist')
    p = sub.add_parser('chart', parents=[common],
                       help='stability map over two of k, v, sigma, lambda: '
                            '--k START:STOP:STEP --v START:STOP:STEP')
    for name in AXES:
        p.add_argument(f'--{name}-range', metavar='START:STOP:STEP', help=f'same as --{name} '
                       'START:STOP:STEP')
    add_engine_options(p)
    p = sub.add_parser('response', parents=[common], help='offline nonlinear simulation')
    p.add_argument('--duration', type=float, default=4.0, help='[s] (default 4)')
    for name in ('delta0', 'y0'):
        default = table.BY_NODE[('plant', name)].default
        p.add_argument(f'--{name}', type=float, default=default, help=help_text(name, default))
    p.add_argument('--dt', type=float, default=parameters.STEP,
                   help=f"fixed step [s] (default the plant's, {parameters.STEP:g})")
    p.add_argument('--loop-seed', type=int, default=LOOP_SEED,
                   help=help_text('loop_seed', LOOP_SEED))
    add_animation_options(p)
    p = sub.add_parser('tune', parents=[common], help='lambda for a multiple of the critical '
                       'gain, or for a damping ratio of the shimmy mode')
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument('--factor', type=float)
    g.add_argument('--zeta', type=float)
    g.add_argument('--max-delay-margin', action='store_true',
                   help='the gain whose loop survives the longest delay')
    g.add_argument('--for-delay', type=float, metavar='TAU',
                   help='the gain whose loop decays fastest with a delay of TAU [s]')
    p = sub.add_parser('compare-tyres', parents=[common],
                       help='the string tyre beside the relaxed tyre (sigma, sigma + a) over '
                            'speed: where the relaxed approximation fails')
    p.add_argument('--speeds', default=tyres.COMPARE_SPEEDS, metavar='START:STOP:STEP',
                   help=f'forward speeds [m/s] (default {tyres.COMPARE_SPEEDS})')


def _axis_attr(name: str) -> str:
    """Return the attribute of the parsed options that holds a parameter of the loop."""
    return control.FIELD.get(name, name)


def model_and_damper(a) -> tuple:
    """(ShimmyParams, Damper) of the options, each value refused as the table refuses it."""
    for name in AXES:  # a range stands only for an axis of `chart`; the loop takes defaults
        value = getattr(a, _axis_attr(name))
        if isinstance(value, RangeArg):
            if getattr(a, 'cmd', None) != 'chart':
                raise UsageError(f'--{name} takes a number here (START:STOP:STEP is for chart)')
            if getattr(a, f'{name}_range', None):
                raise UsageError(f'--{name} and --{name}-range give the same axis twice: give '
                                 'one')
            setattr(a, f'{name}_range', value)
            setattr(a, _axis_attr(name), value_of(parameters.DEFAULTS, control.DEFAULT, name))
    for name in parameters.NUMERIC + control.NAMES:
        check_values(name, [getattr(a, _axis_attr(name))])
    p = ShimmyParams(**{name: getattr(a, name) for name in parameters.NUMERIC},
                     tyre_model=a.tyre_model)
    return p, Damper(**{field: getattr(a, field) for field in control.FIELD.values()})


def _ev_list(ev) -> list:
    """Return the eigenvalues found as {re, im} (a NaN of a batch row, no root, is left out)."""
    ev = np.asarray(ev)
    return [{'re': r, 'im': i} for r, i in zip(ev.real.tolist(), ev.imag.tolist()) if r == r]


def _ev_records(values, ev) -> list:
    """Return a sweep's records {value, eigenvalues}, built from lists (10,000 in ~50 ms)."""
    ev = np.asarray(ev)
    return [{'value': v, 'eigenvalues': [{'re': r, 'im': i} for r, i in zip(rr, ii) if r == r]}
            for v, rr, ii in zip(np.asarray(values, dtype=float).tolist(), ev.real.tolist(),
                                 ev.imag.tolist())]


def _fmt_ev(d: dict) -> str:
    per = f'{d["period_s"]:8.4f}' if d['period_s'] else f'{"-":>8}'
    zeta = f'{d["zeta"]:+8.4f}' if d['zeta'] is not None else f'{"-":>8}'
    return (f'{d["re"]:+12.4f} {d["im"]:+12.4f}i  {d["freq_hz"]:8.4f} {per} {zeta}')


# --------------------------------------------------------------------------------------------

def root_check_text(check: dict, delay: float) -> str:
    """Say how the listed roots of a delay equation were checked, and how far that holds."""
    n = check['roots_checked']
    lines = [f'the {n} rightmost roots of the characteristic equation (infinitely many: the '
             f'delay {delay:.4g} s), each settled on the exact equation (M(s) singular to '
             f"{check['residual']:.1e})"]
    if check['agreed'] == n:
        lines.append(f"{check['nodes']} and {check['nodes_fine']} Chebyshev nodes give the same "
                     f"{n} to {check['agree']:.1e}")
    else:
        lines.append(f"{check['nodes']} and {check['nodes_fine']} Chebyshev nodes agree on the "
                     f"first {check['agreed']} of them only")
    if check['none_missed']:
        lines.append(f"{check['count_note']}: none missed there")
    elif check['complete_to']:
        lines.append(f"{check['count_note']}: the list is complete down to its "
                     f"{check['complete_to']}th root; past it, roots may be missed")
    else:
        lines.append(f"no count of the roots could check the list ({check['count_note']}): "
                     'roots may be missed')
    return ';\n'.join(lines)


def cmd_eig(a, p, d):
    if d.delay > 0:
        return analyze_delay.eig(a, p, d)
    rows = st.eig_table(p, d)
    if a.plot:
        from shimmy_ros.views.figures import plot_eig
        plot_eig(rows, a.plot, f'k={p.k:g} N/m, v={p.v:g} m/s, sigma={p.sigma:g} m, '
                               f'lambda={d.lam:g} N m s/rad')
    check = string_check.convergence(p, d.linear_gain) \
        if p.tyre_model in parameters.STRING_TYRES else None
    if a.json:
        return {'eigenvalues': rows, **({'convergence': check} if check else {})}
    loop = f'closed loop, lambda = {d.lam:g} N m s/rad' if d.lam else 'open loop'
    patch = (f', a={p.tyre_contact_half_length:g} m' if check else '')
    print(f'eigenvalues ({loop}; {p.tyre_model} tyre; k={p.k:g} N/m, v={p.v:g} m/s, '
          f'sigma={p.sigma:g} m{patch}), by real part:')
    print(f'{"re [1/s]":>12} {"im [rad/s]":>13}  {"f [Hz]":>8} {"T [s]":>8} {"zeta":>8}')
    for row in rows:
        print(_fmt_ev(row))
    if check:
        print(root_check_text(check, 2 * p.tyre_contact_half_length / p.v))
    g = rows[0]['re']
    print('stable' if g < 0 else 'unstable' if g > 0 else 'marginally stable')


def cmd_sweep(a, p, d):
    acting(a.param, p)
    values = parse_range(a.range, a.param)
    check_values(a.param, values)
    ev = st.batch_eigenvalues(p, d, a.param, values)
    cross = st.crossings(p, d, a.param, values[0], values[-1]) if len(values) > 1 else []
    if a.plot:
        from shimmy_ros.views.figures import plot_sweep
        plot_sweep(a.param, values, ev, cross, a.plot)
    if a.json:
        return {'parameter': a.param, 'records': _ev_records(values, ev),
                'crossings': [c.__dict__ for c in cross]}
    print(f'{a.param} [{unit(a.param)}]   least-damped eigenvalue [1/s]   stable')
    step = max(1, len(values) // 40)
    for v, e in list(zip(values, ev))[::step]:
        print(f'{v:12.6g}   {e[0].real:+10.4f} {e[0].imag:+10.4f}i   '
              f'{"yes" if e[0].real < 0 else "no"}')
    if step > 1:
        print(f'({len(values)} values; every {step}th shown; --json for all)')
    _print_crossings(a.param, cross)


def _print_crossings(param, cross):
    if not cross:
        print(f'no crossing of the imaginary axis: the stability does not change with {param} '
              'in this range')
    for c in cross:
        print(f'crossing at {param} = {c.value:.9g} {unit(param)}, omega = {c.omega:.6g} rad/s '
              f'({c.direction})')


def cmd_critical(a, p, d):
    acting(a.param, p)
    lo, hi = st.search_range(a.param)
    lo = a.min if a.min is not None else lo
    hi = a.max if a.max is not None else hi
    if not lo < hi:
        raise UsageError(f'empty range: --min {lo:g} must be below --max {hi:g}')
    check_values(a.param, [lo, hi])
    if a.param == 'loop_delay':
        if d.delay > 0:
            raise UsageError('critical loop_delay searches the delay itself: --loop-delay is '
                             'not taken here')
        return analyze_delay.critical(a, p, d, lo, hi)
    if d.delay > 0:
        return analyze_delay.critical_in(a, p, d, lo, hi)
    cross = st.crossings(p, d, a.param, lo, hi)
    if a.plot:
        from shimmy_ros.views.figures import plot_critical
        grid = st.search_grid(lo, hi, 2001)
        plot_critical(a.param, grid, st.growth_rate(p, d, a.param, grid), cross, a.plot)
    if a.json:
        return {'parameter': a.param, 'range': [lo, hi],
                'crossings': [c.__dict__ for c in cross]}
    print(f'searching {a.param} in [{lo:g}, {hi:g}] {unit(a.param)}')
    _print_crossings(a.param, cross)


def cmd_margin(a, p, d):
    g = gain_margin(p)
    m = g.margin
    if a.plot and m is not None:
        from shimmy_ros.views.figures import plot_nyquist
        plot_nyquist(p, m, a.plot)
    elif a.plot:
        raise UsageError('margin --plot: the Nyquist figure marks the critical gain, and '
                         'there is none (gain margin infinite)')
    delay_lines, delay = analyze_delay.margin_part(p, d)
    if a.json:
        poles = _ev_list(m.closed_loop_poles) if m is not None else None
        return {**g.as_dict(), 'closed_loop_poles': poles, 'delay_margin': delay}
    print('open loop T -> delta_dot (torque on the fork [N m] to fork rate [rad/s])')
    if m is not None:
        print(f'Nyquist crosses the negative real axis at {m.real_axis_crossing:.6g} '
              f'(omega = {m.omega_crossover:.6f} rad/s)')
        print(f'critical gain lambda = 1/|a| = {m.lambda_critical:.6f} N m s/rad '
              '(the loop T = -lambda delta_dot is on the stability limit)')
        print('closed-loop poles at that gain:')
        for z in _ev_list(m.closed_loop_poles):
            print(f'  {z["re"]:+12.4f} {z["im"]:+12.4f}i')
    for line in g.text() + delay_lines:
        print(line)


def cmd_chart(a, p, d):
    given = [(n, getattr(a, f'{n}_range')) for n in AXES
             if getattr(a, f'{n}_range')]
    if len(given) != 2:
        raise UsageError('chart needs exactly two axes of k, v, sigma, lambda, each as '
                         'START:STOP:STEP (e.g. --k 10000:150000:2000 --v 1:50:1)')
    (xn, xr), (yn, yr) = given
    xv, yv = parse_range(xr, xn), parse_range(yr, yn)
    if 'loop_delay' in (xn, yn):
        if {xn, yn} != {'lambda', 'loop_delay'}:
            raise UsageError('chart with loop_delay: its other axis is lambda (--lambda '
                             'START:STOP:STEP --loop-delay START:STOP:STEP)')
        lams, taus = (xv, yv) if xn == 'lambda' else (yv, xv)
        check_values('lambda', lams)
        check_values('loop_delay', taus)
        return analyze_delay.chart(a, p, d, lams, taus)
    if len(xv) < 2 or len(yv) < 2:
        raise UsageError('chart needs at least two values in each range')
    if len(xv) * len(yv) > 1_000_000:
        raise UsageError(f'{len(xv) * len(yv)} grid points is too many (at most 1,000,000)')
    check_values(xn, xv)
    check_values(yn, yv)
    if d.delay > 0:
        return analyze_delay.chart_in(a, p, d, xn, xv, yn, yv)
    g = np.vstack(by_rows(a, functools.partial(st.chart, p, d, xn, xv, yn), yv))
    bx = np.linspace(xv[0], xv[-1], min(len(xv), 60))
    by = np.linspace(yv[0], yv[-1], min(len(yv), 60))
    boundary = st.chart_boundary(p, d, xn, bx, yn, by)
    if a.plot:
        from shimmy_ros.views.figures import plot_chart
        plot_chart(xn, xv, yn, yv, g, boundary, a.plot)
    if a.json:
        return {'x': {'name': xn, 'values': xv.tolist()}, 'y': {'name': yn, 'values': yv.tolist()},
                'growth': g.tolist(), 'boundary': [{'x': x, 'y': y} for x, y in boundary]}
    frac = float(np.mean(g < 0))
    print(f'stability chart over {xn} x {yn}: {g.shape[1]} x {g.shape[0]} points, '
          f'{100 * frac:.1f}% stable; growth rate of the least-damped mode from '
          f'{g.min():+.4f} to {g.max():+.4f} 1/s; {len(boundary)} exact boundary points')


def cmd_response(a, p, d):
    if not (0 < a.duration <= 3600):
        raise UsageError(f'--duration must be in (0, 3600] s, got {a.duration:g}')
    if not (1e-5 <= a.dt <= 0.1):
        raise UsageError(f'--dt must be in [1e-5, 0.1] s, got {a.dt:g}')
    for name in ('delta0', 'y0', 'loop_seed'):
        reason = table.validate(name, getattr(a, name), 'plant')
        if reason:
            raise UsageError(reason)
    if a.loop_seed != LOOP_SEED and not (d.jitter or d.loss):
        raise UsageError('--loop-seed draws the faults: it needs --loop-delay-jitter or '
                         '--answer-loss')
    problem = animation_problem(a, a.duration)
    if problem:
        raise UsageError(problem if not a.animate else f'--animate: {problem}')
    r = nl_response.response(p, d, a.duration, a.dt, a.delta0, a.y0, a.loop_seed)
    if a.plot:
        from shimmy_ros.views.figures import plot_response
        plot_response(r.t, r.x, p, d.lam, a.plot)
    if a.animate:
        from shimmy_ros.views.animation import Motion
        try:
            said = animate(a, Motion.of_states(r.t, r.x, p), f'lambda = {d.lam:g}')
        except (ValueError, OSError) as exc:
            raise UsageError(f'--animate: {exc}') from None
        print(said, file=sys.stderr)
    if a.json:
        return r.as_dict()
    print_response(a, p, d, r)


def cmd_tune(a, p, d):
    if a.plot:
        raise UsageError('tune draws nothing (margin --plot draws the Nyquist plot)')
    if a.max_delay_margin or a.for_delay is not None:
        return analyze_delay.tune(a, p, d)
    if a.factor is not None:
        if not 0 < a.factor < math.inf:
            raise UsageError(f'--factor must be a finite number > 0, got {a.factor:g}')
        lam = st.tune_factor(p, a.factor)
        how = f'{a.factor:g} x the critical gain'
    else:
        if not 0 < a.zeta < 1:
            raise UsageError(f'--zeta must be in (0, 1), got {a.zeta:g}')
        lam = st.tune_zeta(p, a.zeta)
        how = f'damping ratio {a.zeta:g} of the shimmy mode'
    mode = complex(shimmy_eigenvalue(p, lam))
    zeta = -mode.real / abs(mode)
    if a.json:
        return {'lambda': lam, 'shimmy_mode': {'re': mode.real, 'im': mode.imag, 'zeta': zeta}}
    print(f'lambda = {lam:.6g} N m s/rad ({how})')
    print(f'shimmy mode: {mode.real:+.4f} {mode.imag:+.4f}i 1/s, zeta = {zeta:.4f}')
    print(f'set it live: shimmy param set /controller lambda {lam:.6g}')


#: the commands whose solvers have no memory of the road: not for the string tyre yet
MEMORYLESS = ('orbits', 'basin', 'folds', 'regions')


#: the commands whose solvers take no loop delay (their runs or roots would be the undelayed)
UNDELAYED = ('sweep', 'orbits', 'folds', 'regions')


def tyre_taken(cmd: str, p, d=None) -> None:
    """Refuse the string tyre, or a loop delay, where the solver cannot carry the memory."""
    if d is not None and cmd in UNDELAYED and np.any(np.asarray(d.delay) > 0):
        raise UsageError(f'{cmd} does not take a loop delay: its solver has no buffer of '
                         'torques (margin, critical loop_delay, chart --loop-delay, eig '
                         '--loop-delay, basin and study do)')
    if cmd in MEMORYLESS and p.tyre_model == 'brush':
        raise UsageError(f'{cmd} does not take the brush tyre yet: its orbits need the '
                         "patch's memory of the road in the shooting solver (not built; "
                         'simulate it: analyze response, study, the rig)')
    if cmd in MEMORYLESS and p.tyre_model in parameters.STRING_TYRES:
        raise UsageError(f'{cmd} does not take the {p.tyre_model} tyre yet: its orbits would '
                         "need the patch's memory of the road in the solver, and a linear "
                         'string has no limit cycle of its own (--tyre-model magic_formula)')


COMMANDS = {'eig': cmd_eig, 'sweep': cmd_sweep, 'critical': cmd_critical,
            'margin': cmd_margin, 'chart': cmd_chart, 'response': cmd_response,
            'tune': cmd_tune, 'compare-tyres': tyres.cmd_compare_tyres, **nonlinear.COMMANDS,
            **analyze_folds.COMMANDS, **analyze_tyre.COMMANDS}


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    try:
        a = _parser().parse_args(argv)
        p, d = model_and_damper(a)
        tyre_taken(a.cmd, p, d)
        taken.refuse_ignored(a.cmd, a, p, d)
        check_output(a.plot)
        out = COMMANDS[a.cmd](a, p, d)
    except UsageError as exc:
        print(f'shimmy analyze: error: {exc}', file=sys.stderr)
        return 2
    except ValueError as exc:
        print(f'shimmy analyze: {exc}', file=sys.stderr)
        return 1
    if a.json and out is not None:
        print(json_text(out))
    if a.plot and not a.json:
        print(f'figure written to {a.plot}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
