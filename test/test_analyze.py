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

"""`shimmy analyze`: the seed's numbers from every command, boundaries checked by simulation."""
import json
import re
import subprocess
import sys

import numpy as np
import pytest
from shimmy_ros.cli.analyze import main
from shimmy_ros.linear.modes import measure_shimmy
from shimmy_ros.model.control import Damper
from shimmy_ros.model.equations import DELTA
from shimmy_ros.model.parameters import ShimmyParams
from shimmy_ros.model.simulator import simulate


def run_json(capsys, *argv):
    assert main(list(argv) + ['--json']) == 0
    return json.loads(capsys.readouterr().out)


def near(values, z, tol=1e-3):
    return min(abs(complex(v['re'], v['im']) - z) for v in values) < tol


def test_eig_open_loop_k60000(capsys):
    ev = run_json(capsys, 'eig')['eigenvalues']
    assert len(ev) == 5  # no spurious rigid-body zero modes
    for z in (0.3462 + 17.0988j, 0.3462 - 17.0988j, -17.2014 + 23.3163j, -16.2896):
        assert near(ev, z)
    assert [e['re'] for e in ev] == sorted((e['re'] for e in ev), reverse=True)
    shimmy = ev[0]
    assert shimmy['freq_hz'] == pytest.approx(17.0988 / (2 * np.pi), rel=1e-4)
    assert shimmy['period_s'] == pytest.approx(2 * np.pi / 17.0988, rel=1e-4)
    assert shimmy['zeta'] == pytest.approx(-0.3462 / abs(0.3462 + 17.0988j), rel=1e-3)


def test_eig_closed_loop_at_the_critical_gain(capsys):
    ev = run_json(capsys, 'eig', '--lambda', '114.78')['eigenvalues']
    for z in (17.1309j, -17.1309j, -17.2945 + 23.3132j, -16.1761):
        assert near(ev, z, 2e-3)


@pytest.mark.parametrize('k, period', [(30000, 0.49), (100000, 0.29)])
def test_eig_periods(capsys, k, period):
    ev = run_json(capsys, 'eig', '--k', str(k))['eigenvalues']
    shimmy = max((e for e in ev if e['im'] > 0), key=lambda e: e['re'])
    assert shimmy['period_s'] == pytest.approx(period, abs=0.005)


def test_sweep_v_at_k100000_is_stable_everywhere(capsys):
    out = run_json(capsys, 'sweep', 'v', '1:50:1', '--k', '100000')
    assert len(out['records']) == 50
    assert all(e['re'] < 0 for r in out['records'] for e in r['eigenvalues'])
    assert out['crossings'] == []


def test_sweep_k_finds_the_seed_boundary(capsys):
    out = run_json(capsys, 'sweep', 'k', '5000:100000:5000')
    assert [r['value'] for r in out['records']] == [5000.0 * i for i in range(1, 21)]
    assert len(out['crossings']) == 1 and 65000 < out['crossings'][0]['value'] < 67000


def test_sweep_of_10000_points_is_one_batched_call(capsys):
    import time
    t0 = time.perf_counter()
    out = run_json(capsys, 'sweep', 'k', '10000:109999:10')
    assert len(out['records']) == 10000
    assert time.perf_counter() - t0 < 10  # generous: the figure is measured in bench/


def test_sweep_json_is_json_dumps_content_a_record_a_line_without_nan(capsys):
    """Issue 36: the pure-Python indenting encoder was most of a big sweep's time (bench/)."""
    from shimmy_ros.cli.options import json_text
    obj = {'a': [{'x': 1.5, 'y': [1, 2, {'z': None}]}, {'x': -0.0, 'y': []}], 'b': 'q"\n',
           'c': {}, 'd': [], 'e': {'f': [True, 3e300]}}
    assert json.loads(json_text(obj)) == obj
    assert main(['sweep', 'v', '1:2:0.25', '--json']) == 0
    text = capsys.readouterr().out
    records = [ln for ln in text.splitlines() if '"eigenvalues": [' in ln]
    assert len(records) == 5                                    # a record a line
    out = json.loads(text)
    assert [r['value'] for r in out['records']] == [1.0, 1.25, 1.5, 1.75, 2.0]
    # the string tyre's rows of a batch hold NaN past their roots: never in the JSON
    assert main(['eig', '--tyre-model', 'stretched_string', '--json']) == 0
    json.loads(capsys.readouterr().out, parse_constant=lambda c: pytest.fail(f'{c} in JSON'))


