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
Benchmark: the loop's delay (issue 39), each figure beside a baseline of the same run.

    .venv/bin/python bench/bench_delay.py [--speeds 191] [--grid 100] [--seconds 10]

1. The delay margin over ``--speeds`` speeds 1..20 m/s at lambda 573.9 (target: < 1 s),
   beside today's gain-margin sweep over the same speeds (``margin`` at each).
2. A ``--grid`` x ``--grid`` gain-delay chart (target: 100 x 100 < 10 s), beside the same
   grid of undelayed eigenvalues (``chart`` over lambda alone).
3. The lockstep rig (``shimmy rig``, real_time_factor 0, no recording) with a 100-step delay,
   beside the same rig without (target: no slower): the rig's own figure of simulated seconds
   per wall second.
"""
import argparse
import re
import subprocess
import sys
import time

import numpy as np
from shimmy_ros.linear import loop_delay as ld
from shimmy_ros.linear import stability as st
from shimmy_ros.model.control import Damper
from shimmy_ros.model.parameters import ShimmyParams

P = ShimmyParams()
LAM = 573.9


def margins(n: int) -> tuple:
    speeds = np.linspace(1.0, 20.0, n)
    t0 = time.perf_counter()
    delay = [ld.delay_margin(P.with_(v=float(v)), LAM).margin for v in speeds]
    t_delay = time.perf_counter() - t0
    t0 = time.perf_counter()
    [st.margin(P.with_(v=float(v))).lambda_critical for v in speeds]
    return t_delay, time.perf_counter() - t0, delay


def chart(n: int) -> tuple:
    lams = np.linspace(120.0, 3000.0, n)
    taus = np.linspace(0.0, 0.4, n)
    t0 = time.perf_counter()
    for lam in lams:
        ld.delay_margin(P, float(lam), tau_max=float(taus[-1]))
    t_delay = time.perf_counter() - t0
    t0 = time.perf_counter()
    st.chart(P, Damper(), 'lambda', lams, 'k', np.full(n, P.k))
    return t_delay, time.perf_counter() - t0


def rig_speed(steps: int, seconds: float) -> float:
    """Return the lockstep rig's simulated seconds per wall second, from its own summary."""
    r = subprocess.run([sys.executable, '-m', 'shimmy_ros.cli.main', 'rig', '--ros-args', '-p',
                        f'duration:={seconds}', '-p', 'real_time_factor:=0.0', '-p',
                        'record:=false', '-p', f'lambda:={LAM}', '-p',
                        f'loop_delay:={steps / 1000}'], capture_output=True, text=True,
                       timeout=600)
    found = re.search(r'\(([\d.]+)x real time\)', r.stdout)
    return float(found.group(1)) if found else float('nan')


if __name__ == '__main__':
    ap = argparse.ArgumentParser()
    ap.add_argument('--speeds', type=int, default=191)
    ap.add_argument('--grid', type=int, default=100)
    ap.add_argument('--seconds', type=float, default=10.0)
    a = ap.parse_args()
    t_delay, t_gain, delay = margins(a.speeds)
    print(f'delay margin over {a.speeds} speeds 1..20 m/s at lambda {LAM:g}: {t_delay:.2f} s  '
          f'[target: < 1 s]; {min(delay) * 1e3:.3g} to {max(delay) * 1e3:.3g} ms')
    print(f'  baseline: the gain margin over the same speeds: {t_gain:.2f} s '
          f'(the delay margin costs {t_delay / t_gain:.1f}x)')
    t_delay, t_plain = chart(a.grid)
    print(f'gain-delay chart {a.grid} x {a.grid}: {t_delay:.2f} s  [target: < 10 s]')
    print(f'  baseline: the undelayed eigenvalues over the same {a.grid} x {a.grid} grid: '
          f'{t_plain:.2f} s')
    with_delay, without = rig_speed(100, a.seconds), rig_speed(0, a.seconds)
    print(f'lockstep rig, {a.seconds:g} s with a 100-step delay: {with_delay:.1f}x real time  '
          f'[target: no slower]')
    print(f'  baseline: the same rig without a delay: {without:.1f}x real time '
          f'(ratio {with_delay / without:.2f})')
