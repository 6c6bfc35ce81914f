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

"""Issue 42, part 2: every flag an analysis takes changes its answer or is refused; the domain."""
import json
import math
import subprocess
import sys

import numpy as np
import pytest
from shimmy_ros.cli.analyze import main
from shimmy_ros.linear.brackets import bracketed_root


def run(capsys, *argv):
    """Return (exit code, stdout, stderr) of ``shimmy analyze argv``."""
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def run_json(capsys, *argv):
    code, out, err = run(capsys, *argv, '--json')
    assert code == 0, err
    return json.loads(out)


# ------------------------------------------------------------------ sweep --json speed

def test_sweep_with_a_crossing_imports_no_scipy_optimize():
    """The sweep's crossings are refined without scipy.optimize (half a second to import)."""
    code = ('import io, contextlib, sys; from shimmy_ros.cli.analyze import main\n'
            'with contextlib.redirect_stdout(io.StringIO()) as out:\n'
            '    assert main(["sweep", "lambda", "0:1000:0.1", "--json"]) == 0\n'
            'import json; c = json.loads(out.getvalue())["crossings"]\n'
            'print(len(c), c[0]["value"], sorted(m for m in sys.modules '
            'if m.startswith("scipy.optimize")))')
    r = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    n, value, modules = r.stdout.split(' ', 2)
    assert n == '1' and modules.strip() == '[]', r.stdout
    assert float(value) == pytest.approx(114.7757, abs=1e-4)   # the seed's critical gain


def test_bracketed_root_agrees_with_brent():
    """The shared regula falsi against scipy's brentq, an independent bracketed method."""
    from scipy.optimize import brentq
    for f, a, b in [(lambda x: math.cos(x) - x, 0.0, 1.0), (lambda x: x ** 3 - 2, 0.0, 4.0),
                    (lambda x: math.exp(x) - 1e6, 0.0, 20.0), (lambda x: x - 1e-9, -1.0, 1.0)]:
        got = bracketed_root(f, a, b, xtol=1e-14)
        assert got == pytest.approx(brentq(f, a, b, xtol=1e-15), abs=1e-13)


# ------------------------------------------------------------------ the loop's delay taken

def _measured_growth(k: float, lam: float, tau: float) -> float:
    """Return the growth rate [1/s] of a small run of the plant's own integrator, delayed."""
    from shimmy_ros.linear.modes import measure_shimmy
    from shimmy_ros.model.control import Damper
    from shimmy_ros.model.equations import DELTA
    from shimmy_ros.model.parameters import ShimmyParams
    from shimmy_ros.model.simulator import simulate
    t, x = simulate(ShimmyParams(k=k), 6.0, delta0=1e-4, damper=Damper(lam, delay=tau))
    sel = t > 1.0
    return measure_shimmy(t[sel], x[sel, DELTA]).growth


def test_critical_k_takes_the_loop_delay(capsys):
    """Issue 42: 33835.89 N/m was the answer with no delay; with 50 ms it is near 40042."""
    out = run_json(capsys, 'critical', 'k', '--lambda', '573.9', '--loop-delay', '0.05')
    assert out['loop_delay'] == 0.05
    [c] = out['crossings']
    assert c['value'] == pytest.approx(40042.1, abs=0.5) and c['direction'] == 'stabilising'
    assert abs(c['root_on_axis']['re']) < 1e-8
    # the plant's own integrator, a small run either side (the rig's half-step hold aside)
    assert _measured_growth(0.9 * c['value'], 573.9, 0.05) > 0
    assert _measured_growth(1.1 * c['value'], 573.9, 0.05) < 0


def test_critical_lambda_takes_the_loop_delay(capsys):
    """At 50 ms the loop is stable only for lambda in [199.64, 3713.79]: two crossings."""
    out = run_json(capsys, 'critical', 'lambda', '--loop-delay', '0.05', '--min', '50',
                   '--max', '5000')
    values = [c['value'] for c in out['crossings']]
    assert values == pytest.approx([199.643, 3713.79], abs=0.01)
    assert [c['direction'] for c in out['crossings']] == ['stabilising', 'destabilising']
    # independent: the delay margin at each gain is the delay itself
    from shimmy_ros.linear.loop_delay import delay_margin
    from shimmy_ros.model.parameters import ShimmyParams
    for lam in values:
        assert delay_margin(ShimmyParams(), lam).margin == pytest.approx(0.05, abs=1e-9)


def test_critical_loop_delay_refuses_a_delay_given_too(capsys):
    code, _, err = run(capsys, 'critical', 'loop_delay', '--lambda', '573.9',
                       '--loop-delay', '0.05')
    assert code == 2 and len(err.strip().splitlines()) == 1


