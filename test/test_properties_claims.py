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
The "safe" and "PASSED" claims can fail (issue 42): a planted persisting start breaks them.

The start (y 0.3 m, y_dot 0, delta 0.6 rad, delta_dot 0, Y 1880 N) at v 20 m/s, lambda 300,
the Magic Formula tyre and torque_limit 250 N m keeps the wheel swinging at |delta| ~0.67
rad for 60 s inside the domain: shown here first by scipy's DOP853 on the plant's equations
(not the batch integrator the claims use). Planted among a check's starts, it must turn
"PASSED" into a failure and a "safe" cell into another region; a check of a torque limit
that is not a number must not pass.
"""
from dataclasses import replace
import inspect
import math
from types import SimpleNamespace

import numpy as np
from property_support import run, usage_refusal
import pytest
from scipy.integrate import solve_ivp
from shimmy_ros.model.control import Damper, damping_torque
from shimmy_ros.model.equations import dynamic_derivatives, longitudinal_speed
from shimmy_ros.model.parameters import DEFAULTS
from shimmy_ros.nonlinear import design, regions
try:   # the search box's own module, where the design engineer moves it
    from shimmy_ros.nonlinear.search_box import SearchBox
except ImportError:
    from shimmy_ros.nonlinear.search import SearchBox

RIG = DEFAULTS.with_(tyre_model='magic_formula', v=20.0)
LAM, LIMIT = 300.0, 250.0
#: the dynamic state (y, y_dot, delta, delta_dot, Y) of the planted start
PLANTED = np.array([0.3, 0.0, 0.6, 0.0, 1880.0])
#: the self-checks' runs [s] (the design's are 60 s: the planted motion shows by 20)
CHECK_S = 20.0


def _rhs(t, x):
    T = damping_torque(x[3], LAM, LIMIT)
    return np.asarray(dynamic_derivatives(x, T, RIG, np), dtype=float)


@pytest.fixture(scope='module')
def planted_run():
    """60 s from the planted start by DOP853 (rtol 1e-8): (t, x)."""
    sol = solve_ivp(_rhs, (0.0, 60.0), PLANTED, method='DOP853', rtol=1e-8, atol=1e-10,
                    max_step=0.01)
    assert sol.success, sol.message
    return sol.t, sol.y


def test_the_planted_start_persists_by_an_independent_integrator(planted_run):
    """The premise: |delta| still ~0.67 rad after 55 s, the contact point rolling forwards."""
    t, x = planted_run
    late = t > 55.0
    swing = float(np.max(np.abs(x[2, late])))
    assert 0.55 < swing < 0.8, swing
    early_swing = float(np.max(np.abs(x[2, (t > 25.0) & (t < 30.0)])))
    assert abs(swing - early_swing) < 0.02 * swing, 'still growing or dying away'
    v_long = longitudinal_speed(x[1], x[2], RIG, np)
    assert float(np.min(v_long)) > 0.0, 'left the domain'


def _planted_check(planted: bool) -> design.Check:
    """Run the design's self-check at the planted point, the start among its starts or not."""
    box = SearchBox.default(RIG)
    taken = inspect.signature(design.self_check).parameters
    kwargs: dict = {}
    if planted and 'extra_starts' in taken:
        kwargs['extra_starts'] = [design.Start(RIG, 20.0, state=PLANTED.copy())]
    elif planted:   # before extra_starts: a start on a "motion found" is the way in
        start = (PLANTED.copy(), 0.9, 0.6)
        kwargs['motions'] = [SimpleNamespace(speed=20.0, rig=None,
                                             motion=SimpleNamespace(start=start))]
    return design.self_check([RIG], LAM, LIMIT, 20.0, 0.05, box=box, speeds=[20.0],
                             duration=CHECK_S, **kwargs)


def test_a_passed_self_check_is_falsified_by_a_planted_start(planted_run):
    """PASSED without the start; FAILED with it, the planted run counted as shimmy."""
    assert _planted_check(False).passed, 'the check fails already: it shows nothing here'
    check = _planted_check(True)
    assert not check.passed, 'a start that swings at 0.67 rad for 60 s, and PASSED'
    assert check.shimmy >= 1


@pytest.mark.parametrize('limit', [math.nan, -math.inf, -5.0])   # inf: no limit, a real one
def test_a_self_check_of_no_torque_limit_does_not_pass(limit):
    """The check of a torque limit that is NaN, infinite or negative is refused or fails."""
    try:
        check = design.self_check([RIG], LAM, limit, 20.0, 0.05, duration=CHECK_S)
    except ValueError:
        return
    assert not check.passed, f'self-check of torque_limit {limit}: PASSED ({check})'


DESIGN = ['--tyre-model', 'magic_formula', '--lambda', '300', '--speeds', '18:20:2',
          '--no-search']


@pytest.mark.parametrize('value', ['nan', 'inf'])   # -5: the library's test above
def test_design_refuses_a_check_torque_limit_that_is_none(value):
    """Refuse `design --check-torque-limit nan` in one line, exit 2; never "PASSED"."""
    rc, out, err = run('design', *DESIGN, '--check-torque-limit', value)
    assert 'PASSED' not in out, out
    assert usage_refusal(rc, err), f'exit {rc}: {err!r}'


def _takes_extra_starts() -> bool:
    return 'extra_starts' in inspect.signature(regions.regions).parameters


@pytest.mark.xfail(not _takes_extra_starts(), strict=True,
                   reason='regions() takes no extra_starts yet: no way to plant a start')
def test_a_safe_region_is_falsified_by_a_planted_start():
    """A cell with the planted start among its starts is not "safe" (issue 42, regions)."""
    box = SearchBox.default(RIG)
    small = replace(box, samples=2, seconds=10.0)   # too few to find the motion by chance
    r = regions.regions(RIG, Damper(LAM, LIMIT), 'lambda', [300.0, 400.0], 'torque_limit',
                        [250.0, 260.0], box=small,
                        extra_starts=PLANTED[:, None])
    assert regions.kind_at(r, 300.0, 250.0) != regions.SAFE, r.region
