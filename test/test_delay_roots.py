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
Issue 42, part 1: the delayed loop's roots, their count and verdict, its margins and tuning.

Each verdict against an independent method: the seed's eigenvalues (the delay does nothing
without gain), Lambert W (the roots of ``s - a exp(-s tau)`` in closed form: a count with a
known total), a pseudospectral model four times as fine, the exact zero-order hold of the
linearisation (scipy's expm, not the plant's integrator), the closed loop's eigenvalues at
random gains.
"""
import json
import math

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.special import lambertw
from shimmy_ros.cli.analyze import main
from shimmy_ros.linear import delay_check
from shimmy_ros.linear import delay_roots as dr
from shimmy_ros.linear import delay_tuning as tuning
from shimmy_ros.linear import loop_delay as ld
from shimmy_ros.linear import sampled_loop as sl
from shimmy_ros.linear.linearise import eigenvalues, linearise
from shimmy_ros.linear.root_count import count_zeros_bounded, CountFailed
from shimmy_ros.model.parameters import ShimmyParams

P = ShimmyParams()
SEED = [0.3462 + 17.0988j, -17.2014 + 23.3163j, -16.2896]   # the seed's k = 60000, no damper


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out = capsys.readouterr().out
    assert code == 0, out
    return out


def strict(text):
    def refuse(name):
        raise AssertionError(f'{name} in the JSON')
    return json.loads(text, parse_constant=refuse)


def near(roots, z, tol):
    return min(abs(complex(r) - z) for r in roots) < tol


# ------------------------------------------------------------ a verdict from a check that passed

@pytest.mark.parametrize('lam', [0.0, 0.001])
def test_no_gain_with_a_delay_is_the_seeds_unstable_rig(capsys, lam):
    if lam == 0:   # no torque to delay: the command refuses the delay it would ignore
        assert main(['eig', '--lambda', '0', '--loop-delay', '0.05']) == 2
        assert 'the loop has no torque to delay' in capsys.readouterr().err
    else:
        out = run(capsys, 'eig', '--lambda', lam, '--loop-delay', 0.05)
        assert '+0.34622    +17.09883i' in out and 'none missed' in out
        assert '\nunstable: the rightmost root of all is +0.3462' in out
        assert '\nstable' not in out
    found = dr.rightmost_roots(P, lam, 0.05)
    for z in SEED:
        assert near(found.roots, z, 1e-3)
    assert found.verdict == 'unstable' and found.count == found.listed_in_box == len(found.roots)


def test_the_box_reaches_a_root_the_candidates_missed(monkeypatch, capsys):
    """Drop the rightmost candidates: the count sees them, the split box finds them."""
    honest = dr.pseudospectral

    def blind(loop, nodes):
        ev = honest(loop, nodes)
        return ev[ev.real < 0]
    monkeypatch.setattr(dr, 'pseudospectral', blind)
    found = dr.rightmost_roots(P, 0.001, 0.05)
    assert found.verdict == 'unstable' and near(found.roots, SEED[0], 1e-3)
    # and with the search of the split box blinded too, no verdict
    monkeypatch.setattr(dr, 'fill', lambda loop, found: np.zeros(0, dtype=complex))
    found = dr.rightmost_roots(P, 0.001, 0.05)
    assert found.count is not None and found.count > found.listed_in_box
    assert found.box[1] > 0.3462         # the box reaches the missed pair
    assert found.verdict is None and found.verdict_text().startswith('verdict unknown')
    out = run(capsys, 'eig', '--lambda', 0.001, '--loop-delay', 0.05)
    assert 'verdict unknown: the argument principle counts' in out
    assert '\nstable' not in out and '\nunstable' not in out


def test_a_count_that_cannot_be_made_gives_no_verdict(monkeypatch, capsys):
    def fails(*args, **kwargs):
        raise CountFailed('a root lies on the contour')
    monkeypatch.setattr(dr, 'count_zeros_bounded', fails)
    out = run(capsys, 'eig', '--lambda', 573.9, '--loop-delay', 0.05)
    assert 'verdict unknown: the count could not be made (a root lies on the contour)' in out
    assert '\nstable' not in out
    js = strict(run(capsys, 'eig', '--lambda', 573.9, '--loop-delay', 0.05, '--json'))
    assert js['verdict'] is None and 'could not be made' in js['verdict_unknown']


# ------------------------------------------------------------ the count: known totals, no aliasing

@pytest.mark.parametrize('a,tau,left,top', [(2.0, 1.0, -6.0, 400.0), (50.0, 0.05, -200.0, 3000.0),
                                            (-3.0, 0.5, -9.0, 800.0)])
def test_the_count_against_lambert_w(a, tau, left, top):
    """Count s - a exp(-s tau): its roots are W_k(a tau) / tau, every branch k (a known total)."""
    loop = ld.DelayedLoop(P=np.array([1.0, 0.0]), Q=np.array([0.0, 1.0]), lam=-a, tau=tau)
    roots = np.array([complex(lambertw(a * tau, k)) / tau for k in range(-400, 401)])
    right = 2 * abs(a) + 5
    want = int(np.sum((roots.real > left) & (roots.real < right) & (np.abs(roots.imag) < top)))
    assert want > 20
    got = count_zeros_bounded(loop, lambda s0, s1: dr.slope(loop, s0, s1), left, right, top)
    assert got.zeros == want


CASES = [({}, 573.9, 0.05), ({}, 50000.0, 0.004),
         ({'m': 120.0, 'Izz': 90.0, 'e': 0.7, 'f': 0.3, 'C': 25000.0}, 800.0, 0.05),
         ({'k': 120000.0, 'v': 22.0, 'sigma': 0.15}, 1200.0, 0.001)]


@pytest.mark.parametrize('kw,lam,tau', CASES)
def test_the_issues_aliased_counts_agree_with_a_finer_model(capsys, kw, lam, tau):
    p = P.with_(**kw)
    found = dr.rightmost_roots(p, lam, tau)
    assert found.count == found.listed_in_box == 8 and found.none_missed
    assert max(found.residuals) < 1e-12
    fine = dr.settle(ld.delayed_loop(p, lam, tau),
                     dr.pseudospectral(ld.delayed_loop(p, lam, tau), 4 * found.nodes))
    left = found.box[0]
    assert len(fine[fine.real > left]) == 8
    for z in found.roots:
        assert near(fine, z, 1e-9 * abs(z) + 1e-11)
    args = ['eig', '--lambda', lam, '--loop-delay', tau]
    for name, value in kw.items():
        args += [f'--{name}', value]
    out = run(capsys, *args)
    assert 'none missed' in out and 'MISSED' not in out


@pytest.mark.parametrize('lam,tau,pair', [(573.9, 1.0, -1.9166 + 32.9406j),
                                          (573.9, 0.95, -2.0929 + 34.680j),
                                          (2000.0, 0.9, -0.8999 + 36.665j)])
def test_long_delays_list_the_pair(lam, tau, pair):
    found = dr.rightmost_roots(P, lam, tau, count=10)
    assert found.none_missed, found.says()
    assert near(found.roots, pair, 1e-3) and near(found.roots, pair.conjugate(), 1e-3)
    assert dr.rightmost_roots(P, lam, tau).none_missed


# ------------------------------------------------------------ margin

def exact_hold_growth(p, lam, dt=1e-3):
    """Return the rightmost root of the loop held over a step, from scipy's expm of (A, B)."""
    lin = linearise(p)
    A, B, c = np.asarray(lin.A), np.asarray(lin.B), np.asarray(lin.c)
    n = len(B)
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n] = A, B
    E = expm(M * dt)
    z = np.linalg.eigvals(E[:n, :n] - lam * np.outer(E[:n, n], c))
    return float(np.max(np.log(np.abs(z))) / dt)