def test_chart_takes_the_loop_delay(capsys):
    """Issue 42: the chart with --loop-delay 0.09 was byte-identical to the one without."""
    argv = ['chart', '--k', '20000:100000:20000', '--v', '5:15:5', '--lambda', '573.9']
    plain = run_json(capsys, *argv)
    delayed = run_json(capsys, *argv, '--loop-delay', '0.09')
    assert delayed['growth'] != plain['growth'] and delayed['disagree'] == []
    g = np.array(delayed['growth'])
    assert np.array_equal(np.array(delayed['stable']), g < 0)
    # the rightmost root at v = 10 m/s (the model's default), against the plant's integrator
    row = delayed['y']['values'].index(10.0)
    i = int(np.argmax(g[row]))
    k = delayed['x']['values'][i]
    assert _measured_growth(k, 573.9, 0.09) == pytest.approx(g[row][i], abs=0.1)


# ------------------------------------------------------------------ every option taken or refused

#: a command, and a second value of each option it shares with the others
BASES = {'eig': ['eig', '--lambda', '300'], 'margin': ['margin', '--lambda', '300'],
         'tune': ['tune', '--factor', '2'],
         'chart': ['chart', '--k', '20000:100000:80000', '--v', '5:15:10', '--lambda', '50']}
SECOND = {'lambda': '120', 'torque_limit': '30', 'loop_delay': '0.02',
          'loop_delay_jitter': '0.005', 'answer_loss': '0.3'}


def _options():
    from shimmy_ros.model import control, parameters
    out = [(n, str(getattr(parameters.DEFAULTS, n) * 1.1 or 0.1)) for n in parameters.NUMERIC]
    out += [(n, SECOND[n]) for n in control.NAMES] + [('torque_limit', '0')]
    return out + [('tyre_model', t) for t in parameters.TYRE_MODELS if t != 'relaxed']


@pytest.mark.parametrize('cmd', sorted(BASES))
def test_every_shared_option_changes_the_answer_or_is_refused(capsys, cmd):
    """Issue 42: a flag taken and ignored (the delay in chart, the torque limit in eig, ...)."""
    code, base, err = run(capsys, *BASES[cmd])
    assert code == 0, err
    ignored = []
    for name, value in _options():
        argv = list(BASES[cmd])
        option = '--' + name.replace('_', '-')
        if option in argv:
            argv[argv.index(option) + 1] = value
        else:
            argv += [option, value]
        code, out, err = run(capsys, *argv)
        if code == 0 and out == base:
            ignored.append(f'{option} {value}')
        if code == 2:
            assert len(err.strip().splitlines()) == 1, err
    assert not ignored, f'{cmd} took and ignored: {", ".join(ignored)}'


@pytest.mark.parametrize('argv', [
    ['sweep', 'k', '20000:100000:5000', '--k', '66000'],
    ['critical', 'lambda', '--lambda', '50'],
    ['critical', 'k', '--torque-limit', '30'],
    ['critical', 'k', '--answer-loss', '0.3'],
    ['sweep', 'k', '20000:100000:5000', '--loop-delay-jitter', '0.005'],
    ['sweep', 'k', '20000:100000:5000', '--tyre-model', 'magic_formula'],
    ['eig', '--tyre-contact-half-length', '0.11'],
    ['compare-tyres', '--tyre-model', 'nonholonomic'],
    ['compare-tyres', '--loop-delay', '0.05'],
    ['compare-tyres', '--v', '11'],
    ['compare-tyres', '--torque-limit', '30'],
    ['compare-tyres', '--answer-loss', '0.3'],
    ['compare-tyres', '--tyre-peak-force', '3000'],
    ['orbits', 'lambda', '0:400:10', '--lambda', '50'],
    ['orbits', 'lambda', '0:400:10', '--answer-loss', '0.3'],
    ['folds', 'lambda', '150:1000:50', 'torque_limit', '--loop-delay-jitter', '0.005'],
    ['basin', '--x', 'lambda=60:400:100', '--y', 'delta0=0.01:0.05:0.02', '--lambda', '50'],
    ['eig', '--loop-delay', '0.05'],   # no gain: nothing to delay
    ['response', '--answer-loss', '0.5'],   # nor to lose
    ['response', '--loop-delay', '0.05', '--lambda', '300', '--torque-limit', '0'],
    ['tune', '--factor', '2', '--plot', 'tune.png'],
    ['tune', '--zeta', '0.1', '--torque-limit', '0'],
    ['critical', 'k', '--lambda', '300', '--loop-delay', '0.05', '--tyre-model',
     'stretched_string'],
    ['critical', 'loop_delay', '--lambda', '573.9', '--plot', 'critical.png'],
])
def test_an_option_not_seen_is_refused_in_one_line(capsys, argv):
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == '' and len(err.strip().splitlines()) == 1, (code, err)
    assert 'Traceback' not in err


