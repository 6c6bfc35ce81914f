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
The friction-limited tyre, limit cycles, their continuation, and the kick a damper survives.

The references are independent of the code under test where they can be: a long run of
scipy's solve_ivp (DOP853, rtol 1e-10) on the same equations for every orbit's amplitude and
period, the seed's relaxed tyre for a peak force that never binds, and simulations on both
sides of each Hopf point and fold for their types. Two cases: the default Magic Formula tyre
(at lambda = 0 it settles on a stable orbit), and a saturated damper (lambda = 300 above the
critical 114.78, torque_limit 10 N m: the straight run is stable for small kicks only).
"""
import json
import math
import re
import subprocess
import sys

from conftest import JointProbe
from guide_examples import run_with_json
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from scipy.integrate import solve_ivp
from shimmy_ros.linear.linearise import eigenvalues
from shimmy_ros.model import batch, tyre
from shimmy_ros.model.control import Damper, damping_torque
from shimmy_ros.model.equations import DELTA, DELTA_DOT, dynamic_derivatives, DYNAMIC_STATES, Y_POS
from shimmy_ros.model.parameters import ShimmyParams
from shimmy_ros.model.simulator import simulate
from shimmy_ros.nodes.controller import ControllerNode
from shimmy_ros.nodes.plant import PlantNode
from shimmy_ros.nonlinear import shooting
from shimmy_ros.nonlinear.cycles import settled_cycle
from std_srvs.srv import Trigger

MF = ShimmyParams(tyre_model='magic_formula')
#: the saturated damper
SAT_LAM, SAT_LIMIT = 300.0, 10.0
#: the critical gain of the seed's section 10 (the Hopf point in lambda)
LAMBDA_C = 114.78


def shimmy_cli(*args, timeout=300):
    return subprocess.run([sys.executable, '-m', 'shimmy_ros.cli.main', *map(str, args)],
                          capture_output=True, text=True, timeout=timeout)


def cli_json(*args) -> dict:
    r = shimmy_cli(*args, '--json')
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def long_run(p, lam, limit, x0, seconds, keep=5.0):
    """solve_ivp (DOP853, tight) of the closed loop: (t, states) over its last ``keep`` s."""
    i_rate = DYNAMIC_STATES[p.tyre_model].index(DELTA_DOT)

    def f(_, x):
        return dynamic_derivatives(list(x), damping_torque(x[i_rate], lam, limit), p, math)
    sol = solve_ivp(f, (0.0, seconds), x0, method='DOP853', rtol=1e-10, atol=1e-12,
                    dense_output=True)
    assert sol.success
    t = np.linspace(seconds - keep, seconds, int(keep * 2000) + 1)
    return t, sol.sol(t)


def orbit_of(t, X):
    """(max |delta|, max |y|, mean period by upward zero crossings of delta) of a run's end."""
    d = X[DELTA]
    up = np.nonzero((d[:-1] <= 0) & (d[1:] > 0))[0]
    tc = t[up] - d[up] * (t[up + 1] - t[up]) / (d[up + 1] - d[up])
    return float(np.abs(d).max()), float(np.abs(X[Y_POS]).max()), float(np.diff(tc).mean())


def from_rest(delta0):
    return [0.0, 0.0, delta0, 0.0, 0.0]


def at_value(branches, value, stable):
    """Interpolate the orbits of the branches at a parameter value, of one stability."""
    out = []
    for b in branches:
        o = b['orbits']
        for a, c in zip(o, o[1:]):
            lo, hi = sorted((a['value'], c['value']))
            if lo <= value <= hi and hi > lo and a['stable'] == c['stable'] == stable:
                w = (value - a['value']) / (c['value'] - a['value'])
                out.append({k: a[k] + w * (c[k] - a[k])
                            for k in ('amplitude_delta', 'amplitude_y', 'period')})
    return out


# ---------------------------------------------------------------- the tyre

