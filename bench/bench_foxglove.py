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
Benchmark of `shimmy foxglove` at the rig's full rate, beside a bare baseline of the same run.

    .venv/bin/python bench/bench_foxglove.py [--seconds 10]

A real-time rig (`shimmy rig`, no recording) runs throughout. Measured, each over the same
number of seconds: the bridge's CPU with no client (it takes joint_states only, for its
time), with one client and with ten watching every 1 kHz topic (npm @foxglove/ws-protocol
clients, installed into a temporary folder), and, as the bare baseline, a process that takes
the same six topics raw with the same capture thread and does nothing with them. Also the
rig's CPU in each case (every reader in another process costs the publisher). Nothing is
asserted: this machine is shared, so the ratio to the baseline is what holds.
"""
import argparse
import json
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import tempfile
import time

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(150 + os.getpid() % 80))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_loop import cpu_s  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CLIENT = ROOT / 'test' / 'foxglove_client.js'
PY = sys.executable
TOPICS = ['/joint_states', '/fork_rate', '/tyre_force', '/steer_torque', '/fork_angle',
          '/king_pin_displacement']

BARE = r"""
import sys, time, rclpy
from rclpy.node import Node
from shimmy_ros.nodes.capture import Capture
from shimmy_ros.nodes.topics import KNOWN
rclpy.init()
node = Node('bare_capture')
n = [0]
cap = Capture(node, lambda topic, data, info: n.__setitem__(0, n[0] + 1))
for t in sys.argv[1:]:
    cap.subscribe(t, *KNOWN[t.lstrip('/')])
print('ready', flush=True)
try:
    while True:
        time.sleep(0.5)
except KeyboardInterrupt:
    pass
cap.stop()
node.destroy_node()
rclpy.try_shutdown()
print(n[0], flush=True)
"""


def shares(pids, seconds):
    """Percent of one core each process used over the next ``seconds``, as text."""
    c0, t0 = [cpu_s(p) for p in pids], time.monotonic()
    time.sleep(seconds)
    dt = time.monotonic() - t0
    return [f'{100.0 * (cpu_s(p) - c) / dt:.1f}%' for p, c in zip(pids, c0)]


def npm_modules() -> Path:
    top = Path(tempfile.mkdtemp(prefix='fx_npm_'))
    subprocess.run(['npm', 'install', '--silent', '--no-audit', '--no-fund', '--prefix',
                    str(top), '@foxglove/ws-protocol@0.8', 'ws@8', '@foxglove/rosmsg@5',
                    '@foxglove/rosmsg2-serialization@3'], check=True, timeout=300)
    return top / 'node_modules'


def clients(modules, url, n, seconds):
    plan = [{'op': 'quiet', 'topics': TOPICS}, {'op': 'subscribe', 'topics': TOPICS},
            {'op': 'sleep', 's': seconds + 2.0}]
    env = dict(os.environ, NODE_PATH=str(modules))
    return [subprocess.Popen(['node', str(CLIENT), url, json.dumps(plan)], env=env,
                             stdout=subprocess.PIPE, text=True) for _ in range(n)]


def counts(procs):
    out = []
    for p in procs:
        text, _ = p.communicate(timeout=60)
        done = [json.loads(line) for line in text.splitlines() if '"done"' in line]
        out.append(done[-1]['counts'] if done else {})
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--seconds', type=float, default=10.0)
    a = ap.parse_args()
    s = a.seconds
    modules = npm_modules()
    rig = subprocess.Popen([PY, '-m', 'shimmy_ros.cli.main', 'rig', '--ros-args', '-p',
                            'duration:=0.0', '-p', 'record:=false'], stdout=subprocess.PIPE,
                           stderr=subprocess.STDOUT, text=True)
    time.sleep(4.0)
    rows = []
    try:
        rows.append(('rig alone', '', shares([rig.pid], s)[0]))
        bare = subprocess.Popen([PY, '-c', BARE] + TOPICS, stdout=subprocess.PIPE, text=True)
        bare.stdout.readline()
        time.sleep(2.0)
        rows.append(('bare capture of the 6 topics (baseline)', *shares([bare.pid, rig.pid], s)))
        bare.send_signal(signal.SIGINT)
        taken = int(bare.communicate(timeout=30)[0].split()[-1])
        bridge = subprocess.Popen([PY, '-m', 'shimmy_ros.cli.main', 'foxglove', '--ros-args', '-p',
                                   'port:=0'], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                  text=True)
        port = None
        while port is None:
            m = re.search(r'ws://127\.0\.0\.1:(\d+)', bridge.stdout.readline())
            port = m and m.group(1)
        url = f'ws://127.0.0.1:{port}'
        time.sleep(2.0)
        rows.append(('bridge, no client (joint_states only)',
                     *shares([bridge.pid, rig.pid], s)))
        got = {}
        for n in (1, 10):
            procs = clients(modules, url, n, s)
            time.sleep(2.0)
            rows.append((f'bridge, {n} client(s) on the 6 topics',
                         *shares([bridge.pid, rig.pid], s)))
            got[n] = counts(procs)
        bridge.send_signal(signal.SIGINT)
        bridge.communicate(timeout=30)
    finally:
        rig.send_signal(signal.SIGINT)
        log = rig.communicate(timeout=60)[0]
    print(f'\nbench_foxglove: {s:g} s per figure, rig at 1 kHz real time '
          f'(bare capture took {taken} messages in {s + 2:g} s)')
    print(f'  {"case":<44}{"process CPU":>12}{"rig CPU":>10}')
    for name, cpu, rig_cpu in rows:
        print(f'  {name:<44}{cpu:>12}{rig_cpu:>10}')
    for n, cs in got.items():
        js = [c.get('/joint_states', 0) for c in cs]
        print(f'  {n} client(s): joint_states received per client {min(js)}..{max(js)} '
              f'in ~{s + 2:g} s')
    m = re.search(r'control loop: .*', log)
    print('  rig over the whole run: ' + (m.group(0) if m else log[-500:]))


if __name__ == '__main__':
    main()
