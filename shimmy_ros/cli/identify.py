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
``shimmy identify FILE.mcap``: the rig's parameters, with confidence, from a recording.

Reads the states (``joint_states``, or ``--topic`` with ``--joints``), the torque input
(the steer joint's effort; zero where the states carry none), and the parameters the
recording holds; fits :mod:`shimmy_ros.identification.fit` to each report segment (or to the
stretch asked for) and prints each estimate with its standard error, 95% interval and
correlations, and what follows from the identified model. Exit 0; 1 for a damaged file
(the intact part was used); 2 when nothing can be fitted (no file, no such joints, too few
samples), with one line saying why.
"""
from __future__ import annotations

import argparse
import sys
from typing import Optional

import numpy as np
from shimmy_ros import names
from shimmy_ros.cli.identify_output import (BIC_CLEARLY, COMPARE_S, lag_text, segment_dict,
                                            text, top_lag)
from shimmy_ros.cli.options import output_problem
from shimmy_ros.cli.report import no_states, say_problems
from shimmy_ros.identification import fit as fitting
from shimmy_ros.identification.models import IDENTIFIABLE
from shimmy_ros.identification.problem import Stretch
from shimmy_ros.linear import modes
from shimmy_ros.model.control import Damper
from shimmy_ros.model.parameters import DEFAULTS, NUMERIC, STRING_TYRES, TYRE_MODELS, unused_by
from shimmy_ros.recording.delay_report import delay_read, recorded_lag
from shimmy_ros.recording.report import segment_domain, segments
from shimmy_ros.recording.run import load_run
from shimmy_ros.recording.run_data import changes_until, params_at
from shimmy_ros.recording.salvage import UnusableFile
from shimmy_ros.wire import strict_json

#: the tyre models identify does not fit yet, and why (issue 43 step 6: a fit of the brush
#: tyre's a, C and friction limit converged to a wrong minimum in trials: no numbers, then)
UNFITTED = {'brush': 'identify --tyre-model brush is not built yet: its fit of a, C and the '
            'friction limit is not checked (it found a wrong minimum in trials)'}


def _parse_sets(items) -> dict:
    out = {}
    for item in items or []:
        name, sep, value = item.partition('=')
        if not sep or name not in NUMERIC:
            raise ValueError(f'--set {item}: expected NAME=VALUE with NAME one of '
                             f'{", ".join(NUMERIC)}')
        out[name] = float(value)
    return out


def _recorded_at(run, t: float) -> dict:
    """Return the plant parameters the recording says were in force at t (no defaults)."""
    values = params_at(run.initial, run.changes, changes_until(run.changes, t), defaults=False)
    return {k: v for (node, k), v in values.items() if node == names.PLANT}


def _stretches(run, a) -> list:
    """
    Group the stretches to fit: [([(t_start, t_end), ...], recorded plant parameters, lambda)].

    Each report segment (or the one asked for, cut to --from/--to); consecutive ones in which
    the recording's plant parameters did not change are fitted together (a change of lambda
    alone does not part them: the torque is an input).
    """
    segs = segments(run)
    if a.segment is not None:
        if not 1 <= a.segment <= len(segs):
            raise ValueError(f'--segment {a.segment}: the recording has {len(segs)} '
                             'segments (1 to {})'.format(len(segs)))
        segs = [segs[a.segment - 1]]
    out = []
    for s in segs:
        t0 = max(s.t_start, a.t_from) if a.t_from is not None else s.t_start
        t1 = min(s.t_end, a.t_to) if a.t_to is not None else s.t_end
        if t1 - t0 <= 0:
            continue
        recorded = _recorded_at(run, t0)
        if out and out[-1][1] == recorded:
            out[-1][0].append((t0, t1))
        else:
            out.append(([(t0, t1)], recorded, Damper.of(s.parameters).lam))
    return out


def torque_input(run, sel) -> tuple:
    """
    Return the torque input of the selected states [N m], and where it came from.

    The steer joint's effort (what the plant applied); else the last ``steer_torque`` that
    had arrived (the plant applies it in the next step); else zero.
    """
    effort = run.effort[sel] if len(run.effort) else np.full(int(sel.sum()), np.nan)
    if np.all(np.isfinite(effort)):
        return effort, 'effort'
    if run.torque_t is not None and len(run.torque_t):
        t = run.t[sel]
        i = np.searchsorted(run.torque_t, t, side='left') - 1   # arrived before this state
        held = np.where(i >= 0, run.torque_value[np.maximum(i, 0)], 0.0)
        held = np.where(np.isfinite(effort), effort, np.nan_to_num(held))
        return held, names.STEER_TORQUE.name
    return np.nan_to_num(effort, nan=0.0), 'zero'


#: the most seconds of a stretch fitted by default (--max-seconds): a long recording is fitted
#: on its stretches with the most motion, so the cost does not grow with its length
MAX_FIT_S = 20.0


#: a piece between gaps with fewer samples than this is not fitted
MIN_PIECE_SAMPLES = 50


def finite_samples(run) -> np.ndarray:
    """Say which states have a finite time, y and delta (the others are left out)."""
    return np.isfinite(run.t) & np.isfinite(run.y) & np.isfinite(run.delta)


def fitted_parts(run, parts, usable: np.ndarray, max_seconds: float) -> tuple:
    """
    Return ([(t0, t1)] to fit, notes) for the stretches ``parts``.

    Each is split at its gaps (a gap is not integrated across); pieces too short are left out;
    past ``max_seconds`` in all (0: no limit), the windows with the most motion of delta are
    kept, and a note says so.
    """
    pieces, total = [], 0.0
    for t0, t1 in parts:
        idx = np.nonzero((run.t >= t0) & (run.t <= t1) & usable)[0]
        for piece in modes.pieces(run.t[idx]):
            i = idx[piece]
            if len(i) >= MIN_PIECE_SAMPLES:
                pieces.append((float(run.t[i[0]]), float(run.t[i[-1]])))
                total += run.t[i[-1]] - run.t[i[0]]
    if not max_seconds or total <= max_seconds:
        return pieces, []
    windows = []
    for a, b in pieces:
        n = max(1, int(np.ceil((b - a) / max_seconds - 1e-9)))
        for k in range(n):
            lo, hi = a + k * (b - a) / n, a + (k + 1) * (b - a) / n
            sel = (run.t >= lo) & (run.t <= hi) & usable
            windows.append((float(np.var(run.delta[sel])) if sel.any() else 0.0, lo, hi))
    kept, used = [], 0.0
    for _, lo, hi in sorted(windows, reverse=True):   # whole windows, the liveliest first
        if used + (hi - lo) <= max_seconds * (1 + 1e-9):
            kept.append((lo, hi))
            used += hi - lo
    kept.sort()
    where = ', '.join(f'{lo:.1f}-{hi:.1f}' for lo, hi in kept)
    return kept, [f'fitted {used:.1f} s of {total:.1f} s (the stretch with the most motion: '
                  f'{where} s); --max-seconds or --from/--to fit more or another']


def identify_stretch(run, parts, estimated, recorded, sets, tyre_model, lam=0.0,
                     usable=None):
    """
    Fit ``estimated`` to the stretches ``parts`` [(t0, t1)] together (parameters shared).

    ``tyre_model`` 'auto': every tyre model is fitted quickly on the liveliest COMPARE_S
    seconds and one chosen (:func:`chosen_model`); that one is then fitted in full.
    Returns (the Fit reported, its tyre model, where each fixed value came from, the quick
    fits compared {model: Fit} (empty unless auto)).
    """
    usable = finite_samples(run) if usable is None else usable
    recs, sources = _records(run, parts, usable)
    fixed, source = _fixed_values(estimated, sets, recorded)
    source['torque'] = '+'.join(sorted(sources))
    fits = {}
    if tyre_model in UNFITTED:
        raise ValueError(UNFITTED[tyre_model])
    if tyre_model == 'auto':
        short = _records(run, fitted_parts(run, parts, usable, COMPARE_S)[0], usable)[0]
        for model in auto_models(recorded.get('tyre_model')):
            use = [n for n in estimated if n not in unused_by(model)]
            if use:
                fits[model] = fitting.fit(short, use, fixed, model, lam=lam,
                                          derive=False, quick=True)
        tyre_model = chosen_model(fits, recorded.get('tyre_model'))
    use = [n for n in estimated if n not in unused_by(tyre_model)]
    if not use:
        raise ValueError(f'the {tyre_model} tyre has no {", ".join(estimated)} to estimate '
                         '(--params, or --tyre-model)')
    start = [{n: e.value for n, e in fits[tyre_model].estimates.items()}] \
        if tyre_model in fits else None
    final = fitting.fit(recs, use, fixed, tyre_model, lam=lam, starts=start,
                        plant_dt=plant_step(recorded))
    if tyre_model in fits:
        final.warnings[:0] = fits[tyre_model].warnings
    return final, tyre_model, source, fits


def auto_models(recorded_tyre=None) -> tuple:
    """
    Return the tyre models ``--tyre-model auto`` compares.

    The memoryless ones, and the stretched string where the recording says it ran (its fits
    step the plant's integrator over the patch's memory: several times slower).
    """
    return tuple(m for m in TYRE_MODELS
                 if m not in STRING_TYRES or (m == recorded_tyre and m not in UNFITTED))


def _records(run, parts, usable) -> tuple:
    """([Stretch] of the parts [(t0, t1)], where their torque came from)."""
    recs, sources = [], set()
    for t0, t1 in parts:
        sel = (run.t >= t0) & (run.t <= t1) & usable
        torque, source = torque_input(run, sel)
        sources.add(source)
        recs.append(Stretch(t=run.t[sel], y=run.y[sel], delta=run.delta[sel],
                            torque=torque))
    return recs, sources


def _fixed_values(estimated, sets, recorded) -> tuple:
    """({name: value} of every parameter not estimated, {name: where it came from})."""
    defaults = DEFAULTS.as_dict()
    fixed, source = {}, {}
    for name in NUMERIC:
        if name in estimated:
            continue
        if name in sets:
            fixed[name], source[name] = sets[name], '--set'
        elif name in recorded:
            fixed[name], source[name] = float(recorded[name]), 'recording'
        else:
            fixed[name], source[name] = defaults[name], 'default'
    return fixed, source


def plant_step(recorded: dict) -> Optional[float]:
    """Return the plant's physics step [s] where the recording says its rate, else None."""
    rate = recorded.get('rate_hz')
    return 1.0 / float(rate) if rate else None


