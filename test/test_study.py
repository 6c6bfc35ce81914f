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

"""`shimmy study`: runs equal the plant's Simulator, the boundary is the chart's, engines agree."""
import json
import math
import signal
import subprocess
import time

import numpy as np
import pytest
from shimmy_ros.linear import stability
from shimmy_ros.model import batch
from shimmy_ros.model.control import Damper
from shimmy_ros.model.equations import DELTA, Y_POS
from shimmy_ros.model.parameters import ShimmyParams
from shimmy_ros.model.simulator import simulate
from shimmy_ros.study import spec as studyspec
from shimmy_ros.study.driver import run_study
from shimmy_ros.study.engines import DaskEngine, InProcessEngine, LocalEngine
from shimmy_ros.study.store import read_table
from shimmy_ros.study.summary import wilson
from support import SHIMMY

SAT = [('tyre_model', 'magic_formula'), ('lambda', '300'), ('torque_limit', '50')]


def study(*args, timeout=300, cwd=None):
    return subprocess.run(SHIMMY + ['study', *args], capture_output=True, text=True,
                          timeout=timeout, cwd=cwd)


def same_table(a: dict, b: dict) -> bool:
    """Equal columns, a NaN (domain_exit_s of a run that stayed in the domain) equal to a NaN."""
    def same(x, y) -> bool:
        nan = np.asarray(x).dtype.kind == 'f'
        return np.array_equal(x, y, equal_nan=nan)
    return list(a) == list(b) and all(same(a[k], b[k]) for k in a)


def test_every_run_equals_a_single_simulation_by_the_plants_simulator(tmp_path):
    spec = studyspec.build(grid=[('k', '20000,60000,100000'), ('delta0', '0.01,0.05')],
                           fixed=SAT, duration=3.0)
    cols = run_study(spec, tmp_path / 's.parquet', InProcessEngine(), progress=False).columns
    assert len(cols['run']) == 6
    for i in range(6):
        p = ShimmyParams(k=cols['k'][i], tyre_model='magic_formula')
        t, x = simulate(p, 3.0, delta0=cols['delta0'][i], damper=Damper(300.0, 50.0))
        last = x[-1000:]   # the last second, as the study's figures
        assert cols['amplitude_delta'][i] == pytest.approx(np.abs(last[:, DELTA]).max(),
                                                           rel=1e-9, abs=1e-15)
        assert cols['amplitude_y'][i] == pytest.approx(np.abs(last[:, Y_POS]).max(),
                                                       rel=1e-9, abs=1e-15)
    assert cols['shimmy'].any() and not cols['shimmy'].all()


def test_grid_boundary_is_within_one_step_of_the_charts_exact_boundary(tmp_path):
    """
    Linear tyre, lambda = 0: shimmy where the straight run is unstable, to one grid step.

    Where it is unstable a run is shimmy by definition; where it is stable only the
    simulation decides, and a run judged shimmy there must lie by the exact boundary.
    """
    v_values, k_step = np.arange(2.0, 30.0, 2.0), 5000.0
    spec = studyspec.build(grid=[('v', '2:28:2'), ('k', f'5000:120000:{k_step:g}')],
                           duration=3.0)
    cols = run_study(spec, tmp_path / 'g.csv', LocalEngine(2), progress=False).columns
    exact = stability.chart_boundary(ShimmyParams(), Damper(), 'v', v_values, 'k',
                                     np.arange(5000.0, 120001.0, k_step))
    wrong = np.flatnonzero(cols['shimmy'] != (cols['linear_growth'] > 0))
    for i in wrong:   # a run on the other side of the boundary: one step from it at most
        on_line = [k for v, k in exact if v == cols['v'][i]]
        assert on_line and min(abs(k - cols['k'][i]) for k in on_line) <= k_step, i
    assert cols['shimmy'].sum() > 20 and (~cols['shimmy']).sum() > 20
    assert len(wrong) < 0.05 * len(cols['run'])


def test_local_processes_and_a_dask_local_cluster_give_the_same_table(tmp_path):
    spec = studyspec.build(vary=[('k', 'normal:60000:10%'), ('lambda', 'uniform:60:160')],
                           samples=600, seed=3, fixed=[('tyre_model', 'magic_formula')],
                           duration=2.0, batch_size=150)
    local = LocalEngine(2)
    try:
        a = run_study(spec, tmp_path / 'local.parquet', local, progress=False).columns
    finally:
        local.close()
    dask = DaskEngine(workers=2)
    try:
        assert dask.workers == 2
        b = run_study(spec, tmp_path / 'dask.parquet', dask, progress=False).columns
    finally:
        dask.close()
    assert same_table(a, b)
    assert same_table(a, read_table(tmp_path / 'dask.parquet')[0])
    c, meta = read_table(tmp_path / 'local.parquet')
    assert same_table(a, c) and json.loads(meta['shimmy_study'])['runs'] == 600
    assert meta['shimmy_ros_version'] and json.loads(meta['shimmy_units'])['k'] == 'N/m'


