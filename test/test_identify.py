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
shimmy identify: parameters with confidence from recordings made by the plant's own code.

Recordings come from :class:`shimmy_ros.model.simulator.Simulator` (what the plant node steps) at
1 kHz, with Gaussian noise of 1% of each signal's amplitude added to the positions, as a
rig's sensors would give them; the CLI tests write them as MCAP with the project's writer.
"""
import json
import math
import subprocess
import sys

import numpy as np
import pytest
from recordings import simulate_run
from shimmy_ros.identification import fit, intervals, models, problem
from shimmy_ros.linear.linearise import shimmy_eigenvalue
from shimmy_ros.model.control import Damper
from shimmy_ros.model.parameters import ShimmyParams
from shimmy_ros.recording.bag import BagWriter, qos_entry
from shimmy_ros.wire.cdr import JointStateWire

NAMES = ['k', 'sigma', 'C']


def write_mcap(path, t, y, delta, torque, names=('king_pin_lateral', 'fork_steer'),
               plant=None):
    """Write the states as MCAP; ``plant``: the plant's parameters snapshot to record."""
    w = BagWriter(path)
    w.add_topic('/joint_states', 'sensor_msgs/msg/JointState', [qos_entry(1, 1000, 1, 2)])
    wire = JointStateWire(list(names))
    t0 = 1_700_000_000_000_000_000
    if plant:
        w.add_parameters('/plant', plant, t0)
    for ti, yi, di, Ti in zip(t, y, delta, torque):
        ns = t0 + int(round(ti * 1e9))
        data = wire.pack(ns // 10**9, ns % 10**9, [yi, di], [0.0, 0.0], [0.0, Ti])
        w.write('/joint_states', data, ns, ns)
    w.close()


def identify(*args):
    out = subprocess.run([sys.executable, '-m', 'shimmy_ros.cli.identify', *map(str, args)],
                         capture_output=True, text=True, timeout=300)
    return out


def periods(p, seconds):
    """Periods of the shimmy mode the run shows: until it has decayed to 5%, if it does."""
    s = complex(shimmy_eigenvalue(p))
    if s.real < 0:
        seconds = min(seconds, math.log(20.0) / -s.real)
    return seconds * s.imag / (2 * math.pi)


@pytest.mark.parametrize('tyre_model, n_dyn', [('relaxed', 5), ('magic_formula', 5),
                                               ('nonholonomic', 3)])
def test_a_small_batch_in_floats_steps_as_the_batch_by_numpy(tyre_model, n_dyn):
    # up to BY_COLUMN models are stepped one at a time by RK4 written out for 5 and 3 states,
    # more by numpy over the batch: the same steps, to the last bits of sin and arctan
    N = models.BY_COLUMN + 1
    p = ShimmyParams().with_(tyre_model=tyre_model, k=np.linspace(40000.0, 90000.0, N))
    x0 = np.zeros((n_dyn, N))
    x0[n_dyn // 2] = 0.05   # delta [rad]
    t = np.linspace(0.0, 1.0, 1001)
    torque = 50.0 * np.sin(20.0 * t)
    by_numpy = models.simulate_batch(p, x0, t, torque)
    small = models.simulate_batch(p.with_(k=p.k[:-1]), x0[:, :-1], t, torque)
    scale = np.abs(by_numpy).max(axis=(1, 2))[:, None, None]
    assert np.all(np.abs(small - by_numpy[:, :-1]) <= 1e-12 * scale)
    assert np.abs(by_numpy[n_dyn // 2]).max() > 0.01   # the fork swings: not a trivial match


def test_randomised_rigs_true_values_in_their_intervals_and_within_2_percent():
    rng = np.random.default_rng(20261213)
    inside, trials = dict.fromkeys(NAMES, 0), 0
    for trial in range(10):
        true = {n: ShimmyParams().as_dict()[n] * float(np.exp(rng.uniform(-0.4, 0.4)))
                for n in NAMES}
        p = ShimmyParams(**true)
        # the oscillation ends near 0.05 rad, whether it grows or decays (a linear regime)
        growth = complex(shimmy_eigenvalue(p)).real
        delta0 = min(0.02, 0.05 * math.exp(-4.0 * growth))
        t, y, d, T = simulate_run(p, delta0=delta0, seed=trial, rate=1000.0)   # plant rate
        f = fit.fit(problem.Stretch(t, y, d, T), NAMES, {})
        trials += 1
        for n in NAMES:
            e = f.estimates[n]
            inside[n] += e.ci95[0] <= true[n] <= e.ci95[1]
            if periods(p, t[-1] - t[0]) >= 3:
                assert abs(e.value / true[n] - 1) < 0.02, (trial, n, e.value, true[n])
    assert trials >= 8
    for n in NAMES:
        assert inside[n] >= 0.9 * trials, (n, inside[n], trials)


def test_the_issue_case_found_from_no_initial_guess():
    # a plain start from the defaults fits the wrong frequency here
    true = {'k': 72000.0, 'sigma': 0.25, 'C': 45000.0}
    t, y, d, T = simulate_run(ShimmyParams(v=12.0, **true))
    f = fit.fit(problem.Stretch(t, y, d, T), NAMES, {'v': 12.0})
    for n in NAMES:
        assert f.estimates[n].value == pytest.approx(true[n], rel=0.002)
    assert np.min(np.abs(f.correlation[np.triu_indices(3, 1)])) > 0.95


def test_resampled_with_a_gap_and_starting_mid_oscillation():
    true = {'k': 65000.0, 'sigma': 0.25, 'C': 45000.0}   # grows at 0.47 1/s
    p = ShimmyParams(**true)
    t, y, d, T = simulate_run(p, seconds=6.0, delta0=0.003, rate=1000.0, seed=3)
    keep = (t >= 1.23) & ~((t > 3.0) & (t < 3.2))        # mid-oscillation, a 0.2 s gap
    t, y, d, T = t[keep], y[keep], d[keep], T[keep]
    grid = np.arange(t[0], t[-1], 1 / 250.0)               # resampled to 250 Hz
    grid = grid[~((grid > 3.0) & (grid < 3.2))]
    f = fit.fit(problem.Stretch(grid, np.interp(grid, t, y), np.interp(grid, t, d),
                                np.interp(grid, t, T)), NAMES, {})
    for n in NAMES:
        e = f.estimates[n]
        assert abs(e.value / true[n] - 1) < 0.02, (n, e.value)
        assert e.ci95[0] <= true[n] <= e.ci95[1], (n, e.value, e.ci95)


@pytest.mark.parametrize('rate', [100.0, 10000.0])
def test_any_sample_rate_from_100_hz_to_10_khz(rate):
    true = {'k': 72000.0, 'sigma': 0.25, 'C': 45000.0}
    t, y, d, T = simulate_run(ShimmyParams(v=12.0, **true), rate=rate, plant_rate=max(rate, 1e3),
                              seed=41)
    f = fit.fit(problem.Stretch(t, y, d, T), NAMES, {'v': 12.0})
    for n in NAMES:
        assert f.estimates[n].value == pytest.approx(true[n], rel=0.01), (rate, n)


def test_a_few_outliers_and_constant_offsets_do_not_pull_the_fit():
    true = {'k': 72000.0, 'sigma': 0.25, 'C': 45000.0}
    t, y, d, T = simulate_run(ShimmyParams(v=12.0, **true), rate=1000.0, seed=13)
    y, d = y + 0.002, d - 0.003                     # sensors zeroed off the straight run
    spikes = np.random.default_rng(1).choice(len(t), 12, replace=False)
    d[spikes] += 20 * np.ptp(d)                     # a few wild samples
    f = fit.fit(problem.Stretch(t, y, d, T), NAMES, {'v': 12.0})
    for n in NAMES:
        assert f.estimates[n].value == pytest.approx(true[n], rel=0.01), n


def test_little_signal_gives_wide_intervals_and_the_warning_not_false_precision():
    p = ShimmyParams()
    # damped at 5 x the critical gain it decays in ~0.2 s; 0.5 s of it, noisy
    t, y, d, T = simulate_run(p, seconds=0.5, lam=573.9, seed=5, noise=0.1, rate=1000.0)
    f = fit.fit(problem.Stretch(t, y, d, T), NAMES, {}, lam=573.9)
    assert f.warnings, 'no separability warning'
    rse = {n: e.stderr / e.value for n, e in f.estimates.items()}
    assert max(rse.values()) > fit.SEPARABLE_RSE, rse
    for n in NAMES:   # wide, but honest: the truth inside
        e = f.estimates[n]
        assert e.ci95[0] <= getattr(p, n) <= e.ci95[1], (n, e)
        assert (rse[n] > fit.SEPARABLE_RSE) == any(w.startswith(f'{n}:') for w in f.warnings)


def test_cli_json_shape_and_what_follows(tmp_path):
    true = {'k': 72000.0, 'sigma': 0.25, 'C': 45000.0}
    p = ShimmyParams(**true)
    path = tmp_path / 'rig.mcap'
    write_mcap(path, *simulate_run(p, seed=7))
    out = identify(path, '--json')
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    assert d['file'] == str(path) and d['tyre_model'] == 'relaxed'
    seg = d['segments'][0]
    assert seg['torque_from'] == 'effort' and seg['parts'] == [[seg['t_start'], seg['t_end']]]
    assert set(seg['derived']) >= {'eigenvalues', 'lambda_critical', 'k_critical',
                                   'sigma_critical', 'lambda_tuned'}
    kc = seg['derived']['k_critical']
    from shimmy_ros.linear.stability import crossings
    exact_k = crossings(p, Damper(), 'k', 1e3, 1e6)[0].value
    assert kc['ci95'][0] - 0.01 * exact_k <= exact_k <= kc['ci95'][1] + 0.01 * exact_k
    assert set(seg['estimates']) == set(NAMES)
    for n in NAMES:
        e = seg['estimates'][n]
        assert set(e) == {'value', 'stderr', 'ci95'}
        assert e['value'] == pytest.approx(true[n], rel=0.02)
    assert seg['fixed']['v'] == 10.0 and seg['fixed_from']['v'] == 'default'
    assert seg['correlation']['names'] == NAMES
    assert np.array(seg['correlation']['matrix']).shape == (3, 3)
    assert set(seg['rms_residual']) == {'delta', 'y'}
    lc = seg['derived']['lambda_critical']
    from shimmy_ros.linear.stability import margin
    exact = margin(p).lambda_critical
    assert lc['ci95'][0] - 0.01 * exact <= exact <= lc['ci95'][1] + 0.01 * exact
    assert lc['value'] == pytest.approx(exact, rel=0.02)
    assert {'re', 'im', 're_ci95', 'im_ci95'} <= set(seg['derived']['eigenvalues'][0])
    exact_mode = complex(shimmy_eigenvalue(p))
    mode = max((e for e in seg['derived']['eigenvalues'] if e['im'] > 0), key=lambda e: e['re'])
    tol = 0.01 * abs(exact_mode)
    assert mode['re_ci95'][0] - tol <= exact_mode.real <= mode['re_ci95'][1] + tol
    assert mode['im_ci95'][0] - tol <= exact_mode.imag <= mode['im_ci95'][1] + tol
    png = tmp_path / 'fit.png'
    text = identify(path, '--set', 'v=10', '--plot', png)
    assert text.returncode == 0 and 'lambda_critical' in text.stdout
    assert 'v=10 (--set)' in text.stdout
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_no_slip_recording_is_told_apart_by_auto(tmp_path):
    p = ShimmyParams(tyre_model='nonholonomic', k=20000.0, v=5.0)   # grows at 1.18 1/s
    path = tmp_path / 'noslip.mcap'
    write_mcap(path, *simulate_run(p, seconds=2.5, delta0=0.002, seed=11))
    out = identify(path, '--tyre-model', 'auto', '--set', 'v=5', '--json')
    assert out.returncode == 0, out.stderr
    seg = json.loads(out.stdout)['segments'][0]
    assert seg['tyre_model'] == 'nonholonomic', seg['tyre_models']
    assert set(seg['tyre_models']) == {'relaxed', 'nonholonomic', 'magic_formula'}
    assert set(seg['estimates']) == {'k'}   # no tyre force: no C, no sigma to estimate
    assert seg['estimates']['k']['value'] == pytest.approx(20000.0, rel=0.02)


TYRE_RUNS = [('nonholonomic', 20000.0, 5.0, 0.002), ('magic_formula', 60000.0, 10.0, 0.05)]


@pytest.mark.parametrize('tyre, k, v, delta0', TYRE_RUNS)
def test_a_segment_is_fitted_with_the_tyre_the_recording_says_the_plant_ran(
        tmp_path, tyre, k, v, delta0):
    """
    No --tyre-model: the segment's own tyre is fitted, and the output says it is the recording's.

    (The relaxed tyre fitted to the no-slip run gave sigma = 0.24, C = 160000 with no word.)
    """
    p = ShimmyParams(tyre_model=tyre, k=k, v=v)
    path = tmp_path / f'{tyre}.mcap'
    write_mcap(path, *simulate_run(p, seconds=2.5, delta0=delta0, seed=11),
               plant={'tyre_model': tyre, 'k': k, 'v': v})
    out = identify(path, '--segment', 1, '--json')
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    seg = d['segments'][0]
    assert d['tyre_model'] == seg['tyre_model'] == tyre
    assert seg['tyre_model_from'] == 'recording'
    assert seg['estimates']['k']['value'] == pytest.approx(k, rel=0.02)
    if tyre == 'nonholonomic':   # no tyre force: sigma and C are said, not fitted or listed
        assert set(seg['estimates']) == {'k'} and not {'sigma', 'C'} & set(seg['fixed'])
        assert any('sigma, C not estimated' in w for w in seg['warnings']), seg['warnings']
    else:
        assert seg['estimates']['sigma']['value'] == pytest.approx(0.2, rel=0.02)
        assert seg['estimates']['C']['value'] == pytest.approx(40000.0, rel=0.02)
    words = identify(path, '--segment', 1)
    assert f"{tyre} tyre (the recording's" in words.stdout, words.stdout
    asked = identify(path, '--tyre-model', 'relaxed', '--json')   # what is asked is fitted
    seg = json.loads(asked.stdout)['segments'][0]
    assert seg['tyre_model'] == 'relaxed' and seg['tyre_model_from'] == '--tyre-model'
    assert any(f'ran the {tyre} tyre' in w for w in seg['warnings']), seg['warnings']


def test_a_string_tyre_segment_is_fitted_as_the_string_it_ran(tmp_path):
    """The relaxed tyre fitted to it gave k = 63400 +/- 150 for 60000; the string finds it."""
    p = ShimmyParams(tyre_model='stretched_string', k=60000.0)
    path = tmp_path / 'string.mcap'   # as the rig records it: every step of the plant
    write_mcap(path, *simulate_run(p, seconds=1.5, delta0=0.05, seed=3, rate=1000.0),
               plant={'tyre_model': 'stretched_string', 'k': 60000.0, 'rate_hz': 1000.0})
    out = identify(path, '--segment', 1, '--json')
    assert out.returncode == 0, out.stderr
    seg = json.loads(out.stdout)['segments'][0]
    assert (seg['tyre_model'], seg['tyre_model_from']) == ('stretched_string', 'recording')
    for name, true in (('k', 60000.0), ('sigma', 0.2), ('C', 40000.0)):
        e = seg['estimates'][name]
        assert e['value'] == pytest.approx(true, rel=0.01) and e['ci95'][0] <= true <= \
            e['ci95'][1], (name, e)


@pytest.mark.parametrize('plant_dt', [None, 1e-3])
def test_a_string_tyre_away_from_the_default_k_is_found_at_the_plants_step(plant_dt):
    """
    The true k = 40000 was fitted as 59985, 95% [47680, 72291], far off (--params k).

    The string was stepped at the fine problem's 5 ms, where a run at the true k is 0.026
    rad off the plant's; the test above starts at its true k = 60000, the default, so a fit
    that never moved passed it. No rate in the recording: the plant's default step.
    """
    p = ShimmyParams(tyre_model='stretched_string', k=40000.0, v=8.0,
                     tyre_contact_half_length=0.15)
    run = problem.Stretch(*simulate_run(p, seconds=1.5, delta0=0.01, seed=3))
    f = fit.fit(run, ['k'], {'v': 8.0, 'tyre_contact_half_length': 0.15},
                tyre_model='stretched_string', plant_dt=plant_dt, derive=False)
    e = f.estimates['k']
    assert e.value == pytest.approx(40000.0, rel=0.005)
    assert e.value - 2.5 * e.stderr <= 40000.0 <= e.value + 2.5 * e.stderr, (e.value, e.stderr)


def test_stretches_of_one_rig_are_fitted_together_with_their_own_initial_states():
    true = {'k': 72000.0, 'sigma': 0.25, 'C': 45000.0}
    p = ShimmyParams(v=12.0, **true)
    a = problem.Stretch(*simulate_run(p, seconds=2.0, rate=1000.0, seed=21))
    b = problem.Stretch(*simulate_run(p, seconds=2.0, delta0=-0.015, lam=20.0, rate=1000.0,
                                      seed=22))
    b.t = b.t + 2.5                                   # later in the run, damped a little
    f = fit.fit([a, b], NAMES, {'v': 12.0})
    alone = fit.fit(a, NAMES, {'v': 12.0})
    for n in NAMES:
        assert f.estimates[n].value == pytest.approx(true[n], rel=0.01), n
        assert f.estimates[n].stderr < alone.estimates[n].stderr   # more data, surer
    assert f.n_unknowns == 3 + 2 * 7                  # shared parameters, own x0 + offsets


def test_torque_from_steer_torque_when_the_states_carry_no_effort(tmp_path):
    """A recording by another writer (mcap_ros2): states without effort, torques apart."""
    from mcap_ros2.writer import Writer
    from shimmy_ros.wire.msgdefs import full_text
    true = {'k': 72000.0, 'sigma': 0.25, 'C': 45000.0}
    t, y, d, T = simulate_run(ShimmyParams(v=12.0, **true), lam=60.0, rate=1000.0, seed=31)
    path = tmp_path / 'other_writer.mcap'
    t0 = 1_700_000_000_000_000_000
    with open(path, 'wb') as fh:
        w = Writer(fh)
        js = w.register_msgdef('sensor_msgs/msg/JointState',
                               full_text('sensor_msgs/msg/JointState'))
        f64 = w.register_msgdef('std_msgs/msg/Float64', full_text('std_msgs/msg/Float64'))
        for i, ti in enumerate(t):
            ns = t0 + int(round(ti * 1e9))
            w.write_message('/joint_states', js, {
                'header': {'stamp': {'sec': ns // 10**9, 'nanosec': ns % 10**9},
                           'frame_id': ''},
                'name': ['king_pin_lateral', 'fork_steer'], 'position': [y[i], d[i]],
                'velocity': [], 'effort': []}, log_time=ns, publish_time=ns)
            if i + 1 < len(t):   # the answer to this state: the torque of the next step
                w.write_message('/steer_torque', f64, {'data': float(T[i + 1])},
                                log_time=ns + 200_000, publish_time=ns + 150_000)
        w.finish()
    out = identify(path, '--set', 'v=12', '--json')
    assert out.returncode == 0, out.stderr
    seg = json.loads(out.stdout)['segments'][0]
    assert seg['torque_from'] == 'steer_torque'
    for n in NAMES:
        assert seg['estimates'][n]['value'] == pytest.approx(true[n], rel=0.02), n


def test_bad_input_is_one_line_and_exit_2(tmp_path):
    path = tmp_path / 'other.mcap'
    t, y, d, T = simulate_run(ShimmyParams(), seconds=1.0)
    write_mcap(path, t, y, d, T, names=('a', 'b'))
    out = identify(path)
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1, out.stderr
    assert 'king_pin_lateral' in out.stderr
    ok = identify(path, '--joints', 'a,b', '--json')          # named as they are: it fits
    assert ok.returncode == 0, ok.stderr
    short = tmp_path / 'short.mcap'
    write_mcap(short, t[:8], y[:8], d[:8], T[:8])
    out = identify(short)
    assert out.returncode == 2 and 'too few' in out.stderr
    out = identify(tmp_path / 'missing.mcap')
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1
    out = identify(path, '--params', 'k,lamda')
    assert out.returncode == 2 and 'lamda' in out.stderr


# ---------------------------------------------------------------- intervals that hold

def coloured(x, rho, rng, share=0.01):
    """Add AR(1) noise of ``share`` of half the signal's range, correlation ``rho`` a sample."""
    from scipy.signal import lfilter
    e = lfilter([1.0], [1.0, -rho], rng.standard_normal(len(x))) * math.sqrt(1 - rho ** 2)
    return x + share * 0.5 * np.ptp(x) * e


@pytest.mark.parametrize('rho,method', [(0.0, 'jacobian'), (0.8, 'newey-west')])
def test_intervals_cover_the_truth_at_about_their_rate(rho, method):
    """
    Thirty rigs with white and with coloured sensor noise: the 95% interval holds k in about 95%.

    White noise passes the residuals' whiteness test and keeps the Jacobian's interval;
    AR(1) noise fails it and gets Newey-West's. The Jacobian's interval on the coloured noise
    covers far less (checked here, so the test tells them apart).
    """
    p = ShimmyParams()
    inside, narrow, methods = 0, 0, []
    t, y, d, T = simulate_run(p, seconds=2.0, noise=0.0, rate=100.0)   # one run, 30 noises
    for seed in range(30):
        rng = np.random.default_rng(1000 + seed)
        f = fit.fit(problem.Stretch(t, coloured(y, rho, rng), coloured(d, rho, rng), T), ['k'],
                    {}, starts=[{'k': 61000.0}], derive=False)
        e = f.estimates['k']
        inside += e.ci95[0] <= p.k <= e.ci95[1]
        se = e.stderr / f.whiteness.widening     # the Jacobian's own, without Newey-West
        narrow += abs(e.value - p.k) <= intervals.Z95 * se
        methods.append(f.whiteness.method)
    assert methods.count(method) >= 27, methods   # a test at 1%: a false alarm or two
    assert inside >= 26, inside                  # 95% of 30 is 28.5; 26 is 2 sd below
    if rho:
        assert narrow <= 22, narrow              # the white-noise interval would not hold


def test_a_noise_free_recording_of_the_plant_is_fitted_to_its_last_digit():
    """
    Fit a noise-free recording: the truth inside the interval, none too wide.

    With the plant's own integrator the fit finds the plant's parameters to rounding; with
    RK4 (what a recording that does not name the plant's step gets) only near them.
    """
    p = ShimmyParams(tyre_model='magic_formula', tyre_peak_force=2500.0)
    t, y, d, T = simulate_run(p, seconds=4.0, delta0=0.03, noise=0.0, rate=1000.0)
    rec = problem.Stretch(t, y, d, T)
    exact = fit.fit(rec, ['k', 'tyre_peak_force'], {}, 'magic_formula', plant_dt=1e-3,
                    derive=False)
    rk4 = fit.fit(rec, ['k', 'tyre_peak_force'], {}, 'magic_formula', derive=False)
    assert exact.exact and not rk4.exact
    for name, true in (('k', 60000.0), ('tyre_peak_force', 2500.0)):
        e = exact.estimates[name]   # residuals below the noise floor: intervals at that floor
        assert exact.whiteness.floored and e.ci95[0] <= true <= e.ci95[1], (name, e)
        assert e.stderr < 1e-5 * true
        assert abs(e.value - true) < 1e-9 * true                   # the plant, to rounding
        assert abs(rk4.estimates[name].value - true) > 1e-7 * true  # RK4: near it, not it
