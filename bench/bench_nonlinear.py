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
Benchmark: a branch of periodic orbits, a fold curve, and a basin map as one batch.

    .venv/bin/python bench/bench_nonlinear.py [--orbits 50] [--folds 20] [--grid 100]

1. ``shimmy analyze orbits``' continuation: ``--orbits`` orbits of the branch born at the
   Hopf point in lambda (Magic Formula tyre, torque_limit 10 N m: the saturated damper),
   each a converged Newton solve with its Floquet multipliers (target, issue 27: at
   most 30 ms an orbit). Baseline in the same run: one long solve_ivp (DOP853, rtol 1e-10) that
   settles on one orbit, which is how one orbit is found by hand.
2. ``shimmy analyze folds``: ``--folds`` folds of cycles in torque_limit along lambda
   (target, issue 27: 20 folds in under 30 s), beside the one-parameter branch of the same
   system that the curve starts from (``orbits torque_limit`` at the first lambda, timed
   in the same run: the baseline a fold costs against).
3. ``shimmy analyze basin``'s map: ``--grid`` x ``--grid`` runs of ``--duration`` s over
   (lambda, delta0), one numpy batch (target: 100 x 100 of 10 s in under 60 s). Baseline:
   single simulations of a few of its points with the plant's own Simulator, one by one.
4. ``orbits --search``' global search over the default box (256 starts of 10 s, the runs
   that do not die away watched on, each motion's Newton solve) at one value, torque_limit
   33.75 N m at lambda 300 (target, issue 38: under 10 s), beside the Hopf branch's
   continuation of the same loop over torque_limit 5:120 in the same run.
