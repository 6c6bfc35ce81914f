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
The rig's and the report's delay verdicts, and the loop lag per segment (issue 42, part 3).

- The rig's verdict is the measurement's: with every answer lost the fork runs open loop
  and grows at the seed's +0.3462 1/s (its eigenvalue at k = 60000), whatever the nominal
  delayed loop's root says; the model is said not to describe the run.
- A delay past the margin can be stable again: at lambda 573.9 a delay of 360 ms lies in
  the interval 311.4-402.3 ms of ``analyze margin``; the rig decays there, as the sampled
  loop's root (-1.6399 1/s) says. A delay of 200 ms lies between the intervals and warns.
- The loop lag of each segment: a live change of loop_delay from 0 to 50 ms reads 0 and
  50 ms, in the report and in identify (``--segment 2``, ``--from``/``--to``), none below 0.
- One rule for a lag that explains the torque poorly (jitter): report and identify alike.
"""
import json
import re
import subprocess
import sys

import numpy as np
import pytest
from shimmy_ros.identification.loop_lag import loop_lag, MIN_R2
from shimmy_ros.linear import loop_delay as ld
from shimmy_ros.linear import sampled_loop as sl
from shimmy_ros.linear.linearise import shimmy_eigenvalue
from shimmy_ros.model.parameters import ShimmyParams

SHIMMY = [sys.executable, '-m', 'shimmy_ros.cli.main']
P = ShimmyParams()
LAM = 573.9


def shimmy(*args, timeout=300):
    return subprocess.run(SHIMMY + [str(a) for a in args], capture_output=True, text=True,
                          timeout=timeout)


def lockstep_rig(tmp_path, name, seconds, *params):
    out = tmp_path / f'{name}.mcap'
    args = ['rig', '--ros-args', '-p', 'real_time_factor:=0.0', '-p', f'duration:={seconds}',
            '-p', f'lambda:={LAM}', '-p', f'output:={out}', '-p', 'answer_timeout:=5.0']
    for p in params:
        args += ['-p', p]
    r = shimmy(*args)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    return r.stdout, out


def test_the_rigs_verdict_is_the_measurements_where_every_answer_is_lost(tmp_path):
    text, _ = lockstep_rig(tmp_path, 'lost', 4, 'loop_delay:=0.02', 'answer_loss:=1.0',
                           'loop_seed:=3')
    line = next(x for x in text.splitlines() if x.startswith('last segment:'))
    found = re.search(r'measured growth ([-+][\d.]+) 1/s over ([\d.]+) to ([\d.]+) s: (.*?);',
                      line)
    assert found, line
    # no torque ever applied: the open loop, whose root is the seed's +0.3462 at k = 60000
    assert float(found.group(1)) == pytest.approx(shimmy_eigenvalue(P, 0.0).real, abs=2e-3)
    assert float(found.group(1)) == pytest.approx(0.3462, abs=2e-3)
    assert found.group(4) == 'unstable (shimmy grows)', line
    assert 'stable (shimmy decays)' not in line
    # the nominal loop's root (20 steps, the sampled loop) beside it, said not to describe it
    nominal = sl.sampled_roots(P, LAM, 20).shimmy.real
    assert f'model {nominal:+.4f} 1/s' in line and nominal < 0
    assert 'does not describe this run: 100% of the answers lost' in line


@pytest.mark.parametrize('delay, inside', [(0.36, True), (0.2, False)])
def test_a_delay_is_judged_by_the_stable_intervals_and_the_sampled_loop(tmp_path, delay,
                                                                        inside):
    text, out = lockstep_rig(tmp_path, f'd{delay}', 6, f'loop_delay:={delay}',
                             'delta0:=0.001')
    steps = round(delay * 1000)
    sampled = sl.sampled_roots(P, LAM, steps)
    stable = bool(np.max(np.abs(sampled.z)) < 1)
    assert stable == inside   # the independent check: the rig's loop as it steps
    intervals = ld.delay_margin(P, LAM).stable_intervals
    assert any(a <= steps / 1000 < b for a, b in intervals) == inside
    report = shimmy('report', out).stdout
    for said in (text, report):
        assert "with a loop_delay the model is the delayed loop's root as the plant steps" in said
        line = next(x for x in said.splitlines() if 'delay margin 69.16 ms' in x)
        if inside:
            assert 'past its margin' not in line and 'WARNING' not in line, line
            assert 'inside the delays where the loop is stable again (311.4 to 402.3 ms)' \
                in line, line
            assert '41.84 ms left to its end' in line, line
        else:
            assert line.startswith('WARNING') and 'past its margin' in line, line
            assert 'unstable (from 69.16 ms to 311.4 ms' in line, line
    if inside:   # and the run decays as the sampled root says
        assert sampled.shimmy.real == pytest.approx(-1.6399, abs=1e-4)
        seg = json.loads(shimmy('report', out, '--json').stdout)['segments'][0]
        assert seg['predicted']['re'] == pytest.approx(sampled.shimmy.real, rel=1e-9)
        assert seg['delay']['sampled_stable'] is True


def test_the_verdict_is_unknown_where_the_intervals_and_the_sampled_loop_disagree():
    from shimmy_ros.recording import delay_report as dr

    class Seg:
        parameters = {'lambda': LAM}
    d = {'loop_delay': 0.068, 'steps': 68, 'dt': 0.001, 'jitter': 0.0, 'answer_loss': 0.0,
         'delay_margin': 0.06916, 'omega': 18.86, 'stable_intervals': [[0.0, 0.06916]],
         'sampled_stable': False}
    line = dr._margin_line(Seg(), d, {})
    assert 'verdict unknown' in line and 'leave' in line
    assert not line.startswith('WARNING') and 'lockstep' not in line


def test_a_delay_under_a_step_and_the_string_tyres_delay_are_reported(tmp_path):
    """A loop_delay that rounds to 0 steps, and the string tyre's: once a KeyError."""
    # under half a step: 0 whole steps, the undelayed loop's eigenvalue is the model
    text, _ = lockstep_rig(tmp_path, 'x', 1, 'record:=false', 'loop_delay:=0.0004')
    line = next(x for x in text.splitlines() if x.startswith('last segment:'))
    assert f'model {shimmy_eigenvalue(P, LAM).real:+.4f} 1/s' in line, line
    text, out = lockstep_rig(tmp_path, 'y', 1, 'loop_delay:=0.02',
                             'tyre_model:=stretched_string')
    line = next(x for x in text.splitlines() if x.startswith('last segment:'))
    assert 'no model root: the loop of the stretched_string tyre with a delay' in line, line
    assert 'measured growth' in line and 'delay margin 72.61 ms' in text
    row = next(x for x in text.splitlines() if x.strip().startswith('1 '))
    assert 'nan' not in row and row.split('|')[2].split() == ['-', '-'], row
    seg = json.loads(shimmy('report', out, '--json').stdout)['segments'][0]
    assert seg['predicted']['re'] is None and 'no model root' in seg['predicted']['reason']


