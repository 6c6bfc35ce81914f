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
The stretched-string tyre: its patch, its exact roots, checked by two independent methods.

The independent equations here are typed from the model's statement (the issue's and
Pacejka's), not taken from the package: the linear equations about the straight run with
the patch's integrals over the delay, integrated in time by Runge-Kutta over a history
buffer, and their characteristic function in the Laplace domain in closed form.
"""
import json
import math
import subprocess
import sys

from cli_runs import run_tool
import numpy as np
import pytest
from shimmy_ros.cli.analyze import main as analyze_main
from shimmy_ros.linear import stability, string_check, string_roots
from shimmy_ros.linear.linearise import eigenvalues
from shimmy_ros.model.parameters import ShimmyParams
from shimmy_ros.model.simulator import simulate, Simulator
from shimmy_ros.model.string_tyre import (Patch, patch_integrals, patch_integrals_of_one,
                                          PATCH_SEGMENTS, SPARE, wheel_frame)
from shimmy_ros.views.scene import PatchTrace, scene_update, Trace

STRING = ShimmyParams(tyre_model='stretched_string')
#: cases not in the docs (the docs use the defaults, v = 2 and a = 0.2)
CASES = [{'k': 45000.0, 'v': 6.0, 'tyre_contact_half_length': 0.15, 'sigma': 0.25},
         {'k': 80000.0, 'v': 4.0, 'tyre_contact_half_length': 0.3, 'sigma': 0.15, 'e': 0.8}]


def hand_typed(p):
    """Return (a, sigma, v, c_c) of the rig, typed from the model's statement."""
    a, sigma, v = p.tyre_contact_half_length, p.sigma, p.v
    c_c = p.C / (2 * (sigma + a) ** 2)
    return a, sigma, v, c_c


def hand_char(s, p):
    """
    Return det M(s) of the hand-typed linear equations (over y, delta, eta1's transforms).

    Izz delta'' = -f k y - (e - f) Y + M_z;  m y'' = -k y + Y + m f delta''
    eta1' = -(y' - v delta - e delta') - a delta' - v eta1 / sigma
    p = y - (e - a) delta + eta1;  eta(xi) = p(t - (a - xi)/v) - y + e delta - xi delta
    """
    a, sigma, v, c_c = hand_typed(p)
    tau = 2 * a / v
    E0 = (1 - np.exp(-s * tau)) / s
    E1 = a * E0 - v * (1 - np.exp(-s * tau) * (1 + s * tau)) / s ** 2
    # rows over (y, delta, eta1): p, I0, I1, eta1, eta2
    P = np.array([1.0, -(p.e - a), 1.0], dtype=complex)
    I0 = v * E0 * P + np.array([-2 * a, 2 * a * p.e, 0.0])
    I1 = v * E1 * P + np.array([0.0, -2 * a ** 3 / 3, 0.0])
    eta1 = np.array([0.0, 0.0, 1.0])
    eta2 = np.exp(-s * tau) * P + np.array([-1.0, p.e + a, 0.0])
    Y = c_c * (I0 + sigma * (eta1 + eta2))
    Mz = c_c * (I1 + sigma * (sigma + a) * (eta1 - eta2))
    # the equations as rows of M(s) over (y, delta, eta1)
    r_delta = p.Izz * s ** 2 * np.array([0, 1, 0]) + np.array([p.f * p.k, 0, 0]) \
        + (p.e - p.f) * Y - Mz
    r_y = p.m * s ** 2 * np.array([1, 0, 0]) + np.array([p.k, 0, 0]) - Y \
        - p.m * p.f * s ** 2 * np.array([0, 1, 0])
    r_eta = np.array([s, -v - p.e * s + a * s, s + v / sigma])
    return np.linalg.det(np.array([r_y, r_delta, r_eta]))


