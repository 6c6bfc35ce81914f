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
Benchmark of the closed loop (issue 7): each figure beside its target and a bare baseline.

    .venv/bin/python bench/bench_loop.py [--seconds 20] [--lockstep-seconds 10]

The machine is shared and noisy, so every figure is printed next to a bare rclpy baseline
measured in the same run (same executor, same DDS): the ratio is what holds. Nothing is
asserted. Runs: bare baselines; the composed rig (`shimmy rig`, plant + controller in one
process, recorder beside it); plant, controller and recorder as three processes; the
lockstep rig (real_time_factor 0) with and without its recorder; the model alone.
"""
import argparse
import os
import re
import signal
import subprocess
import sys
import tempfile
import time

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(150 + os.getpid() % 80))

import numpy as np  # noqa: E402

PY = sys.executable
TICK = os.sysconf('SC_CLK_TCK')
ROWS = []


def row(figure, measured, target, baseline=''):
    ROWS.append((figure, measured, target, baseline))
    print(f'  {figure}: {measured}   [target {target}]   {baseline}', flush=True)


def cpu_s(pid):
    """User + system CPU seconds of a live process."""
    with open(f'/proc/{pid}/stat') as fh:
        fields = fh.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK


def children(pid):
    try:
        with open(f'/proc/{pid}/task/{pid}/children') as fh:
            return [int(p) for p in fh.read().split()]
    except OSError:
        return []


# ------------------------------------------------------------------ bare baselines
BARE = r"""
import sys, time, rclpy
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from std_msgs.msg import Float64
from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy
Q = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
mode, dur = sys.argv[1], float(sys.argv[2])
rclpy.init(); ex = EventsExecutor()
lat, state = [], {'sent': None, 'n': 0}
nodes = []
if mode == 'wsecho':   # answers from a wait-set thread, as shimmy controller does
    import threading
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
    from rclpy.type_support import check_is_valid_msg_type
    check_is_valid_msg_type(Float64)
    e = Node('bare_echo'); pe = e.create_publisher(Float64, 'bare_pong', Q)
    sub = _rclpy.Subscription(e.handle, Float64, 'bare_ping', Q.get_c_qos_profile())
    ws = _rclpy.WaitSet(1, 0, 0, 0, 0, 0, e.context.handle)
    def serve():
        while rclpy.ok():
            ws.clear_entities(); ws.add_subscription(sub); ws.wait(50_000_000)
            while (t := sub.take_message(Float64, True)) is not None:
                pe.publish(t[0])
    threading.Thread(target=serve, daemon=True).start(); nodes.append(e)
if mode in ('echo', 'same', 'pingpong'):
    e = Node('bare_echo'); pe = e.create_publisher(Float64, 'bare_pong', Q)
    e.create_subscription(Float64, 'bare_ping', lambda m: pe.publish(m), Q); nodes.append(e)
if mode in ('ping', 'same', 'pingpong'):
    p = Node('bare_ping'); pp = p.create_publisher(Float64, 'bare_ping', Q)
    def pong(m):
        if state['sent'] is not None and m.data == state['sent']:
            lat.append(time.perf_counter() - state['sent']); state['sent'] = None
            if mode == 'pingpong':
                state['sent'] = time.perf_counter(); pp.publish(Float64(data=state['sent']))
    p.create_subscription(Float64, 'bare_pong', pong, Q)
    def tick():
        sent = state['sent']
        if mode == 'pingpong' and sent is not None and time.perf_counter() - sent < 0.01:
            return
        state['sent'] = time.perf_counter(); pp.publish(Float64(data=state['sent']))
    p.create_timer(0.001, tick); nodes.append(p)
if mode == 'timer':
    t = Node('bare_timer'); t.create_timer(0.001, lambda: None); nodes.append(t)
for n in nodes: ex.add_node(n)
if mode == 'ping':
    while pp.get_subscription_count() < 1: ex.spin_once(timeout_sec=0.05)
end = time.monotonic() + 1.0
while time.monotonic() < end: ex.spin_once(timeout_sec=0.05)
lat.clear(); t0 = time.monotonic(); c0 = time.process_time()
while time.monotonic() - t0 < dur: ex.spin_once(timeout_sec=0.05)
el = time.monotonic() - t0
import numpy as np
a = np.array(lat) * 1e3 if lat else np.array([np.nan])
print(f'RESULT cpu={(time.process_time() - c0) / el:.4f} n={len(lat)} rate={len(lat) / el:.1f} '
      f'p50={np.percentile(a, 50):.4f} p99={np.percentile(a, 99):.4f} max={a.max():.4f}')