def chosen_model(fits: dict, recorded: Optional[str]) -> str:
    """
    Say which tyre model's fit to report: the recording's own where it says which, else the data's.

    The data's verdict is the lower information criterion (no side slip has two unknowns, C
    and sigma, fewer, so a relaxed fit must be clearly better to win). Where the recording
    names the tyre the plant ran and another fits better, a warning says so.
    """
    by_data = min(fits, key=lambda m: fitting.bic(fits[m]))
    if recorded not in fits:
        return by_data
    if by_data != recorded and \
            fitting.bic(fits[by_data]) < fitting.bic(fits[recorded]) - BIC_CLEARLY:
        fits[recorded].warnings.append(
            f'the {by_data} tyre fits these data better (BIC {fitting.bic(fits[by_data]):.6g} '
            f'against {fitting.bic(fits[recorded]):.6g}) than the {recorded} tyre the '
            'recording says the plant ran')
    return recorded


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='shimmy identify', description='Model parameters, with '
                                 'confidence, from a recording')
    ap.add_argument('file')
    ap.add_argument('--params', default='k,sigma,C', help='parameters to estimate '
                    f'(default k,sigma,C; any of {",".join(IDENTIFIABLE)})')
    ap.add_argument('--set', action='append', metavar='NAME=VALUE',
                    help="a parameter not estimated (over the recording's and the default)")
    ap.add_argument('--from', dest='t_from', type=float, help='start of the stretch [s]')
    ap.add_argument('--to', dest='t_to', type=float, help='end of the stretch [s]')
    ap.add_argument('--segment', type=int, help="one of the report's segments (1, 2, ...)")
    ap.add_argument('--max-seconds', type=float, default=MAX_FIT_S, metavar='S',
                    help=f'fit at most S seconds of each stretch, those with the most motion '
                         f'(default {MAX_FIT_S:g}; 0 = all of it)')
    ap.add_argument('--channel', type=int, metavar='ID',
                    help='the MCAP channel of the states, where several carry the topic')
    ap.add_argument('--run', type=int, default=1, metavar='N',
                    help='where the file holds several runs of the plant (another plant '
                         'recorded into it), the one to fit (default 1)')
    ap.add_argument('--topic', default=names.JOINT_STATES.name,
                    help=f'{names.JOINT_STATES.type} topic')
    ap.add_argument('--joints', default=','.join(names.JOINTS), metavar='LATERAL,STEER',
                    help=f'joint names of y and delta (default {",".join(names.JOINTS)})')
    ap.add_argument('--tyre-model', choices=TYRE_MODELS + ('auto',),
                    help='the tyre of the model fitted (default: the tyre the recording says '
                         f'the plant ran in each segment, else {DEFAULTS.tyre_model}); auto: '
                         "every tyre model fitted; the recording's own tyre is reported where it "
                         'says which (a warning where another fits better), else the data '
                         'choose (by BIC); magic_formula: the friction-limited tyre, for '
                         'tyre_peak_force from a run that reaches a limit cycle')
    ap.add_argument('--json', action='store_true')
    ap.add_argument('--plot', metavar='FILE.png')
    return ap