def test_magic_formula_is_pacejkas_curve_with_slope_C_and_peak_D():
    C, D, Cm = MF.C, MF.tyre_peak_force, MF.tyre_shape_factor
    s = np.linspace(-1.0, 1.0, 20001)
    F = tyre.magic_formula(s, MF, np)
    assert np.allclose(F, -F[::-1])                               # odd
    assert tyre.magic_formula(1e-8, MF) / 1e-8 == pytest.approx(C, rel=1e-9)
    assert F.max() == pytest.approx(D, rel=1e-6)                 # Cm > 1: the peak is D
    B = C / (Cm * D)
    s_peak = math.tan(math.pi / (2 * Cm)) / B                     # where Cm atan(B s) = pi/2
    assert s[np.argmax(F)] == pytest.approx(s_peak, abs=2e-4)
    # E < 0 makes it peak sooner, as Pacejka's E does
    assert s[np.argmax(tyre.magic_formula(s, MF.with_(tyre_curvature=-2.0), np))] < s_peak
    assert tyre.magic_formula(0.05, MF) == pytest.approx(F[10500])   # floats as arrays


@pytest.mark.parametrize('D,Cm,E', [(300.0, 1.3, 0.0), (2000.0, 1.0, 0.9), (1e5, 1.9, -4.0)])
def test_linear_eigenvalues_are_the_relaxed_tyres_for_any_peak_force(D, Cm, E):
    mf = MF.with_(tyre_peak_force=D, tyre_shape_factor=Cm, tyre_curvature=E)
    for lam in (0.0, LAMBDA_C, 573.9):
        assert np.allclose(eigenvalues(mf, lam), eigenvalues(ShimmyParams(), lam),
                           rtol=1e-9, atol=1e-9)


def test_a_peak_force_that_never_binds_is_the_relaxed_tyre():
    huge = MF.with_(tyre_peak_force=1e9)
    for lam in (0.0, 573.9):
        t, relaxed = simulate(ShimmyParams(), 4.0, damper=Damper(lam))
        _, mf = simulate(huge, 4.0, damper=Damper(lam))
        scale = np.abs(relaxed).max(axis=0)
        assert np.max(np.abs(mf - relaxed) / scale) < 1e-9
    # and the seed's eigenvalues at k = 60000 (its Table 2, from the same equations)
    ev = eigenvalues(huge, 0.0)
    shimmy = ev[np.argmax(ev.real)]
    assert shimmy.real == pytest.approx(0.3462, abs=1e-3)
    assert 2 * math.pi / shimmy.imag == pytest.approx(0.367, abs=2e-3)


def test_the_default_tyre_is_still_the_seeds():
    assert ShimmyParams().tyre_model == 'relaxed'


# ---------------------------------------------------------------- orbits vs long runs

@pytest.fixture(scope='module')
def free_orbits():
    """Run analyze orbits at lambda 0:20 with the default Magic Formula tyre (the free wheel)."""
    return cli_json('analyze', 'orbits', 'lambda', '0:20:5', '--tyre-model', 'magic_formula')


@pytest.fixture(scope='module')
def saturated():
    """Run analyze orbits in lambda over the Hopf point and past SAT_LAM, damper limit 10 N m."""
    return cli_json('analyze', 'orbits', 'lambda', '100:320:10', '--tyre-model',
                    'magic_formula', '--torque-limit', SAT_LIMIT)


def test_free_limit_cycle_equals_a_long_solve_ivp_run(free_orbits):
    orbit = at_value(free_orbits['branches'], 0.0, True) or \
        [o for b in free_orbits['branches'] for o in b['orbits']
         if o['value'] == 0.0 and o['stable']]
    assert len(orbit) == 1
    amp, amp_y, period = orbit_of(*long_run(MF, 0.0, 2000.0, from_rest(0.01), 60.0))
    assert orbit[0]['amplitude_delta'] == pytest.approx(amp, rel=0.01)
    assert orbit[0]['amplitude_y'] == pytest.approx(amp_y, rel=0.01)
    assert orbit[0]['period'] == pytest.approx(period, rel=0.01)
    assert 0.02 < amp < 0.04   # bounded: the tyre saturates (the relaxed tyre grows for ever)