# ------------------------------------------------------------------ response

def test_response_takes_the_lost_answers(capsys):
    """Issue 42: --answer-loss 1.0 gave the damped decay; no answer at all is the open loop."""
    lost = run_json(capsys, 'response', '--lambda', '300', '--answer-loss', '1.0')
    assert lost['measured']['growth'] == pytest.approx(0.3462, abs=2e-3)   # the seed's k=60000
    assert lost['predicted'] is None and 'lost' in lost['predicted_note']
    some = run_json(capsys, 'response', '--lambda', '300', '--answer-loss', '0.5')
    plain = run_json(capsys, 'response', '--lambda', '300')
    assert plain['measured']['growth'] < 0 and some['measured'] != plain['measured']


def test_response_takes_the_jitter_and_its_seed(capsys):
    argv = ('response', '--lambda', '300', '--loop-delay', '0.075', '--loop-delay-jitter', '0.01')
    a, b = run_json(capsys, *argv), run_json(capsys, *argv, '--loop-seed', '3')
    c = run_json(capsys, 'response', '--lambda', '300', '--loop-delay', '0.075')
    assert a['measured'] != b['measured'] and a['measured'] != c['measured']
    assert a['predicted'] is None and 'jitter' in a['predicted_note']
    code, _, err = run(capsys, 'response', '--loop-seed', '3')
    assert code == 2 and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize('dt', ['0.001', '0.01'])
def test_response_model_line_takes_the_delay(capsys, dt):
    """Issue 42: with 75 ms the model line said -1.3673 beside a measured +0.22."""
    out = run_json(capsys, 'response', '--lambda', '300', '--loop-delay', '0.075', '--dt', dt)
    measured, model = out['measured']['growth'], out['predicted']['re']
    assert measured > 0 and model > 0
    # the run's delay: whole steps (8 of 10 ms at 0.01) and half a step for the hold
    assert model == pytest.approx(measured, abs=2e-3)
    assert out['predicted']['im'] == pytest.approx(out['measured']['omega'], abs=2e-3)


def test_response_says_where_the_run_leaves_the_domain(capsys):
    """Issue 42: max|delta| 1.22 and no word of the domain; the batch (study) says 0.514 s."""
    from shimmy_ros.model import batch
    from shimmy_ros.model.control import Damper
    from shimmy_ros.model.parameters import ShimmyParams
    argv = ['response', '--tyre-model', 'magic_formula', '--v', '10', '--lambda', '300',
            '--torque-limit', '30', '--y0', '0.6', '--duration', '10']
    out = run_json(capsys, *argv)
    assert out['domain']['left'] and out['domain']['first_s'] == pytest.approx(0.514, abs=2e-3)
    p = ShimmyParams(tyre_model='magic_formula', v=10.0)
    res = batch.run(p, Damper(300.0, 30.0), batch.initial_states(p, 1, 0.01, y0=0.6), 10.0)
    assert res.domain_exit_s[0] == pytest.approx(out['domain']['first_s'], abs=2e-3)
    assert out['measured'] is None or out['measured']['fit_until_s'] <= out['domain']['first_s']
    code, text, _ = run(capsys, *argv)
    assert 'outside the domain from t = 0.514 s' in text and 'WARNING: the contact point' in text
    plain = run_json(capsys, 'response')
    assert plain['domain'] == {'left': False}


# ------------------------------------------------------------------ basin

BASIN = ('basin', '--v', '20', '--lambda', '300', '--torque-limit', '300', '--duration', '4')


def test_basin_threshold_takes_the_rest_of_the_start(capsys):
    """Issue 42: the threshold mode ignored --y0, --y-dot0 and --Y0."""
    plain = run_json(capsys, *BASIN)
    assert plain['status'] == 'threshold'
    for option, value in (('--y0', '0.05'), ('--y-dot0', '0.5'), ('--Y0', '500')):
        moved = run_json(capsys, *BASIN, option, value)
        assert moved['delta0'] != plain['delta0'], option


