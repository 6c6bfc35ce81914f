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

"""Issue 42, hostile pass: verdicts that claimed more than their checks covered."""
import numpy as np
import pytest
from shimmy_ros.cli.analyze import main


def run(capsys, *argv):
    """Return (exit code, stdout) of ``shimmy analyze argv``."""
    code = main(list(argv))
    return code, capsys.readouterr().out


# y0 0.3 m, Y0 1880 N at v 20, lambda 300, 250 N m: the kicks from 0.401 to 0.413 rad end in
# shimmy, between the threshold's 24 geometric kicks (0.34 and 0.5). Checked by Radau
# (rtol 1e-9) on relaxed_derivatives: delta0 0.407 keeps |delta| 0.2524 at 55-60 s with
# v_long >= 17.26 m/s; 0.395 and 0.42 die away (2e-6 rad at 55-60 s).
WINDOW = ('--v', '20', '--lambda', '300', '--torque-limit', '250', '--tyre-model',
          'magic_formula', '--y0', '0.3', '--Y0', '1880')


def test_basin_never_is_said_over_the_kicks_tried(capsys):
    """'no kick up to 0.5 rad ends in shimmy: the damper holds' rested on 24 kicks."""
    from shimmy_ros.model import batch
    from shimmy_ros.model.control import Damper
    from shimmy_ros.model.parameters import ShimmyParams
    p = ShimmyParams(v=20.0, tyre_model='magic_formula')
    kicks = np.array([0.395, 0.407, 0.42])
    res = batch.run(p, Damper(300.0, 250.0),
                    batch.initial_states(p, 3, kicks, 0.0, y0=0.3, Y0=1880.0), 20.0)
    assert list(np.asarray(res.shimmy)) == [False, True, False]   # the planted window
    assert not np.asarray(res.left_domain | res.ran_away).any()
    code, text = run(capsys, 'basin', *WINDOW)
    assert code == 0
    assert 'no kick up to' not in text   # the claim the window falsifies
    assert 'none of the 24 kicks tried from 0.0001 to 0.5 rad' in text
    assert 'not ruled out' in text


def test_critical_lambda_with_a_delay_finds_a_window_between_its_grid_values(capsys):
    """
    At 69.936 ms the loop is stable only for lambda in [778.56, 784.01].

    That lies between two of the 401 grid values (every 25): it once said "no crossing: the
    stability does not change".

    Reference (independent): the rightmost root of my own chi(s) = det(s I - A + lambda
    exp(-s tau) B c) from the seed's equations by hand, by Newton from a dense grid:
    +2.1e-5 at lambda 775, -3.8e-6 at 780, +4.1e-6 at 785.
    """
    code, text = run(capsys, 'critical', 'lambda', '--loop-delay', '0.069936')
    assert code == 0
    values = [float(line.split('lambda = ')[1].split()[0]) for line in text.splitlines()
              if line.startswith('crossing at')]
    assert values == [pytest.approx(778.563, abs=0.01), pytest.approx(784.012, abs=0.01)]
    assert 'stabilising' in text.splitlines()[1] and 'destabilising' in text.splitlines()[2]


def test_gains_on_axis_put_a_root_on_the_axis():
    """Each gain the exact D-subdivision gives has a root of chi at j omega (a dense check)."""
    from shimmy_ros.linear import loop_delay as ld
    from shimmy_ros.linear.delay_crossings import gains_on_axis
    from shimmy_ros.model.parameters import ShimmyParams
    p = ShimmyParams()
    gains = gains_on_axis(p, 0.05, 0.0, 10000.0)
    assert gains == [pytest.approx(199.642824, abs=1e-5), pytest.approx(3713.78791, abs=1e-4)]
    loop = ld.delayed_loop(p, 0.0, 0.0)
    w = np.linspace(0.01, 200.0, 400001)
    for g in gains:
        chi = np.polyval(loop.P, 1j * w) + g * np.exp(-0.05j * w) * np.polyval(loop.Q, 1j * w)
        size = np.abs(np.polyval(loop.P, 1j * w))
        assert np.min(np.abs(chi) / size) < 1e-3