def test_saturated_damper_has_a_stable_and_an_unstable_orbit(saturated):
    stable = at_value(saturated['branches'], SAT_LAM, True)
    unstable = at_value(saturated['branches'], SAT_LAM, False)
    assert len(stable) == 1 and len(unstable) == 1
    assert unstable[0]['amplitude_delta'] < stable[0]['amplitude_delta']
    # the straight run is stable there (lambda above critical): small kicks die away
    row = min(saturated['straight_run'], key=lambda r: abs(r['value'] - SAT_LAM))
    assert row['stable']
    # the stable one against a long independent run from a kick well above the threshold
    amp, amp_y, period = orbit_of(*long_run(MF, SAT_LAM, SAT_LIMIT, from_rest(0.03), 60.0))
    assert stable[0]['amplitude_delta'] == pytest.approx(amp, rel=0.01)
    assert stable[0]['amplitude_y'] == pytest.approx(amp_y, rel=0.01)
    assert stable[0]['period'] == pytest.approx(period, rel=0.01)


def test_unstable_orbit_is_the_edge_between_decay_and_shimmy(saturated):
    """Runs from the unstable orbit's own state, 5% smaller and larger: one each way."""
    b = next(b for b in saturated['branches'] if b['start'] == 'hopf')
    o = min((o for o in b['orbits'] if not o['stable']), key=lambda o: abs(o['value'] - 250))
    x0 = np.array(list(o['state_at_max_delta'].values()))
    stable_amp = at_value(saturated['branches'], o['value'], True)[0]['amplitude_delta']
    below = orbit_of(*long_run(MF, o['value'], SAT_LIMIT, 0.95 * x0, 40.0))[0]
    above = orbit_of(*long_run(MF, o['value'], SAT_LIMIT, 1.05 * x0, 40.0))[0]
    assert below < 0.2 * o['amplitude_delta']
    assert above == pytest.approx(stable_amp, rel=0.01)


# ---------------------------------------------------------------- Hopf types and folds

def test_supercritical_hopf_small_stable_orbits_where_the_straight_run_is_unstable():
    d = cli_json('analyze', 'orbits', 'lambda', '80:140:5', '--tyre-model', 'magic_formula')
    (h,) = d['hopf_points']
    assert h['value'] == pytest.approx(LAMBDA_C, abs=0.01) and h['type'] == 'supercritical'
    assert not d['folds']
    below = at_value(d['branches'], 95.0, True)
    assert len(below) == 1 and below[0]['amplitude_delta'] < 0.02
    # a small kick below the Hopf point grows onto that small orbit; above it, dies away
    lam = np.array([95.0, 125.0])
    res = batch.run(MF, Damper(lam), batch.initial_states(MF, 2, 0.002), 80.0)
    assert res.amplitude_delta[0] == pytest.approx(below[0]['amplitude_delta'], rel=0.01)
    assert res.amplitude_delta[1] < 1e-3 and not res.shimmy[1]