def test_basin_threshold_says_when_the_kicks_leave_the_domain(capsys):
    """Issue 42: 'every kick ... ends in shimmy' where every run leaves the domain."""
    from shimmy_ros.model.control import Damper
    from shimmy_ros.model.domain import domain_exit
    from shimmy_ros.model.equations import DELTA, longitudinal_speed, Y_DOT
    from shimmy_ros.model.parameters import ShimmyParams
    from shimmy_ros.model.simulator import simulate
    out = run_json(capsys, *BASIN, '--delta-dot0', '8')
    assert out['status'] == 'unknown' and out['delta0'] is None and 'domain' in out['reason']
    assert out['linear_growth'] < 0   # the straight run is stable: its verdict would not do
    code, text, _ = run(capsys, *BASIN, '--delta-dot0', '8')
    assert text.startswith('verdict unknown') and 'ends in shimmy' not in text
    # the plant's single run of the smallest kick, watched on: it leaves the domain
    p = ShimmyParams(v=20.0)
    t, x = simulate(p, 4.0, delta0=out['first_kick_outside'], delta_dot0=8.0,
                    damper=Damper(300.0, 300.0))
    assert domain_exit(t, longitudinal_speed(x[:, Y_DOT], x[:, DELTA], p)) is not None


def test_basin_threshold_refuses_what_only_a_map_takes(capsys):
    for extra in (['--delta0', '0.02'], ['--workers', '2'], ['--plot', '/tmp/basin.png']):
        code, _, err = run(capsys, *BASIN, *extra)
        assert code == 2 and len(err.strip().splitlines()) == 1, extra
    code, _, err = run(capsys, 'basin', '--x', 'lambda=60:400:100', '--y',
                       'delta0=0.01:0.05:0.02', '--max-kick', '0.3')
    assert code == 2 and len(err.strip().splitlines()) == 1


def test_basin_map_with_a_delay_judges_by_the_delayed_loop():
    """The map's linear verdict is the delayed loop's (it was the undelayed one's)."""
    from shimmy_ros.linear.loop_delay import delay_margin
    from shimmy_ros.model.control import Damper
    from shimmy_ros.model.parameters import ShimmyParams
    from shimmy_ros.nonlinear import basin
    p = ShimmyParams()
    m = basin.basin_map(p, Damper(573.9, delay=0.09), 'lambda', [573.9, 1000.0], 'delta0',
                        [0.001], duration=4.0)
    for lam, g in zip((573.9, 1000.0), m.growth[0]):
        # independent: the delay margin's intervals say the same
        stable = any(a <= 0.09 < b for a, b in delay_margin(p, lam).stable_intervals)
        assert (g < 0) == stable
    assert m.growth[0][0] > 0 and m.shimmy[0][0]   # 90 ms is past 573.9's delay margin


def test_eig_with_a_delay_draws_its_roots(capsys, tmp_path):
    path = tmp_path / 'eig.png'
    code, out, err = run(capsys, 'eig', '--lambda', '300', '--loop-delay', '0.05', '--plot',
                         str(path))
    assert code == 0 and path.stat().st_size > 1000, err


def test_delayed_chart_through_no_gain(capsys):
    """A row of the chart at lambda = 0: the open loop's crossing in k (the seed's 65873)."""
    out = run_json(capsys, 'chart', '--k', '20000:100000:20000', '--lambda', '0:600:300',
                   '--loop-delay', '0.05')
    at_zero = [b['x'] for b in out['boundary'] if b['y'] == 0.0]
    assert at_zero == pytest.approx([65873.0159], abs=1e-3) and out['disagree'] == []


def test_response_says_whether_the_torque_limit_was_reached(capsys):
    """--torque-limit changes a response's answer: the limit reached, or not (the run said)."""
    low = run_json(capsys, 'response', '--lambda', '50', '--duration', '2', '--torque-limit', '3')
    high = run_json(capsys, 'response', '--lambda', '50', '--duration', '2',
                    '--torque-limit', '30')
    assert low['saturated'] and not high['saturated']
    # the law's demand: lambda times the largest fork rate of the run (5.28 N m here)
    assert high['peak_torque_demand'] == pytest.approx(5.276, abs=0.01)
    assert low['measured'] != high['measured']


@pytest.mark.parametrize('argv, says', [
    (['tune', '--factor', 'inf'], '--factor must be a finite number > 0'),
    (['tune', '--factor', 'nan'], '--factor must be a finite number > 0'),
    (['chart', '--k', '20000:100000:20000', '--v', '5:15:5', '--k-range', '20000:90000:35000'],
     'give the same axis twice'),
])
def test_a_value_it_cannot_use_is_refused_in_one_line(capsys, argv, says):
    """Property tests found these: an infinite factor failed in numpy; --k-range was dropped."""
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert says in err and 'Traceback' not in err and len(err.strip().splitlines()) == 1, err