def _read(a) -> tuple:
    """(parameters to estimate, --set values, the run) as asked; ValueError if asked wrong."""
    estimated = [n.strip() for n in a.params.split(',') if n.strip()]
    bad = [n for n in estimated if n not in IDENTIFIABLE]
    if bad or not estimated:
        raise ValueError(f'--params {a.params}: not model parameters: '
                         f'{", ".join(bad) or "none given"} (any of '
                         f'{", ".join(IDENTIFIABLE)})')
    if a.tyre_model in UNFITTED:
        raise ValueError(UNFITTED[a.tyre_model])
    models = auto_models() if a.tyre_model == 'auto' else \
        (a.tyre_model,) if a.tyre_model else TYRE_MODELS   # (none: the recording's, any)
    idle = [n for n in estimated if all(n in unused_by(m) for m in models)]
    if idle:
        having = [m for m in TYRE_MODELS if not any(n in unused_by(m) for n in idle)]
        raise ValueError(f'--params {a.params}: the {" and ".join(models)} tyre has no '
                         f'{", ".join(idle)}' + (f' (the {having[0]} tyre has: --tyre-model '
                                                 f'{having[0]})' if having else ''))
    sets = _parse_sets(a.set)
    joints = tuple(j.strip() for j in a.joints.split(','))
    if len(joints) != 2:
        raise ValueError(f'--joints {a.joints}: expected LATERAL,STEER')
    return estimated, sets, load_run(a.file, topic=a.topic, joints=joints, channel=a.channel,
                                     run_number=a.run)