def test_subcritical_hopf_and_its_fold_agree_with_simulations():
    """A tyre that stiffens before it saturates (E = -4): unstable small orbits, a fold."""
    p = MF.with_(tyre_curvature=-4.0)
    d = cli_json('analyze', 'orbits', 'lambda', '100:200:5', '--tyre-model', 'magic_formula',
                 '--tyre-curvature', -4)
    (h,) = d['hopf_points']
    assert h['type'] == 'subcritical'
    (fold,) = d['folds']
    assert LAMBDA_C < fold['value'] < 200
    # on the stable side, runs from the small unstable orbit's state, shrunk and grown
    b = d['branches'][0]
    o = min((o for o in b['orbits'] if not o['stable']), key=lambda o: abs(o['value'] - 150))
    x0 = np.array(list(o['state_at_max_delta'].values()))
    big = at_value(d['branches'], o['value'], True)[0]['amplitude_delta']
    assert orbit_of(*long_run(p, o['value'], 2000.0, 0.95 * x0, 40.0))[0] < 0.5 * \
        o['amplitude_delta']
    assert orbit_of(*long_run(p, o['value'], 2000.0, 1.05 * x0, 40.0))[0] == \
        pytest.approx(big, rel=0.01)
    # from the orbit at the fold: 1% inside it the run stays on the big orbit, 1% past it,
    # where there is no orbit any more, it dies away; and well on the unstable side a small
    # kick does not settle on a small orbit: it jumps to the big one (one batch of runs)
    x0 = np.array(list(fold['state_at_max_delta'].values()))
    lam = np.array([0.97, 0.99, 1.01, 0.0]) * fold['value'] + [0.0, 0.0, 0.0, 80.0]
    start = np.tile(x0[:, None], (1, 4))
    start[:, 3] = batch.initial_states(p, 1, 0.002)[:, 0]
    res = batch.run(p, Damper(lam), start, 60.0)
    assert res.shimmy[:2].all() and not res.shimmy[2] and res.amplitude_delta[2] < 1e-3
    inside = at_value(d['branches'], lam[0], True)[0]['amplitude_delta']
    assert res.amplitude_delta[0] == pytest.approx(inside, rel=0.01)
    assert res.amplitude_delta[3] > 0.04


def test_the_torque_limit_a_damper_needs_is_the_fold_in_torque_limit():
    """
    Find the torque limit a damper needs as the fold of the orbits in torque_limit.

    No Hopf point in torque_limit (the straight run ignores it): the branch comes from
    simulations, and its fold is the smallest limit for which no kick shimmies.
    """
    d = cli_json('analyze', 'orbits', 'torque_limit', '5:30:1', '--lambda', SAT_LAM,
                 '--tyre-model', 'magic_formula')
    assert d['hopf_points'] == [] and all(r['stable'] for r in d['straight_run'])
    (fold,) = d['folds']
    assert 5 < fold['value'] < 30
    orbits_ = d['branches'][0]['orbits']
    assert {o['stable'] for o in orbits_} == {True, False}
    x0 = np.array(list(fold['state_at_max_delta'].values()))
    limit = np.array([0.97, 1.03]) * fold['value']
    res = batch.run(MF, Damper(SAT_LAM, limit), np.tile(x0[:, None], (1, 2)), 60.0)
    assert res.shimmy[0] and not res.shimmy[1] and res.amplitude_delta[1] < 1e-3


@pytest.mark.parametrize('param', shooting.FREE)
def test_every_parameter_of_the_loop_can_be_the_free_one(param):
    loop = shooting.Loop(MF, Damper(SAT_LAM, SAT_LIMIT), (param,))
    (value,) = loop.values()
    mu = 1.1 * value if value else 0.5
    p, damper = loop.at([mu])
    got = damper.lam if param == 'lambda' else damper.torque_limit \
        if param == 'torque_limit' else getattr(p, param)
    assert got == mu
    assert (damper.lam, damper.torque_limit) == ((mu if param == 'lambda' else SAT_LAM),
                                                 (mu if param == 'torque_limit' else SAT_LIMIT))


# ---------------------------------------------------------------- the kick a damper survives

def test_basin_threshold_below_decays_above_ends_on_the_stable_orbit(saturated, tmp_path):
    # the guide's example: at SAT_LAM and SAT_LIMIT
    th = run_with_json(r'^shimmy analyze basin --tyre-model magic_formula --lambda 300 '
                       r'--torque-limit 10$', tmp_path)
    assert th['status'] == 'threshold' and 0.005 < th['delta0'] < 0.05
    lo, hi = th['bracket']
    assert hi - lo < 1e-4 * th['delta0'] and lo < th['delta0'] <= hi
    stable = at_value(saturated['branches'], SAT_LAM, True)[0]['amplitude_delta']
    # the plant's own integrator (the threshold is a property of it: 1 ms ETD2RK)
    for kick, shimmy in ((0.99 * th['delta0'], False), (1.01 * th['delta0'], True)):
        t, x = simulate(MF, 60.0, delta0=kick, damper=Damper(SAT_LAM, SAT_LIMIT))
        end = np.abs(x[t > 55.0, DELTA]).max()
        if shimmy:
            assert end == pytest.approx(stable, rel=0.01), kick
        else:
            assert end < 0.1 * kick, kick


