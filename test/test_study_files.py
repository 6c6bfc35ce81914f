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
A study's files after a crash or an edit (issue 45): each bad file named with its cause.

Every number in a table belongs to the study it is labelled with, and nothing is counted
that was not computed.
"""
import json
import math
import shutil
import subprocess

import numpy as np
import pytest
from shimmy_ros.study import spec as studyspec
from shimmy_ros.study.driver import run_study
from shimmy_ros.study.engines import InProcessEngine
from shimmy_ros.study.runner import run_batch
from shimmy_ros.study.spec import StudyError
from shimmy_ros.study.store import PartStore, read_table
from shimmy_ros.study.summary import summary, summary_lines
from support import SHIMMY

#: 9 runs in 3 batches of 3 (a second each in this process)
GRID = ['--grid', 'k=40000,60000,80000', 'v=5,10,15', '--duration', '2', '--batch-size', '3']


def spec_at(lam: str = '200'):
    return studyspec.build(grid=[('k', '40000,60000,80000'), ('v', '5,10,15')],
                           fixed=[('lambda', lam)], duration=2.0, batch_size=3)


def study(*args, cwd):
    return subprocess.run(SHIMMY + ['study', *args, '--no-progress'], capture_output=True,
                          text=True, timeout=120, cwd=cwd)


def interrupted(out, spec, kept=(0, 1)):
    """Leave ``out``'s parts as an interrupted study leaves them: the batches ``kept``."""
    store = PartStore(out, spec, resume=False)
    for i in kept:
        store.save(i, run_batch(spec, i))
    return store.dir


def same(a: dict, b: dict) -> bool:
    return list(a) == list(b) and all(
        np.array_equal(a[k], b[k], equal_nan=np.asarray(a[k]).dtype.kind == 'f') for k in a)


@pytest.fixture(scope='module')
def whole(tmp_path_factory):
    """Make the uninterrupted study's table (CSV), once."""
    out = tmp_path_factory.mktemp('whole') / 't.csv'
    run_study(spec_at(), out, InProcessEngine(), progress=False)
    return out


def test_a_part_cut_short_is_named_and_run_again_not_counted(tmp_path, whole):
    """Cut to 100 bytes, it was counted as kept and every later --resume failed (BadZipFile)."""
    out = tmp_path / 't.csv'
    parts = interrupted(out, spec_at())
    part = parts / 'batch_000001.npz'
    part.write_bytes(part.read_bytes()[:100])
    outcome = run_study(spec_at(), out, InProcessEngine(), resume=True, progress=False)
    assert outcome.batches_run == 2   # the cut one and the one never run
    assert len(outcome.notes) == 1 and 'batch_000001.npz is damaged' in outcome.notes[0]
    assert same(read_table(out)[0], read_table(whole)[0]) and not parts.exists()