def stretch_lag(run, parts: list, recorded: dict) -> Optional[dict]:
    """
    Return the loop's delay read from the stretch ``parts`` [(t0, t1)] (None: not there).

    The lag of the torque the plant applied (the steer joint's effort) behind the fork rate
    it answers (:mod:`shimmy_ros.identification.loop_lag`) over those states alone, less the
    plant's one step; read as the report reads it
    (:func:`shimmy_ros.recording.delay_report.delay_read`: ``loop_delay`` None, with a
    ``reason``, where the lag explains the torque poorly).
    """
    lag = recorded_lag(run, parts)
    if lag is None:
        return None
    out = delay_read(lag, plant_step(recorded) or lag.dt)
    out['over'] = [[float(t0), float(t1)] for t0, t1 in parts]
    return out


def _domain_notes(run, parts: list, recorded: dict) -> list:
    """Say where the stretch fitted leaves the tyre model's domain (none: it stays)."""
    sel = np.zeros(len(run.t), dtype=bool)
    for t0, t1 in parts:
        sel |= (run.t >= t0) & (run.t <= t1)
    p = DEFAULTS.with_(v=float(recorded.get('v', DEFAULTS.v)))
    out = segment_domain(run, sel, p)
    if out is None:
        return []
    return [f"the recording leaves the model's domain here: {out.text()}; the fit there is "
            'of the model outside it']


def stretch_tyre(asked: Optional[str], recorded: dict) -> tuple:
    """
    Return (the tyre model to fit on a stretch, why that one) from --tyre-model and the recording.

    No --tyre-model: the tyre the recording says the plant ran there ('recording'), else the
    Table 1 default ('default: the recording does not say'); else what was asked
    ('--tyre-model', or 'auto').
    """
    if asked is not None:
        return asked, 'auto' if asked == 'auto' else '--tyre-model'
    said = recorded.get('tyre_model')
    if said in TYRE_MODELS:
        return str(said), 'recording'
    return DEFAULTS.tyre_model, 'default'


