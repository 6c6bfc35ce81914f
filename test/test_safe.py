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
Safe means safe: the model's domain, starts anywhere, and the large motions off the Hopf branch.

Issue 38's cases, as a user meets them (Magic Formula tyre, lambda = 300): the start at
y = 0.582 m, delta = 0.944 rad leaves the tyre's domain (the contact point rolls backwards)
within 0.1 s, and an integrator written here (scipy's DOP853 on the plant's equations, not
the plant's step) says when, as the rig's report, the study's column and the orbits' flags
do; the search finds the isolated branch at 10 m/s (outside the domain, ending at a fold
near 49 N m) and the one at 20 m/s (inside, ending near 274 N m), and ``regions`` and
``design`` name what they found instead of calling a cell or a damper safe.
"""
import csv
import json
import subprocess
import sys

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from shimmy_ros.model import batch
from shimmy_ros.model.control import Damper
from shimmy_ros.model.equations import dynamic_derivatives, DYNAMIC_STATES
from shimmy_ros.model.parameters import ShimmyParams

SHIMMY = [sys.executable, '-m', 'shimmy_ros.cli.main']
MF = ShimmyParams(tyre_model='magic_formula')
#: the issue's start (v = 10): it does not die away at torque limits 20, 30 and 40 N m
START = {'y0': 0.582, 'y_dot0': 0.0926, 'delta0': 0.944, 'delta_dot0': 0.0, 'Y0': 1877.0}
LAM = 300.0


def shimmy(*args, timeout=600):
    return subprocess.run(SHIMMY + [str(a) for a in args], capture_output=True, text=True,
                          timeout=timeout)


#: keys whose null is an object's absence (no orbit, no branch, no Hopf point, not looked at)
OBJECTS = ('orbit', 'branch', 'hopf', 'in_domain', 'check', 'search', 'settled_after')


def strict(text: str):
    """Parse JSON as a strict parser does, and see a reason beside every numeric null."""
    def refuse(name):
        raise ValueError(f'not JSON: {name}')
    d = json.loads(text, parse_constant=refuse)

    def walk(o, path):
        if isinstance(o, dict):
            for k, v in o.items():
                if (v is None or (isinstance(v, list) and None in v)) and k not in OBJECTS:
                    assert f'{k}_reason' in o, f'{path}.{k} is null with no reason beside it'
                walk(v, f'{path}.{k}')
        elif isinstance(o, list):
            for v in o:
                walk(v, path + '[]')
    walk(d, '')
    return d


def first_exit(p: ShimmyParams, damper: Damper, start: dict, seconds: float) -> float:
    """When the contact point first stops rolling forwards, by DOP853 (rtol 1e-9) [s]."""
    x0 = batch.initial_states(p, 1, start['delta0'], start['delta_dot0'], start['y0'],
                              start['y_dot0'], start['Y0'])[:, 0]
    i_delta = DYNAMIC_STATES[p.tyre_model].index(2)

    def f(t, x):
        return dynamic_derivatives(list(x), damper.torque(x[i_delta + 1]), p)

    def rolls_back(t, x):   # v_long = v cos(delta) + y_dot sin(delta), typed here
        return p.v * np.cos(x[i_delta]) + x[1] * np.sin(x[i_delta])
    rolls_back.terminal = True
    rolls_back.direction = -1
    sol = solve_ivp(f, (0.0, seconds), x0, method='DOP853', rtol=1e-9, atol=1e-9,
                    events=rolls_back)
    assert sol.status == 1, 'the independent run stayed in the domain'
    return float(sol.t_events[0][0])


def test_the_start_leaves_the_domain_in_every_tool_when_the_independent_run_says():
    damper = Damper(LAM, 30.0)
    when = first_exit(MF, damper, START, 2.0)
    assert 0.02 < when < 0.2
    # the batch (study, basin, design's check) at the plant's step: within two steps
    x0 = batch.initial_states(MF, 1, START['delta0'], 0.0, START['y0'], START['y_dot0'],
                              START['Y0'])
    res = batch.run(MF, damper, x0, 1.0)
    assert res.left_domain[0] and abs(res.domain_exit_s[0] - when) <= 2e-3
    assert res.least_v_long[0] < 0


def test_the_studys_column_says_when_the_run_left_the_domain(tmp_path):
    when = first_exit(MF, Damper(LAM, 30.0), START, 2.0)
    out = tmp_path / 's.csv'
    r = shimmy('study', '--set', *[f'{k}={v}' for k, v in START.items()],
               'lambda=300', 'torque_limit=30', 'tyre_model=magic_formula', '--duration', 2,
               '--out', out, '--no-progress')
    assert r.returncode == 0, r.stderr
    assert "left the model's domain: 1 of 1 runs" in r.stdout
    assert "shimmy: no run stayed in the model's domain to tell" in r.stdout
    row = next(csv.DictReader(out.open()))
    assert row['left_domain'] == 'true' and abs(float(row['domain_exit_s']) - when) <= 2e-3
    assert float(row['least_v_long']) < 0


@pytest.mark.parametrize('v,start', [
    (10.0, START),
    # issue 38's full turn: at 20 m/s a fork rate of 8 rad/s turns the fork past 90 degrees
    (20.0, {'y0': 0.0, 'y_dot0': 0.0, 'delta0': 0.0, 'delta_dot0': 8.0, 'Y0': 0.0})])
def test_the_rigs_report_says_when_the_run_left_the_domain(tmp_path, v, start):
    when = first_exit(MF.with_(v=v), Damper(LAM), start, 1.0)
    out = tmp_path / 'r.mcap'
    r = subprocess.run(SHIMMY + ['rig', '--ros-args', '-p', 'duration:=1.0',
                                 '-p', 'real_time_factor:=0.0', '-p', f'output:={out}',
                                 '-p', 'tyre_model:=magic_formula', '-p', 'lambda:=300.0',
                                 '-p', f'v:={v}',
                                 *[a for k, x in start.items() for a in ('-p', f'{k}:={x}')]],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    line = next(ln for ln in r.stdout.splitlines() if ln.startswith('WARNING') and
                'moved backwards' in ln)
    said = float(line.split('from t = ')[1].split(' s')[0])
    assert abs(said - when) <= 2e-3, line
    report = shimmy('report', out, '--json')
    assert report.returncode == 0, report.stderr
    domain = json.loads(report.stdout)['domain']
    assert abs(domain['first_s'] - when) <= 2e-3 and domain['least_v_long'] < 0


def test_orbits_search_finds_the_branch_outside_the_domain_and_its_end():
    r = shimmy('analyze', 'orbits', 'torque_limit', '30:60:1', '--lambda', LAM,
               '--tyre-model', 'magic_formula', '--search', '--json')
    assert r.returncode == 0, r.stderr
    d = strict(r.stdout)
    found = [b for b in d['branches'] if b['start'] == 'search']
    assert found, d['search']
    b = found[0]
    assert b['in_domain'] is False and 'OUTSIDE the model' in b['domain']
    assert sum(not o['in_domain'] for o in b['orbits']) > len(b['orbits']) // 2
    fold = max(b['folds'], key=lambda f: f['value'])
    assert 45.0 < fold['value'] < 52.0 and abs(fold['amplitude_delta'] - 0.95) < 0.03
    assert fold['in_domain'] is False and fold['least_v_long'] < 0
    assert d['search']['box']['samples'] == 256 and d['search']['values'][0] == 30.0
    # the branch's orbit, run on by the independent integrator: back where it began
    o = b['orbits'][len(b['orbits']) // 2]
    p = MF.with_(v=10.0)
    damper = Damper(LAM, o['value'])
    x0 = np.array(list(o['state_at_max_delta'].values()))
    sol = solve_ivp(lambda t, x: dynamic_derivatives(list(x), damper.torque(x[3]), p),
                    (0.0, o['period']), x0, method='DOP853', rtol=1e-10, atol=1e-10)
    assert np.allclose(sol.y[:, -1], x0, atol=2e-3 * np.abs(x0).max())


def test_regions_name_what_they_found_in_a_cell_that_is_not_safe():
    r = shimmy('analyze', 'regions', 'lambda', '275:300:25', 'torque_limit', '25:30:5',
               '--tyre-model', 'magic_formula', '--json')
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    i, j = d['x']['values'].index(300.0), d['y']['values'].index(30.0)
    kind = d['region'][j][i]
    found = [m for m in d['search']['motions'] if m['value'] == [300.0, 30.0]]
    assert kind != 'safe' and kind in ('isolated', 'outside') and found
    assert d['domain'][j][i] is (kind == 'isolated' and all(m['in_domain'] for m in found))
    # the start it names, run by the batch again: it does not die away
    m = found[0]
    o = m['origin']
    x0 = batch.initial_states(MF, 1, o['delta0'], 0.0, o['y0'], o['y_dot0'], o['Y0'])
    res = batch.run(MF, Damper(LAM, 30.0), x0, 10.0)
    assert res.ran_away[0] or res.amplitude_delta[0] > 1e-3
    # a box too small to find it says so: safe over that box, and only that box
    small = shimmy('analyze', 'regions', 'lambda', '275:300:25', 'torque_limit', '25:30:5',
                   '--tyre-model', 'magic_formula', '--search-box', 'delta=0.1,y=0.05')
    assert 'safe 100%' in small.stdout, small.stdout
    assert 'safe: every start tried died away (32 starts in |y| <= 0.05 m' in small.stdout
    assert 'safe over those starts only, not every start' in small.stdout
    assert '|delta| <= 0.1 rad' in small.stdout


def test_regions_refuse_a_box_with_no_search():
    """--no-search with --search-box: the box was used and --no-search ignored; refused."""
    r = shimmy('analyze', 'regions', 'lambda', '300:400:100', 'torque_limit', '250:260:10',
               '--tyre-model', 'magic_formula', '--no-search', '--search-box', 'samples=8',
               timeout=60)
    assert r.returncode == 2 and r.stdout == '', r.stdout
    assert '--no-search and --search-box' in r.stderr and len(r.stderr.splitlines()) == 1


def test_design_at_10_says_what_it_found_outside_the_domain():
    r = shimmy('design', '--speeds', '8:10:2', '--lambda', LAM, '--tyre-model',
               'magic_formula', '--search-box', 'samples=32')
    assert r.returncode in (0, 1), r.stderr
    lines = r.stdout.splitlines()
    head = next(i for i, ln in enumerate(lines)
                if ln.startswith("  outside the model's domain (the contact point moves"))
    assert 'the torque limit that removes these too:' in lines[head]
    listed = [ln for ln in lines[head + 1:] if ln.startswith('    ')]
    assert listed and any('v = ' in ln and '10' in ln for ln in listed), r.stdout
    assert 'scope: ' in r.stdout and '32 starts in |y| <= 0.6 m' in r.stdout


def test_design_sizes_against_the_large_motion_in_the_domain_at_20():
    r = shimmy('design', '--speeds', '20:20:1', '--lambda', LAM, '--tyre-model',
               'magic_formula', '--search-box', 'samples=16', '--json')
    d = strict(r.stdout)
    assert d['hopf_torque_limit'] == pytest.approx(1.02 * 39.36, rel=0.01)
    first = d['search']['rounds'][0]
    big = [m for m in first['motions'] if m['speed'] == 20.0 and m['in_domain'] and
           m['motion']['kind'] == 'orbit' and m['motion']['amplitude_delta'] > 0.6]
    assert big, first
    removed = max(m['removed_at'] for m in big)
    assert 250.0 < removed < 300.0
    # the answer removes it (or names it beside the answer) and checks a start on it
    assert d['torque_limit'] >= removed or d['search']['left_in_domain']
    assert d['check']['on_orbits'] >= 1 and d['check']['box_edges'] == 6
    if d['torque_limit'] >= removed:
        limit = d['torque_limit']
        start = big[0]['motion']['orbit']['state_at_max_delta']
        p = MF.with_(v=20.0)
        x0 = np.array(list(start.values()))[:, None]
        res = batch.run(p, Damper(LAM, limit), x0, 60.0)
        assert not res.shimmy[0] and res.amplitude_delta[0] < 1e-3
