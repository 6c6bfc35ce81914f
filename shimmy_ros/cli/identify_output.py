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
What ``shimmy identify`` says of a fit: each segment's JSON (:func:`segment_dict`) and text.

Estimates with their intervals, the tyre model the data prefer, the residuals' whiteness, the
derived figures (eigenvalue, critical gain) and the damping the rig needs; a number that is
not finite is said as none, never as NaN in the JSON.
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np
from shimmy_ros.identification.fit import bic
from shimmy_ros.identification.residuals import Whiteness
from shimmy_ros.model.parameters import NUMERIC

#: the seed's choice in section 10: lambda = 5 x the critical gain (573.9 N m s/rad)
TUNE_FACTOR = 5.0
#: a BIC lower by this much is a clear preference (Kass and Raftery: "strong" from 6)
BIC_CLEARLY = 10.0
#: --tyre-model auto compares the tyre models on this many seconds of the stretch [s]
COMPARE_S = 5.0


#: why the tyre fitted is that one, as the header says it
TYRE_FROM = {'recording': " (the recording's: the plant ran it here)",
             'default': ' (the default: the recording does not say which tyre the plant ran)'}


def _finite(x):
    """Return the same structure with NaN and infinities as None (JSON has no NaN)."""
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    return x


def segment_dict(parts, fit, source, others, recorded_model: Optional[str] = None) -> dict:
    """
    Say one stretch's fit as JSON: estimates, what was fixed, residuals, what follows.

    Damper advice (lambda_critical and the tuned gain) is left out, with the reason, where
    the recording names another tyre than the fit's: it would be advice from a wrong model.
    """
    d = {'t_start': parts[0][0], 't_end': parts[-1][1], 'parts': [list(q) for q in parts],
         'tyre_model': fit.tyre_model, 'torque_from': source.get('torque', ''),
         'estimates': {n: {'value': e.value, 'stderr': e.stderr, 'ci95': list(e.ci95)}
                       for n, e in fit.estimates.items()},
         'fixed': {n: v for n, v in fit.fixed.items() if n in NUMERIC and n in source},
         'fixed_from': {n: source[n] for n in fit.fixed if n in source and n != 'torque'},
         'correlation': {'names': fit.names,
                         'matrix': [[None if not math.isfinite(x) else float(x) for x in row]
                                    for row in np.atleast_2d(fit.correlation)]},
         'rms_residual': fit.rms_residual,
         'residuals': fit.whiteness.as_dict() if fit.whiteness else None,
         'integrator': 'plant' if fit.exact else 'rk4',
         'derived': dict(fit.derived), 'warnings': list(fit.warnings)}
    lc = fit.derived['lambda_critical']
    d['derived']['lambda_tuned'] = {'factor': TUNE_FACTOR, 'value': TUNE_FACTOR * lc['value'],
                                    'ci95': [TUNE_FACTOR * x for x in lc['ci95']]}
    if recorded_model and recorded_model != fit.tyre_model:
        why = (f'no damper advice: the recording says the plant ran the {recorded_model} tyre, '
               f'not the {fit.tyre_model} tyre fitted')
        for key in ('lambda_critical', 'lambda_tuned'):
            d['derived'][key] = None
        d['derived']['advice_withheld'] = why
        d['warnings'].append(why)
    if others:   # the quick fits on the liveliest COMPARE_S seconds
        d['tyre_models'] = {m: {'rms_residual': f.rms_residual, 'bic': bic(f)}
                            for m, f in others.items()}
        d['tyre_models_compared_on_s'] = COMPARE_S
    return _finite(d)


def _num(x, spec: str) -> str:
    """Format a figure; '-' for one that does not exist (None: NaN in the JSON)."""
    return '-' if x is None else format(x, spec)


