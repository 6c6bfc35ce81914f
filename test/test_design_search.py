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
Issue 42, part 4: ``design`` and ``regions`` safe over what they claim, each checked apart.

The design searches every rig it draws (the 4th rig of the README's example needs 344 N m,
not the 264 the nominal rig's search gave), sizes the stiff rig whose straight run needs no
damping, tells a slow decay from a motion, and sizes where the last stable motion ends
(the 1.1 rad orbit's torus near 264 N m at 20 m/s, not the 0.66 rad branch's fold at 274);
``regions`` carries every motion found at a cell to the others. Each claim is checked by
scipy's DOP853 on the plant's equations (not the plant's integrator), and a start planted
where it persists makes "safe" fail.
"""
import copy
from dataclasses import replace
import json
import subprocess
import sys

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from shimmy_ros.model import batch
from shimmy_ros.model.control import Damper
from shimmy_ros.model.equations import dynamic_derivatives
from shimmy_ros.model.parameters import ShimmyParams
from shimmy_ros.nonlinear import across, design, large_motions, orbits, regions
from shimmy_ros.nonlinear.search import Motion, SearchBox
from shimmy_ros.nonlinear.shooting import Loop
from shimmy_ros.wire import strict_json
from test_safe import strict

SHIMMY = [sys.executable, '-m', 'shimmy_ros.cli.main']
MF = ShimmyParams(tyre_model='magic_formula')
#: the README example's 4th sampled rig (k=normal:60000:5% C=normal:40000:5%, seed 0)
RIG4 = MF.with_(k=53605.766, C=41222.582)
#: the README example's gain (3 x the largest critical gain of its rigs)
README_LAMBDA, README_TORQUE = 1582.03, 264.474


def swing(p: ShimmyParams, damper: Damper, x0, seconds: float, last: float = 5.0) -> tuple:
    """Return (max |delta| over the last ``last`` s, least v_long) by DOP853 (rtol 1e-7)."""
    def f(t, x):
        return dynamic_derivatives(list(x), damper.torque(x[3]), p)
    sol = solve_ivp(f, (0.0, seconds), np.asarray(x0, float), method='DOP853', rtol=1e-7,
                    atol=1e-9, t_eval=np.linspace(seconds - last, seconds, 400))
    assert sol.status == 0
    v_long = p.v * np.cos(sol.y[2]) + sol.y[1] * np.sin(sol.y[2])
    return float(np.max(np.abs(sol.y[2]))), float(np.min(v_long))


def state(start: dict, p: ShimmyParams) -> np.ndarray:
    return batch.initial_states(p, 1, start.get('delta0', 0.0), start.get('delta_dot0', 0.0),
                                start.get('y0', 0.0), start.get('y_dot0', 0.0),
                                start.get('Y0', 0.0))[:, 0]


def test_a_design_searches_every_rig_it_covers():
    """The README's 4th rig at 20 m/s: its motion lives at 264.474 N m, the design removes it."""
    rigs = [MF, RIG4]
    d = design.design(rigs, [20.0], README_LAMBDA, searching=True)
    box = SearchBox.default(MF.with_(v=20.0))
    design.searched(d, rigs, box)
    assert d.rigs == 2 and d.final is not None and not d.left_in_domain
    # the motions it sized against on rig 4, and the one that needs the most
    on4 = [m for m in d.motions if m.rig is not None and float(m.rig.k) == RIG4.k and
           m.in_domain and m.motion.orbit is not None]
    assert on4, [m.text() for m in d.motions]
    assert d.torque_limit > 1.1 * README_TORQUE   # the nominal rig's search gave 264.474
    worst = max(on4, key=lambda m: m.removed_at or 0.0)
    x0 = worst.motion.orbit.x0
    p4 = RIG4.with_(v=20.0)
    # independent: at the README's answer it swings on, at the design's it dies away
    kept, v_long = swing(p4, Damper(README_LAMBDA, README_TORQUE), x0, 60.0)
    assert kept > 0.2 and v_long > 0, (kept, v_long)
    gone, _ = swing(p4, Damper(README_LAMBDA, d.torque_limit), x0, 60.0)
    assert gone < 1e-3, gone


def test_the_stiff_rig_has_a_torque_limit_to_size():
    """The stiff rig (k 80000): stable undamped (no crossover), a big start persists at 20."""
    stiff = MF.with_(k=80000.0)
    d = design.design([stiff], [20.0], 300.0, searching=True)
    assert d.lam_min == 0.0 and np.isnan(d.hopf_torque_limit)
    design.searched(d, [stiff], SearchBox(y=0.6, y_dot=2.0, delta=1.0, samples=32))
    assert 100.0 < d.torque_limit < 1000.0 and not d.left_in_domain
    strict(strict_json.dumps(d.as_dict()))   # its NaNs (no Hopf fold) null, with reasons
    # the start, by DOP853: it persists at 20 N m, and dies away at the answer
    p = stiff.with_(v=20.0)
    x0 = state({'y0': 0.5, 'delta0': 0.9, 'Y0': 1900.0}, p)
    kept, v_long = swing(p, Damper(300.0, 20.0), x0, 60.0)
    assert kept > 1.0 and v_long > 0, (kept, v_long)
    gone, _ = swing(p, Damper(300.0, d.torque_limit), x0, 60.0)
    assert gone < 1e-3, gone


def test_a_slow_decay_is_not_a_motion():
    """A swing still 0.01 rad after 20 s that dies away later: decaying() drops it."""
    p, damper = MF.with_(v=12.0), Damper(200.0, 23.22)
    res = batch.run(p, damper, state({'delta0': 0.3}, p)[:, None], 20.0)
    assert 2e-3 < res.amplitude_delta[0] < 0.05   # still swinging: what the search saw
    x0 = res.final[:, 0]
    motion = Motion((12.0, 23.22), 'settled', (-res.amplitude_delta[0], res.amplitude_delta[0]),
                    1, least_v_long=float(res.least_v_long[0]),
                    start=(x0, 0.4, (0.0, res.amplitude_delta[0])))
    assert motion.in_domain
    lm = large_motions.LargeMotion(12.0, 23.22, motion)
    loop = Loop(MF, damper, ['v', 'torque_limit'])
    assert large_motions.decaying(loop, [lm]) == [lm]
    gone, _ = swing(p, damper, x0, 60.0)   # independent: it dies away
    assert gone < across.DECAYED * res.amplitude_delta[0], gone
    # a motion that does not decay (the stiff rig's big start at 20 N m) is kept
    stiff = MF.with_(k=80000.0, v=20.0)
    run = batch.run(stiff, Damper(300.0, 20.0),
                    state({'y0': 0.5, 'delta0': 0.9, 'Y0': 1900.0}, stiff)[:, None], 20.0)
    big = Motion((20.0, 20.0), 'settled', (-1.1, 1.1), 1, least_v_long=2.0,
                 start=(run.final[:, 0], 2.0, (0.0, 1.1)))
    keep = large_motions.LargeMotion(20.0, 20.0, big)
    loop = Loop(MF.with_(k=80000.0), Damper(300.0, 20.0), ['v', 'torque_limit'])
    assert large_motions.decaying(loop, [keep]) == []


def test_a_planted_persisting_start_makes_the_design_size_against_it():
    """A box too small to find anything; the planted start (issue 42's) raises the answer."""
    tiny = SearchBox(y=0.01, y_dot=0.01, delta=0.01, samples=8)
    p = MF.with_(v=20.0)
    plant = state({'y0': 0.3, 'delta0': 0.6, 'Y0': 1880.0}, p)[:, None]
    sized = design.design([MF], [20.0], 300.0, searching=True)
    alone = design.searched(copy.deepcopy(sized), [MF], tiny)
    planted = design.searched(sized, [MF], tiny, extra_starts=plant)
    assert alone.torque_limit < 50.0 and not alone.motions
    assert planted.torque_limit > 250.0, [m.text() for m in planted.motions]
    check = design.self_check([MF], 300.0, alone.torque_limit, 20.0, 0.05, duration=20.0,
                              extra_starts=[design.Start(MF, 20.0, state=plant[:, 0])])
    assert not check.passed and check.extra == 1


@pytest.fixture(scope='module')
def torus():
    r = subprocess.run(SHIMMY + ['design', '--tyre-model', 'magic_formula', '--lambda', '300',
                                 '--speeds', '20:20:1', '--json'],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr
    return json.loads(r.stdout)


def test_the_torque_limit_is_where_the_last_stable_motion_ends(torus):
    """At 20 m/s: above the 1.1 rad orbit's torus (264), below the 0.66 rad branch's fold."""
    d = torus
    assert 264.0 <= d['worst_fold'] < 274.0 and d['torque_limit'] < 274.0
    found = [m for r in d['search']['rounds'] for m in r['motions']
             if m['in_domain'] and m['motion']['orbit'] is not None]
    stable_ends = [m for m in found if m['removed_by'] in ('torus', 'fold')]
    assert stable_ends
    top = max(stable_ends, key=lambda m: m['removed_at'])
    # independent: the orbit that sets it persists 2% below where its stability ends,
    # and dies away at the answer
    p = MF.with_(v=20.0)
    x0 = np.array(list(top['motion']['orbit']['state_at_max_delta'].values()))
    kept, _ = swing(p, Damper(300.0, 0.98 * top['removed_at']), x0, 60.0)
    assert kept > 0.5, kept
    gone, _ = swing(p, Damper(300.0, d['torque_limit']), x0, 60.0)
    assert gone < 1e-3, gone


def test_regions_carry_a_motion_to_every_cell_and_say_what_safe_rests_on():
    """At 20 m/s, lambda 300: 250 N m is not safe; DOP853 keeps what it found there."""
    args = ['analyze', 'regions', 'lambda', '300:500:100', 'torque_limit', '240:290:10', '--v',
            '20', '--tyre-model', 'magic_formula']
    r = subprocess.run(SHIMMY + args + ['--json'], capture_output=True, text=True,
                       timeout=600)   # once: the text's wording is test_safe's small run's
    assert r.returncode == 0 and r.stderr == '', r.stderr
    d = strict(r.stdout)
    assert d['search']['carried_starts'] >= 1
    # the safe cells next to a cell with a motion in the domain, counted here apart
    reg, dom = d['region'], d['domain']
    ny, nx = len(reg), len(reg[0])
    weak = sum(reg[j][i] == 'safe' and any(
        0 <= i + a < nx and 0 <= j + b < ny and reg[j + b][i + a] in ('isolated', 'bistable')
        and dom[j + b][i + a] is not False for a, b in ((1, 0), (-1, 0), (0, 1), (0, -1)))
        for j in range(ny) for i in range(nx))
    assert weak >= 1 and d['safe_beside_motion'] == weak, (weak, reg)
    p = MF.with_(v=20.0)
    for limit in (250.0,):
        j = d['y']['values'].index(limit)
        assert d['region'][j][0] == 'isolated', (limit, d['region'])
        found = [m for m in d['search']['motions'] if m['value'] == [300.0, limit] and
                 m['in_domain'] and m['kind'] != 'left the range']
        assert found, limit
        o = found[0]['origin']
        x0 = np.array(list(o['state'].values())) if 'state' in o else state(o, p)
        kept, v_long = swing(p, Damper(300.0, limit), x0, 60.0)
        assert kept > 0.5 and v_long > 0, (limit, kept, v_long)


#: the stable 1.1 rad orbit at v 20, lambda 300, 260 N m (its state at the big maximum of
#: delta, from ``orbits torque_limit 250:270:10 --search``; multiplier 0.87)
ORBIT_11 = (0.2771483, -2.0417334, 1.1006956, 0.0, 1819.1353)


@pytest.fixture(scope='module')
def beside_orbit():
    """Map lambda 300 x 260, 270 N m at 20 m/s: the box's 32 starts a cell."""
    p = MF.with_(v=20.0)
    box = replace(SearchBox.default(p), samples=regions.CELL_SAMPLES)
    return regions.regions(p, Damper(300.0, 260.0), 'lambda', [300.0], 'torque_limit',
                           [260.0, 270.0], box=box)


def test_a_safe_cell_beside_a_motion_says_its_claim_is_the_weakest(beside_orbit):
    """(300, 260 N m) is called safe, yet DOP853 keeps the 1.1 rad orbit there: the text says."""
    p = MF.with_(v=20.0)
    kept, v_long = swing(p, Damper(300.0, 260.0), ORBIT_11, 60.0)
    assert kept > 1.0 and v_long > 0, (kept, v_long)   # it persists, in the domain
    assert beside_orbit.region[1] == ['isolated'], beside_orbit.region
    weak = 1 if beside_orbit.region[0] == ['safe'] else 0
    assert regions.safe_beside_motion(beside_orbit) == weak
    assert beside_orbit.as_dict()['safe_beside_motion'] == weak


@pytest.mark.xfail(strict=True, reason='the 1.1 rad orbit at lambda 300, 260 N m, 20 m/s has '
                   'a basin none of the 32 box starts hits, and no cell of this grid finds it '
                   'to carry: regions still calls the cell safe (DOP853 keeps 1.10 rad for 60 '
                   's); finding it needs a continuation of branches into the grid, not starts')
def test_a_cell_where_a_stable_orbit_lives_is_not_safe(beside_orbit):
    assert beside_orbit.region[0] != ['safe']


def test_a_planted_persisting_start_makes_a_safe_cell_unsafe():
    p, damper = MF.with_(v=20.0), Damper(300.0, 250.0)
    tiny = SearchBox(y=0.01, y_dot=0.01, delta=0.01, samples=8)
    plant = state({'y0': 0.3, 'delta0': 0.6, 'Y0': 1880.0}, p)[:, None]
    args = (p, damper, 'lambda', [300.0], 'torque_limit', [250.0, 255.0])
    assert regions.regions(*args, box=tiny).region == [['safe'], ['safe']]
    planted = regions.regions(*args, box=tiny, extra_starts=plant)
    assert planted.region[0] == ['isolated'] and planted.search.extra[0] == 1


def test_a_fold_says_what_meets_there_from_the_multipliers():
    def orbit(value, amp, stable):
        return orbits.Orbit(value, np.zeros(5), 1.0, amp, 0.1, np.array([0.5]), stable)
    fold = orbits.Fold(orbit(10.0, 0.5, False))
    mixed = orbits.Branch(orbits=[orbit(9.0, 0.4, True), orbit(9.5, 0.6, False)], start='search')
    both = orbits.Branch(orbits=[orbit(9.0, 0.4, False), orbit(9.5, 0.6, False)], start='search')
    assert orbits.fold_meets(mixed, fold) == 'a stable and an unstable orbit meet'
    assert 'two unstable orbits meet' in orbits.fold_meets(both, fold)


def test_a_kick_no_torque_limit_holds_is_the_gains_not_the_torque_limits():
    """The stiff rig at 20 m/s, lambda 300: y0 = 0.6 m swings past 1.2 rad at 1000 N m too."""
    stiff = MF.with_(k=80000.0)
    p = stiff.with_(v=20.0)
    x0 = state({'y0': 0.6}, p)
    at_max = batch.run(p, Damper(300.0, large_motions.TORQUE_MAX), x0[:, None], 20.0)
    assert at_max.ran_away[0] and not at_max.left_domain[0]
    check = design.self_check([stiff], 300.0, 160.0, 20.0, 0.05, duration=20.0,
                              extra_starts=[design.Start(stiff, 20.0, state=x0)])
    assert check.past_any_torque == 1 and check.past_range == 0 and check.passed