def test_basin_map_is_one_batch_with_its_boundary(tmp_path):
    png = tmp_path / 'basin.png'
    m = cli_json('analyze', 'basin', '--tyre-model', 'magic_formula', '--torque-limit',
                 SAT_LIMIT, '--x', 'lambda=60:300:60', '--y', 'delta0=0.005:0.03:0.005',
                 '--duration', 10, '--plot', png)
    shimmy = np.array(m['shimmy'])
    assert shimmy.shape == (6, 5) and png.stat().st_size > 10_000
    lam = np.array(m['x']['values'])
    # below critical every kick shimmies; above it only the large ones
    assert shimmy[:, lam < LAMBDA_C].all()
    assert not shimmy[0, lam > LAMBDA_C].any() and shimmy[-1, lam > LAMBDA_C].all()
    assert m['seconds'] > 0 and m['single_run_seconds'] > 0


# ---------------------------------------------------------------- the rig

@pytest.fixture(scope='module')
def free_rig(tmp_path_factory):
    """`shimmy rig` in lockstep, 25 s at lambda = 0 with the Magic Formula tyre."""
    out = tmp_path_factory.mktemp('mf') / 'free.mcap'
    r = shimmy_cli('rig', '--ros-args', '-p', 'real_time_factor:=0.0', '-p', 'duration:=25.0',
                   '-p', 'tyre_model:=magic_formula', '-p', f'output:={out}', timeout=300)
    assert r.returncode == 0, r.stderr
    return out, r.stdout


def test_rig_at_lambda_0_ends_on_the_orbit_and_the_report_says_so(free_rig, free_orbits):
    out, summary = free_rig
    orbit = [o for b in free_orbits['branches'] for o in b['orbits'] if o['value'] == 0.0]
    assert orbit
    assert 'last segment: ends on a periodic orbit' in summary
    seg = cli_json('report', out)['segments'][-1]
    assert seg['behaviour'] == 'orbit' and seg['measured'] is None
    measured, predicted = seg['orbit']['measured'], seg['orbit']['predicted']
    assert measured['amplitude_delta'] == pytest.approx(orbit[0]['amplitude_delta'], rel=0.03)
    assert measured['amplitude_y'] == pytest.approx(orbit[0]['amplitude_y'], rel=0.03)
    assert measured['frequency_hz'] == pytest.approx(orbit[0]['frequency_hz'], rel=0.03)
    assert predicted['stable'] and abs(seg['orbit']['error']['amplitude_delta']) < 0.03
    assert seg['parameters']['tyre_model'] == 'magic_formula'
    text = shimmy_cli('report', out).stdout
    assert re.search(r'^\s+1 .*\|\s+orbit\s+17\.0\d\d \|', text, re.M), text
    assert 'ends on a periodic orbit' in text


def test_report_says_a_segment_still_growing_onto_the_orbit_is_a_transition(free_rig):
    out, _ = free_rig
    from shimmy_ros.recording.report import segments
    from shimmy_ros.recording.run import load_run
    run = load_run(out)
    keep = run.t <= 6.0       # growing from 0.01 rad, not yet on the orbit at 0.029
    run.t, run.y, run.delta = run.t[keep], run.y[keep], run.delta[keep]
    run.effort, run.torque_t = run.effort[keep], None
    (seg,) = segments(run)
    assert seg.behaviour == 'transition' and seg.measured is None
    assert seg.transition['trend'] == 'growing' and 'has not settled' in seg.note


