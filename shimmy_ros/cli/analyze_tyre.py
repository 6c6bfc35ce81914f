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
``shimmy analyze tyre``: a tyre's steady characteristic over the slip tan(alpha).

The steady side force, aligning moment, pneumatic trail and the share of the patch that
slides (:func:`shimmy_ros.model.steady_tyre.steady_curve`), each tyre's checked against
its closed form where it has one (:func:`~shimmy_ros.model.steady_tyre.check_curve`).
Only the tyre's own rows are taken; the others, and the rows its steady curve does not
contain (sigma of a relaxed tyre: how fast, not how much), are refused in one line.
"""
from __future__ import annotations

import argparse
import math

import numpy as np
from shimmy_ros.cli.options import check_values, help_text, parse_range, UsageError
from shimmy_ros.model import control, parameters
from shimmy_ros.model import steady_tyre as steady

DEFAULT_SLIP = '-0.3:0.3:0.01'
#: the largest |slip| taken: tan(alpha) of 84 degrees
MAX_SLIP = 10.0
#: the tyre's rows: what its steady curve can depend on
ROWS = tuple(n for n in parameters.NUMERIC if parameters.INFO[n].tyre_models is not None)


class _Given(argparse.Action):
    """Store the value and remember that it was given (only given rows are checked)."""

    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, self.dest, values)
        namespace.given = getattr(namespace, 'given', ()) + (self.dest,)


def add_commands(sub) -> None:
    """Add ``tyre``: its own options (the tyre's rows), the others at their defaults."""
    p = sub.add_parser('tyre', help="a tyre's steady side force, aligning moment and "
                       'sliding share over the slip tan(alpha)')
    for name in ROWS:
        default = getattr(parameters.DEFAULTS, name)
        p.add_argument(f'--{name.replace("_", "-")}', f'--{name}', dest=name, type=float,
                       default=default, action=_Given, metavar=name.upper(),
                       help=help_text(name, default))
    p.add_argument('--tyre-model', default=parameters.DEFAULTS.tyre_model,
                   choices=parameters.TYRE_MODELS)
    p.add_argument('--slip', default=DEFAULT_SLIP, metavar='START:STOP:STEP',
                   help=f'tan(alpha) [-] (default {DEFAULT_SLIP})')
    p.add_argument('--all-tyres', action='store_true',
                   help='with --plot: every tyre model on the same slip axis beside it')
    p.add_argument('--json', action='store_true', help='machine-readable output on stdout')
    p.add_argument('--plot', metavar='FILE.png', help='write a figure')
    others = {n: getattr(parameters.DEFAULTS, n) for n in parameters.NUMERIC if n not in ROWS}
    others.update({f: control.DEFAULT.value(n) for n, f in control.FIELD.items()})
    p.set_defaults(given=(), **others)


def _slips(a) -> np.ndarray:
    slip = parse_range(a.slip, '--slip')
    if not 1 <= len(slip) <= 5000:
        raise UsageError(f'--slip {a.slip}: {len(slip)} slips; 1 to 5000')
    if not np.all(np.isfinite(slip)) or np.max(np.abs(slip)) > MAX_SLIP:
        raise UsageError(f'--slip {a.slip}: tan(alpha) must be finite and within '
                         f'+-{MAX_SLIP:g} (84 degrees)')
    return slip


def _refuse_idle(a, p) -> None:
    for name in a.given:
        check_values(name, [getattr(a, name)])
        why = parameters.idle_under(name, p.tyre_model)
        if why:
            raise UsageError(f'--{name.replace("_", "-")}: {why}')
        if name == 'sigma' and p.tyre_model in parameters.RELAXED_TYRES:
            raise UsageError('--sigma: a relaxed tyre settles to the same force whatever its '
                             'relaxation length (sigma sets how fast, not how much)')
    if a.all_tyres and not a.plot:
        raise UsageError('--all-tyres draws the other tyres in the figure: give --plot')


def cmd_tyre(a, p, d):
    """Print (or return as JSON) the steady characteristic of ``p.tyre_model``."""
    _refuse_idle(a, p)
    slip = _slips(a)
    if p.tyre_model == 'nonholonomic':
        raise UsageError('the nonholonomic tyre has no side slip: its side force is a '
                         'constraint force, with no steady characteristic')
    curve = steady.steady_curve(p, slip)
    check = steady.check_curve(curve, p)
    if a.plot:
        from shimmy_ros.views.tyre_figures import plot_steady_curves
        curves = [curve]
        if a.all_tyres:
            curves += [steady.steady_curve(p.with_(tyre_model=m), slip)
                       for m in parameters.TYRE_MODELS
                       if m not in (p.tyre_model, 'nonholonomic')]
        plot_steady_curves(curves, a.plot, _title(p))
    if a.json:
        return _as_json(curve, check, p)
    _print_curve(curve, check, p)


def _title(p) -> str:
    return (f'C = {p.C:g} N/rad, a = {p.tyre_contact_half_length:g} m, '
            f'sigma = {p.sigma:g} m, peak force {p.tyre_peak_force:g} N')


def _nulls(values: np.ndarray, reason: str) -> tuple:
    out = [None if not math.isfinite(v) else float(v) for v in values]
    return out, (reason if any(v is None for v in out) else None)


def _as_json(curve, check, p) -> dict:
    share_why = 'a point contact: no patch' if p.tyre_model not in \
        parameters.STRING_TYRES else 'none'
    sliding, sliding_reason = _nulls(curve.sliding, share_why)
    trail, trail_reason = _nulls(curve.trail, 'no side force at this slip: no trail')
    out = {'tyre_model': p.tyre_model, 'slip': curve.slip.tolist(),
           'alpha_deg': np.degrees(np.arctan(curve.slip)).tolist(),
           'Y': curve.Y.tolist(), 'Mz': curve.Mz.tolist(), 'trail': trail,
           'trail_reason': trail_reason, 'sliding': sliding, 'sliding_reason': sliding_reason}
    if check.method:
        out['check'] = {'method': check.method, 'max_dY': check.dY, 'max_dMz': check.dMz,
                        'max_dsliding': check.dshare if math.isfinite(check.dshare) else None,
                        'scale': check.scale, 'tolerance': steady.TOLERANCE,
                        'passed': check.passed}
    else:
        out['check'] = None
        out['check_reason'] = _unchecked(p)
    return out


def _unchecked(p) -> str:
    return (f"the {p.tyre_model} tyre's steady force is its force law itself "
            '(a point contact, no aligning moment): no second method to check it by')


def _print_curve(curve, check, p) -> None:
    patch = p.tyre_model in parameters.STRING_TYRES
    print(f'steady characteristic of the {p.tyre_model} tyre ({_title(p)})')
    print(f'{"tan(alpha)":>10} {"alpha [deg]":>11} {"Y [N]":>11} {"M_z [N m]":>11} '
          f'{"trail [m]":>10}' + (f' {"sliding":>8}' if patch else ''))
    step = max(1, len(curve.slip) // 40)
    for i in range(0, len(curve.slip), step):
        trail = f'{round(curve.trail[i], 4) + 0.0:10.4f}' \
            if math.isfinite(curve.trail[i]) else f'{"-":>10}'
        row = (f'{curve.slip[i]:10.4f} {math.degrees(math.atan(curve.slip[i])):11.3f} '
               f'{round(curve.Y[i], 2) + 0.0:11.2f} {round(curve.Mz[i], 3) + 0.0:11.3f} {trail}')
        print(row + (f' {100 * curve.sliding[i]:7.1f}%' if patch else ''))
    if not check.method:
        print(f'not checked: {_unchecked(p)}')
        return
    what = (f'max |dY| {check.dY:.3g} N, max |dM_z| {check.dMz:.3g} N m '
            f'({check.dY / check.scale:.1e} of {check.scale:g} N, '
            f'{check.dMz / (check.scale * p.tyre_contact_half_length):.1e} of it times a)')
    if math.isfinite(check.dshare):
        what += f', sliding share to {check.dshare:.1e}'
    verdict = 'agrees' if check.passed else 'DISAGREES'
    print(f'{verdict} with {check.method} at these {len(curve.slip)} slip(s), within '
          f'{steady.TOLERANCE:g}: {what}')


COMMANDS = {'tyre': cmd_tyre}