def test_response_model_line_holds_the_torque_over_a_step_without_a_delay(capsys):
    """
    With no loop delay the run still holds each torque over its step.

    At --dt 0.01 the model line gave the undelayed -5.4100 +17.2726i beside a measured
    -5.5193 +17.7562i.

    Reference: my own chi (see above) with tau = dt / 2 = 5 ms: -5.5277 +17.7642i.
    """
    import json
    assert main(['response', '--lambda', '2000', '--duration', '6', '--dt', '0.01',
                 '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    assert out['predicted']['re'] == pytest.approx(-5.5277, abs=2e-3)
    assert out['predicted']['im'] == pytest.approx(17.7642, abs=2e-3)
    assert abs(out['predicted']['re'] - out['measured']['growth']) < 0.02
    assert abs(out['predicted']['im'] - out['measured']['omega']) < 0.02


@pytest.mark.parametrize('option', [('--from', '1'), ('--to', '1'), ('--speed', '0.5'),
                                    ('--fps', '5'), ('--scale', '3')])
def test_animation_options_without_animate_are_refused(capsys, option):
    """The response took --from/--to/--speed/--fps/--scale without --animate and ignored them."""
    code = main(['response', '--lambda', '573.9', '--duration', '0.5', *option])
    err = capsys.readouterr().err
    assert code == 2 and f'{option[0]} is an option of --animate' in err


def test_report_and_study_refuse_animation_options_without_animate(capsys):
    from shimmy_ros.cli import report, study
    assert report.main(['/nonexistent.mcap', '--fps', '5']) == 2
    assert '--fps is an option of --animate' in capsys.readouterr().err
    assert study.main(['--scale', '3']) == 2
    assert '--scale is an option of --animate' in capsys.readouterr().err


def test_basin_runs_the_no_slip_tyre(capsys):
    """The basin of the no-slip tyre gave a traceback (initial_states: index 4 of 4)."""
    code, text = run(capsys, 'basin', '--lambda', '300', '--torque-limit', '30',
                     '--tyre-model', 'nonholonomic', '--duration', '2')
    assert code == 0 and 'ends in shimmy' in text
    from shimmy_ros.linear.linearise import eigenvalues
    from shimmy_ros.model.parameters import ShimmyParams
    assert eigenvalues(ShimmyParams(tyre_model='nonholonomic'), 300.0)[0].real > 0   # always


@pytest.mark.parametrize('argv', [['--Y0', '100'], ['--y-dot0', '0.5'],
                                  ['--x', 'lambda=60:400:100', '--y', 'Y0=0:500:250']])
def test_basin_refuses_the_start_the_no_slip_tyre_does_not_take(capsys, argv):
    """Its y_dot and Y follow from the constraint: --Y0 100 was taken and ignored."""
    code = main(['basin', '--tyre-model', 'nonholonomic', '--duration', '2', *argv])
    err = capsys.readouterr().err
    assert code == 2 and 'the nonholonomic tyre does not take it' in err
    assert len(err.strip().splitlines()) == 1


def test_gain_delay_chart_judges_its_last_row(capsys):
    """
    The chart's last delay was the delay margin's tau_max, where its stable interval was cut.

    (tau < tau_max): lambda 400 at 400 ms was marked unstable inside 307.2-409.6 ms.

    Reference: my own chi's rightmost root there, -0.2453 +18.3254i (Newton from a dense
    grid; the argument principle, 4e5 samples an edge, counts 0 right of the axis).
    """
    import json
    assert main(['chart', '--lambda', '100:700:300', '--loop-delay', '0.36:0.4:0.02',
                 '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    assert out['y']['values'] == pytest.approx([0.36, 0.38, 0.4])
    assert [row[1] for row in out['stable']] == [True, True, True]   # lambda 400
    assert all(b['y'] <= 0.4 + 1e-12 for b in out['boundary'])