def simulate_hand_typed(p, duration, dt=2e-4, delta0=1e-3):
    """RK4 of the hand-typed linear equations, the history p on a buffer of every step."""
    a, sigma, v, c_c = hand_typed(p)
    tau = 2 * a / v
    lag = int(round(tau / dt))
    assert abs(lag * dt - tau) < 1e-12, 'pick a, v so that the delay is a whole number of steps'
    theta = np.arange(lag + 1) * dt
    xi = a - v * theta
    w = np.full(lag + 1, dt)
    w[0] = w[-1] = dt / 2      # trapezoids over the history
    hist = np.zeros(lag + 1)   # p(t - theta_j); the straight run before t = 0

    def f(u, past):
        y, yd, d, dd, e1 = u
        ph = np.concatenate([[y - (p.e - a) * d + e1], past[1:]])
        eta = ph - y + p.e * d - xi * d
        I0, I1 = v * 0 + np.sum(w * eta) * v, np.sum(w * xi * eta) * v
        eta2 = eta[-1]
        Y = c_c * (I0 + sigma * (e1 + eta2))
        Mz = c_c * (I1 + sigma * (sigma + a) * (e1 - eta2))
        ddd = (-p.f * p.k * y - (p.e - p.f) * Y + Mz) / p.Izz
        ydd = (-p.k * y + Y + p.m * p.f * ddd) / p.m
        v_lat = yd - v * d - p.e * dd
        return np.array([yd, ydd, dd, ddd, -v_lat - a * dd - v * e1 / sigma])

    u = np.array([0.0, 0.0, delta0, 0.0, 0.0])
    hist[0] = -(p.e - a) * delta0
    n = int(round(duration / dt))
    out = np.empty(n)
    for i in range(n):
        k1 = f(u, hist)
        k2 = f(u + dt / 2 * k1, hist)
        k3 = f(u + dt / 2 * k2, hist)
        k4 = f(u + dt * k3, hist)
        u = u + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        hist = np.concatenate([[u[0] - (p.e - a) * u[2] + u[4]], hist[:-1]])
        out[i] = u[2]
    return np.arange(1, n + 1) * dt, out


def fitted_root(t, x, after):
    """Growth [1/s] and frequency [rad/s] of the signal's dominant mode, from its peaks."""
    keep = t > after
    t, x = t[keep], x[keep]
    i = np.nonzero((x[1:-1] > x[:-2]) & (x[1:-1] >= x[2:]))[0] + 1
    # each peak to parabolic accuracy
    y0, y1, y2 = x[i - 1], x[i], x[i + 1]
    off = 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2)
    tp = t[i] + off * (t[1] - t[0])
    xp = y1 - 0.25 * (y0 - y2) * off
    growth = np.polyfit(tp, np.log(xp), 1)[0]
    omega = 2 * math.pi / np.mean(np.diff(tp))
    return complex(growth, omega)


def test_the_limit_of_a_short_patch_is_the_relaxed_tyre():
    relaxed = eigenvalues(ShimmyParams())
    short = eigenvalues(STRING.with_(tyre_contact_half_length=1e-7))[:5]
    assert np.max(np.abs(short - relaxed) / np.abs(relaxed)) < 1e-6
    assert stability.margin(STRING.with_(tyre_contact_half_length=1e-7)).lambda_critical \
        == pytest.approx(stability.margin(ShimmyParams()).lambda_critical, rel=1e-6)


@pytest.mark.parametrize('case', CASES)
def test_every_root_is_a_root_of_the_hand_typed_characteristic_function(case):
    p = STRING.with_(**case)
    roots = eigenvalues(p)
    near = [s for s in roots if s.real > -60]
    assert len(near) >= 5
    for s in near:
        scale = abs(hand_char(s * (1 + 1e-3), p))   # the function's size just beside it
        assert abs(hand_char(s, p)) < 1e-6 * scale, s


@pytest.mark.parametrize('case', CASES)
def test_no_root_is_missed_the_argument_principle_counts_them(case):
    """Roots of the hand-typed function in a box, counted by its winding: those we list."""
    p = STRING.with_(**case)
    roots = eigenvalues(p)
    lo, hi = -12.0, 5.0
    top = 60.0
    inside = [s for s in roots if lo < s.real < hi and abs(s.imag) < top]
    edge = np.concatenate([np.linspace(lo, hi, 2000) - 1j * top,      # anticlockwise
                           hi + 1j * np.linspace(-top, top, 4000),
                           np.linspace(hi, lo, 2000) + 1j * top,
                           lo + 1j * np.linspace(top, -top, 4000)])
    values = np.array([hand_char(z, p) for z in edge])
    winding = np.sum(np.angle(values[1:] / values[:-1])) / (2 * math.pi)
    # M(s) is entire (E0, E1 have removable singularities at 0): the winding counts its zeros
    assert round(winding) == len(inside)
    assert len(inside) >= 2


@pytest.mark.parametrize('case', CASES)
def test_a_time_domain_simulation_of_the_linear_equations_gives_the_rightmost_root(case):
    p = STRING.with_(**case)
    root = eigenvalues(p)[0]
    t, delta = simulate_hand_typed(p, 5.0)
    fitted = fitted_root(t, delta, after=2.0)
    assert abs(fitted - root) < 0.005 * abs(root), (fitted, root)