def live_change_recording(shimmy_rig):
    """Lockstep: 3.6 s without delay, then loop_delay 50 ms live for 10.4 s."""
    from rclpy.parameter import Parameter
    from shimmy_ros.nodes.controller import ControllerNode
    shimmy_rig.add_node(ControllerNode(parameter_overrides=[Parameter('lambda', value=LAM)]))
    shimmy_rig.run(3.6)
    shimmy_rig.set_parameters(loop_delay=0.05)
    shimmy_rig.run(10.4)
    shimmy_rig.plant.close_recording()
    return shimmy_rig.path


@pytest.mark.shimmy_rig(delta0=0.02)
def test_the_loop_lag_is_read_per_segment(shimmy_rig):
    path = live_change_recording(shimmy_rig)
    report = shimmy('report', path).stdout
    seg1 = re.search(r'segment 1 \(injected loop_delay 0 ms\): loop delay from the data: '
                     r'.*so a loop delay of ([\d.]+) ms \(95% ([-\d.]+) to ([\d.]+) ms\)', report)
    seg2 = re.search(r'segment 2 \(injected loop_delay 50 ms\): loop delay from the data: '
                     r'.*so a loop delay of ([\d.]+) ms \(95% ([-\d.]+) to ([\d.]+) ms\)', report)
    assert seg1 and seg2, report
    assert float(seg1.group(1)) <= 0.5 and float(seg1.group(2)) >= 0.0   # clipped, said so
    assert 'clipped at 0' in next(x for x in report.splitlines() if x.startswith('segment 1 ('))
    lo, hi = float(seg2.group(2)), float(seg2.group(3))
    assert abs(float(seg2.group(1)) - 50.0) <= 0.5 and lo <= 50.0 <= hi
    for args in (['--segment', '2'], ['--from', '4', '--to', '14']):
        fit = json.loads(shimmy('identify', path, '--params', 'k', '--max-seconds', '2',
                                '--json', *args).stdout)
        lag = fit['loop_delay']
        assert abs(lag['loop_delay'] - 0.05) <= 5e-4, (args, lag)
        assert lag['interval'][0] <= 0.05 <= lag['interval'][1] and lag['lag']['r2'] > 0.999
        assert fit['segments'][0]['loop_delay'] == lag
    # over the whole run: each stretch its own, none at the top
    whole = json.loads(shimmy('identify', path, '--params', 'k', '--max-seconds', '2',
                              '--json').stdout)
    got = [s['loop_delay']['loop_delay'] for s in whole['segments']]
    assert got[0] == pytest.approx(0.0, abs=5e-4) and got[1] == pytest.approx(0.05, abs=5e-4)
    assert whole['loop_delay'] is None and 'stretches' in whole['loop_delay_reason']


