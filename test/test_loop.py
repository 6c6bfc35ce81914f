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
The closed loop: every state answered, latency counted, lockstep, /clock, determinism.

The nodes spin under the executor the executables use (``spin.make_executor``: rclpy's
EventsExecutor here). Figures are checked with wide margins; speed lives in bench/.
"""
import contextlib
import math
import os
import signal
import subprocess
import sys
import threading
import time

from conftest import Spinner
import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from shimmy_ros.linear.linearise import shimmy_eigenvalue
from shimmy_ros.model.parameters import ShimmyParams
from shimmy_ros.nodes.controller import ControllerNode
from shimmy_ros.nodes.plant import PlantNode
from shimmy_ros.nodes.qos import RECORD_QOS_BEST_EFFORT, RECORD_QOS_RELIABLE
from shimmy_ros.nodes.spin import make_executor
from shimmy_ros.nodes.stepping import LatencyStats, StallClock, StepScheduler, window_percentiles

LAM = 573.9


# ---------------------------------------------------------------- the scheduler alone

def test_real_time_step_waits_half_a_step_past_its_slot_for_the_answer():
    s = StepScheduler(dt=1e-3)
    s.start(0.0)
    assert not s.may_step(0.0009)           # slot of step 1 is 0.001
    assert s.may_step(0.001)
    s.stepped(0.001)
    s.state_published(0.001)
    assert not s.may_step(0.0012)           # step 2 not due yet
    assert not s.may_step(0.0021)           # due, but waiting for the answer (until 0.0025)
    assert s.torque_arrived(0.0022)
    assert s.latency.count == 1 and s.latency.max == pytest.approx(0.0012)
    assert s.may_step(0.0022)
    s.stepped(0.0022)
    s.state_published(0.0022)
    assert not s.may_step(0.0034)           # no answer: wait until 0.0035
    assert s.may_step(0.0036) and s.missed == 1 and s.answered == 1
    assert s.torque_arrived(0.004) is False and s.extra == 1   # late: answers nothing
    s.stepped(0.004)
    s.state_published(0.004)
    assert not s.may_step(0.0044)           # the controller answered again: waiting again


def test_lockstep_waits_answer_timeout_then_stops_waiting_until_an_answer_comes():
    s = StepScheduler(dt=1e-3, real_time_factor=0.0, answer_timeout=0.05)
    s.start(0.0)
    assert s.may_step(0.0)                  # no slots: due at once
    s.stepped(0.0)
    s.state_published(0.0)
    assert not s.may_step(0.049)
    assert s.may_step(0.051) and s.missed == 1
    s.stepped(0.051)
    s.state_published(0.051)                # free run: no waiting, the state counts missed
    assert s.may_step(0.051) and s.missed == 2
    s.stepped(0.051)
    s.state_published(0.051)
    assert s.torque_arrived(0.052)          # the controller is back: answered, waiting again
    assert s.may_step(0.052)
    s.stepped(0.052)
    s.state_published(0.052)
    assert not s.may_step(0.053) and s.answered == 1


def test_lockstep_stopped_with_its_process_still_waits_but_not_for_a_slow_controller():
    stops = []   # (end, length) of the process's stops, as the plant's StallClock sees them
    s = StepScheduler(dt=1e-3, real_time_factor=0.0, answer_timeout=0.05,
                      stopped_since=lambda t: sum(n for end, n in stops if end > t))
    s.start(0.0)
    s.stepped(0.0)
    s.state_published(0.0)
    stops.append((0.3, 0.3))             # the whole process stopped 0.3 s (a busy machine)
    assert not s.may_step(0.3)           # the wait goes on: its deadline moved to 0.35 s
    assert s.torque_arrived(0.301) and s.answered == 1 and s.missed == 0 and s.late == 0
    s.stepped(0.301)                     # the same, seen first by the torque callback
    s.state_published(0.301)
    stops.append((0.6, 0.29))
    assert s.torque_arrived(0.6) and s.answered == 2 and s.late == 0
    s.stepped(0.6)                       # a controller that blocks the executor 0.1 s: the
    s.state_published(0.6)               # process ran meanwhile, so it is late as ever
    assert s.torque_arrived(0.7) and s.late == 1 and s.missed == 1
    s.stepped(0.7)                       # and a dead one is given up at answer_timeout
    s.state_published(0.7)
    assert not s.may_step(0.749) and s.may_step(0.751) and s.missed == 2


def test_the_stall_clock_counts_a_stop_of_the_process_not_a_sleeping_thread():
    clock = StallClock()
    t0 = time.monotonic()
    try:
        time.sleep(0.2)                  # this thread blocked: the clock's thread runs
        assert clock.since(t0) < 0.01
        # every other thread held off 0.3 s (the GIL not handed over): as a stop
        interval = sys.getswitchinterval()
        sys.setswitchinterval(5.0)
        try:
            end = time.monotonic() + 0.3
            while time.monotonic() < end:
                pass
        finally:
            sys.setswitchinterval(interval)
        time.sleep(0.05)
        assert 0.2 < clock.since(t0) < 0.4, clock.since(t0)
        assert clock.since(time.monotonic()) == 0.0
    finally:
        clock.close()

    def threads():
        return {t for t in threading.enumerate() if t.name == 'shimmy-stall-clock'}
    before = threads()   # other tests' plants, if any are still alive
    dropped = StallClock()   # never closed: its thread ends with it
    (thread,) = threads() - before
    del dropped
    thread.join(timeout=1.0)
    assert not thread.is_alive()


def test_latency_percentiles_are_exact_to_the_microsecond():
    stats = LatencyStats()
    values = [i * 1e-6 for i in range(1, 1001)]   # 1 .. 1000 us
    for v in values:
        stats.add(v)
    assert stats.percentile(50) == pytest.approx(500e-6, abs=1.01e-6)
    assert stats.percentile(99) == pytest.approx(990e-6, abs=1.01e-6)
    assert stats.max == pytest.approx(1e-3)
    w = window_percentiles(stats.take_window())
    assert w['p50'] == pytest.approx(500e-6) and w['max'] == pytest.approx(1e-3)
    assert stats.take_window() == []
    stats.add(5.0)                                 # beyond the histogram: still the max
    assert stats.percentile(100) == 5.0


# ---------------------------------------------------------------- nodes under the executor

def Loop():
    """Nodes under the executables' own executor (spin.make_executor), spun from the test."""
    return Spinner(make_executor()[0])