def test_margin_says_the_rig_is_unstable_with_no_delay(capsys):
    rig = sl.sampled_stability(P, 400000.0)
    assert rig.most_steps is None
    assert rig.at_zero.real == pytest.approx(510.9, abs=0.1)
    assert rig.at_zero.real == pytest.approx(exact_hold_growth(P, 400000.0), rel=1e-5)
    assert exact_hold_growth(P, 250000.0) < 0 < exact_hold_growth(P, 350000.0)
    out = run(capsys, 'margin', '--lambda', 400000)
    assert 'UNSTABLE with no delay at lambda 400000' in out and '+510.9' in out
    js = strict(run(capsys, 'margin', '--lambda', 400000, '--json'))
    assert js['delay_margin']['sampled']['most_steps'] is None
    assert 'most_steps_reason' in js['delay_margin']['sampled']


NO_CROSSOVER = [({'v': 8.0, 'k': 70000.0, 'sigma': 0.25}, 250.0, 94.59),
                ({'k': 120000.0, 'v': 22.0, 'sigma': 0.15}, 1200.0, 66.36),
                ({'tyre_model': 'stretched_string', 'tyre_contact_half_length': 0.25,
                  'v': 20.0, 'k': 90000.0, 'sigma': 0.3}, 1500.0, 72.22)]