def test_one_rule_declines_a_lag_that_explains_the_torque_poorly(tmp_path):
    text, out = lockstep_rig(tmp_path, 'jitter', 6, 'loop_delay:=0.02',
                             'loop_delay_jitter:=0.05', 'loop_seed:=3')
    report = shimmy('report', out).stdout
    assert re.search(r'loop delay from the data: not read: the best lag .* explains the torque '
                     rf'poorly \(R\^2 0\.\d+, at most {MIN_R2:g}\)', report), report
    assert 'so a loop delay of' not in report
    fit = json.loads(shimmy('identify', out, '--params', 'k', '--max-seconds', '2',
                            '--json').stdout)
    lag = fit['loop_delay']
    assert lag['loop_delay'] is None and lag['interval'] is None and 'poorly' in lag['reason']
    assert lag['lag']['r2'] <= MIN_R2
    # the last segment's verdict is the measurement's, the model said not to describe it
    line = next(x for x in text.splitlines() if x.startswith('last segment:'))
    assert "the nominal loop's, which does not describe this run: the delay's jitter" in line


def test_the_lag_of_pieces_pairs_no_sample_across_a_gap():
    """Two pieces with their own gains: the lag is theirs, not a shift across the cut."""
    rng = np.random.default_rng(1)
    t = np.arange(4000) * 1e-3
    rate = np.convolve(rng.standard_normal(4000), np.ones(20) / 20, mode='same')
    torque = np.zeros(4000)
    torque[7:] = -300.0 * rate[:-7]                      # 7 samples of lag
    torque[2000:] = np.r_[np.zeros(7), -900.0 * rate[2000:-7]]   # another gain after the cut
    pieces = (t >= 2.0).astype(int)
    lag = loop_lag(t, rate, torque, pieces=pieces)
    assert lag.lag == pytest.approx(7e-3, abs=1e-4) and lag.r2 > 0.999
    assert lag.gain == pytest.approx(600.0, rel=1e-3)    # the mean of 300 and 900, by samples
    # a lag under the plant's step is no delay: clipped at 0, and said
    d = loop_lag(t, rate, -300.0 * rate).delay(1e-3)
    assert d.value == 0.0 and d.low == 0.0 and d.clipped and 'clipped at 0' in d.text()