def _probe(loop, raw=False):
    rows = []
    node = loop.add(Node('probe_host'))
    node.create_subscription(JointState, 'joint_states', rows.append, RECORD_QOS_RELIABLE,
                             raw=raw)
    return node, rows


def _decode(rows):
    return np.array([(r.header.stamp.sec + 1e-9 * r.header.stamp.nanosec, r.position[1],
                      r.velocity[1], r.effort[1]) for r in rows])


def _start_matched(loop, plant, controller):
    assert loop.spin_until(lambda: plant.pub_fork_rate.get_subscription_count() >= 1 and
                           controller.pub_steer_torque.get_subscription_count() >= 1 and
                           plant.pub_joint_states.get_subscription_count() >= 1, 10.0)
    end = time.monotonic() + 0.3   # both sides of each match
    loop.spin_until(lambda: time.monotonic() > end, 1.0)
    plant.start()


def test_executor_is_the_events_executor_where_rclpy_has_it(ros, monkeypatch):
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:
        pytest.skip('this rclpy has no EventsExecutor')
    ex, name = make_executor()
    reference = EventsExecutor()   # (a factory: the C++ class is its product's type)
    assert type(ex) is type(reference) and name == 'EventsExecutor'
    for e in (ex, reference):
        e.shutdown()
    # SHIMMY_EXECUTOR=single forces the standard one (for comparisons), as the README says
    monkeypatch.setenv('SHIMMY_EXECUTOR', 'single')
    ex, name = make_executor()
    assert type(ex) is SingleThreadedExecutor and name == 'SingleThreadedExecutor'
    ex.shutdown()


def test_real_time_every_state_answered_and_applied_in_the_next_step(loop):
    plant = loop.add(PlantNode(autostart=False))
    controller = loop.add(ControllerNode(parameter_overrides=[Parameter('lambda', value=LAM)]))
    _, rows = _probe(loop)
    plant.stop_at(2.0)   # the counts and the probe's rows then cover the same 2000 steps
    _start_matched(loop, plant, controller)
    assert loop.spin_until(lambda: plant.finished, 10.0)
    s = plant.scheduler
    assert s.answered + s.missed >= 1990
    # a state goes unanswered only when the machine stalled the loop past its slots (this VM
    # stalls up to 64 ms a few times a minute; the plant then catches up without waiting,
    # CI once: 64 missed of 2000): never while the loop keeps its wall-clock slots
    assert s.missed <= s.late_steps, plant.diagnostics()
    answered = s.answered / (s.answered + s.missed)
    # (the share depends on the machine: 99.8% here alone, 91.6% once on a busy CI VM)
    assert answered > 0.85, plant.diagnostics()
    assert s.latency.count == s.answered and 0 < s.latency.percentile(50) < 0.005
    loop.spin_until(lambda: len(rows) >= plant.published, 2.0)
    data = _decode(rows)
    # the torque applied in step n+1 (its effort) is the damping law on state n's delta_dot
    T_next, rate = data[1:, 3], data[:-1, 2]
    matched = np.abs(T_next + LAM * rate) <= 1e-9 * (1 + np.abs(T_next))
    # every answer is applied in the next step, but the torque carries no stamp: after a miss
    # the late answer to state n counts as the answer to state n + 1 (applied, it matches
    # neither), so each miss may cost one match beside its own
    assert len(data) == 2000 and matched.sum() >= s.answered - s.missed - 2, \
        (matched.sum(), s.answered, s.missed)
    d = plant.diagnostics()
    assert d['answered'] == s.answered and d['missed'] == s.missed
    # every step is timed against its wall-clock slot, and the share is what the counts say
    # (how many are on time depends on the machine's load: bench/bench_loop.py measures it)
    timed = d['steps_on_time'] + d['steps_late']
    assert timed >= s.answered + s.missed - 1
    assert d['on_time_pct'] == pytest.approx(100.0 * d['steps_on_time'] / timed)
    assert d['steps_on_time'] > 0 and d['max_lateness_ms'] >= d['mean_lateness_ms'] >= 0


