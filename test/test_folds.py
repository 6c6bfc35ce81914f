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
Fold-of-cycles curves (``shimmy analyze folds``), checked by other means than their own.

Against AUTO-07p's fold at lambda = 400, against the folds that ``orbits`` finds on its own
one-parameter branches (golden section on the amplitude, no fold condition), and against long
simulations by the plant's integrator (ETD2RK at 1 ms, not the shooting's RK4) 2% on either
side of the fold.
"""
import json
import subprocess
import sys

from guide_examples import run_with_json
import numpy as np
import pytest
from shimmy_ros.model import batch
from shimmy_ros.model.control import Damper
from shimmy_ros.model.parameters import ShimmyParams

MF = ShimmyParams(tyre_model='magic_formula')
SHIMMY = [sys.executable, '-m', 'shimmy_ros.cli.main']


def shimmy(*args, timeout=300):
    return subprocess.run(SHIMMY + [str(a) for a in args], capture_output=True, text=True,
                          timeout=timeout)


def shimmy_json(*args):
    r = shimmy(*args, '--json')
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


@pytest.fixture(scope='module')
def lambda_curve(tmp_path_factory):
    """Run the guide's folds lambda 150:1000:50 torque_limit: the torque limit a damper needs."""
    return run_with_json(r'^shimmy analyze folds lambda 150:1000:50 ',
                         tmp_path_factory.mktemp('folds'))


def at(curve, x):
    return next(pt for pt in curve['points'] if pt['lambda'] == x)


def test_the_fold_at_lambda_400_is_auto_07ps(lambda_curve):
    assert at(lambda_curve, 400.0)['torque_limit'] == pytest.approx(18.2586, abs=3e-4)


def test_the_curve_is_followed_over_the_whole_range_as_the_json_says(lambda_curve):
    c = lambda_curve
    assert c['x'] == 'lambda' and c['y'] == 'torque_limit' and len(c['curves']) == 1
    assert c['curves'][0]['end'] == 'at the end of the range'
    assert [pt['lambda'] for pt in c['points']] == list(np.arange(150.0, 1001.0, 50.0))
    for pt in c['points']:
        assert set(pt) >= {'lambda', 'torque_limit', 'amplitude_delta', 'amplitude_y', 'period',
                           'multipliers', 'state_at_max_delta'}
    limits = [pt['torque_limit'] for pt in c['points']]
    assert np.all(np.diff(limits) < 0)          # more gain, a little less torque needed
    assert c['seconds'] < 30.0                   # 18 folds: interactive


@pytest.mark.parametrize('lam', [200.0, 700.0])
def test_a_fold_of_the_curve_is_the_fold_orbits_finds_on_its_own_branch(lambda_curve, lam):
    y = at(lambda_curve, lam)['torque_limit']
    d = shimmy_json('analyze', 'orbits', 'torque_limit', f'{y - 1.5}:{y + 1.5}:0.05',
                    '--lambda', lam, '--tyre-model', 'magic_formula')
    values = [f['value'] for f in d['folds']]
    assert len(values) == 1 and values[0] == pytest.approx(y, rel=1e-4)


def test_past_the_fold_a_long_run_decays_and_before_it_stays_on_the_orbit(lambda_curve):
    pt = at(lambda_curve, 700.0)
    x0 = np.array(list(pt['state_at_max_delta'].values()))[:, None].repeat(2, axis=1)
    limits = np.array([1.02, 0.98]) * pt['torque_limit']
    res = batch.run(MF, Damper(700.0, limits), x0, 60.0)
    past, before = 0, 1
    assert not res.shimmy[past] and res.amplitude_delta[past] < 1e-3
    assert res.shimmy[before]
    assert res.amplitude_delta[before] == pytest.approx(pt['amplitude_delta'], rel=0.3)