def test_the_command_says_which_part_it_reruns(tmp_path):
    parts = interrupted(tmp_path / 't.csv', spec_at())
    (parts / 'batch_000000.npz').write_bytes(b'PK\x03\x04' + bytes(96))
    r = study('--resume', '--out', 't.csv', cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert 'batch_000000.npz is damaged' in r.stderr and 'run again' in r.stderr, r.stderr
    assert '2 of 3 batches' in r.stdout, r.stdout


def test_parts_of_another_study_are_refused_not_relabelled(tmp_path):
    """Parts computed at lambda 200, study.json edited to 300: a table labelled 300 before."""
    out = tmp_path / 't.csv'
    parts = interrupted(out, spec_at('200'))
    begun = parts / 'study.json'
    begun.write_text(begun.read_text().replace('"lambda": 200.0', '"lambda": 300.0'))
    assert '300' in begun.read_text()
    with pytest.raises(StudyError, match='batch_000000.npz was computed for another study'):
        run_study(spec_at('300'), out, InProcessEngine(), resume=True, progress=False)
    r = study('--resume', '--out', 't.csv', cwd=tmp_path)
    assert r.returncode == 2 and 'batch_000000.npz was computed for another study' in r.stderr
    assert not out.exists() and (parts / 'batch_000000.npz').exists()   # nothing lost


def test_parts_without_their_study_json(tmp_path):
    """Said as such (was: "no study at t.csv"); the same options given, the parts resume."""
    parts = interrupted(tmp_path / 't.csv', spec_at())
    (parts / 'study.json').unlink()
    r = study('--resume', '--out', 't.csv', cwd=tmp_path)
    assert r.returncode == 2 and 'holds no study.json' in r.stderr, r.stderr
    other = study(*GRID, '--set', 'lambda=300', '--resume', '--out', 't.csv', cwd=tmp_path)
    assert other.returncode == 2 and 'another study' in other.stderr, other.stderr
    assert not (parts / 'study.json').exists()   # the wrong options leave it as it was
    given = study(*GRID, '--set', 'lambda=200', '--resume', '--out', 't.csv', cwd=tmp_path)
    assert given.returncode == 0 and 'written again' in given.stderr, given.stderr
    assert '1 of 3 batches' in given.stdout, given.stdout


def _delete_row(t, side):
    lines = t.read_text().splitlines(keepends=True)
    t.write_text(''.join(lines[:3] + lines[4:]))


def _duplicate_row(t, side):
    lines = t.read_text().splitlines(keepends=True)
    t.write_text(''.join(lines[:4] + lines[3:]))


def _claim_six_runs(t, side):
    d = json.loads(side.read_text())
    d['shimmy_study']['runs'] = 6
    side.write_text(json.dumps(d))


def _relabel(t, side):
    d = json.loads(side.read_text())
    d['shimmy_study']['set']['lambda'] = 300.0
    side.write_text(json.dumps(d))


def _text_in_a_number(t, side):
    t.write_text(t.read_text().replace(',40000.0,', ',forty,', 1))


def _empty_first_flag(t, side):
    lines = t.read_text().splitlines(keepends=True)
    cells = lines[1].split(',')
    cells[lines[0].split(',').index('shimmy')] = ''
    t.write_text(''.join(lines[:1] + [','.join(cells)] + lines[2:]))


@pytest.mark.parametrize('damage, says', [
    (_delete_row, '8 rows, but its study has 9 runs'),
    (_duplicate_row, '10 rows, but its study has 9 runs'),
    (_claim_six_runs, 'its metadata says 6 runs, but the study it defines has 9'),
    (_relabel, 'does not match the digest'),
    (lambda t, side: side.unlink(), 'no t.csv-metadata.json beside it'),
    (lambda t, side: side.write_text('{"shimmy_study": '), 't.csv-metadata.json: not JSON'),
    (_text_in_a_number, "line 2: k is not a number: 'forty'"),
    # a text in a boolean column was read as false (shimmy: 2 of 8, not 3), and an empty
    # first cell was blamed on the next row's 'true' as "not a number"
    (lambda t, side: t.write_text(t.read_text().replace(',true,', ',maybe,', 1)),
     "shimmy is not true or false: 'maybe'"),
    (_empty_first_flag, "line 2: shimmy is not true or false: ''"),
    (lambda t, side: t.write_text(''), 't.csv is empty'),
])
def test_a_finished_table_that_disagrees_with_its_study_says_which(
        tmp_path, whole, damage, says):
    t, side = tmp_path / 't.csv', tmp_path / 't.csv-metadata.json'
    shutil.copy(whole, t)
    shutil.copy(whole.with_name('t.csv-metadata.json'), side)
    damage(t, side)
    r = study('--resume', '--out', 't.csv', cwd=tmp_path)
    assert r.returncode == 2 and says in r.stderr, r.stderr
    assert 'no study at' not in r.stderr and 'shimmy:' not in r.stdout


def test_a_finished_tables_summary_names_no_engine_and_its_empty_cells(tmp_path, whole):
    shutil.copy(whole, tmp_path / 't.csv')
    shutil.copy(whole.with_name('t.csv-metadata.json'), tmp_path / 't.csv-metadata.json')
    r = study('--resume', '--out', 't.csv', cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert 'a finished table: nothing to run' in r.stdout and 'engine' not in r.stdout
    # domain_exit_s of a run that stayed in the domain: an empty cell, as the guide says
    header, first = (tmp_path / 't.csv').read_text().splitlines()[:2]
    cell = first.split(',')[header.split(',').index('domain_exit_s')]
    assert cell == ''
    assert np.isnan(read_table(tmp_path / 't.csv')[0]['domain_exit_s'][0])


@pytest.mark.parametrize('text, says', [
    ('grid:\n  k: 40000,60000\nset:\n  lambda: 200\n  lambda: 300\n',
     "line 5: 'lambda' is given twice"),
    ('', 'empty: no study in it'),
    ('# a study to come\n', 'empty: no study in it'),
])
def test_a_study_file_with_a_key_twice_or_nothing_in_it_is_refused(tmp_path, text, says):
    (tmp_path / 's.yaml').write_text(text)
    r = study('s.yaml', '--out', 't.csv', cwd=tmp_path)
    assert r.returncode == 2 and says in r.stderr and not (tmp_path / 't.csv').exists(), \
        r.stderr


def test_the_summary_says_shimmy_once_and_the_runs_that_ran_away():
    """Issue 42: "shimmy: 10 of 89", then "of the runs that shimmy in the domain: none"."""
    spec = studyspec.build(grid=[('k', '1000:89000:1000')])
    n = spec.size
    shimmy = np.arange(n) < 10
    cols = {'run': np.arange(n), 'k': np.arange(1000.0, 90000.0, 1000.0), 'shimmy': shimmy,
            'amplitude_delta': np.where(shimmy, math.inf, 1e-3), 'peak_torque': np.zeros(n),
            'left_domain': np.zeros(n, dtype=bool)}
    lines = summary_lines(spec, summary(spec, cols))
    assert lines[0].startswith('shimmy: 10 of 89 runs')
    said = [ln for ln in lines if 'that shimmy' in ln]
    assert said == ['  of the 10 that shimmy in the domain: all 10 ran away (past 1.2 rad: no '
                    'final amplitude)'], lines
    assert 'none' not in '\n'.join(lines)
    cols.update(shimmy=np.zeros(n, dtype=bool), amplitude_delta=np.full(n, 1e-3))
    lines = summary_lines(spec, summary(spec, cols))
    assert lines[0].startswith('shimmy: 0 of 89 runs')
    assert not [ln for ln in lines if 'that shimmy' in ln], lines


class DamagingEngine:
    """Run the batches here, cutting the first part short once the last batch is done."""

    name, workers = 'damaging', 1

    def __init__(self, parts):
        self.parts = parts

    def results(self, fn, args):
        args = list(args)
        for pos, a in enumerate(args):
            result = fn(*a)
            if pos == len(args) - 1:
                first = self.parts / 'batch_000000.npz'
                first.write_bytes(first.read_bytes()[:100])
            yield pos, result

    def close(self):
        pass


def test_a_part_damaged_while_the_study_runs_is_named_not_blamed_on_the_engine(tmp_path):
    out = tmp_path / 't.csv'
    engine = DamagingEngine(out.with_name('t.csv.parts'))
    with pytest.raises(StudyError, match='batch_000000.npz is damaged.*--resume to redo it'):
        run_study(spec_at(), out, engine, progress=False)
    assert not out.exists()
    again = run_study(spec_at(), out, InProcessEngine(), resume=True, progress=False)
    assert again.batches_run == 1 and 'batch_000000.npz is damaged' in again.notes[0]


@pytest.mark.parametrize('column, kind, says', [
    ('shimmy', float, 'its shimmy column holds float64 values, not true or false'),
    ('k', str, 'its k column holds object values, not numbers')])
def test_a_parquet_table_saved_again_with_a_column_of_another_kind_is_named(
        tmp_path, column, kind, says):
    """Its shimmy column as floats, or k as text (pandas, saved again): a numpy traceback."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    out = tmp_path / 't.parquet'
    spec = studyspec.build(grid=[('k', '40000,60000')], fixed=[('lambda', '200')],
                           duration=2.0, batch_size=3)
    run_study(spec, out, InProcessEngine(), progress=False)
    t = pq.read_table(out)
    cols = {n: t.column(n).to_numpy() for n in t.column_names}
    cols[column] = cols[column].astype(kind)
    pq.write_table(pa.table(cols).replace_schema_metadata(t.schema.metadata), out)
    r = study('--resume', '--out', 't.parquet', cwd=tmp_path)
    assert r.returncode == 2 and says in r.stderr and 'Traceback' not in r.stderr, r.stderr
    assert 'shimmy:' not in r.stdout


def test_the_flags_are_the_boolean_figures_a_batch_gives():
    """checks.kind_problem's FLAGS are the figures run_batch gives as booleans, no other."""
    from shimmy_ros.study.runner import FLAGS
    cols = run_batch(studyspec.build(grid=[('k', '40000')], duration=2.0), 0)
    assert sorted(n for n, v in cols.items() if v.dtype == bool) == sorted(FLAGS)


def test_a_seed_is_refused_where_the_study_draws_nothing_from_it(tmp_path):
    """--seed 5 on a grid was taken and changed nothing (--samples 2 there is refused)."""
    r = study('--grid', 'k=40000,60000', '--seed', '5', '--duration', '2', '--out', 't.csv',
              cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.strip() == (
        'shimmy study: --seed 5: this study draws nothing at random (no --vary, and no '
        'answer_loss or loop_delay_jitter): the seed would change nothing'), r.stderr
    assert not (tmp_path / 't.csv').exists()
    # where the loop loses answers the seed draws which: it changes the runs, and is taken
    lossy = [studyspec.build(grid=[('k', '60000')], fixed=[('answer_loss', '0.5'),
                                                           ('lambda', '300')],
                             seed=seed, duration=2.0) for seed in (1, 2)]
    a, b = (run_batch(spec, 0)['amplitude_delta'] for spec in lossy)
    assert a[0] != b[0]
    studyspec.check_seed_used(lossy[0])
