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
The nonlinear tools on the whole of their domain: inputs beyond the README's examples.

Each case of issue 25 that died, invented an orbit or misplaced a fold, as a user types it,
and a property test over random valid parameter sets and ranges. Every orbit found is
checked by an integrator that is not the continuation's (scipy's DOP853): a stable one stays
on itself over a long run, an unstable one comes back to its own state after one period.
"""
import json
import math
import subprocess
import sys

from hypothesis import given, HealthCheck, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from shimmy_ros.model.control import Damper, damping_torque, value_of, with_value
from shimmy_ros.model.equations import DELTA, DELTA_DOT, dynamic_derivatives, DYNAMIC_STATES
from shimmy_ros.model.parameters import INFO, ShimmyParams
from shimmy_ros.nonlinear import basin, diagram, shooting

MF = ShimmyParams(tyre_model='magic_formula')


def analyze(*args, timeout=600):
    r = subprocess.run([sys.executable, '-m', 'shimmy_ros.cli.main', 'analyze', *map(str, args)],
                       capture_output=True, text=True, timeout=timeout)
    return r


def orbits_json(*args) -> dict:
    r = analyze('orbits', *args, '--json')
    assert r.returncode == 0 and 'Traceback' not in r.stderr, r.stderr
    return json.loads(r.stdout)


def loop_of(d: dict, p: ShimmyParams, damper: Damper, value: float):
    """(ShimmyParams, Damper) of a diagram's loop with its parameter at ``value``."""
    return with_value(p, damper, d['parameter'], value)


def field(p: ShimmyParams, damper: Damper):
    i_rate = DYNAMIC_STATES[p.tyre_model].index(DELTA_DOT)

    def f(_, x):
        return dynamic_derivatives(list(x), damping_torque(x[i_rate], damper.lam,
                                                           damper.torque_limit), p, math)
    return f


def check_orbit(o: dict, p: ShimmyParams, damper: Damper) -> None:
    """
    Check an orbit with DOP853, an integrator the continuation does not use.

    Any orbit is back at its own state after one period; a stable one is still on it after
    a long run (its amplitude within 1%).
    """
    x0 = np.array(list(o['state_at_max_delta'].values()))
    f = field(p, damper)
    sol = solve_ivp(f, (0.0, o['period']), x0, method='DOP853', rtol=1e-10, atol=1e-12)
    i = DYNAMIC_STATES[p.tyre_model].index(DELTA)
    assert abs(sol.y[i, -1] - x0[i]) < 1e-3 * o['amplitude_delta'], (o['value'], sol.y[:, -1])
    if not o['stable']:
        return
    periods = 30
    t = np.linspace((periods - 5) * o['period'], periods * o['period'], 5001)
    run = solve_ivp(f, (0.0, t[-1]), x0, method='DOP853', rtol=1e-10, atol=1e-12, t_eval=t)
    assert np.abs(run.y[i]).max() == pytest.approx(o['amplitude_delta'], rel=0.01)


def check_diagram(d: dict, p: ShimmyParams, damper: Damper, checked: int = 0) -> None:
    """Every orbit above 1e-6 rad, every fold inside the range; ``checked`` a branch by DOP853."""
    lo, hi = d['range']
    for b in d['branches']:
        for o in b['orbits']:
            assert o['amplitude_delta'] > 1e-6, o
            assert lo <= o['value'] <= hi, (o['value'], lo, hi)
        picks = np.unique(np.linspace(0, len(b['orbits']) - 1, checked).round().astype(int)) \
            if checked and b['orbits'] else []
        for i in picks:
            o = b['orbits'][i]
            check_orbit(o, *loop_of(d, p, damper, o['value']))
    for fold in d['folds']:
        assert lo < fold['value'] < hi, fold


# ---------------------------------------------------------------- continuation that died

@pytest.mark.parametrize('args, p', [
    (('k', '45000:70000:500', '--tyre-peak-force', 2500, '--tyre-shape-factor', 1.4,
      '--tyre-curvature', 0.2), MF.with_(tyre_peak_force=2500.0, tyre_shape_factor=1.4,
                                         tyre_curvature=0.2)),
    (('sigma', '0.01:2:0.05'), MF),
    (('Izz', '0.1:10000:100'), MF),
    (('k', '10000:150000:1000', '--v', 100), MF.with_(v=100.0)),
])
def test_a_trial_step_that_overflows_is_a_failed_step_not_an_error(args, p):
    d = orbits_json(*args, '--tyre-model', 'magic_formula')
    assert d['branches'] and all(b['end'] for b in d['branches'])
    check_diagram(d, p, Damper(0.0, 2000.0), checked=3)


# ---------------------------------------------------------------- orbits that do not exist

@pytest.mark.parametrize('args', [('v', '0.1:100:1'), ('lambda', '0:1000000:10000')])
def test_newton_on_the_straight_run_is_no_orbit(args):
    d = orbits_json(*args, '--tyre-model', 'magic_formula')
    check_diagram(d, MF, Damper(0.0, 2000.0), checked=3)
    for b in d['branches']:   # the shimmy orbit of this rig: 0.37 s, not 4 ms
        assert all(o['period'] > 0.3 and o['amplitude_delta'] > 5e-4 for o in b['orbits'])