"""


def bare(mode, seconds, echo=False, helper_mode='echo'):
    path = os.path.join(tempfile.gettempdir(), 'shimmy_bench_bare.py')
    with open(path, 'w') as fh:
        fh.write(BARE)
    helper = subprocess.Popen([PY, path, helper_mode, str(seconds + 4)], stdout=subprocess.PIPE,
                              text=True) if echo else None
    proc = subprocess.Popen([PY, path, mode, str(seconds)], stdout=subprocess.PIPE, text=True)
    echo_cpu = None
    if helper:   # the answering process's CPU over (about) the pinger's measured window
        time.sleep(2.5)
        c0, t0 = cpu_s(helper.pid), time.monotonic()
    out = proc.communicate(timeout=seconds + 60)[0]
    if helper:
        echo_cpu = (cpu_s(helper.pid) - c0) / (time.monotonic() - t0)
        helper.kill()
        helper.wait()
    m = re.search(r'RESULT (.*)', out)
    res = {k: float(v) for k, v in (kv.split('=') for kv in m.group(1).split())}
    if echo_cpu is not None:
        res['echo_cpu'] = echo_cpu
    return res


def bench_bare(seconds):
    print('bare baselines (rclpy EventsExecutor, Fast DDS, best effort keep last 1):')
    b = {'timer': bare('timer', seconds), 'same': bare('same', seconds),
         'cross': bare('ping', seconds, echo=True), 'pingpong': bare('pingpong', seconds),
         'cross_ws': bare('ping', seconds, echo=True, helper_mode='wsecho')}
    print(f'  1 kHz timer, nothing else: {100 * b["timer"]["cpu"]:.1f}% of a core')
    print(f'  round trip at 1 kHz, one process: p50 {b["same"]["p50"]:.3f} ms, '
          f'p99 {b["same"]["p99"]:.3f} ms')
    print(f'  round trip at 1 kHz, two processes: p50 {b["cross"]["p50"]:.3f} ms, '
          f'p99 {b["cross"]["p99"]:.3f} ms; CPU of the pinging process (1 kHz timer, '
          f'a publish, an answer taken: the least a plant does) {100 * b["cross"]["cpu"]:.1f}%, '
          f'of the answering one (the least a controller does) '
          f'{100 * b["cross"]["echo_cpu"]:.1f}%; answering from a wait-set thread '
          f'{100 * b["cross_ws"]["echo_cpu"]:.1f}%')
    print(f'  back-to-back round trips, one process: {b["pingpong"]["rate"]:.0f}/s')
    from shimmy_ros.linear.linearise import linearise
    from shimmy_ros.model.parameters import ShimmyParams
    A = linearise(ShimmyParams(k=np.linspace(5000, 100000, 10000))).A
    np.linalg.eigvals(A[:10])
    t0 = time.perf_counter()
    np.linalg.eigvals(A)
    b['eigvals_s'] = time.perf_counter() - t0
    print(f'  numpy.linalg.eigvals of 10,000 5x5 matrices (batched): {1e3 * b["eigvals_s"]:.1f}'
          ' ms')
    return b


# ------------------------------------------------------------------ the rig
def summary_figures(text):
    f = {}
    m = re.search(r'control loop: (\d+) of (\d+) states answered.*?p50 ([\d.]+) ms, p99 '
                  r'([\d.]+) ms, max ([\d.]+) ms', text)
    if m:
        f.update(answered=int(m.group(1)), decided=int(m.group(2)), p50=float(m.group(3)),
                 p99=float(m.group(4)), max=float(m.group(5)))
    m = re.search(r'timing: ([\d.]+)% of steps within 1 ms', text)
    if m:
        f['on_time'] = float(m.group(1))
    m = re.search(r'\(([\d.]+)x real time\)', text)
    if m:
        f['speed'] = float(m.group(1))
    m = re.search(r'in (\d+) steps of', text)
    if m:
        f['steps'] = int(m.group(1))
    return f


def run_rig(args, seconds):
    out = os.path.join(tempfile.mkdtemp(), 'bench.mcap')
    proc = subprocess.Popen([PY, '-m', 'shimmy_ros.nodes.rig', '--ros-args', '-p',
                             f'duration:={seconds}', '-p', f'output:={out}'] + args,
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    cpu = {}
    t_start = time.monotonic()
    samples = {}
    while proc.poll() is None:
        time.sleep(0.5)
        pids = [proc.pid] + children(proc.pid)
        for i, pid in enumerate(pids):
            try:
                samples.setdefault(i, []).append((time.monotonic(), cpu_s(pid)))
            except OSError:
                pass
    text = proc.stdout.read()
    for i, s in samples.items():   # the middle of the run: start-up and clean-up left out
        s = s[len(s) // 5: -max(1, len(s) // 5)] or s
        if len(s) >= 2:
            cpu[i] = (s[-1][1] - s[0][1]) / (s[-1][0] - s[0][0])
    return text, cpu, time.monotonic() - t_start


def bench_composed(seconds, b):
    print(f'composed rig: shimmy rig, {seconds:g} s real time (plant + controller in one '
          'process, recorder beside it)')
    text, cpu, _ = run_rig([], seconds)
    f = summary_figures(text)
    row('states answered (composed rig)',
        f'{100 * f["answered"] / f["decided"]:.2f}% ({f["answered"]}/{f["decided"]})', '>= 99.9%')
    row('steps on time (composed rig)', f'{f["on_time"]:.2f}%', '>= 99.9%')
    row('closed-loop latency (composed rig)',
        f'p50 {f["p50"]:.3f} ms, p99 {f["p99"]:.3f} ms, max {f["max"]:.3f} ms',
        '< 1 ms, <= 2x bare p99',
        f'bare one-process p99 {b["same"]["p99"]:.3f} ms: ratio {f["p99"] / b["same"]["p99"]:.2f}')
    if cpu:
        row('rig process CPU (plant + controller)', f'{100 * cpu.get(0, np.nan):.0f}% of a core',
            '< 35% (25% + 10%)', f'bare 1 kHz timer {100 * b["timer"]["cpu"]:.1f}%')
        row('recorder CPU (composed rig)', f'{100 * cpu.get(1, np.nan):.0f}% of a core', '< 20%')


DIAG = r"""
import sys, time, rclpy
from rclpy.node import Node
from diagnostic_msgs.msg import DiagnosticArray
rclpy.init(); n = Node('bench_diag'); last = {}; first = {}
def cb(m):
    for s in m.status:
        if s.name.endswith('control loop'):
            last.clear(); last.update({kv.key: kv.value for kv in s.values})
            if not first: first.update(last)
