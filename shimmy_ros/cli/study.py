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

r"""
``shimmy study``: thousands of nonlinear runs of the rig's closed loop, one table.

    shimmy study --grid v=1:50:1 --grid k=10000:150000:2000 \\
        --set tyre_model=magic_formula lambda=300 torque_limit=50 --delta0 0.035
    shimmy study --vary k=normal:60000:5% C=normal:40000:5% sigma=normal:0.2:5% \\
        --samples 100000 --seed 1 --out tolerances.parquet --plot tolerances.png
    shimmy study STUDY.yaml [more options] [--resume] [--workers N | --scheduler ADDR]

The study is defined by :mod:`shimmy_ros.study.spec`, each batch run by
:mod:`shimmy_ros.study.runner` on an engine of :mod:`shimmy_ros.study.engines`, saved by
:mod:`shimmy_ros.study.store` and summarised by :mod:`shimmy_ros.study.summary`.
"""
from __future__ import annotations

from pathlib import Path
import sys
import time

from shimmy_ros.cli.options import (add_animation_options, add_engine_options, animate,
                                    animation_problem, check_output, Parser, UsageError)
from shimmy_ros.model.parameters import STEP
from shimmy_ros.study import spec as studyspec
from shimmy_ros.study.driver import finished, Interrupted, run_study
from shimmy_ros.study.engines import make_engine
from shimmy_ros.study.spec import StudyError
from shimmy_ros.study.store import sidecar, stored_study
from shimmy_ros.study.summary import summary, summary_lines
from shimmy_ros.wire import strict_json


def _parser() -> Parser:
    p = Parser(prog='shimmy study', description='Many nonlinear runs of the closed loop: '
               'grids, random samples, fixed values; one table and a summary')
    p.add_argument('file', nargs='?', help='a YAML study (keys: grid, vary, samples, seed, '
                   'set, duration, dt, batch_size); the options below add to it')
    p.add_argument('--grid', nargs='+', action='extend', default=[], metavar='NAME=RANGE',
                   help='a grid axis: START:STOP:STEP or a,b,c')
    p.add_argument('--vary', nargs='+', action='extend', default=[], metavar='NAME=DIST',
                   help='a random parameter: normal:MEAN:SD (SD may be 5%%) or '
                        'uniform:LOW:HIGH')
    p.add_argument('--samples', type=int, help='random samples per grid point (default 1000 '
                   'with --vary)')
    p.add_argument('--seed', type=int, help='of the random samples (default 0)')
    p.add_argument('--set', nargs='+', action='extend', default=[], metavar='NAME=VALUE',
                   help="a fixed plant or controller parameter (the table's default otherwise)")
    p.add_argument('--delta0', type=float, help='the kick: initial fork angle [rad] (plant '
                   'default 0.01)')
    p.add_argument('--delta-dot0', type=float, help='the kick: initial fork rate [rad/s]')
    p.add_argument('--duration', type=float, help='of each run [s] (default 5)')
    p.add_argument('--dt', type=float, help=f"step [s] (default the plant's, {STEP:g})")
    p.add_argument('--batch-size', type=int, help='runs simulated together (default 2000)')
    p.add_argument('--out', help='the table: .parquet or .csv (default '
                   'studies/study_DATE_TIME.parquet)')
    p.add_argument('--resume', action='store_true', help='finish the unfinished study of '
                   '--out (the same options), without redoing its finished batches')
    p.add_argument('--overwrite', action='store_true', help='replace the table --out if it '
                   'exists (a finished study is never replaced otherwise)')
    add_engine_options(p)
    p.add_argument('--processes', type=int, metavar='N', help='worker processes of the local '
                   'engine (default every core; 1: in this process)')
    p.add_argument('--plot', metavar='PNG', help='a map (2-D grid), a curve (1-D grid) or '
                   'histograms and the most sensitive pair (random study)')
    p.add_argument('--json', action='store_true', help='the summary as JSON')
    p.add_argument('--no-progress', action='store_true', help='no progress bar')
    p.add_argument('--run', type=int, metavar='N', help='with --animate: simulate run N of the '
                   'study alone (the table\'s "run") and animate it, instead of the study')
    add_animation_options(p)
    return p