def _nan(x):
    """Return the same structure with None (NaN in the JSON) back as NaN (prints 'nan')."""
    if isinstance(x, dict):
        return {k: _nan(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_nan(v) for v in x]
    return math.nan if x is None else x


def text(d: dict) -> str:
    """Say a segment's fit in words (a figure that does not exist prints as '-' or nan)."""
    estimates, d = d['estimates'], _nan(d)
    d['estimates'] = estimates
    parts = ', '.join(f'{a:.3f}-{b:.3f}' for a, b in d['parts'])
    shared = f' (segments {parts} s fitted together)' if len(d['parts']) > 1 else ''
    lines = [f'{d["t_start"]:.3f}-{d["t_end"]:.3f} s{shared}, {d["tyre_model"]} tyre'
             f'{TYRE_FROM.get(d.get("tyre_model_from"), "")}, torque from {d["torque_from"]}:']
    for n, e in d['estimates'].items():
        rse = e['stderr'] / e['value'] if e['value'] and e['stderr'] is not None else None
        lines.append(f'  {n:<6} = {_num(e["value"], ".6g")} +/- {_num(e["stderr"], ".3g")} '
                     f'({_num(rse and 100 * rse, ".2f")}%), 95% [{_num(e["ci95"][0], ".6g")}, '
                     f'{_num(e["ci95"][1], ".6g")}]')
    fixed = ', '.join(f'{n}={v:g} ({d["fixed_from"].get(n, "")})' for n, v in d['fixed'].items())
    lines.append(f'  fixed: {fixed}')
    c = d['correlation']
    if len(c['names']) > 1:
        lines.append('  correlation: ' + '; '.join(
            f'{a}-{b} {c["matrix"][i][j]:+.3f}' for i, a in enumerate(c['names'])
            for j, b in enumerate(c['names']) if j > i and not math.isnan(c['matrix'][i][j])))
    r = d['rms_residual']
    lines.append(f'  rms residual: delta {r["delta"]:.3g} rad, y {r["y"]:.3g} m')
    if d.get('residuals'):
        r = d['residuals']
        lines.append('  residuals: ' + Whiteness(
            r['ljung_box_p'], r['lags'], r['white'], r['interval'], r['bandwidth'],
            r['widening'], r['below_noise_floor']).text()
            + ('; the model stepped as the plant steps' if d.get('integrator') == 'plant'
               else ''))
    for m, f in d.get('tyre_models', {}).items():
        lines.append(f'    {m:<12} rms delta {f["rms_residual"]["delta"]:.3g} rad, y '
                     f'{f["rms_residual"]["y"]:.3g} m')
    osc = [e for e in d['derived']['eigenvalues'] if e['im'] > 0]
    if osc:
        s = max(osc, key=lambda e: e['re'])
        lines.append(f'  shimmy mode {s["re"]:+.4f} {s["im"]:+.4f}i 1/s '
                     f'({s["im"] / (2 * math.pi):.3f} Hz), 95% re [{s["re_ci95"][0]:+.4f}, '
                     f'{s["re_ci95"][1]:+.4f}], im [{s["im_ci95"][0]:.4f}, '
                     f'{s["im_ci95"][1]:.4f}]')
    for key, unit in (('lambda_critical', 'N m s/rad'), ('k_critical', 'N/m'),
                      ('sigma_critical', 'm')):
        c = d['derived'].get(key)
        if c is None or (isinstance(c, float) and math.isnan(c)):
            continue
        if math.isnan(c['value']):
            lines.append(f'  {key}: no crossing in the search range')
        elif math.isnan(c['ci95'][0]):
            lines.append(f'  {key} = {c["value"]:.5g} {unit}')
        else:
            lines.append(f'  {key} = {c["value"]:.5g} {unit}, 95% [{c["ci95"][0]:.5g}, '
                         f'{c["ci95"][1]:.5g}]')
    lt = d['derived']['lambda_tuned']
    if isinstance(lt, dict) and not math.isnan(lt['value']):
        interval = '' if math.isnan(lt['ci95'][0]) else \
            f', 95% [{lt["ci95"][0]:.5g}, {lt["ci95"][1]:.5g}]'
        lines.append(f'  damping for {lt["factor"]:g} x critical (shimmy analyze tune '
                     f'--factor {lt["factor"]:g}): lambda = {lt["value"]:.5g}{interval}')
    for w in d['warnings']:
        lines.append(f'  WARNING: {w}')
    return '\n'.join(lines)


def lag_text(lag: dict) -> str:
    """Say a stretch's loop delay from the data, as identify prints it."""
    over = ', '.join(f'{a:.3f}-{b:.3f}' for a, b in lag['over'])
    if lag['loop_delay'] is None:
        return f"loop_delay over {over} s: {lag['text']}"
    lo, hi = lag['interval']
    said = (f"loop_delay over {over} s = {1e3 * lag['loop_delay']:.3f} ms (95% {1e3 * lo:.3f} to "
            f"{1e3 * hi:.3f} ms): the applied torque's lag behind the fork rate, less the "
            "plant's step")
    return said + ('; clipped at 0 (an answer is never applied before its state)'
                   if lag['clipped'] else '')


def top_lag(segs: list) -> dict:
    """
    Return the JSON's top ``loop_delay``: the one stretch's, else None with the reason.

    Each stretch fitted carries its own (its ``loop_delay``): a delay read over stretches
    with different loop delays would be none of them.
    """
    if len(segs) == 1 and segs[0]['loop_delay'] is None:
        return {'loop_delay': None, 'loop_delay_reason': 'the stretch has no fork rate, or no '
                'torque applied, to read a lag from (or too few samples)'}
    if len(segs) == 1:
        return {'loop_delay': segs[0]['loop_delay']}
    return {'loop_delay': None, 'loop_delay_reason': f'{len(segs)} stretches fitted: each '
            "segment's loop_delay is read over it alone"}
