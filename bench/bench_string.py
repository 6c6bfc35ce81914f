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
Benchmark: the stretched-string tyre's exact roots over speed, and its step in the plant.

    .venv/bin/python bench/bench_string.py [--speeds 191] [--a 0.2] [--steps 5000]

1. ``shimmy analyze sweep v``'s eigenvalues of the string tyre at ``--speeds`` speeds from
   0.5 to 20 m/s (target, issue 28: 191 speeds in under 10 s), each the rightmost roots of
   the characteristic equation refined on the exact matrix. Baseline in the same run: the
   relaxed tyre's sweep of the same speeds (a 5 x 5 eigenvalue problem each), and the
   convergence check at the slowest speed (n and 2n nodes).
2. The plant's step (``Simulator.step``: the integrator, the patch's forces, the laying) with
   the string tyre, beside the relaxed tyre's step in the same run (the bare baseline); the
   real-time loop has 1 ms a step for all of its work.
3. The brush tyre's step (the same patch, its sliding) beside the string tyre's, each in a
   shimmy that slides (delta0 = 0.02 rad at the defaults; target, issue 43: at most twice).
"""
import argparse
import time

import numpy as np
from shimmy_ros.linear import string_check
from shimmy_ros.linear.linearise import eigenvalues
from shimmy_ros.model.parameters import ShimmyParams
from shimmy_ros.model.simulator import Simulator


def sweep(p: ShimmyParams, speeds: np.ndarray) -> tuple:
    """(seconds, eigenvalues) of one batched sweep over ``speeds``."""
    t0 = time.perf_counter()
    ev = eigenvalues(p.with_(v=speeds))
    return time.perf_counter() - t0, ev


def step_time(p: ShimmyParams, steps: int, delta0: float = 0.01) -> float:
    """Mean seconds of one plant step."""
    sim = Simulator(p, 1e-3, delta0=delta0)
    t0 = time.perf_counter()
    for _ in range(steps):
        sim.step(0.0)
    return (time.perf_counter() - t0) / steps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('--speeds', type=int, default=191)
    ap.add_argument('--a', type=float, default=0.2, help='tyre_contact_half_length [m]')
    ap.add_argument('--steps', type=int, default=5000)
    a = ap.parse_args()
    speeds = np.linspace(0.5, 20.0, a.speeds)
    string = ShimmyParams(tyre_model='stretched_string', tyre_contact_half_length=a.a)
    t_string, ev = sweep(string, speeds)
    t_relaxed, _ = sweep(ShimmyParams(), speeds)
    t0 = time.perf_counter()
    check = string_check.convergence(string.with_(v=float(speeds[0])))
    t_check = time.perf_counter() - t0
    unstable = np.count_nonzero(ev[:, 0].real > 0)
    print(f'sweep of {a.speeds} speeds (0.5..20 m/s), a = {a.a:g} m: string tyre '
          f'{t_string:.2f} s (target < 10 s); relaxed tyre {t_relaxed:.3f} s '
          f'(ratio {t_string / t_relaxed:.0f}x); {unstable} speeds unstable')
    print(f'convergence check at {speeds[0]:g} m/s: {check["nodes"]} and '
          f'{check["nodes_fine"]} nodes agree to {check["agree"]:.1e} on '
          f'{check["roots_checked"]} roots ({t_check:.2f} s)')
    s_string = step_time(string, a.steps)
    s_relaxed = step_time(ShimmyParams(), a.steps)
    print(f'plant step: string tyre {s_string * 1e6:.0f} us, relaxed tyre '
          f'{s_relaxed * 1e6:.0f} us (ratio {s_string / s_relaxed:.1f}x; the loop has 1000 us)')
    s_string = step_time(ShimmyParams(tyre_model='stretched_string'), a.steps, 0.02)
    s_brush = step_time(ShimmyParams(tyre_model='brush'), a.steps, 0.02)
    print(f'plant step in a sliding shimmy: brush tyre {s_brush * 1e6:.0f} us, string tyre '
          f'{s_string * 1e6:.0f} us (ratio {s_brush / s_string:.2f}x; target at most 2x)')


if __name__ == '__main__':
    main()