# ---------------------------------------------------------------- folds and branches

def test_a_fold_outside_the_range_is_not_reported_and_one_inside_is_the_finer_ranges():
    outside = orbits_json('lambda', '113.5:120:1', '--tyre-model', 'magic_formula',
                          '--torque-limit', 10)
    assert outside['folds'] == []
    check_diagram(outside, MF, Damper(0.0, 10.0))
    inside = orbits_json('lambda', '105:120:1', '--tyre-model', 'magic_formula',
                         '--torque-limit', 10)
    finer = orbits_json('lambda', '105:120:0.25', '--tyre-model', 'magic_formula',
                        '--torque-limit', 10)
    (fold,), (fine,) = inside['folds'], finer['folds']
    assert fold['value'] == pytest.approx(111.598, abs=1e-3)
    assert fold['value'] == pytest.approx(fine['value'], rel=1e-5)


def test_a_range_over_decades_finds_the_orbit_in_it():
    """tyre_peak_force 1 N to 1e7 N: the orbit at D = 2000 (the default tyre's) is on it."""
    d = orbits_json('tyre_peak_force', '1:1e7:1e5', '--tyre-model', 'magic_formula')
    check_diagram(d, MF, Damper(0.0, 2000.0))
    free = diagram.predicted_orbit(MF, Damper(0.0, 2000.0), 0.03)
    near = [(a, b) for br in d['branches'] for a, b in zip(br['orbits'], br['orbits'][1:])
            if min(a['value'], b['value']) <= 2000.0 <= max(a['value'], b['value'])]
    assert near, 'no branch passes D = 2000'
    a, b = near[0]
    w = (2000.0 - a['value']) / (b['value'] - a['value'])
    amp = a['amplitude_delta'] + w * (b['amplitude_delta'] - a['amplitude_delta'])
    assert amp == pytest.approx(free.amplitude_delta, rel=0.02)


def test_a_fine_step_gives_one_branch_not_overlapping_pieces():
    """
    The relaxed tyre in k with steps of 1 N/m: one branch, through its fold.

    Its orbits live by the geometry's nonlinearity alone: from the Hopf point (65873 N/m) the
    branch turns at 65683 N/m and grows past the range's end.
    """
    d = orbits_json('k', '65000:66000:1')
    (branch,) = d['branches']
    assert branch['start'] == 'hopf' and branch['end'] == 'left the range'
    steps = np.abs(np.diff([o['value'] for o in branch['orbits']]))
    assert steps.max() <= 1.0 + 1e-6 and len(branch['orbits']) > 500
    (fold,) = d['folds']
    assert fold['value'] == pytest.approx(65683.1, abs=1.0)


def test_the_range_ends_at_stop_not_at_a_multiple_of_step():
    d = orbits_json('lambda', '0:400:300', '--tyre-model', 'magic_formula', '--torque-limit', 10)
    assert d['range'] == [0.0, 400.0]
    assert max(o['value'] for b in d['branches'] for o in b['orbits']) == pytest.approx(400.0)


# ---------------------------------------------------------------- property test

PARAMS = ('k', 'v', 'sigma', 'C', 'tyre_peak_force', 'tyre_shape_factor', 'tyre_curvature')


@st.composite
def loops(draw):
    """Draw a Magic Formula rig: each parameter at 1/3 to 3 x its default, in its range."""
    values = {}
    for name in PARAMS:
        info, default = INFO[name], getattr(MF, name)
        if default > 0:
            v = default * math.exp(draw(st.floats(-math.log(3), math.log(3))))
        else:
            v = draw(st.floats(-3.0, 0.9))
        values[name] = min(max(v, info.min), info.max)
    lam = draw(st.sampled_from([0.0, 50.0, 300.0]))
    limit = draw(st.sampled_from([10.0, 50.0, 2000.0]))
    return MF.with_(**values), Damper(lam, limit)


@settings(max_examples=6, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(loops(), st.sampled_from(['lambda', 'k', 'torque_limit', 'tyre_peak_force']),
       st.floats(0.05, 0.9))
def test_orbits_over_random_rigs_and_ranges(loop, param, width):
    """No exception, every orbit above 1e-6 rad and in the range, every fold inside it."""
    p, damper = loop
    value = value_of(p, damper, param)
    centre = value if value > 0 else 150.0          # lambda 0: a range about the critical gain
    lo, hi = centre * (1 - width), centre * (1 + width)
    d = diagram.diagram(shooting.Loop(p, damper, (param,)), lo, hi, (hi - lo) / 10)
    check_diagram(d.as_dict(), p, damper)


@settings(max_examples=6, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(loops(), st.floats(0.0, 20.0))
def test_basin_over_random_rigs(loop, delta_dot0):
    """No exception; a threshold, where there is one, inside the kicks tried."""
    p, damper = loop
    th = basin.kick_threshold(p, damper, delta_dot0, duration=6.0,
                              rounds=2, per_round=12)
    assert th.status in ('threshold', 'always', 'never', 'not monotone')
    if th.value is not None:
        assert 1e-4 <= th.value <= 0.5 and th.bracket[0] <= th.value <= th.bracket[1]