n.create_subscription(DiagnosticArray, '/diagnostics', cb, 10)
end = time.monotonic() + float(sys.argv[1])
while time.monotonic() < end: rclpy.spin_once(n, timeout_sec=0.1)
print('DIAG ' + ' '.join(f'{k}={v}' for k, v in last.items()))
print('DIAG0 ' + ' '.join(f'{k}={v}' for k, v in first.items()))
"""


def bench_separate(seconds, b):
    print(f'separate processes: shimmy plant, controller, recorder, {seconds:g} s')
    out = os.path.join(tempfile.mkdtemp(), 'sep.mcap')
    diag_path = os.path.join(tempfile.gettempdir(), 'shimmy_bench_diag.py')
    with open(diag_path, 'w') as fh:
        fh.write(DIAG)
    rec = subprocess.Popen([PY, '-m', 'shimmy_ros.nodes.recorder', '--ros-args', '-p',
                            f'output:={out}'], stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL)
    ctl = subprocess.Popen([PY, '-m', 'shimmy_ros.nodes.controller', '--ros-args', '-p',
                            'lambda:=573.9'], stderr=subprocess.DEVNULL)
    time.sleep(2.0)
    plant = subprocess.Popen([PY, '-m', 'shimmy_ros.nodes.plant'], stderr=subprocess.DEVNULL)
    time.sleep(3.0)   # discovery and start-up
    diag = subprocess.Popen([PY, diag_path, str(seconds)], stdout=subprocess.PIPE, text=True)
    procs = {'plant': plant, 'controller': ctl, 'recorder': rec}
    c0 = {k: cpu_s(p.pid) for k, p in procs.items()}
    t0 = time.monotonic()
    text = diag.communicate(timeout=seconds + 30)[0]
    el = time.monotonic() - t0
    cpu = {k: (cpu_s(p.pid) - c0[k]) / el for k, p in procs.items()}
    for p in procs.values():
        p.send_signal(signal.SIGINT)
    for p in procs.values():
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            p.kill()
    m = re.search(r'DIAG (.*)', text)
    m0 = re.search(r'DIAG0 (.*)', text)
    d = dict(kv.split('=', 1) for kv in m.group(1).split()) if m and m.group(1) else {}
    d0 = dict(kv.split('=', 1) for kv in m0.group(1).split()) if m0 and m0.group(1) else {}
    if not d or not d0:
        print('  no /diagnostics from the plant')
        return
    # the measurement window only (from the first report in it to the last): the plant's
    # start, before the controller is discovered, is left out
    delta = {k: int(d[k]) - int(d0[k]) for k in ('answered', 'missed', 'steps_on_time',
                                                 'steps_late')}
    ans, mis = delta['answered'], delta['missed']
    row('states answered (separate processes)', f'{100 * ans / max(1, ans + mis):.2f}% '
        f'({ans}/{ans + mis})', '>= 99.9%', f'whole run incl. start-up: {d["answered"]}/'
        f'{int(d["answered"]) + int(d["missed"])}')
    timed = delta['steps_on_time'] + delta['steps_late']
    row('steps on time (separate processes)',
        f'{100 * delta["steps_on_time"] / max(1, timed):.2f}%', '>= 99.9%')
    p99 = float(d['latency_p99_ms'])
    row('closed-loop latency (separate processes)',
        f'p50 {float(d["latency_p50_ms"]):.3f} ms, p99 {p99:.3f} ms, '
        f'max {float(d["latency_max_ms"]):.3f} ms', '< 1 ms, <= 2x bare p99',
        f'bare two-process p99 {b["cross"]["p99"]:.3f} ms: ratio {p99 / b["cross"]["p99"]:.2f}')
    row('plant CPU (own process)', f'{100 * cpu["plant"]:.0f}% of a core', '< 25%',
        f'bare pinger (timer + publish + answer) {100 * b["cross"]["cpu"]:.1f}%: ratio '
        f'{cpu["plant"] / b["cross"]["cpu"]:.2f}')
    echo_cpu = b['cross']['echo_cpu']
    row('controller CPU', f'{100 * cpu["controller"]:.0f}% of a core', '< 10%',
        f'bare answering node {100 * echo_cpu:.1f}% (EventsExecutor; '
        f'{100 * b["cross_ws"]["echo_cpu"]:.1f}% from a wait-set thread): ratio '
        f'{cpu["controller"] / echo_cpu:.2f}')
    row('recorder CPU (rig full rate)', f'{100 * cpu["recorder"]:.0f}% of a core', '< 20%')


def bench_lockstep(seconds, b):
    print(f'lockstep rig: real_time_factor 0, {seconds:g} s simulated, 1 ms steps')
    bare_rate = b['pingpong']['rate']
    for label, extra in (('no recorder', ['-p', 'record:=false']), ('recorded', [])):
        text, _, _ = run_rig(['-p', 'real_time_factor:=0'] + extra, seconds)
        f = summary_figures(text)
        rate = f['speed'] * 1000.0
        row(f'lockstep speed ({label})', f'{f["speed"]:.1f}x real time ({rate:.0f} steps/s), '
            f'answered {f["answered"]}/{f["decided"]}', '>= 10x, >= 1/3 of bare',
            f'bare back-to-back round trips {bare_rate:.0f}/s: ratio {rate / bare_rate:.2f}')


def bench_model(b):
    from shimmy_ros.model.parameters import ShimmyParams
    from shimmy_ros.model.simulator import simulate
    simulate(ShimmyParams(), 0.1)
    t0 = time.perf_counter()
    from shimmy_ros.model.control import Damper
    simulate(ShimmyParams(), 10.0, dt=1e-3, damper=Damper(200.0))
    el = time.perf_counter() - t0
    row('shimmy analyze response (model alone, dt = 1 ms)', f'{10.0 / el:.0f}x real time',
        '>= 100x', f'batched eigvals of 10,000 systems {1e3 * b["eigvals_s"]:.1f} ms')


if __name__ == '__main__':
    ap = argparse.ArgumentParser()
    ap.add_argument('--seconds', type=float, default=20.0, help='real-time runs [s]')
    ap.add_argument('--lockstep-seconds', type=float, default=10.0)
    ap.add_argument('--bare-seconds', type=float, default=4.0)
    a = ap.parse_args()
    base = bench_bare(a.bare_seconds)
    bench_model(base)
    bench_composed(a.seconds, base)
    bench_separate(a.seconds, base)
    bench_lockstep(a.lockstep_seconds, base)
    print('\n| figure | measured | target | baseline (same run) |\n|---|---|---|---|')
    for r in ROWS:
        print('| ' + ' | '.join(r) + ' |')