def test_identify_the_peak_force_from_the_limit_cycle(free_rig):
    """
    Fit the rig's own noise-free recording: the truth inside every interval.

    The recording names the plant's step, so the fit ends with the plant's own integrator.
    """
    out, _ = free_rig
    d = cli_json('identify', out, '--tyre-model', 'magic_formula', '--params',
                 'k,tyre_peak_force', '--from', 10)
    seg = d['segments'][0]
    e = seg['estimates']
    assert seg['tyre_model'] == 'magic_formula' and seg['integrator'] == 'plant'
    assert seg['residuals']['below_noise_floor']
    for name, true in (('tyre_peak_force', 2000.0), ('k', 60000.0)):
        assert e[name]['ci95'][0] <= true <= e[name]['ci95'][1], (name, e[name])
        assert e[name]['value'] == pytest.approx(true, rel=1e-9)
    # the relaxed tyre asked for has no peak force: refused in one line
    r = shimmy_cli('identify', out, '--tyre-model', 'relaxed', '--params', 'k,tyre_peak_force')
    assert r.returncode == 2 and 'relaxed tyre has no tyre_peak_force' in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    # none asked for: the recording's own tyre is fitted, and said (issue 45)
    d = cli_json('identify', out, '--params', 'k,tyre_peak_force', '--from', 10)
    assert d['segments'][0]['tyre_model'] == 'magic_formula'


def test_identify_auto_takes_the_recordings_tyre_and_no_advice_from_a_wrong_one(free_rig):
    """
    Fit every tyre model to a Magic Formula recording: auto reports the recording's own.

    Asked for the relaxed tyre on it, the fit is made, but no damper advice is given from it.
    """
    out, _ = free_rig
    auto = cli_json('identify', out, '--tyre-model', 'auto', '--params', 'k', '--from', 23)
    seg = auto['segments'][0]
    assert auto['tyre_model'] == seg['tyre_model'] == 'magic_formula'
    assert set(seg['tyre_models']) == {'relaxed', 'nonholonomic', 'magic_formula'}
    assert seg['derived']['lambda_critical']['value'] == pytest.approx(LAMBDA_C, abs=0.01)
    wrong = cli_json('identify', out, '--tyre-model', 'relaxed', '--params', 'k', '--from', 23)
    seg = wrong['segments'][0]
    assert seg['derived']['lambda_critical'] is None and seg['derived']['lambda_tuned'] is None
    assert 'the recording says the plant ran the magic_formula tyre' in \
        seg['derived']['advice_withheld']
    # the words the command prints for that segment (the same fit, not made again)
    from shimmy_ros.cli.identify import text as segment_text
    words = segment_text(seg)
    assert 'no damper advice' in words and 'lambda_critical' not in words


def test_identify_curvature_is_a_parameter_too():
    """tyre_curvature (E, default 0, may be negative) is fitted as itself, not its logarithm."""
    from recordings import simulate_run
    from shimmy_ros.identification import fit, problem
    p = MF.with_(tyre_curvature=-1.5)
    t, y, d, T = simulate_run(p, seconds=6.0, delta0=0.03, noise=0.01, rate=200.0)
    f = fit.fit(problem.Stretch(t, y, d, T), ['tyre_curvature'], {}, 'magic_formula',
                derive=False)
    e = f.estimates['tyre_curvature']
    assert e.ci95[0] <= -1.5 <= e.ci95[1] and abs(e.value + 1.5) < 0.1, e


def test_identify_peak_force_interval_holds_the_truth_in_noise():
    from recordings import simulate_run
    from shimmy_ros.identification import fit, problem
    p = MF.with_(tyre_peak_force=1800.0, k=62000.0)
    t, y, d, T = simulate_run(p, seconds=20.0, noise=0.01, rate=1000.0)
    keep = t >= 12.0
    f = fit.fit(problem.Stretch(t[keep], y[keep], d[keep], T[keep]), ['k', 'tyre_peak_force'],
                {}, 'magic_formula')
    for name, true in (('k', 62000.0), ('tyre_peak_force', 1800.0)):
        e = f.estimates[name]
        assert e.ci95[0] <= true <= e.ci95[1], (name, e)
        assert e.value == pytest.approx(true, rel=0.005)


