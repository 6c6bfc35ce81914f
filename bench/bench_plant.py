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
Benchmark: cost of one physics step, offline simulation speed, a batched eigen sweep.

    .venv/bin/python bench/bench_plant.py

(The real-time loop, lockstep and their baselines: bench/bench_loop.py.)

Prints the numbers quoted in the README (no pass/fail: targets are read, not asserted).
"""
import argparse
import os
import time

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

import numpy as np  # noqa: E402
from shimmy_ros.linear.linearise import eigenvalues  # noqa: E402
from shimmy_ros.model.parameters import ShimmyParams  # noqa: E402
from shimmy_ros.model.simulator import simulate, Simulator  # noqa: E402


def bench_step():
    for tyre in ('relaxed', 'nonholonomic'):
        sim = Simulator(ShimmyParams(tyre_model=tyre), dt=1e-3)
        n = 5000
        t0 = time.perf_counter()
        for _ in range(n):
            sim.step(0.0)
        us = (time.perf_counter() - t0) / n * 1e6
        print(f'physics step ({tyre:12s}): {us:6.1f} us/step  '
              f'(budget at 1 kHz: 1000 us)')


def bench_offline():
    t0 = time.perf_counter()
    simulate(ShimmyParams(), 4.0, dt=1e-3)
    el = time.perf_counter() - t0
    print(f'offline simulation, 4 s at 1 kHz: {el:.3f} s wall = {4.0 / el:.1f}x real time')


def bench_sweep():
    ks = np.linspace(5000, 100000, 10000)
    eigenvalues(ShimmyParams(k=ks[:10]))
    t0 = time.perf_counter()
    eigenvalues(ShimmyParams(k=ks))
    print(f'eigenvalue sweep, 10,000 values of k: {time.perf_counter() - t0:.3f} s')


if __name__ == '__main__':
    argparse.ArgumentParser(description=__doc__).parse_args()
    bench_step()
    bench_offline()
    bench_sweep()