def test_lockstep_publishes_clock_and_waits_for_every_answer(loop):
    plant = loop.add(PlantNode(autostart=False, parameter_overrides=[
        Parameter('real_time_factor', value=0.0)]))
    controller = loop.add(ControllerNode(parameter_overrides=[Parameter('lambda', value=LAM)]))
    host, rows = _probe(loop)
    clocks = []
    host.create_subscription(Clock, '/clock', lambda m: clocks.append(
        m.clock.sec + 1e-9 * m.clock.nanosec), RECORD_QOS_BEST_EFFORT)
    _start_matched(loop, plant, controller)
    plant.stop_at(2.0)
    t0 = time.monotonic()
    assert loop.spin_until(lambda: plant.finished, 30.0)
    wall = time.monotonic() - t0
    loop.spin_until(lambda: plant.scheduler.answered == 2000, 1.0)   # the last answer
    assert plant.scheduler.missed == 0 and plant.scheduler.answered == 2000
    assert wall < 2.0 * 0.8   # faster than real time, with a wide margin (bench: >10x)
    loop.spin_until(lambda: len(rows) >= 2000, 2.0)
    data = _decode(rows)
    assert data[0, 0] == pytest.approx(0.001) and data[-1, 0] == pytest.approx(2.0)
    assert np.all(np.abs(data[1:, 3] + LAM * data[:-1, 2]) <= 1e-9 * (1 + np.abs(data[1:, 3])))
    # /clock carries the simulated time, in step with the stamps
    assert clocks and clocks == sorted(clocks) and 1.9 <= clocks[-1] <= 2.0
    # and the decay is the model's
    from shimmy_ros.linear.modes import measure_shimmy
    mode = measure_shimmy(data[:, 0], data[:, 1])
    assert mode.growth == pytest.approx(shimmy_eigenvalue(ShimmyParams(), LAM).real, rel=0.02)


def _lockstep_run(seconds=1.0):
    """Raw joint_states bytes of a lockstep run at k = 30000, lambda = 200 (own executor)."""
    loop = Loop()
    try:
        plant = loop.add(PlantNode(autostart=False, parameter_overrides=[
            Parameter('real_time_factor', value=0.0), Parameter('k', value=30000.0)]))
        controller = loop.add(ControllerNode(parameter_overrides=[
            Parameter('lambda', value=200.0)]))
        _, rows = _probe(loop, raw=True)
        _start_matched(loop, plant, controller)
        plant.stop_at(seconds)
        assert loop.spin_until(lambda: plant.finished, 30.0)
        loop.spin_until(lambda: len(rows) >= plant.published, 2.0)
        assert plant.scheduler.missed == 0
        return rows
    finally:
        loop.close()


def test_lockstep_runs_are_identical_bit_for_bit(ros):
    first = _lockstep_run()
    second = _lockstep_run()
    assert len(first) == len(second) == 1000
    assert first == second


def test_lockstep_without_a_controller_never_hangs(loop):
    plant = loop.add(PlantNode(parameter_overrides=[
        Parameter('real_time_factor', value=0.0), Parameter('answer_timeout', value=0.05)]))
    assert loop.spin_until(lambda: plant.sim.time >= 1.0, 10.0)
    assert plant.scheduler.missed >= 1 and plant.scheduler.answered == 0


def test_real_time_plant_without_a_controller_keeps_to_its_slots(loop):
    plant = loop.add(PlantNode())
    assert loop.spin_until(lambda: plant.sim.time >= 1.5, 10.0)
    s = plant.scheduler
    assert s.answered == 0 and s.missed >= 1400        # nothing answers: every state missed
    assert plant.diagnostics()['on_time_pct'] > 90.0   # and no step waits for it


