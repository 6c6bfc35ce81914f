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
``shimmy design``: a damper sized for a speed range and tolerances, and its own check.

The design survives its check (every largest kick at the worst speed, on every sampled rig,
decays in a run of the plant's integrator) and fails it with the torque limit 5% lower.
"""
import json
import subprocess
import sys

import numpy as np
import pytest
from shimmy_ros.linear.stability import margin
from shimmy_ros.model import batch
from shimmy_ros.model.control import Damper
from shimmy_ros.model.parameters import ShimmyParams
from shimmy_ros.nonlinear import design as design_module

SHIMMY = [sys.executable, '-m', 'shimmy_ros.cli.main', 'design']
#: the Hopf branch's sizing alone (--no-search): the global search's part is test_safe.py's
ARGS = ['--tyre-model', 'magic_formula', '--speeds', '8:16:4', '--vary',
        'k=normal:60000:3%', 'C=normal:40000:3%', '--samples', '2', '--seed', '3',
        '--no-search']


def design(*extra):
    return subprocess.run(SHIMMY + ARGS + [str(a) for a in extra], capture_output=True,
                          text=True, timeout=600)


@pytest.fixture(scope='module')
def designed(tmp_path_factory):
    png = tmp_path_factory.mktemp('design') / 'design.png'
    r = design('--json', '--plot', png)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout), png


def test_the_design_passes_its_own_check_and_says_what_it_is(designed):
    d, png = designed
    assert d['check']['passed'] and d['check']['runs'] == 9 and d['check']['shimmy'] == 0
    assert d['search'] is None and d['hopf_torque_limit'] == d['torque_limit']
    # every run had settled at the straight run well before the 60 s: the check stopped there
    assert 0 < d['check']['settled_after'] < d['check']['duration']
    assert d['margin'] == pytest.approx(0.02)
    assert d['torque_limit'] == pytest.approx(1.02 * d['worst_fold'])
    assert d['worst_speed'] in (8.0, 12.0, 16.0) and d['worst_speed'] == d['check']['speed']
    worst = max(v for row in d['needed_torque_limit'] for v in row if v is not None)
    assert worst == pytest.approx(d['worst_fold'])
    # the gain: above the critical gain of the nominal rig at every speed
    nominal = ShimmyParams(tyre_model='magic_formula')
    assert d['lambda_range'][0] >= max(margin(nominal.with_(v=v)).lambda_critical
                                       for v in (8.0, 12.0, 16.0))
    assert d['lambda'] > d['lambda_range'][0]
    assert png.stat().st_size > 10_000


def test_five_percent_less_torque_fails_the_check(designed):
    d, _ = designed
    r = design('--lambda', d['lambda'], '--check-torque-limit', 0.95 * d['torque_limit'])
    assert r.returncode == 1, r.stdout + r.stderr
    assert 'FAILED' in r.stdout and 'end in shimmy' in r.stdout
    assert ' runs of 60 s ' in r.stdout   # a run that does not settle: the check runs it all


def test_a_fixed_gain_sizes_the_torque_limit_alone(designed):
    d, _ = designed
    r = design('--lambda', 400, '--json')
    assert r.returncode == 0, r.stderr
    fixed = json.loads(r.stdout)
    assert fixed['lambda'] == 400.0 and fixed['check']['passed']
    assert fixed['torque_limit'] != pytest.approx(d['torque_limit'], rel=1e-6)


def test_a_check_stopped_once_every_run_settled_has_the_verdict_of_the_whole_runs():
    """The check's early stop against one run of the whole duration (a strong damper)."""
    rig, lam, limit, v = ShimmyParams(tyre_model='magic_formula'), 900.0, 200.0, 16.0
    check = design_module.self_check([rig], lam, limit, v, 0.05, duration=20.0)
    assert check.passed and check.runs == 3 and check.settled_after == 10.0
    # the same kicks (delta0 0.05, 0.025; delta_dot0 17 x 0.05) over all 20 s in one run
    x0 = batch.initial_states(rig.with_(v=v), 3, np.array([0.05, 0.025, 0.0]),
                              np.array([0.0, 0.0, 0.85]))
    whole = batch.run(rig.with_(v=v), Damper(lam, limit), x0, 20.0)
    assert not whole.shimmy.any() and whole.amplitude_delta.max() < design_module.SETTLED


@pytest.mark.parametrize('extra,says', [
    (('--vary', 'lambda=normal:300:5%'), '--vary lambda: not a tolerance of the rig'),
    (('--vary', 'k=normal:60000:5%', 'k=normal:60000:5%'), '--vary k: given twice'),
    (('--kick', '0'), '--kick must be in (0, 0.5] rad'),
    (('--lambda', '50'), 'is not above the critical gain'),
    (('--plot', '/nonexistent/d.png'), 'no folder /nonexistent'),
])
def test_bad_input_is_one_line(extra, says):
    r = design(*extra)
    assert r.returncode in (1, 2) and says in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and r.stdout == ''


@pytest.mark.parametrize('extra,says', [
    (('--check-torque-limit', 'nan'), '--check-torque-limit must be a finite torque > 0'),
    (('--check-torque-limit', 'inf'), '--check-torque-limit must be a finite torque > 0'),
    (('--check-torque-limit', '-5'), '--check-torque-limit must be a finite torque > 0'),
    (('--speeds', '20:4:4'), '--speeds 20:4:4: empty range'),
    (('--search-box', 'samples=1e12'), 'samples in [1, 20000]'),
    (('--search-box', 'seed=1.7'), '--search-box seed: a whole number, got 1.7'),
    (('--search-box', 'y=1e308,y_dot=1e308'), '--search-box y: y0 = 1e+308 is above'),
    (('--search-box', 'y_dot=60'), '--search-box y_dot: y_dot0 = 60.0 is above the maximum'),
    (('--search-box', 'seconds=1e9'), 'seconds in [2, 600]'),
    (('--samples', '3'), '--samples and --seed draw rigs from --vary: give --vary too'),
    (('--k', '80000', '--speeds', '10:20:5'), 'stable without damping at every speed and rig'),
    (('--no-search', '--search-box', 'samples=8'), '--no-search and --search-box: a box for'),
])
def test_absurd_input_is_a_usage_error(extra, says):
    """Non-finite, negative, reversed or absurd inputs: exit 2 with a one-line reason."""
    r = subprocess.run(SHIMMY + ['--tyre-model', 'magic_formula'] + list(extra),
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and says in r.stderr, r.stdout + r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and 'Traceback' not in r.stderr


def test_a_run_that_turns_non_finite_fails_the_check():
    """A non-finite run is a failure, never a run that "left the domain"."""
    rig = ShimmyParams(tyre_model='magic_formula')
    bad = design_module.Start(rig, 16.0, state=np.full(5, np.nan))
    check = design_module.self_check([rig], 900.0, 200.0, 16.0, 0.05, duration=10.0,
                                     extra_starts=[bad])
    assert not check.passed and check.nonfinite == 1 and check.shimmy == 1
    assert check.outside == 0 and check.runs == 4 and check.extra == 1


def test_the_relaxed_tyre_has_nothing_to_size():
    r = subprocess.run(SHIMMY + ['--speeds', '8:16:4'], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2 and 'has no limit cycle to size a damper against' in r.stderr
