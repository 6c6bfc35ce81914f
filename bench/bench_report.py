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
Benchmark: shimmy report and shimmy identify on a long recording, beside a bare read of it.

    .venv/bin/python bench/bench_report.py [--seconds 1000] [--file runs/long.mcap]

Writes (once; kept at --file) what a rig recording of SECONDS holds: joint_states,
fork_rate, tyre_force and steer_torque at 1 kHz from the plant's own Simulator, with the
recorder's parameter snapshot, for a rig on its stability boundary (k = 65873 N/m: the
shimmy neither grows nor decays, so the whole run is one segment with signal to the end).
Then runs, each in a process of its own, with its wall time and peak memory (max RSS): a bare
read of every message (bag_info), `shimmy report FILE`, `shimmy identify FILE`. Issue 21's
targets: report and identify under 60 s and 1 GB for 1000 s.
"""
import argparse
import json
from pathlib import Path
import resource
import subprocess
import sys
import time

import numpy as np
from shimmy_ros import names, table
from shimmy_ros.model.parameters import ShimmyParams
from shimmy_ros.model.simulator import simulate
from shimmy_ros.recording.bag import BagWriter, qos_entry
from shimmy_ros.wire.cdr import float64, JointStateWire

K_MARGINAL = 65873.0
T0_NS = 1_700_000_000_000_000_000


def write_recording(path: Path, seconds: float) -> None:
    """Write a recording of `seconds` of a marginal rig, laid out as the recorder writes one."""
    p = ShimmyParams(k=K_MARGINAL)
    t, x = simulate(p, seconds, dt=1e-3, delta0=0.01)
    wire = JointStateWire(names.JOINTS)
    w = BagWriter(path)
    for topic in (names.JOINT_STATES, names.FORK_RATE, names.TYRE_FORCE, names.STEER_TORQUE):
        w.add_topic('/' + topic.name, topic.type, [qos_entry(1, 1000, 1, 2)])
    plant = {**table.defaults('plant'), 'k': K_MARGINAL}
    w.add_metadata('shimmy_parameters', {'node': '/plant', 'time_ns': T0_NS,
                                         'values': json.dumps(plant)})
    w.add_metadata('shimmy_parameters', {'node': '/controller', 'time_ns': T0_NS,
                                         'values': json.dumps(table.defaults('controller'))})
    for i in range(1, len(t)):
        ns = T0_NS + i * 1_000_000
        y, y_dot, delta, delta_dot, Y = x[i]
        w.write('/fork_rate', float64(delta_dot), ns, ns, i)
        w.write('/joint_states', wire.pack(ns // 10 ** 9, ns % 10 ** 9, [y, delta],
                                           [y_dot, delta_dot], [-p.k * y, 0.0]), ns, ns, i)
        w.write('/tyre_force', float64(Y), ns, ns, i)
        w.write('/steer_torque', float64(0.0), ns + 100_000, ns + 100_000, i)
        if i % 500 == 0:
            w.flush()
    w.close()


def timed(cmd) -> tuple:
    """(wall s, peak RSS MB, exit code, stdout) of a command in a process of its own."""
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    rss = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    return wall, rss, r.returncode, r.stdout + r.stderr


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--seconds', type=float, default=1000.0)
    ap.add_argument('--file', default='runs/long_bench.mcap')
    a = ap.parse_args()
    path = Path(a.file)
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        write_recording(path, a.seconds)
        print(f'wrote {path} ({a.seconds:g} s, {path.stat().st_size / 2**20:.0f} MiB) in '
              f'{time.perf_counter() - t0:.0f} s')
    bare = [sys.executable, '-c', 'import sys; '
            'from shimmy_ros.recording.bag_reader import bag_info; '
            'print(bag_info(sys.argv[1])["messages"], "messages")', str(path)]
    shimmy = [sys.executable, '-m', 'shimmy_ros.cli.main']
    rows = []
    # RUSAGE_CHILDREN's max RSS is the largest child so far: the runs go from the lightest up
    for what, cmd in (('bare read of every message (baseline)', bare),
                      ('shimmy report', shimmy + ['report', str(path)]),
                      ('shimmy identify', shimmy + ['identify', str(path)])):
        wall, rss, rc, out = timed(cmd)
        rows.append((what, wall, rss, rc))
        print(f'{what}: {wall:.1f} s, peak {rss:.0f} MB, exit {rc}', flush=True)
        print('   ' + '\n   '.join(out.strip().splitlines()[-6:]), flush=True)
    base = rows[0][1]
    print(f'\n{a.seconds:g} s recording: report {rows[1][1]:.1f} s ({rows[1][1] / base:.1f}x the '
          f'bare read, {rows[1][2]:.0f} MB), identify {rows[2][1]:.1f} s ({rows[2][2]:.0f} MB); '
          f'bare read {base:.1f} s (targets: report and identify < 60 s, < 1 GB)')
    _ = np


if __name__ == '__main__':
    main()