"""
import argparse
import math
import time

import numpy as np
from scipy.integrate import solve_ivp
from shimmy_ros.model.control import Damper, damping_torque
from shimmy_ros.model.equations import DELTA_DOT, dynamic_derivatives
from shimmy_ros.model.parameters import ShimmyParams
from shimmy_ros.model.simulator import simulate
from shimmy_ros.nonlinear import basin, continuation, diagram, folds, orbits, search, shooting

MF = ShimmyParams(tyre_model='magic_formula')
LIMIT = 10.0


def branch(count: int) -> tuple:
    """(seconds, orbits) of ``count`` orbits continued from the Hopf point in lambda."""
    loop = shooting.Loop(MF, Damper(0.0, LIMIT), ('lambda',))
    (hopf,) = orbits.hopf_points(loop, 100.0, 2000.0)   # the linear crossing: not timed
    t0 = time.perf_counter()
    cont = continuation.Continuation(loop, 100.0, 2000.0, 10.0)
    cont.max_orbits = count - len(continuation.HOPF_AMPLITUDES)
    found = cont.hopf_branch(hopf, []).orbits
    return time.perf_counter() - t0, found


def fold_curve(count: int) -> tuple:
    """(seconds of the curve, seconds of its starting branch, folds) over ``count`` gains."""
    lams = np.linspace(150.0, 1000.0, count)
    loop = shooting.Loop(MF, Damper(float(lams[0]), LIMIT), ('torque_limit',))
    t0 = time.perf_counter()
    start = diagram.diagram(loop, 1.0, 1000.0, (1000.0 - 1.0) / 40.0)
    t_branch = time.perf_counter() - t0
    loop2 = shooting.Loop(MF, Damper(float(lams[0]), LIMIT), ('torque_limit', 'lambda'))
    t0 = time.perf_counter()
    curve = folds.follow(loop2, start.folds[0], lams)
    return time.perf_counter() - t0, t_branch, start, curve


def one_orbit_by_hand() -> float:
    """Seconds of a 60 s solve_ivp of the same loop at lambda = 300 (settles on an orbit)."""
    def f(_, x):
        return dynamic_derivatives(list(x), damping_torque(x[DELTA_DOT], 300.0, LIMIT), MF,
                                   math)
    t0 = time.perf_counter()
    solve_ivp(f, (0.0, 60.0), [0.0, 0.0, 0.03, 0.0, 0.0], method='DOP853', rtol=1e-10,
              atol=1e-12)
    return time.perf_counter() - t0


def global_search() -> tuple:
    """(seconds of the search at one value, what it found, seconds of the Hopf branch)."""
    loop = shooting.Loop(MF, Damper(300.0, 30.0), ('torque_limit',))
    t0 = time.perf_counter()
    d = diagram.diagram(loop, 5.0, 120.0, 1.0)   # no box: the Hopf and runs-from-rest branches
    t_branch = time.perf_counter() - t0
    cont = continuation.Continuation(loop, 5.0, 120.0, 1.0)
    t0 = time.perf_counter()
    found = search.search(loop, cont, [33.75], search.SearchBox.default(MF))
    return time.perf_counter() - t0, found, t_branch, d


def basin_map(n: int, duration: float) -> tuple:
    lam = np.linspace(60.0, 400.0, n)
    delta0 = np.linspace(0.002, 0.05, n)
    m = basin.basin_map(MF, Damper(0.0, LIMIT), 'lambda', lam, 'delta0', delta0,
                        duration=duration)
    t0 = time.perf_counter()
    points = 4
    for i in range(points):
        simulate(MF, duration, delta0=float(delta0[i * n // points]),
                 damper=Damper(float(lam[i * n // points]), LIMIT))
    single = (time.perf_counter() - t0) / points
    return m, single


if __name__ == '__main__':
    ap = argparse.ArgumentParser()
    ap.add_argument('--orbits', type=int, default=50)
    ap.add_argument('--folds', type=int, default=20)
    ap.add_argument('--grid', type=int, default=100)
    ap.add_argument('--duration', type=float, default=10.0)
    a = ap.parse_args()
    by_hand = one_orbit_by_hand()
    took, found = branch(a.orbits)
    print(f'branch of {len(found)} orbits from the Hopf point in lambda (Magic Formula, '
          f'torque_limit {LIMIT:g}): {took:.2f} s, {1e3 * took / len(found):.1f} ms an orbit  '
          f'[target: <= 30 ms an orbit]')
    print(f'  lambda {found[0].value:.2f} .. {found[-1].value:.2f}, |delta| '
          f'{found[0].amplitude_delta:.4f} .. {found[-1].amplitude_delta:.4f} rad; '
          f'{sum(o.stable for o in found)} stable')
    print(f'  baseline: one orbit by hand, a 60 s solve_ivp (DOP853, rtol 1e-10): '
          f'{by_hand:.2f} s  (ratio per orbit {took / len(found) / by_hand:.2f})')
    took, t_branch, start, curve = fold_curve(a.folds)
    n_orbits = sum(len(b.orbits) for b in start.branches)
    print(f'fold curve of {len(curve.points)} folds in torque_limit along lambda 150..1000: '
          f'{took:.2f} s, {took / len(curve.points):.2f} s a fold  [target: 20 in < 30 s]; '
          f'ends {curve.end}')
    print(f'  baseline: the branch in torque_limit it starts from, {n_orbits} orbits: '
          f'{t_branch:.2f} s ({1e3 * t_branch / max(n_orbits, 1):.1f} ms an orbit; a fold '
          f'costs {took / len(curve.points) / (t_branch / max(n_orbits, 1)):.0f} orbits)')
    m, single = basin_map(a.grid, a.duration)
    runs = m.shimmy.size
    print(f'basin map {a.grid} x {a.grid} runs of {a.duration:g} s as one batch: '
          f'{m.seconds:.1f} s  [target: 100 x 100 of 10 s in < 60 s]; '
          f'{100 * m.shimmy.mean():.0f}% end in shimmy')
    print('  baseline: one single simulation (model.simulate, the plant Simulator): '
          f'{single:.3f} s, so {single * runs:.0f} s one by one  '
          f'(the batch is {single * runs / m.seconds:.0f}x faster)')
    took, found, t_branch, d = global_search()
    print(f'global search at torque_limit 33.75 (lambda 300): {found.runs} starts, {took:.2f} s  '
          f'[target: < 10 s]; {len(found.motions)} kinds of motion that do not die away')
    for m in found.motions:
        print(f'  {m.text("torque_limit")}')
    n_orbits = sum(len(b.orbits) for b in d.branches)
    print(f'  baseline: the branches from the Hopf point and from rest over torque_limit 5:120, '
          f'{n_orbits} orbits: {t_branch:.2f} s (the search costs {took / t_branch:.1f}x that)')