def test_the_pseudospectral_model_alone_converges_to_the_refined_roots():
    p = STRING.with_(**CASES[0])
    refined = eigenvalues(p)[:5]
    lin = string_roots.linearise(p, 64)
    raw = np.linalg.eigvals(lin.A)
    for s in refined:
        assert np.min(np.abs(raw - s)) < 1e-6 * abs(s)
    check = string_check.convergence(p)
    assert check['agree'] < 1e-9 and check['residual'] < 1e-9


def test_at_a_long_patch_speed_has_a_stable_window_that_the_relaxed_tyre_misses():
    p = STRING.with_(tyre_contact_half_length=0.2)
    found = stability.crossings(p, stability.NO_DAMPER, 'v', 1.0, 5.0, n=401)
    assert [c.direction for c in found] == ['stabilising', 'destabilising']
    low, high = found[0].value, found[1].value
    assert low < 2.0 < high
    assert stability.growth_rate(p, param='v', values=[2.0])[0] < 0
    assert stability.growth_rate(ShimmyParams(), param='v', values=[2.0])[0] > 0


def test_the_steady_side_force_of_a_sideslip_is_the_cornering_stiffness_times_the_slip():
    """Drive the nonlinear patch straight at a small slip angle: Y -> C slip."""
    slip = 1e-3
    p = STRING.with_(v=5.0)
    patch = Patch(p, 0.0, 0.0, 0.0)
    # the wheel heads along x while its path drifts sideways: the slip is -v_lat / v
    dt = 1e-3
    eta1 = 0.0
    for i in range(1, 3000):
        travel, y = p.v * i * dt, -slip * p.v * i * dt
        eta1 += dt * (-(-slip * p.v) - p.v * eta1 / p.sigma)
        patch.lay(travel, y, 0.0, eta1, p)
    Y, Mz = patch.forces(travel, y, 0.0, eta1, p)
    assert Y == pytest.approx(p.C * slip, rel=1e-3)


def test_the_one_run_integrals_are_the_batch_integrals():
    rng = np.random.default_rng(3)
    p = STRING.with_(tyre_contact_half_length=0.12)
    a = p.tyre_contact_half_length
    for _ in range(20):
        patch = Patch(p, 0.0, 0.0, 0.0)
        # road points from just behind the patch to its front, as laid (newest first)
        spacing = 2 * a / PATCH_SEGMENTS * rng.uniform(0.7, 1.3, PATCH_SEGMENTS + SPARE)
        X = 0.01 - p.e + a - rng.uniform(0, 0.01) - np.cumsum(spacing)
        L = rng.normal(0, 1e-3, X.size)
        patch.X.clear()
        patch.L.clear()
        patch.X.extend(X)
        patch.L.extend(L)
        pose = (0.01, 0.002, 0.02)
        eta1 = 3e-4
        one = patch.integrals(*pose, eta1, p)
        xi, eta = wheel_frame(X, L, *pose, p)
        batch = patch_integrals(np.concatenate([[a], xi]), np.concatenate([[eta1], eta]), a)
        assert np.allclose(one[:2], batch[:2], rtol=1e-12, atol=1e-18)
        assert one[3] == pytest.approx(float(batch[2]), rel=1e-12, abs=1e-18)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        direct = patch_integrals_of_one(a, eta1, X, L, c, s, pose[0] - p.e * c,
                                        pose[1] - p.e * s)
        assert direct[0] == pytest.approx(one[0])


def test_the_patch_memory_is_bounded_whatever_the_speed():
    for v in (0.1, 10.0, 100.0):
        p = STRING.with_(v=v, tyre_contact_half_length=1.0 if v < 1 else 0.01)
        t, X = simulate(p, 0.3)
        assert np.all(np.isfinite(X))
    patch = Patch(STRING, 0.0, 0.0, 0.0)
    for i in range(1000):
        patch.lay(0.05 * i, 0.0, 0.0, 0.0, STRING)
    assert len(patch.X) == PATCH_SEGMENTS + SPARE


# -------------------------------------------------------------------------------- commands