def options(kw):
    return [x for n, v in kw.items() for x in ('--' + n.replace('_', '-'), v)]


@pytest.mark.parametrize('kw,lam,ms', NO_CROSSOVER)
def test_no_phase_crossover_is_an_infinite_gain_margin(capsys, kw, lam, ms):
    args = options(kw)
    out = run(capsys, 'margin', '--lambda', lam, *args)
    assert 'gain margin infinite' in out and 'stable at every gain' in out
    assert f'delay margin {ms:.4g} ms' in out
    js = strict(run(capsys, 'margin', '--lambda', lam, *args, '--json'))
    assert js['lambda_critical'] is None and 'infinite' in js['lambda_critical_reason']
    assert 1e3 * js['delay_margin']['delay_margin'] == pytest.approx(ms, abs=0.005)
    crit = strict(run(capsys, 'critical', 'loop_delay', '--lambda', lam, *args, '--json'))
    assert crit['crossings'][0]['value'] == js['delay_margin']['delay_margin']
    # stable at every gain: the eigenvalues at gains the ladder did not take
    p = P.with_(**kw)
    for g in np.random.default_rng(1).uniform(0, 3e5, 5):
        assert np.nanmax(np.real(eigenvalues(p, float(g)))) < 0


def test_a_loop_stable_at_every_delay(capsys):
    out = run(capsys, 'margin', '--lambda', 900, '--f', 1.2)
    assert 'gain margin infinite' in out and 'no delay up to 1 s destabilises it' in out
    assert 'stable with any whole number of steps of delay' in out
    p = P.with_(f=1.2)
    for tau in (0.013, 0.2, 0.61, 0.97):
        assert dr.rightmost_roots(p, 900.0, tau).verdict == 'stable'
    assert abs(sl.sampled_roots(p, 900.0, 377).z[0]) < 1


def test_the_delay_margin_is_where_the_counted_roots_cross(capsys):
    for lam in (150.0, 573.9, 2000.0):
        check = delay_check.checked_margin(P, lam)
        assert check.agrees, check.text()
        crit = strict(run(capsys, 'critical', 'loop_delay', '--lambda', lam, '--json'))
        assert crit['crossings'][0]['value'] == check.margin.margin


# ------------------------------------------------------------ tune

def test_tune_for_a_delay_no_gain_survives(capsys):
    out = run(capsys, 'tune', '--for-delay', 0.1)
    assert 'NO gain over' in out and 'survives a delay of 100 ms' in out
    assert 'set it live' not in out and 'delay margin 69.94 ms at lambda 781.2' in out
    js = strict(run(capsys, 'tune', '--for-delay', 0.1, '--json'))
    assert js['recommended'] is False and js['verdict'] == 'unstable'
    best = js['longest_delay_margin']
    assert 1e3 * best['delay_margin'] == pytest.approx(69.94, abs=0.01)
    # a grid of its own: every gain's counted roots at 100 ms are unstable
    for lam in np.geomspace(117.0, 23000.0, 9):
        assert dr.rightmost_roots(P, float(lam), 0.1).verdict == 'unstable'
    # and the best margin is where the roots cross, at the recommended gain
    lam = best['lambda']
    assert dr.rightmost_roots(P, lam, 0.0699).verdict == 'stable'
    assert dr.rightmost_roots(P, lam, 0.0700).verdict == 'unstable'


def test_tune_max_delay_margin_without_a_critical_gain(capsys):
    out = run(capsys, 'tune', '--max-delay-margin', '--v', 20, '--k', 90000)
    assert 'the delay margin is infinite' in out
    found = tuning.tune_max_delay_margin(P.with_(v=20.0, k=90000.0))
    assert math.isinf(found.margin.margin) and found.recommended
    # just past 1 / max |G| the loop gain crosses 1: a finite margin
    assert math.isfinite(ld.delay_margin(P.with_(v=20.0, k=90000.0), found.lam * 1.01).margin)


# ------------------------------------------------------------ the columns, and strict JSON

