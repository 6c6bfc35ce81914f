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
Benchmark: shimmy identify's fit on a 10 s recording at 1 kHz, three parameters.

    .venv/bin/python bench/bench_identify.py [--seconds 10]

The recording comes from the plant's Simulator (1 kHz, k=72000, sigma=0.25, C=45000,
v=12, a growing shimmy) with 1% noise. Printed beside a bare scipy solve_ivp of the same
run (RK45, the same model function), measured in the same process: the ratio holds on a
noisy machine. Target (issue 10): under 5 s. Then the same fit with every batch of models
integrated by numpy over the batch (``BY_COLUMN = 0``), and how long one RK4 pass takes
either way at a few batch sizes: where ``identification.models.BY_COLUMN`` is set.
"""
import argparse
import math
import time

import numpy as np
from scipy.integrate import solve_ivp
from shimmy_ros.identification import fit, models, problem
from shimmy_ros.linear.linearise import shimmy_eigenvalue
from shimmy_ros.model.equations import relaxed_derivatives
from shimmy_ros.model.parameters import ShimmyParams
from shimmy_ros.model.simulator import Simulator


def recording(p, seconds, noise=0.01, seed=1):
    growth = complex(shimmy_eigenvalue(p)).real
    sim = Simulator(p, dt=1e-3, delta0=min(0.02, 0.05 * math.exp(-seconds * growth)))
    rows = []
    for _ in range(int(round(seconds * 1000))):
        s = sim.step(0.0)
        rows.append((sim.time, s[0], s[2]))
    a = np.array(rows)
    rng = np.random.default_rng(seed)
    y = a[:, 1] + noise * 0.5 * np.ptp(a[:, 1]) * rng.standard_normal(len(a))
    d = a[:, 2] + noise * 0.5 * np.ptp(a[:, 2]) * rng.standard_normal(len(a))
    return problem.Stretch(a[:, 0], y, d, np.zeros(len(a))), sim


if __name__ == '__main__':
    ap = argparse.ArgumentParser()
    ap.add_argument('--seconds', type=float, default=10.0)
    a = ap.parse_args()
    true = {'k': 72000.0, 'sigma': 0.25, 'C': 45000.0}
    p = ShimmyParams(v=12.0, **true)
    rec, sim = recording(p, a.seconds)
    t0 = time.perf_counter()
    sol = solve_ivp(lambda t, x: relaxed_derivatives(x, 0.0, p), (0.0, a.seconds),
                    [0.0, 0.0, float(rec.delta[0]), 0.0, 0.0], rtol=1e-8, atol=1e-10,
                    t_eval=rec.t)
    bare = time.perf_counter() - t0
    t0 = time.perf_counter()
    f = fit.fit(rec, list(true), {'v': 12.0})
    took = time.perf_counter() - t0
    print(f'recording: {a.seconds:g} s at 1 kHz ({len(rec.t)} states), 1% noise')
    print(f'  bare solve_ivp of the same run (RK45, rtol 1e-8): {bare:.2f} s '
          f'({sol.nfev} model calls)')
    print(f'  shimmy identify fit, k, sigma, C: {took:.2f} s   [target < 5 s]   '
          f'ratio to the bare solve_ivp {took / bare:.1f}')
    for n, e in f.estimates.items():
        print(f'    {n} = {e.value:.6g} +/- {e.stderr:.3g} (true {true[n]:g}, '
              f'error {100 * (e.value / true[n] - 1):+.3f}%)')
    by_column = models.BY_COLUMN
    models.BY_COLUMN = 0
    t0 = time.perf_counter()
    fit.fit(rec, list(true), {'v': 12.0})
    batched = time.perf_counter() - t0
    models.BY_COLUMN = by_column
    print(f'  the same fit, every batch by numpy over its models: {batched:.2f} s '
          f'(one model at a time in floats up to {by_column} models: x{batched / took:.2f})')
    t = rec.t[::5]
    for size in (1, 4, 8, 12, 16, 24):
        ps = p.with_(k=np.full(size, 72000.0))
        x0 = np.zeros((5, size))
        x0[2] = rec.delta[0]
        pass_s = {}   # one RK4 pass [s], by BY_COLUMN (0: numpy over the batch)
        for by in (0, size):
            models.BY_COLUMN = by
            t0 = time.perf_counter()
            models.simulate_batch(ps, x0, t, np.zeros(len(t)))
            pass_s[by] = time.perf_counter() - t0
        models.BY_COLUMN = by_column
        print(f'    RK4 over {len(t)} samples, {size:2d} models: numpy '
              f'{pass_s[0] * 1e3:6.1f} ms, floats {pass_s[size] * 1e3:6.1f} ms')