def run_analyze(capsys, *argv):
    code = analyze_main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_compare_tyres_marks_the_window_where_only_the_string_is_stable(capsys):
    code, out, err = run_analyze(capsys, 'compare-tyres', '--tyre-contact-half-length', 0.2,
                                 '--speeds', '1:4:0.05', '--json')
    assert code == 0, err
    d = json.loads(out)
    assert set(d['growth']) == {'stretched_string', 'relaxed_sigma', 'relaxed_sigma_plus_a'}
    (window,) = d['disagree']
    assert window['stable'] == {'stretched_string': True, 'relaxed_sigma': False,
                                'relaxed_sigma_plus_a': False}
    string = [c['value'] for c in d['crossings']['stretched_string']]
    assert window['v_min'] == pytest.approx(string[0]) and \
        window['v_max'] == pytest.approx(string[1])
    code, out, _ = run_analyze(capsys, 'compare-tyres', '--tyre-contact-half-length', 0.2,
                               '--speeds', '1:4:0.05')
    assert code == 0 and 'they disagree for v in' in out


@pytest.mark.parametrize('argv, words', [
    (('orbits', 'v', '1:10:1'), 'orbits does not take the stretched_string tyre'),
    (('basin',), 'basin does not take the stretched_string tyre'),
    (('eig', '--tyre-contact-half-length', '-0.1'), 'must be > 0'),
    (('eig', '--tyre-contact-half-length', 'nan'), 'finite'),
    (('eig', '--tyre-contact-half-length', '5'), 'above the maximum'),
])
def test_what_the_string_tyre_cannot_take_is_one_line_and_exit_2(capsys, argv, words):
    code, out, err = run_analyze(capsys, *argv, '--tyre-model', 'stretched_string')
    assert code == 2 and words in err and len(err.strip().splitlines()) == 1, err


def test_sweeping_the_patch_length_under_another_tyre_is_refused(capsys):
    code, _, err = run_analyze(capsys, 'sweep', 'tyre_contact_half_length', '0.1:0.3:0.1')
    assert code == 2 and 'the relaxed tyre has no tyre_contact_half_length' in err


def test_eig_of_the_string_tyre_says_its_roots_converged(capsys):
    code, out, _ = run_analyze(capsys, 'eig', '--tyre-model', 'stretched_string', '--json')
    d = json.loads(out)
    check = d['convergence']
    assert code == 0 and check['agree'] < 1e-9 and check['none_missed']
    assert check['roots_checked'] == check['counted'] == len(d['eigenvalues'])
    assert string_roots.ROOTS - 1 <= len(d['eigenvalues']) <= string_roots.ROOTS


def test_every_listed_root_settles_on_the_hand_typed_equation_in_whole_pairs(capsys):
    """Issue 36: -174.63 +1367.90i was listed, out of order, without a conjugate, no root."""
    code, out, _ = run_analyze(capsys, 'eig', '--tyre-model', 'stretched_string', '--json')
    roots = np.array([complex(r['re'], r['im']) for r in json.loads(out)['eigenvalues']])
    assert code == 0 and len(roots) >= 5
    assert np.all(np.diff(roots.real) <= 1e-9)                     # by real part
    for s in roots:
        assert np.min(np.abs(roots - s.conjugate())) < 1e-3 * abs(s)   # its conjugate listed
        scale = abs(hand_char(s * (1 + 1e-3), STRING))
        assert abs(hand_char(s, STRING)) < 1e-5 * scale, s         # a root of the equation
    code, out, _ = run_analyze(capsys, 'eig', '--tyre-model', 'stretched_string')
    assert code == 0 and 'none missed there' in out and '174.63' not in out


def test_a_singular_matrix_in_a_batch_does_not_stop_newton_for_the_rest():
    """Issue 36: the batch's roots depended on which other parameter sets it held."""
    p = STRING.with_(tyre_contact_half_length=1e-9)
    sigmas = np.array([7.585775750291836, 0.01513561248436208])
    batch = eigenvalues(p.with_(sigma=sigmas))
    for row, sigma in zip(batch, sigmas):
        alone = eigenvalues(p.with_(sigma=float(sigma)))
        ok = np.isfinite(alone)
        assert np.array_equal(ok, np.isfinite(row))
        assert np.max(np.abs(row[ok] - alone[ok]) / np.abs(alone[ok])) < 1e-12


def test_critical_sigma_of_a_very_short_patch_answers_as_the_relaxed_tyre(capsys):
    """Issue 36: scipy's 'f(a) and f(b) must have different signs' was the answer."""
    answers = [run_analyze(capsys, 'critical', 'sigma', *tyre)
               for tyre in ((), ('--tyre-model', 'stretched_string',
                                 '--tyre-contact-half-length', '1e-8'))]
    for code, out, err in answers:
        assert code == 0 and 'f(a)' not in out + err, (out, err)
    assert answers[0][1].splitlines()[-1] == answers[1][1].splitlines()[-1]