def test_rig_lockstep_prints_the_same_report_as_real_time(tmp_path):
    def run(rtf):
        out = tmp_path / f'rtf{rtf}.mcap'
        proc = subprocess.run(
            [sys.executable, '-m', 'shimmy_ros.nodes.rig', '--ros-args', '-p', 'duration:=3',
             '-p', f'real_time_factor:={rtf}', '-p', f'output:={out}', '-p', 'lambda:=200.0',
             '-p', 'k:=30000'], capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stderr
        return proc.stdout
    lock, real = run(0.0), run(1.0)

    def row(text):
        line = next(ln for ln in text.splitlines() if ln.strip().startswith('1 '))
        return line.split('|')[1:]   # measured and model columns
    assert row(lock)[1] == row(real)[1]     # the model's eigenvalue
    g_lock, g_real = (float(row(t)[0].split()[0]) for t in (lock, real))
    assert g_lock == pytest.approx(g_real, abs=2e-3)
    assert 'states answered (100.00%), 0 missed' in lock
    assert 'lockstep, real_time_factor 0' in lock
    assert 'control loop:' in real and 'of their slot' in real
    assert not math.isnan(g_lock)


def test_a_lockstep_rig_records_itself_the_same_bytes_every_run(tmp_path):
    """
    Two lockstep rigs: identical files, stamped with simulated time, strict CDR, no gaps.

    The second one is stopped for 0.3 s again and again (SIGSTOP: a busy machine that takes
    the whole process away), through its start, its steps and its end: the same bytes.
    """
    from rosbags.highlevel import AnyReader
    from shimmy_ros.recording.bag_reader import bag_info

    def run(folder, stops=False):
        out = tmp_path / folder / 'run.mcap'
        proc = subprocess.Popen(
            [sys.executable, '-m', 'shimmy_ros.nodes.rig', '--ros-args', '-p', 'duration:=6',
             '-p', 'real_time_factor:=0.0', '-p', f'output:={out}', '-p', 'lambda:=300.0'],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        stopped = 0
        while stops and proc.poll() is None:
            time.sleep(0.15)
            with contextlib.suppress(ProcessLookupError):
                proc.send_signal(signal.SIGSTOP)
                time.sleep(0.3)
                proc.send_signal(signal.SIGCONT)
                stopped += 1
        stdout, stderr = proc.communicate(timeout=120)
        assert proc.returncode == 0, stderr
        assert 'recorded to' in stdout
        assert not stops or stopped >= 5, stopped   # its steps alone take 1 s
        return out
    first, second = run('a'), run('b', stops=True)
    assert first.read_bytes() == second.read_bytes()
    counts, stamps, diagnostics = {}, [], []
    with AnyReader([first]) as reader:
        for conn, ts, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)   # strict: raises on a size mismatch
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            if conn.topic == '/joint_states':
                stamps.append((ts, msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec))
            if conn.topic == '/diagnostics':
                diagnostics.append({kv.key: kv.value for kv in msg.status[0].values})
    assert counts['/joint_states'] == counts['/fork_rate'] == counts['/tyre_force'] == 6000
    assert counts['/steer_torque'] == 6000
    # log time = the state's own stamp = simulated time from 0, one step apart
    assert stamps[0] == (10**6, 10**6) and all(a == b for a, b in stamps)
    assert stamps[-1][0] == 6 * 10**9
    assert diagnostics[-1]['answered'] == '6000' and 'latency_p50_ms' not in diagnostics[-1]
    info = bag_info(first)   # sequence numbers 1, 2, 3, ... on every topic: nothing lost
    assert info['complete'] and not any(t.lost for t in info['topics'])


@pytest.mark.parametrize('started_at, taken', [('SCHED_OTHER', True), ('SCHED_IDLE', False)])
def test_realtime_priority_is_taken_unless_the_process_was_started_in_the_background(
        started_at, taken):
    code = ('import os, sys; from shimmy_ros.nodes.spin import set_realtime_priority\n'
            f'os.sched_setscheduler(0, os.{started_at}, os.sched_param(0))\n'
            'print(set_realtime_priority(10), os.sched_getscheduler(0) & 0xff)')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    if taken and out.stdout.split()[0] == 'False':
        pytest.skip('this user may not take SCHED_FIFO (no root, CAP_SYS_NICE or rtprio)')
    policy = os.SCHED_FIFO if taken else os.SCHED_IDLE
    assert out.stdout.split() == [str(taken), str(policy)], out.stdout