def not_estimated(estimated, tyre_model: str) -> list:
    """Say which of the parameters asked for the fitted tyre has not (none: [])."""
    idle = [n for n in estimated if n in unused_by(tyre_model)]
    if not idle:
        return []
    return [f'{", ".join(idle)} not estimated: the {tyre_model} tyre has no '
            f'{" and no ".join(idle)}']


def _fit_all(run, a, estimated, sets) -> tuple:
    """
    Fit every stretch: (its JSON dicts, the fits, why each that could not be fitted was not).

    The reasons are '<t0>-<t1> s: <why>'.
    """
    usable = finite_samples(run)
    dropped = int(len(run.t) - np.count_nonzero(usable))
    dicts, fits, failed = [], [], []
    for parts, recorded, lam in _stretches(run, a):
        where = f'{parts[0][0]:.3f}-{parts[-1][1]:.3f} s'
        fit_parts, notes = fitted_parts(run, parts, usable, a.max_seconds)
        if not fit_parts:
            failed.append(f'{where}: no stretch of {MIN_PIECE_SAMPLES} finite samples '
                          f'between gaps to fit' + (f' ({dropped} non-finite samples)'
                                                    if dropped else ''))
            continue
        tyre, tyre_from = stretch_tyre(a.tyre_model, recorded)
        try:
            fit, best, source, compared = identify_stretch(run, fit_parts, estimated, recorded,
                                                           sets, tyre, lam, usable)
        except ValueError as exc:
            failed.append(f'{where}: {exc}')
            continue
        if dropped:
            notes.append(f'{dropped} non-finite samples (NaN or inf) of the recording left out')
        notes += _domain_notes(run, fit_parts, recorded)
        notes += not_estimated(estimated, fit.tyre_model)
        fit.warnings = notes + fit.warnings
        d = segment_dict(fit_parts, fit, source, compared or None, recorded.get('tyre_model'))
        d['tyre_model_from'] = tyre_from
        d['loop_delay'] = stretch_lag(run, parts, recorded)
        dicts.append(d)
        fits.append(fit)
    return dicts, fits, failed


def main(argv=None) -> int:
    a = _parser().parse_args(sys.argv[1:] if argv is None else argv)
    problem = output_problem(a.plot, '--plot')
    if problem:
        print(f'shimmy identify: {problem}', file=sys.stderr)
        return 2
    try:
        estimated, sets, run = _read(a)
    except (UnusableFile, OSError, ValueError) as exc:
        print(f'shimmy identify: {a.file}: {exc}', file=sys.stderr)
        return 2
    damaged = say_problems('identify', a.file, run)
    joints = ', '.join(j.strip() for j in a.joints.split(','))
    if len(run.t) == 0:
        no_states('identify', a.file, run, 'fit', f'joints {joints} on {a.topic}')
        return 2
    if len(run.t) < 10:
        print(f'shimmy identify: {a.file}: {len(run.t)} states of joints {joints} on '
              f'{a.topic}: too few to fit', file=sys.stderr)
        return 2
    try:
        segs, fits, failed = _fit_all(run, a, estimated, sets)
    except ValueError as exc:
        print(f'shimmy identify: {a.file}: {exc}', file=sys.stderr)
        return 2
    if not segs:   # one line: the reason of the first
        why = f': {failed[0]}' + (f' (and {len(failed) - 1} more)' if len(failed) > 1 else '') \
            if failed else ''
        print(f'shimmy identify: {a.file}: no segment could be fitted{why}', file=sys.stderr)
        return 2
    for line in failed:
        print(f'shimmy identify: {a.file}: {line}', file=sys.stderr)
    out = {'file': str(a.file), 'tyre_model': a.tyre_model, 'segments': segs}
    if a.tyre_model in ('auto', None):   # the tyre fitted, where every segment's is the same
        fitted = {d['tyre_model'] for d in segs}
        out['tyre_model'] = fitted.pop() if len(fitted) == 1 else 'per segment'
    out.update(top_lag(segs))
    if a.json:
        print(strict_json.dumps(out, indent=2))
    else:
        print(f'{a.file}: {len(run.t)} states; estimating {", ".join(estimated)}')
        for d in segs:
            print(text(d))
            if d['loop_delay'] is not None:
                print(lag_text(d['loop_delay']))
    if a.plot:
        from shimmy_ros.views.figures import plot_identification
        plot_identification(fits, a.plot)
        if not a.json:
            print(f'plot written to {a.plot}')
    return 1 if damaged else 0


if __name__ == '__main__':
    sys.exit(main())
