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
Benchmark of issue 19's three speeds, each beside a bare baseline measured in the same run.

    .venv/bin/python bench/bench_testing.py [--repeat 3]

1. a recorded lockstep rig, 20 s simulated, wall time from the command to its exit
   (``shimmy rig --ros-args -p real_time_factor:=0 -p duration:=20``, recorded by the plant
   itself); baselines: the bare process start-up of rclpy (init, one node, shutdown, exit)
   and a bare in-process round trip (two nodes, raw Float64 ping-pong, one executor);
2. the ``shimmy_rig`` fixture's 5 s run with a Python controller in the same process (the
   test's ``call`` time from pytest's JUnit report, and the whole pytest command);
   baseline: 5000 bare round trips;
3. ``shimmy analyze response --duration 20`` beyond its start-up: the command's ``main`` timed
   in a process that has imported it (and run it once, 0.1 s); baseline: a bare loop of
   20,000 ``Simulator`` steps.

The machine is shared and noisy: each figure is the median of ``--repeat`` runs, and the
ratios to the baselines are what hold. Nothing is asserted.
"""
import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from xml.etree import ElementTree

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(150 + os.getpid() % 80))
PY = sys.executable

BARE_START = ('import rclpy; rclpy.init(); from rclpy.node import Node; Node("bare"); '
              'rclpy.shutdown()')

BARE_ROUND_TRIPS = r"""
import sys, time, rclpy
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data as Q
from std_msgs.msg import Float64
from shimmy_ros.nodes.spin import make_executor
from shimmy_ros.wire import cdr
rclpy.init(); a, b = Node('bare_a'), Node('bare_b')
pa, pb = a.create_publisher(Float64, 'x', Q), b.create_publisher(Float64, 'y', Q)
n, N, payload = [0], int(sys.argv[1]), cdr.float64(1.0)
def on_y(data):
    n[0] += 1
    if n[0] < N:
        pa.publish(payload)
b.create_subscription(Float64, 'x', lambda d: pb.publish(d), Q, raw=True)
a.create_subscription(Float64, 'y', on_y, Q, raw=True)
ex = make_executor()[0]; ex.add_node(a); ex.add_node(b)
while not pa.get_subscription_count():
    ex.spin_once(timeout_sec=0.01)
t = time.perf_counter(); pa.publish(payload)
while n[0] < N:
    ex.spin_once(timeout_sec=0.1)
print(f'RESULT {time.perf_counter() - t:.6f}')
"""

RESPONSE = r"""
import contextlib, io, time
from shimmy_ros.cli import analyze
with contextlib.redirect_stdout(io.StringIO()):
    analyze.main(['response', '--duration', '0.1'])
    t = time.perf_counter()
    analyze.main(['response', '--duration', '20'])
print(f'RESULT {time.perf_counter() - t:.6f}')
"""

BARE_SIMULATOR = r"""
import time
from shimmy_ros.model.equations import Simulator
from shimmy_ros.model.parameters import ShimmyParams
sim = Simulator(ShimmyParams(), 1e-3)
t = time.perf_counter()
for _ in range(20000):
    sim.step(0.0)
print(f'RESULT {time.perf_counter() - t:.6f}')
"""

FIXTURE_TEST = r"""
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from std_msgs.msg import Float64


class Damper(Node):
    def __init__(self):
        super().__init__('my_damper')
        self.pub = self.create_publisher(Float64, 'steer_torque', qos_profile_sensor_data)
        self.create_subscription(Float64, 'fork_rate', self.on_rate, qos_profile_sensor_data)

    def on_rate(self, msg):
        self.pub.publish(Float64(data=-573.9 * msg.data))


def test_five_seconds(shimmy_rig):
    shimmy_rig.add_node(Damper())
    run = shimmy_rig.run(5.0)
    run.assert_answered()
    run.assert_growth(lam=573.9)
"""


def wall(cmd, cwd=None) -> float:
    t = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, timeout=300)
    elapsed = time.perf_counter() - t
    if proc.returncode != 0:
        raise RuntimeError(f'{cmd[:4]} failed: {proc.stderr[-2000:]}')
    return elapsed


def result(code: str, *args) -> float:
    out = subprocess.run([PY, '-c', code, *args], capture_output=True, text=True, timeout=300)
    return float(next(ln for ln in out.stdout.splitlines() if ln.startswith('RESULT')).split()[1])


def rig_20s(folder: str, i: int) -> float:
    out = os.path.join(folder, f'rig{i}.mcap')
    return wall([PY, '-m', 'shimmy_ros.nodes.rig', '--ros-args', '-p', 'real_time_factor:=0',
                 '-p', 'duration:=20', '-p', f'output:={out}'])


def fixture_5s(folder: str, i: int) -> tuple:
    work = os.path.join(folder, f'fixture{i}')
    os.makedirs(work)
    with open(os.path.join(work, 'test_five.py'), 'w') as fh:
        fh.write(FIXTURE_TEST)
    xml = os.path.join(work, 'report.xml')
    total = wall([PY, '-m', 'pytest', '-q', '-p', 'no:cacheprovider', f'--junitxml={xml}',
                  'test_five.py'], cwd=work)
    case = next(ElementTree.parse(xml).getroot().iter('testcase'))
    return float(case.get('time')), total


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--repeat', type=int, default=3)
    a = ap.parse_args()
    med = statistics.median
    rows = {k: [] for k in ('rig', 'start', 'rt', 'fix_call', 'fix_total', 'rt5', 'resp', 'resp0',
                            'sim')}
    with tempfile.TemporaryDirectory() as folder:
        for i in range(a.repeat):
            rows['rig'].append(rig_20s(folder, i))
            rows['start'].append(wall([PY, '-c', BARE_START]))
            rows['rt'].append(result(BARE_ROUND_TRIPS, '20000'))
            call, total = fixture_5s(folder, i)
            rows['fix_call'].append(call)
            rows['fix_total'].append(total)
            rows['rt5'].append(result(BARE_ROUND_TRIPS, '5000'))
            shimmy = [PY, '-m', 'shimmy_ros.cli.main', 'analyze', 'response']
            rows['resp'].append(result(RESPONSE))
            rows['resp0'].append(wall(shimmy + ['--duration', '0.01']))
            rows['sim'].append(result(BARE_SIMULATOR))
            print(f'  run {i + 1}/{a.repeat} done', flush=True)
    m = {k: med(v) for k, v in rows.items()}
    print(f'recorded lockstep rig, 20 s, wall incl. start-up: {m["rig"]:.2f} s = '
          f'{20 / m["rig"]:.1f}x real time   [target >= 10x]   bare rclpy process start-up '
          f'{m["start"]:.2f} s; bare in-process round trips {20000 / m["rt"]:.0f}/s '
          f'(20,000 of them: {m["rt"]:.2f} s)')
    print(f'shimmy_rig fixture, 5 s run, in-process controller: {m["fix_call"]:.2f} s '
          f'(whole pytest command {m["fix_total"]:.2f} s)   [target < 1.5 s]   '
          f'5000 bare round trips {m["rt5"]:.2f} s')
    beyond = m['resp']
    print(f'analyze response --duration 20 beyond start-up: {beyond:.3f} s = '
          f'{20 / beyond:.0f}x real time   [target >= 100x]   start-up (a 0.01 s command) '
          f'{m["resp0"]:.2f} s; bare Simulator loop of 20,000 steps {m["sim"]:.3f} s')


if __name__ == '__main__':
    main()