def _pairs(items: list, option: str) -> list:
    return [studyspec.parse_assignment(t, option) for t in items]


def read_study_file(path: str) -> dict:
    """
    Return a YAML study file's mapping, its scalars as text; or say why it is none.

    Refused: a file that is not YAML, is empty (no study in it: not one default run), is
    not a mapping, or gives a key twice (YAML would keep one of the two without a word).
    """
    import yaml

    class Loader(yaml.BaseLoader):   # (all scalars as text: YAML 1.1 reads 4:24:4 as 15844)
        def construct_mapping(self, node, deep=False):
            seen: set = set()
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=deep)
                if key in seen:
                    line = key_node.start_mark.line + 1
                    raise StudyError(f'{path} line {line}: {key!r} is given twice')
                seen.add(key)
            return super().construct_mapping(node, deep=deep)
    try:
        text = Path(path).read_text()
        d = yaml.load(text, Loader=Loader)
    except OSError as exc:
        raise StudyError(f'{path}: {exc.strerror or exc}') from None
    except yaml.YAMLError as exc:
        raise StudyError(f'{path}: not YAML ({str(exc).splitlines()[0]})') from None
    if d is None or d == '':
        raise StudyError(f'{path}: empty: no study in it (grid:, vary:, set:, ...)')
    if not isinstance(d, dict):
        raise StudyError(f'{path}: expected a mapping (grid:, vary:, set:, ...)')
    return d


def _study_dict(a) -> dict:
    """Return the study file's mapping, with the command line's additions over it."""
    d = read_study_file(a.file) if a.file else {}
    for key, items, option in (('grid', a.grid, '--grid'), ('vary', a.vary, '--vary'),
                               ('set', a.set, '--set')):
        if items:
            d[key] = {**(d.get(key) or {}), **dict(_pairs(items, option))}
    for name, value in (('delta0', a.delta0), ('delta_dot0', a.delta_dot0)):
        if value is not None:
            d['set'] = {**(d.get('set') or {}), name: value}
    for key in ('samples', 'seed', 'duration', 'dt', 'batch_size'):
        if getattr(a, key) is not None:
            d[key] = getattr(a, key)
    return d


def _resumed(a) -> dict | None:
    """--resume --out T with no study given: T's own study (its parts' or its metadata)."""
    given = a.file or a.grid or a.vary or a.set or any(
        getattr(a, k) is not None for k in ('samples', 'seed', 'duration', 'dt', 'batch_size',
                                            'delta0', 'delta_dot0'))
    if not a.resume or given:
        return None
    stored = stored_study(Path(a.out))
    if stored is None:
        raise StudyError(f'--resume: no study at {a.out} (neither its unfinished parts nor a '
                         'finished table with its metadata)')
    return stored


def _default_out() -> Path:
    try:
        import pyarrow  # noqa: F401
        ext = '.parquet'
    except ImportError:
        ext = '.csv'
    return Path('studies') / (time.strftime('study_%Y%m%d_%H%M%S') + ext)