def test_an_interrupted_study_resumed_gives_the_uninterrupted_table(tmp_path):
    # 20 batches; Ctrl-C lands once three are kept. The 17 after them take ~1.6 s alone, and
    # a busy machine can starve this process longer than that: the study is stopped while the
    # signal is sent (SIGSTOP, SIGINT, SIGCONT), so it meets Ctrl-C with no more than the
    # batches its workers already hold, however slow this process is
    args = ['--vary', 'k=normal:60000:5%', 'C=uniform:36000:44000', '--samples', '2000',
            '--seed', '7', '--duration', '2', '--batch-size', '100', '--no-progress']
    out = tmp_path / 'cut.csv'
    proc = subprocess.Popen(SHIMMY + ['study', *args, '--out', str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    parts = tmp_path / 'cut.csv.parts'
    end = time.monotonic() + 120
    while time.monotonic() < end and len(list(parts.glob('batch_*.npz'))) < 3:
        time.sleep(0.05)
    for sig in (signal.SIGSTOP, signal.SIGINT, signal.SIGCONT):
        proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    kept = len(list(parts.glob('batch_*.npz')))
    assert 3 <= kept < 20 and 'with --resume' in err and 'Traceback' not in err, err
    assert not out.exists()
    r = study(*args, '--out', str(out), '--resume')
    assert r.returncode == 0, r.stderr
    assert f'{20 - kept} of 20 batches' in r.stdout, r.stdout
    whole = study(*args, '--out', str(tmp_path / 'whole.csv'))
    assert whole.returncode == 0, whole.stderr
    assert same_table(read_table(out)[0], read_table(tmp_path / 'whole.csv')[0])
    assert not parts.exists()


def test_a_random_studys_share_holds_at_another_seed_within_its_interval(tmp_path):
    runs = {}
    for seed in (1, 2):
        r = study('--vary', 'lambda=uniform:60:160', '--samples', '3000', '--seed', str(seed),
                  '--json', '--out', str(tmp_path / f's{seed}.parquet'))
        assert r.returncode == 0, r.stderr
        runs[seed] = json.loads(r.stdout)['summary']
    lo, hi = runs[1]['shimmy_share_95']
    assert lo < runs[2]['shimmy_share'] < hi
    # shimmy where the swing is not dying away by more than 1% a second (SUSTAINED): lambda
    # below the critical 114.78, and a little above it where the decay is that slow
    cols, _ = read_table(tmp_path / 's1.parquet')
    sustained = cols['linear_growth'] > math.log(batch.SUSTAINED)
    assert np.mean(cols['shimmy'] == sustained) > 0.98
    assert np.mean(cols['lambda'][cols['shimmy']] < 114.78) > 0.9
    assert runs[1]['sensitivity'][0]['name'] == 'lambda'
    assert runs[1]['sensitivity'][0]['shimmy_rho'] < -0.8


def test_wilson_interval_is_the_textbook_one():
    # Wilson (1927) / Newcombe (1998) table: 81 of 263 -> 0.2553 to 0.3662
    assert wilson(81, 263) == pytest.approx((0.2553, 0.3662), abs=1e-4)
    assert wilson(0, 10)[0] == 0.0 and wilson(10, 10)[1] == pytest.approx(1.0)


def test_a_yaml_study_and_the_summary_and_plot(tmp_path):
    f = tmp_path / 'study.yaml'
    f.write_text('grid:\n  v: 4:24:4\nset:\n  tyre_model: magic_formula\n  delta0: 0.035\n'
                 'duration: 2\n')
    r = study(str(f), '--out', str(tmp_path / 't.csv'), '--plot', str(tmp_path / 't.png'))
    assert r.returncode == 0, r.stderr
    assert 'study: 6 runs (grid v 6)' in r.stdout and 'shimmy:' in r.stdout
    assert 'matters most: v' in r.stdout or 'the same in every run' in r.stdout
    assert (tmp_path / 't.png').stat().st_size > 10000
    cols, meta = read_table(tmp_path / 't.csv')
    assert list(cols['v']) == [4.0, 8.0, 12.0, 16.0, 20.0, 24.0]
    assert json.loads(meta['shimmy_study'])['set']['delta0'] == 0.035


def test_a_csv_table_reads_as_it_is_and_its_study_is_beside_it(tmp_path):
    """Issue 36: '#' metadata lines made pandas.read_csv read a frame of garbage."""
    import csv

    from pyarrow import csv as arrow_csv
    r = study('--grid', 'k=40000,60000', 'v=5,10', '--duration', '2', '--out', 't.csv',
              '--no-progress', cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    cols, meta = read_table(tmp_path / 't.csv')
    with open(tmp_path / 't.csv', newline='') as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == list(cols) and len(rows) == 5           # the header, then a row a run
    assert [float(row[1]) for row in rows[1:]] == list(cols['k'])
    arrow = arrow_csv.read_csv(tmp_path / 't.csv')             # another reader, no options
    assert arrow.column_names == list(cols)
    assert arrow.column('amplitude_delta').to_pylist() == list(cols['amplitude_delta'])
    assert arrow.column('shimmy').to_pylist() == list(cols['shimmy'])
    side = json.loads((tmp_path / 't.csv-metadata.json').read_text())
    assert side['url'] == 't.csv' and side['shimmy_study']['runs'] == 4
    assert json.loads(meta['shimmy_study']) == side['shimmy_study']
    again = study('--resume', '--out', 't.csv', cwd=tmp_path)  # the study read from beside it
    assert again.returncode == 0, again.stderr
    assert 'study: 4 runs (grid k 2 x v 2)' in again.stdout and '0 of 1 batches' in again.stdout
    other = study('--grid', 'k=1000,2000', '--resume', '--out', 't.csv', cwd=tmp_path)
    assert other.returncode == 2 and 'a finished table of another study' in other.stderr


def test_a_study_file_that_varies_gives_the_command_lines_table(tmp_path):
    """Issue 36: 'samples: 40' in a file was text: '<' not supported between str and int."""
    f = tmp_path / 's.yaml'
    f.write_text('vary: {k: normal:60000:3000}\nsamples: 40\nduration: 2\n')
    by_file = study(str(f), '--out', str(tmp_path / 'file.csv'))
    by_line = study('--vary', 'k=normal:60000:3000', '--samples', '40', '--duration', '2',
                    '--out', str(tmp_path / 'line.csv'))
    assert by_file.returncode == 0 and by_line.returncode == 0, by_file.stderr
    assert 'study: 40 runs' in by_file.stdout
    assert same_table(read_table(tmp_path / 'file.csv')[0], read_table(tmp_path / 'line.csv')[0])
    f.write_text('vary: {k: normal:60000:3000}\nsamples: forty\n')
    bad = study(str(f))
    assert bad.returncode == 2 and bad.stderr.strip().endswith(
        "samples: expected a whole number, got 'forty'"), bad.stderr


@pytest.mark.parametrize('args, says', [
    (['--grid', 'nope=1:2:1'], "unknown parameter 'nope'"),
    (['--vary', 'k=gauss:60000:5%'], 'expected normal:MEAN:SD or uniform:LOW:HIGH'),
    (['--vary', 'k=uniform:5:1'], 'uniform needs LOW < HIGH'),
    (['--vary', 'sigma=normal:0.2:100%'], 'narrow the distribution'),
    (['--grid', 'k=5:1:1'], 'empty range'),
    (['--set', 'sigma=-1'], 'sigma'),
    (['--set', 'tyre_model=slick'], 'tyre_model must be one of'),
    (['--grid', 'tyre_peak_force=1000:3000:1000'], 'does nothing with tyre_model relaxed'),
    (['--samples', '10'], 'more than 1 only with --vary'),
    (['--grid', 'v=1:2:1', '--out', 'x.txt'], '.parquet or .csv'),
    (['--grid', 'v=1:2:1', '--resume'], '--resume needs --out'),
    (['--grid', 'v=1:2:1', '--scheduler', 'tcp://127.0.0.1:9'], 'cannot reach the Dask'),
    (['missing.yaml'], 'missing.yaml'),
    (['--grid', 'k=100000,150000', '--set', 'lambda=600', '--duration', '0.01'],
     'too short to tell shimmy from decay'),
    (['--grid', 'v=1:2:1', '--duration', '1e300'], 'at most 3600 s'),
    (['--grid', 'v=1:2:1', '--duration', 'nan'], '--duration: must be a number'),
    (['--grid', 'v=1:2:1', '--dt', '1e-300'], '--dt: must be in [1e-05, 0.01] s'),
    (['--grid', 'v=1:2:1', '--batch-size', '10000000'], '--batch-size: must be in [1, 200,000]'),
    (['--grid', 'v=1:2:1', '--plot', '/nonexistent/x.png'], 'no folder /nonexistent'),
])
def test_bad_input_gets_one_line_and_exit_2(tmp_path, args, says):
    r = subprocess.run(SHIMMY + ['study', *args], capture_output=True, text=True, timeout=60,
                       cwd=tmp_path)
    assert r.returncode == 2 and says in r.stderr, (r.returncode, r.stderr)
    assert len(r.stderr.strip().splitlines()) == 1 and 'Traceback' not in r.stderr, r.stderr


def test_analyze_basin_and_chart_on_a_dask_cluster_give_the_same_numbers():
    def run(*args):
        r = subprocess.run(SHIMMY + ['analyze', *args, '--json'], capture_output=True,
                           text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        return json.loads(r.stdout)
    basin = ['basin', '--tyre-model', 'magic_formula', '--torque-limit', '10',
             '--x', 'lambda=100:400:50', '--y', 'delta0=0.005:0.05:0.005', '--duration', '3']
    one, dask = run(*basin), run(*basin, '--workers', '2')
    assert dask['amplitude_delta'] == one['amplitude_delta'] and dask['shimmy'] == one['shimmy']
    assert len(dask['shimmy']) == 10 and any(map(any, one['shimmy']))
    chart = ['chart', '--k', '10000:150000:10000', '--v', '1:50:7']
    assert run(*chart, '--workers', '2')['growth'] == run(*chart)['growth']


def test_a_study_on_an_existing_dask_scheduler_gives_the_local_table(tmp_path):
    from dask.distributed import LocalCluster
    args = ['--grid', 'k=20000:100000:20000', '--vary', 'C=uniform:36000:44000',
            '--samples', '40', '--duration', '2', '--batch-size', '100', '--no-progress']
    local = study(*args, '--out', str(tmp_path / 'local.parquet'), '--processes', '1')
    assert local.returncode == 0, local.stderr
    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None) as cluster:
        r = study(*args, '--out', str(tmp_path / 'remote.parquet'), '--scheduler',
                  cluster.scheduler_address)
    assert r.returncode == 0, r.stderr
    assert 'dask engine, 2 worker(s)' in r.stdout, r.stdout
    assert same_table(read_table(tmp_path / 'local.parquet')[0],
                      read_table(tmp_path / 'remote.parquet')[0])


def test_a_finished_table_is_not_replaced_unless_asked(tmp_path):
    first = study('--grid', 'k=100000,150000', '--out', 'a.csv', '--no-progress', cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    before = (tmp_path / 'a.csv').read_bytes()
    again = study('--grid', 'k=50000,60000', '--out', 'a.csv', cwd=tmp_path)
    assert again.returncode == 2 and '--overwrite to replace it' in again.stderr
    assert (tmp_path / 'a.csv').read_bytes() == before
    forced = study('--grid', 'k=50000,60000', '--out', 'a.csv', '--overwrite', cwd=tmp_path)
    assert forced.returncode == 0, forced.stderr
    assert list(read_table(tmp_path / 'a.csv')[0]['k']) == [50000.0, 60000.0]


def _file_limit(limit):
    import resource
    return lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))


@pytest.mark.parametrize('limit', [1_000, 3_500])
def test_a_full_disk_is_one_line_leaves_nothing_half_written_and_resumes(tmp_path, limit):
    """
    A disk that fills while a batch is written (1 kB), or while the table is (3.5 kB).

    One line, exit 1, no temporary file left; the whole batches stay and --resume, with room
    again, gives the table the uninterrupted study gives.
    """
    args = ('--grid', 'k=40000:80000:1000', '--batch-size', '10', '--duration', '2',
            '--processes', '1', '--no-progress', '--out')
    r = subprocess.run(SHIMMY + ['study', *args, 'full.csv'], capture_output=True, text=True,
                       timeout=300, cwd=tmp_path, preexec_fn=_file_limit(limit))
    assert r.returncode == 1, r.stdout + r.stderr
    assert 'File too large' in r.stderr and '--resume' in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and 'Traceback' not in r.stderr
    assert not list(tmp_path.rglob('*.tmp*')) and not (tmp_path / 'full.csv').exists()
    again = study(*args, 'full.csv', '--resume', cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    whole = study(*args, 'whole.csv', cwd=tmp_path)
    assert whole.returncode == 0, whole.stderr
    assert same_table(read_table(tmp_path / 'full.csv')[0], read_table(tmp_path / 'whole.csv')[0])