def test_in_speed_the_needed_torque_grows_and_the_plot_is_written(tmp_path):
    png = tmp_path / 'folds_v.png'
    r = shimmy('analyze', 'folds', 'v', '4:20:2', 'torque_limit', '--tyre-model',
               'magic_formula', '--lambda', '300', '--plot', png)
    assert r.returncode == 0, r.stderr
    rows = [ln.split() for ln in r.stdout.splitlines() if ln.strip()[:1].isdigit()]
    v, limit = (np.array([float(row[i]) for row in rows]) for i in (0, 1))
    assert list(v) == list(np.arange(4.0, 21.0, 2.0)) and np.all(np.diff(limit) > 0)
    assert 'at the end of the range' in r.stdout and png.stat().st_size > 10_000


@pytest.mark.parametrize('args,says', [
    (('lambda', '150:300:50', 'lambda'), 'X and Y are both lambda'),
    (('lambda', '150:300:50', 'tyre_peak_force'), 'the relaxed tyre has no tyre_peak_force'),
    (('mass', '1:2:1', 'torque_limit'), "'mass' is not a parameter of the loop"),
    (('lambda', '300:150:50', 'torque_limit'), 'empty range'),
    (('lambda', '150:300:50', 'torque_limit', '--y-range', '5'), '--y-range'),
    (('lambda', '150:300:50', 'torque_limit', '--plot', '/nonexistent/x.png'),
     'no folder /nonexistent'),
])
def test_bad_input_is_one_line_and_exit_2(args, says):
    r = shimmy('analyze', 'folds', *args, '--tyre-model', 'magic_formula'
               if 'tyre_peak_force' not in args else 'relaxed')
    assert r.returncode == 2 and says in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and r.stdout == ''


def test_a_range_with_no_fold_says_so_in_a_line():
    r = shimmy('analyze', 'folds', 'lambda', '150:300:50', 'torque_limit', '--tyre-model',
               'magic_formula', '--y-range', '100:1000')
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith('no fold of cycles in torque_limit over [100, 1000]')
    assert len(r.stdout.strip().splitlines()) == 1


def test_a_fold_curve_stays_in_range_on_one_fold_and_says_whose_fold_it_is():
    """
    Issue 36: along e the curve went to -571 N m and switched folds without a word.

    At e = 1 it gave 49.30 N m (a fold of the large motion) where ``orbits torque_limit``
    finds 18.3177; numpy's RuntimeWarning was printed with its site-packages path.
    """
    r = shimmy('analyze', 'folds', 'e', '0.5:1.0:0.1', 'torque_limit', '--lambda', 300,
               '--tyre-model', 'magic_formula', '--json')
    assert r.returncode == 0 and 'Warning' not in r.stderr, r.stderr
    d = json.loads(r.stdout)
    assert d['curves']
    for c in d['curves']:
        assert c['branch'] in ('hopf', 'simulation') and c['end']
        points = c['points']
        assert all(0.0 <= pt['torque_limit'] <= 2000.0 for pt in points), points
        for a, b in zip(points, points[1:]):   # one fold followed: its orbit moves smoothly
            assert abs(b['amplitude_delta'] - a['amplitude_delta']) <= 0.5 * a['amplitude_delta']
    at_1 = [pt['torque_limit'] for c in d['curves'] for pt in c['points'] if pt['e'] == 1.0]
    assert at_1 == [pytest.approx(18.3177, abs=2e-4)]


def test_a_fold_that_is_a_corner_of_the_saturation_is_still_followed():
    """Issue 36: 'folds torque_limit 10:16:1 lambda' said '0 folds on 1 curve(s)'."""
    d = shimmy_json('analyze', 'folds', 'torque_limit', '10:13:1', 'lambda',
                    '--tyre-model', 'magic_formula')
    points = [pt for c in d['curves'] for pt in c['points']]
    assert [pt['torque_limit'] for pt in points] == [10.0, 11.0, 12.0, 13.0]
    assert points[0]['lambda'] == pytest.approx(111.598, abs=2e-3)   # orbits lambda finds
    y = points[2]['lambda']
    alone = shimmy_json('analyze', 'orbits', 'lambda', f'{y - 5}:{y + 8}:0.25',
                        '--torque-limit', 12, '--tyre-model', 'magic_formula')
    assert [f['value'] for f in alone['folds']] == [pytest.approx(y, rel=1e-4)]