def test_rig_kick_past_the_threshold_and_reset_starts_shimmy_that_stays(loop):
    plant = loop.add(PlantNode(parameter_overrides=[
        Parameter('real_time_factor', value=0.0), Parameter('tyre_model', value='magic_formula'),
        Parameter('wait_for_matches', value=1)]))
    loop.add(ControllerNode(parameter_overrides=[Parameter('lambda', value=SAT_LAM),
                                                 Parameter('torque_limit', value=SAT_LIMIT)]))
    probe = loop.add(JointProbe())
    assert loop.spin_until(lambda: plant.sim.time >= 10.0, 60.0)
    helper = loop.add(JointProbe('helper', topic='unused'))
    params = AsyncParameterClient(helper, '/plant')
    assert loop.spin_until(params.services_are_ready, 10.0)
    res = loop.wait_future(params.set_parameters([Parameter('delta0', value=0.02)]))
    assert res.results[0].successful
    reset = helper.create_client(Trigger, '/plant/reset')
    assert reset.wait_for_service(timeout_sec=5.0)
    answer = loop.wait_future(reset.call_async(Trigger.Request()))
    t_reset = float(re.search(r'at t=([\d.]+) s', answer.message).group(1))
    # on the orbit from ~13 s after the kick: 7 s of it (~19 cycles) past 15 s tell it stays
    assert loop.spin_until(lambda: plant.sim.time >= t_reset + 22.0, 120.0)
    data = probe.array()
    t, y, delta = data[:, 0] - data[0, 0], data[:, 1], data[:, 2]
    before = (t > 8.0) & (t < t_reset - 0.01)
    assert np.abs(delta[before]).max() < 0.2 * 0.01      # the default kick died away
    after = t > t_reset + 15.0
    cycle, why = settled_cycle(t[after], delta[after], y[after])
    assert cycle is not None, why
    assert cycle.since < t_reset + 15.5                   # on the orbit all that time
    stable = batch.run(MF, Damper(SAT_LAM, SAT_LIMIT), batch.initial_states(MF, 1, 0.03), 60.0)
    assert cycle.amplitude_delta == pytest.approx(stable.amplitude_delta[0], rel=0.03)


# ---------------------------------------------------------------- bad options

@pytest.mark.parametrize('args,says', [
    (('orbits', 'mass', '0:1:0.1'), "'mass' is not a parameter of the loop"),
    (('orbits', 'lambda', '200:0:10'), 'empty range'),
    (('orbits', 'lambda', '0:100:10', '--tyre-peak-force', '-5'), 'tyre_peak_force must be > 0'),
    (('orbits', 'lambda', '0:100:10', '--tyre-shape-factor', '2.5'), 'above the maximum 2'),
    (('orbits', 'tyre_curvature', '0:1.5:0.1', '--tyre-model', 'magic_formula'),
     'above the maximum 0.999'),
    (('orbits', 'tyre_peak_force', '1000:3000:100'), 'the relaxed tyre has no tyre_peak_force'),
    (('basin', '--x', 'mass=0:1:0.5', '--y', 'delta0=0:0.1:0.05'), "'mass' is no axis"),
    (('basin', '--x', 'lambda=0:100:50'), 'needs both --x and --y'),
    (('basin', '--duration', '0'), '--duration 0 s is too short to tell shimmy from decay'),
    (('basin', '--duration', '1e300'), 'is too long (at most 600 s)'),
    (('basin', '--delta-dot0', 'nan'), 'delta_dot0 must be finite, got nan'),
    (('basin', '--delta-dot0', '1e300'), 'delta_dot0 = 1e+300 is above the maximum 50 rad/s'),
    (('basin', '--Y0', '-2e6'), 'Y0 = -2000000.0 is below the minimum -1e+06 N'),
    (('orbits', 'lambda', '0:100:10', '--plot', '/nonexistent/x.png'), 'no folder /nonexistent'),
])
def test_bad_options_get_one_line_and_exit_2(args, says):
    r = shimmy_cli('analyze', *args)
    assert r.returncode == 2, r.stdout
    assert says in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
