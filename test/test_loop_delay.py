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
The loop's own delay: its margin exactly, the rig as it runs, a study, a recording.

Issue 39's facts (relaxed tyre, table defaults): delay margins of 35.7, 69.2, 63.3 and
22.3 ms at lambda 150, 573.9, 2000 and 10000, against a characteristic function typed here
from the seed's equations 24-26 linearised by hand (not the package's Jacobian); the
classic delayed oscillator ``x'' + a x = -b x(t - 1)`` against its chart (the lines
``a = k^2 pi^2 -+ b`` where a pair of roots sits on the axis) and against a simulation of
its own; the lockstep rig with 20, 60 and 75 steps of delay growing as the sampled loop's
roots say (1%), between the continuous roots of its whole and its next step; a study's
``linear_growth`` with the delay; a recording's delay read back from its data.
"""
import csv
import json
import math
import re
import subprocess
import sys

import numpy as np
import pytest
from scipy.optimize import brentq
from shimmy_ros.linear import delay_roots as dr
from shimmy_ros.linear import loop_delay as ld
from shimmy_ros.linear import sampled_loop as sl
from shimmy_ros.model.parameters import ShimmyParams

SHIMMY = [sys.executable, '-m', 'shimmy_ros.cli.main']
P = ShimmyParams()


def shimmy(*args, timeout=300):
    return subprocess.run(SHIMMY + [str(a) for a in args], capture_output=True, text=True,
                          timeout=timeout)


def hand_A(p: ShimmyParams) -> tuple:
    """
    Linearise the straight run by hand: x = (y, y_dot, delta, delta_dot, Y), input T.

    Eq. 24: m (y'' - f delta'') = Y - k y; eq. 25 with the damper's torque: Izz delta'' =
    -f k y - (e - f) Y + T (F_x sin(delta) is of second order); eq. 26: sigma/v Y' + Y =
    -C (-v delta - e delta' + y') / v.
    """
    m, Izz, e, f, k, v, s, C = p.m, p.Izz, p.e, p.f, p.k, p.v, p.sigma, p.C
    dd = np.array([-f * k, 0.0, 0.0, 0.0, -(e - f)]) / Izz     # delta'' per state
    yy = np.array([-k, 0.0, 0.0, 0.0, 1.0]) / m + f * dd          # y'' per state
    A = np.zeros((5, 5))
    A[0, 1], A[2, 3] = 1.0, 1.0
    A[1], A[3] = yy, dd
    A[4] = np.array([0.0, -C / s, C * v / s, C * e / s, -v / s])
    B = np.zeros(5)
    B[3], B[1] = 1.0 / Izz, f / Izz
    return A, B


def hand_margin(p: ShimmyParams, lam: float) -> float:
    """Return the least delay where 1 + lam exp(-j w tau) G(j w) = 0, G typed by hand."""
    A, B = hand_A(p)

    def G(w):
        return np.linalg.solve(1j * w * np.eye(5) - A, B)[3]
    w = np.geomspace(0.01, 1e4, 40001)
    g = np.array([math.log(lam * abs(G(x))) for x in w])
    taus = []
    for i in np.nonzero(np.sign(g[:-1]) != np.sign(g[1:]))[0]:
        wc = brentq(lambda x: math.log(lam * abs(G(x))), w[i], w[i + 1], xtol=1e-14)
        phase = np.angle(lam * G(wc))
        taus.append(((phase - math.pi) % (2 * math.pi)) / wc)
    return min(taus)


@pytest.mark.parametrize('lam,v', [(150.0, 10.0), (573.9, 10.0), (2000.0, 10.0),
                                   (10000.0, 10.0), (573.9, 20.0), (2000.0, 20.0),
                                   (10000.0, 20.0)])
def test_the_delay_margin_is_the_hand_typed_loops(lam, v):
    p = P.with_(v=v)
    got = ld.delay_margin(p, lam)
    assert got.unstable_at_zero == 0
    assert got.margin == pytest.approx(hand_margin(p, lam), rel=1e-7)
    # at the margin the exact quasi-polynomial has a root on the axis, at the crossover
    loop = ld.delayed_loop(p, lam, got.margin)
    assert abs(loop(1j * got.omega)) < 1e-9 * loop.size(1j * got.omega)


def test_the_issues_margins_and_the_growth_past_one():
    said = {150.0: 35.7, 573.9: 69.2, 2000.0: 63.3, 10000.0: 22.3}
    for lam, ms in said.items():
        assert 1e3 * ld.delay_margin(P, lam).margin == pytest.approx(ms, abs=0.05)
    roots = dr.rightmost_roots(P, 573.9, 0.075)
    assert roots.none_missed and roots.roots[0].real == pytest.approx(0.2, abs=0.01)
    # a loop that regains stability at longer delays: 573.9 is stable again from 311 ms
    m = ld.delay_margin(P, 573.9)
    later = [iv for iv in m.stable_intervals if iv[0] > 0]
    assert later and 0.30 < later[0][0] < 0.32
    mid = 0.5 * (later[0][0] + later[0][1])
    inside = dr.rightmost_roots(P, 573.9, mid)
    assert inside.none_missed and inside.roots[0].real < 0


def test_the_string_tyres_margin_against_its_pseudospectral_model():
    """The closed-form open loop of the string tyre, against the model on Chebyshev nodes."""
    from shimmy_ros.linear.string_roots import linearise
    p = P.with_(tyre_model='stretched_string')
    m = ld.delay_margin(p, 573.9)
    assert m.unstable_at_zero == 0 and 0.01 < m.margin < 0.2
    model = linearise(p, nodes=96)
    A, B, c = model.A, model.B, model.c

    def G(w):
        return c @ np.linalg.solve(1j * w * np.eye(len(B)) - A, B)
    wc = brentq(lambda w: math.log(573.9 * abs(G(w))), 0.9 * m.omega, 1.1 * m.omega)
    tau = ((np.angle(573.9 * G(wc)) - math.pi) % (2 * math.pi)) / wc
    assert tau == pytest.approx(m.margin, rel=1e-5) and wc == pytest.approx(m.omega, rel=1e-5)


def oscillator(a: float, b: float, tau: float = 1.0) -> ld.DelayedLoop:
    """Make x'' + a x = -b x(t - tau): chi = s^2 + a + b exp(-s tau)."""
    return ld.DelayedLoop(P=np.array([1.0, 0.0, a]), Q=np.array([0.0, 0.0, 1.0]), lam=b,
                          tau=tau, A=np.array([[0.0, 1.0], [-a, 0.0]]),
                          A1=np.array([[0.0, 0.0], [-b, 0.0]]))


def simulated_growth(a: float, b: float, tau: float = 1.0, seconds: float = 60.0) -> float:
    """Return the growth [1/s] of x'' + a x = -b x(t - tau), run step by step (RK4)."""
    h = 1e-3
    lag = int(round(tau / h))
    n = int(seconds / h)
    x = np.zeros(n + 1)
    xd = np.zeros(n + 1)
    x[: lag + 1] = 1.0   # the history: x = 1 on [-tau, 0]
    start = lag
    for i in range(start, n):
        past = x[i - lag]
        past_next = x[i + 1 - lag]
        mid = 0.5 * (past + past_next)

        def f(xx, vv, delayed):
            return vv, -a * xx - b * delayed
        k1 = f(x[i], xd[i], past)
        k2 = f(x[i] + 0.5 * h * k1[0], xd[i] + 0.5 * h * k1[1], mid)
        k3 = f(x[i] + 0.5 * h * k2[0], xd[i] + 0.5 * h * k2[1], mid)
        k4 = f(x[i] + h * k3[0], xd[i] + h * k3[1], past_next)
        x[i + 1] = x[i] + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        xd[i + 1] = xd[i] + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    env1 = np.max(np.abs(x[n // 2: 3 * n // 4]))
    env2 = np.max(np.abs(x[3 * n // 4:]))
    return math.log(env2 / env1) / (seconds / 4)


def chart_stable(a: float, b: float) -> bool:
    """
    Say where the delayed oscillator's chart is stable, near its first two triangles.

    A pair of roots sits on the axis where ``a = k^2 pi^2 - (-1)^k b``: stable for b < 0
    between the lines k = 0 and 1 (-b < a < pi^2 + b), for b > 0 between k = 1 and 2
    (pi^2 + b < a < 4 pi^2 - b); unstable elsewhere near them.
    """
    pi2 = math.pi ** 2
    return -b < a < pi2 + b if b < 0 else pi2 + b < a < 4 * pi2 - b


@pytest.mark.parametrize('a,b', [(5.0, -1.0), (5.0, 1.0), (9.0, 1.5), (12.0, 1.5),
                                 (20.0, 2.0), (30.0, -3.0), (2.0, 0.5)])
def test_the_delayed_oscillator_against_its_chart_and_a_run(a, b):
    roots = dr.rightmost_of(oscillator(a, b))
    assert roots.none_missed, roots.says()
    lead = roots.roots[0]
    assert (lead.real < 0) == chart_stable(a, b), (a, b, lead)
    run = simulated_growth(a, b)
    assert run == pytest.approx(lead.real, abs=0.015)


def test_the_oscillators_chart_lines_are_where_roots_cross():
    for k in (1, 2):
        b = 1.0
        a = k * k * math.pi ** 2 - (-1) ** k * b
        assert abs(oscillator(a, b)(1j * k * math.pi)) < 1e-12
        # just either side of the line the leading root crosses
        left = dr.rightmost_of(oscillator(a - 0.05, b)).roots[0].real
        right = dr.rightmost_of(oscillator(a + 0.05, b)).roots[0].real
        assert left * right < 0


@pytest.mark.parametrize('steps', [20, 60, 75])
def test_the_lockstep_rig_grows_as_the_sampled_roots_say(tmp_path, steps):
    out = tmp_path / f'd{steps}.mcap'
    r = shimmy('rig', '--ros-args', '-p', 'duration:=6.0', '-p', 'real_time_factor:=0.0',
               '-p', f'output:={out}', '-p', 'lambda:=573.9', '-p', f'loop_delay:={steps / 1000}',
               '-p', 'delta0:=0.001', '-p', 'answer_timeout:=5.0')
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    report = json.loads(shimmy('report', out, '--json').stdout)
    # a missed answer (the torque held a step) changes the run; under a loaded suite this
    # test once measured +0.2285 (alone: the sampled +0.2215), most likely a 0.1 s wait run
    # out: it waits up to 5 s, and says so if an answer was missed all the same
    assert report['control_loop']['missed'] == 0, report['control_loop']
    seg = report['segments'][0]
    measured = seg['measured']
    sampled = sl.sampled_roots(P, 573.9, steps).shimmy
    assert measured['growth'] == pytest.approx(sampled.real, rel=0.01)
    assert measured['omega'] == pytest.approx(sampled.imag, rel=0.01)
    assert seg['predicted']['re'] == pytest.approx(sampled.real, rel=1e-9)   # the model column
    # the continuous loop's roots: the rig's delay lies between its steps and one more
    whole = dr.rightmost_roots(P, 573.9, steps / 1000).roots[0].real
    more = dr.rightmost_roots(P, 573.9, (steps + 1) / 1000).roots[0].real
    assert min(whole, more) <= measured['growth'] <= max(whole, more)
    assert seg['parameters']['loop_delay'] == steps / 1000
    # and the report reads the delay back from the data, within a step
    text = shimmy('report', out).stdout
    found = re.search(r'so a loop delay of ([\d.]+) ms', text)
    assert found and abs(float(found.group(1)) - steps) <= 1.0, text
    assert f'injected loop_delay {steps} ms ({steps} steps)' in text
    if steps == 60:   # identify fits it too, with its interval
        fit = json.loads(shimmy('identify', out, '--params', 'k', '--json').stdout)
        lo, hi = fit['loop_delay']['interval']
        assert abs(fit['loop_delay']['loop_delay'] - 0.06) <= 1e-3 and lo <= 0.06 <= hi


def test_a_study_varying_loop_delay_has_the_delayed_loops_growth(tmp_path):
    out = tmp_path / 's.csv'
    r = shimmy('study', '--grid', 'loop_delay=0.066,0.068,0.070,0.075', '--set', 'lambda=573.9',
               'delta0=0.001', '--duration', '8', '--out', out, '--no-progress')
    assert r.returncode == 0, r.stderr
    rows = list(csv.DictReader(out.open()))
    for row in rows:
        steps = round(float(row['loop_delay']) * 1000)
        want = sl.sampled_roots(P, 573.9, steps).shimmy.real
        assert float(row['linear_growth']) == pytest.approx(want, rel=1e-9)
        assert (row['shimmy'] == 'true') == (want > 0)
    assert [r['shimmy'] for r in rows] == ['false', 'false', 'true', 'true']


def test_analyze_prints_the_margin_the_chart_and_refuses_a_delay_it_cannot_carry(tmp_path):
    m = shimmy('analyze', 'margin', '--lambda', 573.9)
    assert 'delay margin 69.16 ms at lambda 573.9' in m.stdout, m.stdout
    assert 'stable up to 68 whole steps of delay' in m.stdout
    c = json.loads(shimmy('analyze', 'critical', 'loop_delay', '--lambda', 573.9, '--max', 0.5,
                          '--json').stdout)
    assert [round(x['value'], 4) for x in c['crossings']][:3] == [0.0692, 0.3114, 0.4023]
    chart = json.loads(shimmy('analyze', 'chart', '--lambda', '150:2000:185', '--loop-delay',
                              '0:0.1:0.01', '--json').stdout)
    stable = np.array(chart['stable'])
    assert stable.shape == (11, 11) and stable[0].all() and not stable[-1].any()
    for cmd in (['analyze', 'orbits', 'lambda', '0:400:10', '--loop-delay', '0.01'],
                ['design', '--tyre-model', 'magic_formula', '--loop-delay', '0.01']):
        r = shimmy(*cmd)
        assert r.returncode == 2 and 'loop delay' in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1