def test_the_verdict_line_says_where_the_model_disagrees_or_nothing_was_measured():
    from shimmy_ros.nodes.rig import last_segment_lines
    from shimmy_ros.recording.report import Segment
    seg = Segment(t_start=1.0, t_end=5.0, parameters={}, all_parameters={},
                  measured={'growth': 0.05, 'omega': 17.0, 'quality': 0.99, 'ok': True},
                  predicted={'re': -0.5, 'im': 17.0})
    line, = last_segment_lines(seg)
    assert line.startswith('last segment: measured growth +0.0500 1/s over 1.000 to 5.000 s: '
                           'unstable (shimmy grows); model -0.5000 1/s: the model disagrees '
                           '(stable (shimmy decays))'), line
    seg.measured = {'growth': -1.0, 'omega': 17.0, 'quality': 0.5, 'ok': False}
    line, = last_segment_lines(seg)
    assert 'no growth measured, verdict unknown; model -0.5000 1/s' in line
    assert 'stable (shimmy' not in line


def test_the_lag_profile_by_fft_is_the_direct_fits_and_a_long_recording_is_quick():
    import time
    from shimmy_ros.identification.loop_lag import fit_at, residual_profile
    rng = np.random.default_rng(2)
    n = 5000
    t = np.arange(n) * 1e-3
    rate = np.convolve(rng.standard_normal(n), np.ones(30) / 30, mode='same')
    torque = np.r_[np.zeros(12), -500.0 * rate[:-12]] + 0.5 * rng.standard_normal(n)
    use = np.abs(torque) < 0.9 * np.abs(torque).max()
    label = np.cumsum(np.r_[True, (t[1:] > 3.0) != (t[:-1] > 3.0)])   # two pieces
    profile = residual_profile(rate, torque, use, label, 200)
    fits = [fit_at(rate, torque, use, label, k) for k in range(201)]
    direct = np.array([f[0] / f[4] for f in fits])   # the residual variance of each
    assert np.max(np.abs(profile - direct)) <= 1e-10 * direct.max()
    assert int(np.argmin(direct)) == 12
    # ten minutes at 1 kHz: once 72 s a segment (500 least-squares fits of 600,000 samples)
    n = 600_000
    t = np.arange(n) * 1e-3
    rate = np.convolve(rng.standard_normal(n), np.ones(20) / 20, mode='same')
    start = time.perf_counter()
    lag = loop_lag(t, rate, np.r_[np.zeros(7), -300.0 * rate[:-7]])
    assert time.perf_counter() - start < 15.0
    assert lag.lag == pytest.approx(7e-3, abs=1e-6) and lag.gain == pytest.approx(300.0)


def test_identify_says_why_there_is_no_loop_delay_where_no_torque_was_applied(tmp_path):
    _, out = lockstep_rig(tmp_path, 'open', 2, 'answer_loss:=1.0')
    fit = json.loads(shimmy('identify', out, '--params', 'k', '--max-seconds', '1',
                            '--json').stdout)
    assert fit['loop_delay'] is None and 'no torque applied' in fit['loop_delay_reason']


def test_a_bad_sample_every_few_does_not_pull_the_lag_to_the_pieces_length():
    """Pieces of 24 samples: the longer the lag, the fewer pairs, the smaller the raw sum."""
    rng = np.random.default_rng(3)
    n = 20000
    t = np.arange(n) * 1e-3
    rate = np.convolve(rng.standard_normal(n), np.ones(20) / 20, mode='same')
    torque = np.r_[np.zeros(7), -300.0 * rate[:-7]] + 0.01 * rng.standard_normal(n)
    rate[::25] = np.nan
    lag = loop_lag(t, rate, torque)
    assert lag.lag == pytest.approx(7e-3, abs=2e-4) and lag.r2 > 0.99, lag
    assert lag.gain == pytest.approx(300.0, rel=0.01)
