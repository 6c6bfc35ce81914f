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
The brush tyre (issue 43): the string tyre with sigma -> 0 and a friction limit.

Each physics check is against an independent method: the exact sigma -> 0 string roots of
the characteristic equation (not the patch's discretisation), the closed-form brush curve
(Pacejka ch. 3), brute-force quadrature; the discretisation's convergence by halving the
cells.
"""
import json
import math
import subprocess
import sys

from cli_runs import run_tool
from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from shimmy_ros.cli.analyze import main as analyze_main
from shimmy_ros.linear.linearise import eigenvalues, shimmy_eigenvalue
from shimmy_ros.linear.modes import measure
from shimmy_ros.model import brush_tyre, steady_tyre, string_tyre
from shimmy_ros.model.control import Damper
from shimmy_ros.model.parameters import ShimmyParams
from shimmy_ros.model.simulator import simulate, Simulator
from shimmy_ros.nonlinear.cycles import settled_cycle, swings
from shimmy_ros.study import spec as studyspec
from shimmy_ros.study.driver import run_study
from shimmy_ros.study.engines import InProcessEngine
from shimmy_ros.views.scene import PatchTrace

BRUSH = ShimmyParams(tyre_model='brush')


def run(p, seconds, delta0, dt=1e-3):
    """delta(t) [rad] of the plant's own step, and the simulator at its end."""
    sim = Simulator(p, dt, delta0=delta0)
    n = int(round(seconds / dt))
    delta = np.array([sim.step(0.0)[2] for _ in range(n)])
    return np.arange(1, n + 1) * dt, delta, sim


def test_clipped_line_against_quadrature():
    """The rear zone's line held within the limit: closed form (both codes) = quadrature."""
    rng = np.random.default_rng(7)
    a = 0.1
    for _ in range(300):
        q = rng.uniform(1e-4, 1e-2)
        xa = rng.uniform(-a, a)
        xb = xa - rng.uniform(1e-4, 0.05)
        lo = max(xb, -a)
        ea, eb = rng.normal(size=2) * q * rng.choice([0.01, 1.0, 3.0])
        x = np.linspace(lo, xa, 40001)
        e = ea + (ea - eb) / (xa - xb) * (x - xa)
        f = np.clip(e, -q * (1 - x ** 2 / a ** 2), q * (1 - x ** 2 / a ** 2))
        want = np.array([np.trapezoid(f, x), np.trapezoid(x * f, x)])
        for got in (brush_tyre.clipped_line(xa, ea, xb, eb, lo, a, q),
                    brush_tyre.clipped_line_of_one(xa, ea, xb, eb, lo, a, q)):
            assert np.allclose(got, want, rtol=0, atol=1e-7 * q * a * a)


def test_small_motion_grows_as_the_exact_sigma_to_zero_string_root():
    """A kick of 1e-6 rad grows at the exact root of the string's equation with sigma -> 0."""
    t, delta, _ = run(BRUSH, 3.0, 1e-6)
    mode, why = measure(t, delta, skip=0.5)
    exact = eigenvalues(BRUSH.with_(tyre_model='stretched_string', sigma=1e-7))[0]
    assert mode is not None, why
    assert abs(mode.growth - exact.real) < 1e-3 * abs(exact.real)
    assert abs(mode.omega - exact.imag) < 1e-4 * exact.imag


def test_bristles_hold_the_limit_and_enter_undeflected():
    """Over a large shimmy every bristle in the patch is within the limit; eta1 stays 0."""
    _, delta, sim = run(BRUSH, 2.0, 0.05)
    p, patch = sim.p, sim.integrator.patch
    y, _, d = sim.full[:3]
    xi, eta = string_tyre.wheel_frame(np.asarray(patch.X), np.asarray(patch.L), sim.travel,
                                      y, d, p)
    inside = (xi <= p.tyre_contact_half_length) & \
        (xi >= -p.tyre_contact_half_length + patch.spacing(p))
    lim = brush_tyre.limit(xi[inside], p)
    assert np.all(np.abs(eta[inside]) <= lim * (1 + 1e-9) + 1e-15)
    assert np.any(np.abs(eta[inside]) >= lim * (1 - 1e-9))    # and some slide
    assert sim.eta1 == 0.0
    assert np.all(np.isfinite(delta))


@pytest.mark.parametrize('what', ['growth', 'orbit'])
def test_halving_the_cells_changes_growth_and_orbit_by_less_than_a_thousandth(what, monkeypatch):
    """32 and 64 cells: the growth of a small motion, the swing near the orbit (< 0.1%)."""
    got = []
    for cells in (32, 64):
        monkeypatch.setattr(string_tyre, 'BRUSH_SEGMENTS', cells)
        if what == 'growth':
            t, delta, _ = run(BRUSH, 2.5, 1e-6)
            got.append(measure(t, delta, skip=0.5)[0].growth)
        else:
            t, delta, _ = run(BRUSH, 4.0, 0.0227)
            got.append(swings(t, delta).amplitude[-1])
    assert abs(got[1] - got[0]) < 1e-3 * abs(got[1])


def test_live_changes_in_and_out_of_brush_keep_the_run_and_relay_the_patch():
    """Relaxed -> brush -> string -> brush: every step finite, the patch laid anew each time."""
    sim = Simulator(ShimmyParams(), 1e-3, delta0=0.02)
    for model in ('brush', 'stretched_string', 'brush', 'magic_formula', 'brush'):
        patch = sim.integrator.patch
        sim.set_params(sim.p.with_(tyre_model=model))
        if model == 'brush':
            assert sim.integrator.patch is not patch and sim.eta1 == 0.0
        for _ in range(200):
            assert all(math.isfinite(v) for v in sim.step(0.0))
    # every parameter live: a, C and the friction limit change the force at once
    before = sim.integrator.forces(sim.dynamic)
    for change in ({'tyre_contact_half_length': 0.15}, {'C': 60000.0},
                   {'tyre_peak_force': 500.0}):
        sim.set_params(sim.p.with_(**change))
        after = sim.integrator.forces(sim.dynamic)
        assert after != before
        before = after
        for _ in range(100):
            assert all(math.isfinite(v) for v in sim.step(0.0))


def pacejka_brush(s, C, D, a):
    """Return the brush curve with parabolic pressure, typed from Pacejka ch. 3 (not ours)."""
    theta = C / (3.0 * D)          # 2 c_p a^2 / (3 mu F_z) with C = 2 c_p a^2
    u = abs(theta * s)
    if u >= 1.0:
        return D * math.copysign(1.0, s), 0.0, 1.0
    Y = 3.0 * D * theta * s * (1.0 - u + u * u / 3.0)
    Mz = -D * a * theta * s * (1.0 - 3.0 * u + 3.0 * u * u - u ** 3)
    return Y, Mz, u


@settings(max_examples=40, deadline=None)
@given(slip=st.floats(-0.6, 0.6), a=st.floats(0.02, 0.5), C=st.floats(2e3, 5e5),
       D=st.floats(200.0, 2e4))
def test_steady_brush_curve_is_the_closed_form_at_slips_no_test_chose(slip, a, C, D):
    """The plant's own patch laid at a constant slip: Y, M_z and the share, Pacejka's to 1e-3."""
    p = ShimmyParams(tyre_model='brush', tyre_contact_half_length=a, C=C, tyre_peak_force=D)
    curve = steady_tyre.steady_curve(p, np.array([slip]))
    Y, Mz, share = pacejka_brush(slip, C, D, a)
    assert abs(curve.Y[0] - Y) < 1e-3 * D
    assert abs(curve.Mz[0] - Mz) < 1e-3 * D * a
    assert abs(curve.sliding[0] - share) < 1.0 / 32   # within a cell (the rear edge's)
    assert steady_tyre.check_curve(curve, p).passed


def test_analyze_tyre_every_model_and_its_refusals(capsys):
    """`analyze tyre` for each tyre (JSON strict, checked where it can be); bad input exit 2."""
    for model in ('relaxed', 'magic_formula', 'stretched_string', 'brush'):
        assert analyze_main(['tyre', '--tyre-model', model, '--slip', '-0.2:0.2:0.1',
                             '--json']) == 0
        out = json.loads(capsys.readouterr().out)
        assert len(out['Y']) == 5 and out['Y'][2] == 0.0
        if model in ('stretched_string', 'brush'):
            assert out['check']['passed'] is True
        else:
            assert out['check'] is None and out['check_reason']
        if model == 'magic_formula':
            assert abs(out['Y'][4]) < 2000.0 + 1e-9
    assert analyze_main(['tyre', '--tyre-model', 'brush', '--tyre-peak-force', '1000',
                         '--slip', '0.5:0.5:1', '--json']) == 0
    assert json.loads(capsys.readouterr().out)['Y'] == [pytest.approx(1000.0)]
    for bad in (['--tyre-model', 'brush', '--sigma', '0.3'], ['--tyre-model', 'relaxed',
                '--sigma', '0.3'], ['--tyre-model', 'nonholonomic'], ['--slip', '0:20:1'],
                ['--tyre-model', 'brush', '--tyre-peak-force', 'nan'], ['--k', '3'],
                ['--all-tyres'], ['--tyre-model', 'brush', '--tyre-shape-factor', '1.5']):
        assert analyze_main(['tyre'] + bad) == 2, bad
        err = capsys.readouterr().err
        assert err.count('\n') == 1 and 'Traceback' not in err


def test_linear_roots_are_the_sigma_to_zero_string_roots_to_1e6():
    """The sticking patch's roots: the string tyre's with sigma -> 0, over v, a and a gain."""
    v = np.array([0.7, 2.0, 5.0, 10.0, 30.0])
    a = np.array([0.05, 0.1, 0.2, 0.1, 0.3])
    brush = eigenvalues(ShimmyParams(tyre_model='brush', v=v, tyre_contact_half_length=a), 50.0)
    string = eigenvalues(ShimmyParams(tyre_model='stretched_string', sigma=1e-11, v=v,
                                      tyre_contact_half_length=a), 50.0)
    assert np.all(np.isfinite(brush[:, :8]))
    assert np.max(np.abs(brush[:, :8] - string[:, :8])) < 1e-6


def test_linear_commands_take_the_brush_tyre_and_the_plant_agrees(capsys):
    """Take eig (argument principle: none missed), critical, margin: the plant's step checks."""
    assert analyze_main(['eig', '--tyre-model', 'brush', '--json']) == 0
    check = json.loads(capsys.readouterr().out)['convergence']
    assert check['none_missed'] is True and check['agree'] < 1e-10
    assert analyze_main(['margin', '--tyre-model', 'brush', '--json']) == 0
    lam = json.loads(capsys.readouterr().out)['lambda_critical']
    assert analyze_main(['critical', 'k', '--tyre-model', 'brush', '--min', '50000', '--max',
                         '90000', '--json']) == 0
    k = json.loads(capsys.readouterr().out)['crossings'][0]['value']
    # the plant's own step at a tiny amplitude (the patch sticks): no growth at either limit
    for p, damper in ((BRUSH.with_(k=k), 0.0), (BRUSH, lam)):
        sim = Simulator(p, 1e-3, delta0=1e-6)
        delta = []
        for _ in range(3000):
            delta.append(sim.step(-damper * sim.full[3])[2])
        mode = measure(np.arange(1, 3001) * 1e-3, np.array(delta), skip=0.5)[0]
        assert abs(mode.growth) < 2e-3, (p.k, damper, mode.growth)
    assert analyze_main(['margin', '--tyre-model', 'brush', '--lambda', '200', '--json']) == 0
    tau = json.loads(capsys.readouterr().out)['delay_margin']['delay_margin']
    assert 0.03 < tau < 0.05
    # the plant's loop with the delay 6 ms either side of the margin (its step adds ~0.5 ms)
    for delay, grows in ((tau - 0.006, False), (tau + 0.006, True)):
        t, X = simulate(BRUSH, 4.0, delta0=1e-6, damper=Damper(200.0, delay=delay))
        mode = measure(t, X[:, 2], skip=1.0)[0]
        assert (mode.growth > 0) == grows, (delay, mode.growth)
    assert analyze_main(['compare-tyres', '--tyre-model', 'brush', '--speeds', '1:3:1',
                         '--json']) == 0
    assert set(json.loads(capsys.readouterr().out)['growth']) == {'brush', 'stretched_string',
                                                                  'relaxed_a'}


# -------------------------------------------------------------------------------- the rig

@pytest.fixture(scope='module')
def brush_recording(tmp_path_factory):
    """3 s of the lockstep rig with the brush tyre from a small kick (the patch sticks)."""
    out = tmp_path_factory.mktemp('brush') / 'run.mcap'
    r = subprocess.run([sys.executable, '-m', 'shimmy_ros.nodes.rig', '--ros-args',
                        '-p', 'duration:=3', '-p', 'real_time_factor:=0.0',
                        '-p', 'tyre_model:=brush', '-p', 'delta0:=0.001',
                        '-p', f'output:={out}'], capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    return out


def test_the_rigs_brush_recording_reports_the_sticking_patchs_root(brush_recording):
    """Recorded by the rig, read by report: every answer, the growth of the exact root."""
    code, out, err = run_tool('report', brush_recording, '--json')
    assert code == 0, err
    report = json.loads(out)
    assert report['control_loop'] == {'answered': 3000, 'missed': 0}
    (segment,) = report['segments']
    assert segment['parameters']['tyre_model'] == 'brush'
    root = eigenvalues(BRUSH)[0]
    assert segment['measured']['growth'] == pytest.approx(root.real, rel=0.05)
    assert segment['measured']['omega'] == pytest.approx(root.imag, rel=0.01)


def test_identify_refuses_the_brush_tyre_rather_than_print_an_unchecked_fit(brush_recording):
    """Issue 43 step 6 is not built: one line, exit 2, no estimate (asked or recorded)."""
    for argv in (['--tyre-model', 'brush', '--params', 'C'], ['--params', 'C']):
        code, out, err = run_tool('identify', brush_recording, *argv)
        assert code == 2 and 'not built yet' in err and err.count('\n') == 1, (out, err)
        assert '+/-' not in out


def test_the_scene_draws_the_brush_patch_the_plant_holds():
    """Rebuilt from the states alone (Foxglove, replays), the drawn patch is the plant's."""
    p = BRUSH
    sim = Simulator(p, 1e-3, delta0=0.03)
    view = PatchTrace()
    view.use(p.as_dict())
    for i in range(1500):
        y, y_dot, delta, delta_dot, Y = sim.step(0.0)
        view.add((i + 1) * 1_000_000, y, y_dot, delta, delta_dot)
    xi, eta = sim.integrator.patch.shape(sim.travel, y, delta, sim.eta1, p)
    xv, ev = view.patch.shape(view.travel, y, delta, view.eta1, p)
    drawn = np.interp(xi[::-1], xv[::-1], ev[::-1])[::-1]
    # its nodes are laid at other instants: where the limit falls steeply to the rear edge
    # the same profile differs between them by a node's shift; its area (the force) agrees
    assert np.max(np.abs(drawn - eta)) < 0.1 * np.max(np.abs(eta))
    area = -np.trapezoid(eta, xi)
    assert abs(-np.trapezoid(ev, xv) - area) < 0.01 * abs(area)
    assert view.on_ground(y, delta)


def test_a_study_batch_of_brush_runs_equals_the_plants_simulator(tmp_path):
    """A study over the kick (numpy over the batch, each run its patch) = one-run simulations."""
    spec = studyspec.build(grid=[('delta0', '0.002,0.05')], fixed=[('tyre_model', 'brush')],
                           duration=2.0)
    cols = run_study(spec, tmp_path / 's.parquet', InProcessEngine(), progress=False).columns
    for i in range(2):
        t, x = simulate(BRUSH, 2.0, delta0=cols['delta0'][i])
        assert cols['amplitude_delta'][i] == pytest.approx(np.abs(x[-1000:, 2]).max(),
                                                           rel=1e-7)


FIXTURE_USER = """
import pytest
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from std_msgs.msg import Float64


class MyDamper(Node):
    def __init__(self):
        super().__init__('my_damper')
        self.pub = self.create_publisher(Float64, 'steer_torque', qos_profile_sensor_data)
        self.create_subscription(Float64, 'fork_rate', self.on_rate, qos_profile_sensor_data)

    def on_rate(self, msg):
        self.pub.publish(Float64(data=-200.0 * msg.data))


@pytest.mark.shimmy_rig(tyre_model='brush', delta0=0.001)
def test_brush(shimmy_rig):
    shimmy_rig.add_node(MyDamper())
    run = shimmy_rig.run(3.0)
    run.assert_answered()
    run.assert_growth(lam=200.0)
    assert run.plant['tyre_model'] == 'brush'
"""


def test_the_fixture_runs_a_users_controller_on_the_brush_tyre(tmp_path):
    """A user's test with the shimmy_rig fixture on the brush tyre: its growth the model's."""
    (tmp_path / 'test_user.py').write_text(FIXTURE_USER)
    done = subprocess.run([sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider',
                           f'--basetemp={tmp_path / "tmp"}', 'test_user.py'], cwd=tmp_path,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr


@pytest.mark.parametrize('argv', [['orbits', 'lambda', '0:100:50'], ['basin'],
                                  ['folds', 'lambda', '150:300:50', 'torque_limit'],
                                  ['regions', 'lambda', '50:100:50', 'torque_limit', '5:10:5']])
def test_the_orbit_solvers_refuse_the_brush_tyre_in_one_line_saying_why(capsys, argv):
    """Not built yet (issue 43 step 5): refused, exit 2, not a verdict on its orbits."""
    assert analyze_main(argv + ['--tyre-model', 'brush']) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'brush tyre yet' in err and 'no limit cycle' not in err


# ------------------------------------------------------------- the bistable speed range

BISTABLE = BRUSH.with_(k=150000.0, tyre_contact_half_length=0.4)


def swing_at_end(p, delta0, seconds=12.0, dt=1e-3):
    """Return the last 1.5 s's max |delta| [rad] and the settled cycle (or None): plant's step."""
    t, X = simulate(p, seconds, dt=dt, delta0=delta0)
    n = int(round(4.0 / dt))
    cycle, _ = settled_cycle(t[-n:], X[-n:, 2], X[-n:, 0])
    return float(np.abs(X[-int(1.5 / dt):, 2]).max()), cycle


def test_bistable_speed_a_small_kick_decays_a_large_one_stays():
    """At k = 150 kN/m, a = 0.4 m, v = 2 m/s the straight run is stable, and so is a shimmy."""
    p = BISTABLE.with_(v=2.0)
    assert shimmy_eigenvalue(p).real < -0.2           # the exact root: stable
    small, none = swing_at_end(p, 0.01)
    large, cycle = swing_at_end(p, 0.2)
    assert small < 1e-4 and none is None
    assert cycle is not None and 0.025 < cycle.amplitude_delta < 0.04
    # the orbit again with half the step (a second discretisation): within 1%
    again, cycle2 = swing_at_end(p, 0.2, dt=5e-4)
    assert cycle2.amplitude_delta == pytest.approx(cycle.amplitude_delta, rel=0.01)
    assert cycle2.period == pytest.approx(cycle.period, rel=0.01)
    # outside the range: below its fold the large kick dies too; past the exact critical
    # speed (2.0962 m/s) the small kick grows
    assert swing_at_end(p.with_(v=1.8), 0.2, 8.0)[0] < 1e-3
    t, X = simulate(p.with_(v=2.15), 5.0, delta0=1e-4)
    assert measure(t, X[:, 2], skip=1.0)[0].growth > 0.05