def test_the_scene_draws_the_patch_the_plant_holds():
    """Rebuilt from the states alone, the drawn string is the plant's to 2% of its size."""
    p = STRING.with_(v=3.0, tyre_contact_half_length=0.2)
    sim = Simulator(p, 1e-3, delta0=0.02)
    view = PatchTrace()
    view.use(p.as_dict())
    for i in range(1500):
        y, y_dot, delta, delta_dot, Y = sim.step(0.0)
        view.add((i + 1) * 1_000_000, y, y_dot, delta, delta_dot)
    xi, eta = sim.integrator.patch.shape(sim.travel, y, delta, sim.eta1, p)
    xv, ev = view.patch.shape(view.travel, y, delta, view.eta1, p)
    drawn = np.interp(xi[::-1], xv[::-1], ev[::-1])[::-1]
    assert np.max(np.abs(drawn - eta)) < 0.02 * np.max(np.abs(eta))
    msg = json.loads(scene_update(1, y, delta, Y, p.e, p.v, Trace(), view.on_ground(y, delta)))
    (patch,) = [e for e in msg['entities'] if e['id'] == 'tyre_patch']
    assert len(patch['lines'][0]['points']) == len(xi)
    relaxed = PatchTrace()
    relaxed.add(0, 0.0, 0.0, 0.0, 0.0)
    assert relaxed.on_ground(0.0, 0.0) == []   # no patch for the other tyres


# -------------------------------------------------------------------------------- the rig

@pytest.fixture(scope='module')
def string_recording(tmp_path_factory):
    """3 s of the lockstep rig with the string tyre (a = 0.15 m, v = 6 m/s), small swings."""
    out = tmp_path_factory.mktemp('string') / 'run.mcap'
    r = subprocess.run([sys.executable, '-m', 'shimmy_ros.nodes.rig', '--ros-args',
                        '-p', 'duration:=3', '-p', 'real_time_factor:=0.0',
                        '-p', 'tyre_model:=stretched_string',
                        '-p', 'tyre_contact_half_length:=0.15', '-p', 'v:=6.0',
                        '-p', f'output:={out}'], capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    return out


def test_the_rigs_recording_measured_as_report_does_gives_the_models_root(string_recording):
    code, out, err = run_tool('report', string_recording, '--json')
    assert code == 0, err
    report = json.loads(out)
    # lockstep: every state answered, the last one too (the run ends after its answer)
    loop = report['control_loop']
    assert loop == {'answered': 3000, 'missed': 0}, loop
    (segment,) = report['segments']
    assert segment['parameters']['tyre_contact_half_length'] == 0.15
    root = eigenvalues(STRING.with_(tyre_contact_half_length=0.15, v=6.0))[0]
    measured = segment['measured']
    assert measured['growth'] == pytest.approx(root.real, rel=0.05)
    assert measured['omega'] == pytest.approx(root.imag, rel=0.01)


def test_identify_finds_the_patch_length_from_a_rig_recording(string_recording):
    code, out, err = run_tool('identify', string_recording, '--tyre-model', 'stretched_string',
                              '--params', 'tyre_contact_half_length', '--json')
    assert code == 0, err
    (fit,) = json.loads(out)['segments']
    a = fit['estimates']['tyre_contact_half_length']
    assert a['value'] == pytest.approx(0.15, rel=0.05)
    assert a['ci95'][0] <= 0.15 <= a['ci95'][1]


def test_live_changes_of_a_sigma_and_v_keep_the_motion_continuous():
    """Change each of the string's parameters mid-run: no jump, then the new model's mode."""
    p = STRING.with_(v=6.0)
    sim = Simulator(p, 1e-3, delta0=0.01)
    changes = {1000: {'tyre_contact_half_length': 0.2}, 1500: {'sigma': 0.25},
               2000: {'v': 5.0}}
    rows = []
    for i in range(6000):
        if i in changes:
            before = list(sim.full)
            p = p.with_(**changes[i])
            sim.set_params(p)
            assert sim.full[:4] == before[:4]   # the state carries over as it was
        rows.append(sim.step(0.0))
    X = np.array(rows)
    steps = np.abs(np.diff(X[:, 2]))
    rate = np.maximum(np.abs(X[1:, 3]), np.abs(X[:-1, 3]))
    assert np.all(steps <= 1.1 * rate * 1e-3 + 1e-9)   # delta moves by its rate, no jump
    assert np.all(np.isfinite(X))
    t = np.arange(1, len(X) + 1) * 1e-3
    fitted = fitted_root(t, X[:, 2], after=4.0)
    root = eigenvalues(p)[0]
    assert abs(fitted - root) < 0.02 * abs(root), (fitted, root)