def _growth_nonlinear(p, lam=0.0, duration=3.0):
    t, x = simulate(p, duration, dt=1e-3, delta0=1e-3, damper=Damper(lam))
    return measure_shimmy(t, x[:, DELTA]).growth


@pytest.mark.parametrize('param, extra, expected, rel', [
    ('k', [], 65000, 0.02), ('sigma', ['--k', '100000'], 0.74, 0.01)])
def test_critical_exact_and_checked_by_simulation_either_side(capsys, param, extra, expected,
                                                              rel):
    out = run_json(capsys, 'critical', param, *extra)
    assert out['parameter'] == param and len(out['crossings']) == 1
    c = out['crossings'][0]
    assert c['value'] == pytest.approx(expected, rel=rel)
    base = ShimmyParams(k=100000.0) if extra else ShimmyParams()
    # six significant figures: the growth rate changes sign within 1e-6 relative of it
    below = _growth_nonlinear(base.with_(**{param: c['value'] * (1 - 1e-2)}))
    above = _growth_nonlinear(base.with_(**{param: c['value'] * (1 + 1e-2)}))
    assert below * above < 0
    assert (above > 0) == (c['direction'] == 'destabilising')
    from shimmy_ros.linear.stability import growth_rate
    g = growth_rate(base, Damper(), param, [c['value'] * (1 - 1e-6), c['value'] * (1 + 1e-6)])
    assert g[0] * g[1] < 0
    assert c['omega'] > 10


def test_critical_value_is_given_to_six_significant_figures(capsys):
    assert main(['critical', 'k']) == 0
    text = capsys.readouterr().out
    assert 'crossing at k = 65873.0159 N/m' in text


def test_critical_v_at_k100000_says_no_crossing(capsys):
    assert run_json(capsys, 'critical', 'v', '--k', '100000')['crossings'] == []
    assert main(['critical', 'v', '--k', '100000']) == 0
    assert 'no crossing' in capsys.readouterr().out


def test_margin_is_the_seeds_gain_and_poles(capsys):
    out = run_json(capsys, 'margin')
    assert out['lambda_critical'] == pytest.approx(114.7755, abs=0.01)
    assert out['omega_crossover'] == pytest.approx(17.1309, abs=1e-3)
    assert out['real_axis_crossing'] == pytest.approx(-0.00871, abs=1e-5)
    assert near(out['closed_loop_poles'], 17.1309j) and near(out['closed_loop_poles'], -16.1761)
    # just either side of it, the nonlinear plant with that loop grows and decays
    lam = out['lambda_critical']
    assert _growth_nonlinear(ShimmyParams(), lam * 0.95, 4.0) > 0
    assert _growth_nonlinear(ShimmyParams(), lam * 1.05, 4.0) < 0


def test_tune(capsys):
    out = run_json(capsys, 'tune', '--factor', '5')
    assert out['lambda'] == pytest.approx(5 * 114.7757, rel=1e-5)
    assert out['shimmy_mode']['re'] < -1.0
    out = run_json(capsys, 'tune', '--zeta', '0.1')
    assert out['shimmy_mode']['zeta'] == pytest.approx(0.1, abs=1e-6)


def test_chart_growth_and_exact_boundary(capsys):
    out = run_json(capsys, 'chart', '--k', '40000:100000:5000', '--v', '5:30:5')
    g = np.array(out['growth'])
    assert g.shape == (6, 13)
    ks = np.array(out['x']['values'])
    assert np.all(g[:, ks < 65000] > 0) and np.all(g[:, ks > 67000] < 0)
    b = [pt['x'] for pt in out['boundary']]
    assert b and all(abs(x - 65873.0159) < 1 for x in b)


def test_response_matches_the_eigenvalue(capsys):
    out = run_json(capsys, 'response', '--duration', '4', '--delta0', '0.01')
    assert out['measured']['period_s'] == pytest.approx(out['predicted']['period_s'], rel=1e-3)
    assert out['measured']['growth'] == pytest.approx(out['predicted']['re'], abs=2e-3)