def test_folds_start_where_the_first_fold_exists_and_say_so():
    """Issue 36: 'folds lambda 50:300:25 torque_limit' stopped at 'no fold at lambda = 50'."""
    r = shimmy('analyze', 'folds', 'lambda', '50:150:50', 'torque_limit', '--tyre-model',
               'magic_formula')
    assert r.returncode == 0, r.stderr
    assert 'no fold in torque_limit at lambda = 50: the curves are followed from the first ' \
        'value with one' in r.stdout
    rows = {float(ln.split()[0]): float(ln.split()[1]) for ln in r.stdout.splitlines()
            if ln.strip()[:1].isdigit()}
    # the guide's curve (folds lambda 150:1000:50, whose folds a test holds to orbits')
    assert rows[150.0] == pytest.approx(18.776574, abs=2e-4) and min(rows) == 100.0


# ---------------------------------------------------------------------- regions

@pytest.fixture(scope='module')
def plane(tmp_path_factory):
    """Run the guide's regions lambda 50:600:50 torque_limit 5:30:2.5: the damper's plane."""
    return run_with_json(r'^shimmy analyze regions ', tmp_path_factory.mktemp('regions'))


def region(plane, lam, limit):
    i = plane['x']['values'].index(lam)
    j = plane['y']['values'].index(limit)
    return plane['region'][j][i]


def test_the_plane_has_its_three_regions_where_the_boundaries_put_them(plane):
    assert plane['x']['name'] == 'lambda' and plane['y']['name'] == 'torque_limit'
    kinds = {k for row in plane['region'] for k in row}
    assert {'unstable', 'bistable'} <= kinds <= {'unstable', 'bistable', 'safe', 'isolated',
                                                 'outside'}
    assert all(region(plane, 50.0, y) == 'unstable' for y in plane['y']['values'])
    hopf = [pt['lambda'] for pt in plane['boundaries']['hopf']]
    assert hopf and all(abs(h - 114.7757) < 1e-3 for h in hopf)   # the critical gain, exact
    folds = plane['boundaries']['folds']
    assert len(folds) == 1 and len(folds[0]['points']) >= 9
    # above the Hopf branch's fold the search finds a start that does not die away (issue 38)
    assert region(plane, 300.0, 15.0) == 'bistable' and region(plane, 300.0, 25.0) != 'safe'
    assert plane['search']['box']['samples'] == 32
    assert len(plane['thresholds']) == 3
    assert all(0.001 < t['delta0'] < 0.1 for t in plane['thresholds'])


def test_each_region_does_what_it_says_in_a_long_simulation(plane):
    """
    Bistable: a big kick ends in shimmy, a small one dies; above the fold the big one dies.

    There, the start the search names does not die away (what made the cell not safe).
    """
    cells = [(300.0, 15.0, 0.002), (300.0, 15.0, 0.05), (300.0, 25.0, 0.05)]
    lam = np.array([c[0] for c in cells])
    limit = np.array([c[1] for c in cells])
    x0 = batch.initial_states(MF, len(cells), np.array([c[2] for c in cells]))
    res = batch.run(MF, Damper(lam, limit), x0, 30.0)
    assert [region(plane, c[0], c[1]) for c in cells][:2] == ['bistable', 'bistable']
    assert list(res.shimmy) == [False, True, False]
    named = [m for m in plane['search']['motions'] if m['value'] == [300.0, 25.0]]
    o = named[0]['origin']
    x0 = batch.initial_states(MF, 1, o['delta0'], 0.0, o['y0'], o['y_dot0'], o['Y0'])
    res = batch.run(MF, Damper(300.0, 25.0), x0, 30.0)
    assert res.ran_away[0] or res.amplitude_delta[0] > 1e-3