def _describe(spec, engine, finished_table: bool = False) -> str:
    shape = ' x '.join(f'{n} {len(v)}' for n, v in spec.grid)
    parts = [f'grid {shape}'] if spec.grid else []
    if spec.vary:
        parts.append(f'{spec.samples} samples of ' +
                     ', '.join(f'{n}={d.text()}' for n, d in spec.vary) + f' (seed {spec.seed})')
    fixed = spec.fixed_text()
    return (f'study: {spec.size} runs ({"; ".join(parts) or "one run"}), {spec.duration:g} s '
            f'each at {spec.dt * 1e3:g} ms' + (f', {fixed}' if fixed else '') +
            ('; a finished table: nothing to run' if finished_table else
             f'; {engine.name} engine, {engine.workers} worker(s)'))


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    try:
        a = _parser().parse_args(argv)
        if a.resume and not a.out:
            raise StudyError('--resume needs --out: the table whose study to finish')
        given = _resumed(a) or _study_dict(a)
        spec = studyspec.from_dict(given)
        if given.get('seed') is not None and _resumed(a) is None:
            studyspec.check_seed_used(spec)   # --seed 5 on a grid was taken and changed nothing
        out = Path(a.out) if a.out else _default_out()
        if a.animate or a.run is not None:
            return _animate_run(a, spec)
        if animation_problem(a):   # --fps and the rest without --animate
            raise UsageError(animation_problem(a))
        check_outputs(a, out)
        engine = make_engine(a.workers, a.scheduler, a.processes)
    except (UsageError, StudyError, ValueError, OSError) as exc:
        print(f'shimmy study: {exc}', file=sys.stderr)
        return 2
    try:
        return _run(a, spec, out, engine)
    finally:
        engine.close()


def _animate_run(a, spec) -> int:
    """--run N --animate FILE: one run of the study, simulated alone and animated."""
    from shimmy_ros.study.runner import one_run
    from shimmy_ros.views.animation import Motion
    if a.run is None or not a.animate:
        raise UsageError('--run N and --animate FILE.gif go together: they animate run N')
    problem = animation_problem(a, spec.duration)
    if problem:
        raise UsageError(f'--animate: {problem}')
    t, x, p, damper = one_run(spec, a.run)
    print(animate(a, Motion.of_states(t, x, p), f'run {a.run}: lambda = {damper.lam:g}, '
                  f'torque_limit = {damper.torque_limit:g}'))
    return 0


def check_outputs(a, out: Path) -> None:
    """Refuse, before any run, a table that exists (without --overwrite) or a figure path."""
    if out.exists() and not (a.overwrite or a.resume):
        raise StudyError(f'{out} exists (a finished study): --overwrite to replace it, or '
                         'another --out')
    check_output(a.plot)
    if out.parent.exists():
        check_output(out, '--out')


def _run(a, spec, out: Path, engine) -> int:
    print(_describe(spec, engine, a.resume and finished(out)),
          file=sys.stderr if a.json else sys.stdout, flush=True)
    try:
        outcome = run_study(spec, out, engine, a.resume, False if a.no_progress else None,
                            say=lambda note: print(f'shimmy study: {note}', file=sys.stderr))
    except StudyError as exc:
        print(f'shimmy study: {exc}', file=sys.stderr)
        return 2
    except Interrupted as exc:
        print(f'shimmy study: {exc}', file=sys.stderr)
        return exc.code
    s = summary(spec, outcome.columns)
    if a.plot:
        from shimmy_ros.views.study_figures import plot_study
        fixed = spec.fixed_text()
        plot_study(spec.grid, spec.swept, bool(spec.vary), outcome.columns, s, a.plot,
                   f'{spec.size} runs of {spec.duration:g} s' + (f'; {fixed}' if fixed else ''))
    if a.json:
        print(strict_json.dumps({'study': spec.to_dict(), 'table': str(out),
                                 'engine': engine.name if outcome.batches_run else None,
                                 'workers': engine.workers if outcome.batches_run else 0,
                                 'seconds': outcome.seconds, 'notes': outcome.notes,
                                 'summary': s}, indent=1))
        return 0
    print('\n'.join(summary_lines(spec, s)))
    metadata = f', its metadata in {sidecar(out)}' if out.suffix == '.csv' else ''
    print(f'table: {out} ({spec.size} rows; {outcome.batches_run} of {spec.batches} batches '
          f'of {spec.batch_size} run now, {outcome.seconds:.1f} s{metadata})')
    if a.plot:
        print(f'figure written to {a.plot}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