@pytest.mark.parametrize('argv', [
    ['eig'], ['sweep', 'sigma', '0.02:1:0.02', '--k', '100000'], ['critical', 'k'],
    ['margin'], ['chart', '--k-range', '10000:150000:10000', '--v-range', '1:50:7'],
    ['response', '--k', '30000'], ['sweep', 'lambda', '0:600:20']])
def test_plots_are_written(tmp_path, capsys, argv):
    png = tmp_path / 'fig.png'
    assert main(argv + ['--plot', str(png)]) == 0
    assert png.stat().st_size > 20000
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


@pytest.mark.parametrize('argv, words', [
    (['eig', '--k', '-1'], 'k must be > 0'),
    (['sweep', 'k', '100:10:5'], 'empty range'),
    (['sweep', 'q', '1:2:1'], "invalid choice: 'q'"),
    (['critical', 'k', '--min', '5', '--max', '1'], 'empty range'),
    (['chart', '--k-range', '1000:2000:500'], 'exactly two'),
    (['eig', '--k', '1000:2000:500'], 'takes a number here'),
    (['eig', '--k', 'stiff'], "invalid number value: 'stiff'"),
    (['tune'], 'one of the arguments'),
])
def test_bad_options_give_one_line_and_exit_2(argv, words):
    r = subprocess.run([sys.executable, '-m', 'shimmy_ros.cli.main', 'analyze'] + argv,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert 'Traceback' not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and words in r.stderr, r.stderr


def test_nonholonomic_critical_gain_matches_routh(capsys):
    # no-slip model: J s^3 + ((e-f) m v + lam) s^2 + e^2 k s + e k v = 0, J = Izz + m (e-f)^2;
    # Routh-Hurwitz puts the limit at lam = J v / e - (e - f) m v (= 1020 with Table 1)
    p = ShimmyParams()
    J = p.Izz + p.m * (p.e - p.f) ** 2
    expected = J * p.v / p.e - (p.e - p.f) * p.m * p.v
    out = run_json(capsys, 'margin', '--tyre-model', 'nonholonomic')
    assert out['lambda_critical'] == pytest.approx(expected, rel=1e-9)
    out = run_json(capsys, 'critical', 'lambda', '--tyre-model', 'nonholonomic', '--v', '20')
    assert out['crossings'][0]['value'] == pytest.approx(J * 20 / p.e - (p.e - p.f) * p.m * 20,
                                                         rel=1e-9)


def test_help_lists_one_spelling_of_each_option_the_dashed_one(capsys):
    """Issue 37: --help listed --tyre_peak_force and --tyre-peak-force, and --lambda LAM."""
    for cmd in ('eig', 'orbits', 'folds', 'basin'):
        with pytest.raises(SystemExit):
            main([cmd, '--help'])
        text = capsys.readouterr().out
        assert re.findall(r'--[a-z]+_[a-z_]+', text) == [], (cmd, text)
        assert '--tyre-peak-force TYRE_PEAK_FORCE' in text and '--lambda LAMBDA' in text
        assert ' LAM ' not in text and ' LAM\n' not in text
    # the table's own spelling is still taken
    # (response: the linear analyses refuse the Magic Formula's peak, they do not see it)
    argv = ('response', '--duration', '0.5', '--tyre-model', 'magic_formula')
    a = run_json(capsys, *argv, '--tyre_peak_force', '3000')
    b = run_json(capsys, *argv, '--tyre-peak-force', '3000')
    c = run_json(capsys, *argv)
    assert a == b != c


@pytest.mark.parametrize('module', ['shimmy_ros.recording.report', 'shimmy_ros.cli.analyze'])
def test_every_report_and_analyze_command_starts_without_scipy_optimize(module):
    """
    scipy.optimize takes half a second to import: only the commands that use it pay for it.

    Every rig's summary and every ``shimmy report`` import the report, every ``shimmy
    analyze`` the analyze command (issue 39 had put it on both paths at the top).
    """
    code = f'import sys, {module}; print(sorted(m for m in sys.modules ' \
        'if m.startswith("scipy.optimize")))'
    r = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.strip() == '[]', r.stdout + r.stderr