def test_the_columns_are_paired_root_by_root(capsys):
    out = run(capsys, 'eig', '--lambda', 0.001, '--loop-delay', 0.05)
    assert '-355.92095     +0.00000i      -352.29857     +0.00000i' in out
    pairs = sl.paired([1 + 10j, -5 + 0j, -300 + 0j], [-4.9 + 0j, 1.1 + 10j])
    assert pairs == [(1 + 10j, 1.1 + 10j), (-5 + 0j, -4.9 + 0j), (-300 + 0j, None)]


def test_eig_json_is_strict_without_gain(capsys):
    js = strict(run(capsys, 'eig', '--lambda', 1e-9, '--loop-delay', 0.05, '--json'))
    assert all(r['re'] is not None or 'reason' in r for r in js['sampled']['roots'])
    assert js['verdict'] == 'unstable' and js['none_missed'] is True


def exact_hold_delayed(p, lam, d, dt=1e-3):
    """Return the largest |z| of the loop held over a step, d steps of delay (scipy's expm)."""
    lin = linearise(p)
    A, B, c = np.asarray(lin.A), np.asarray(lin.B), np.asarray(lin.c)
    n = len(B)
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n] = A, B
    E = expm(M * dt)
    # z^d det(z I - Phi) + lam c adj(z I - Phi) Gamma, as the step on (x, d answers)
    S = np.zeros((n + d, n + d))
    S[:n, :n] = E[:n, :n] - (lam * np.outer(E[:n, n], c) if d == 0 else 0)
    if d:
        S[:n, n + d - 1] = E[:n, n]
        S[n, :n] = -lam * c
        S[n + 1:, n:n + d - 1] = np.eye(d - 1)
    return float(np.max(np.abs(np.linalg.eigvals(S))))


def test_the_rigs_margin_in_steps_skips_no_step():
    """Doubling the steps jumped into a later stable interval: it said 497 steps here."""
    p = P.with_(k=120000.0, v=22.0, sigma=0.15)
    most = sl.sampled_margin(p, 1200.0)
    assert abs(most - 1e3 * ld.delay_margin(p, 1200.0).margin) < 2       # 66.36 ms
    assert exact_hold_delayed(p, 1200.0, most) < 1 < exact_hold_delayed(p, 1200.0, most + 1)
    assert all(exact_hold_delayed(p, 1200.0, d) < 1 for d in range(0, most, 7))


def test_the_string_tyres_delayed_roots_are_refused_in_one_line(capsys):
    code = main(['eig', '--tyre-model', 'stretched_string', '--loop-delay', '0.05',
                 '--lambda', '500'])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and 'not found here' in err


def test_a_crossover_past_the_frequency_grid_is_found():
    """The loop gain crossing 1 at 15461 rad/s, past the grid's 1e4: it said 2109 ms."""
    p = P.with_(k=13381.79, v=12.6037, sigma=0.8112, m=62.3946, Izz=0.5612, e=0.4898,
                C=90803.5, f=0.0782)
    check = delay_check.checked_margin(p, 8675.78)
    assert check.agrees, check.text()
    assert 1e3 * check.margin.margin == pytest.approx(0.1016, abs=1e-4)
    # the crossover against the loop typed by hand from the seed's equations 24-26
    from test_loop_delay import hand_A
    A, B = hand_A(p)
    w = check.margin.omega
    G = np.linalg.solve(1j * w * np.eye(5) - A, B)[3]
    assert 8675.78 * abs(G) == pytest.approx(1.0, abs=1e-7)
    tau = ((np.angle(8675.78 * G) - math.pi) % (2 * math.pi)) / w
    assert tau == pytest.approx(check.margin.margin, rel=1e-6)


def test_a_margin_the_roots_disagree_with_is_unknown(monkeypatch, capsys):
    """Put the roots' check out of step: the margin must not be printed as known."""
    honest = delay_check.rightmost_roots
    monkeypatch.setattr(delay_check, 'rightmost_roots',
                        lambda p, lam, tau: honest(p, lam, 0.5 * tau))   # both stable
    check = delay_check.checked_margin(P, 573.9)
    assert not check.agrees and check.lines()[0].startswith('delay margin unknown')
    out = run(capsys, 'margin', '--lambda', 573.9)
    assert 'delay margin unknown: the crossover frequencies say' in out
    assert '\ndelay margin 69.16' not in out
    js = strict(run(capsys, 'margin', '--lambda', 573.9, '--json'))['delay_margin']
    assert js['delay_margin'] is None and 'unknown' in js['delay_margin_reason']
