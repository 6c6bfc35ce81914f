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
Issue 45: every run in a file is reported with its own parameters and its own loop figures.

The files here are built message by message (the recorder's layout: a parameter snapshot,
``start_parameters``, ``/diagnostics``, joint states whose sequence numbers start again at
a new plant), so each case is exact and fast; the nodes' part is in the process tests.
"""
import json
import subprocess

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from recordings import joint_state_cdr, simulate_run, T0_NS, typestore
from shimmy_ros.linear.linearise import shimmy_eigenvalue
from shimmy_ros.model.control import Damper
from shimmy_ros.model.parameters import ShimmyParams
from shimmy_ros.nodes.start_parameters import start_event
from shimmy_ros.recording.bag import BagWriter, qos_entry
from shimmy_ros.recording.report import segments
from shimmy_ros.recording.run import load_run
from support import SHIMMY

S = 1_000_000_000
#: the issue's runs: the defaults, then k 30000 on the friction-limited tyre; lambda 300
RUN_1 = {'k': 60000.0, 'tyre_model': 'relaxed', 'delta0': 0.01}
RUN_2 = {'k': 30000.0, 'tyre_model': 'magic_formula', 'delta0': 0.05}
LAMBDA = 300.0


def loop_report(stamp_ns: int, steps: int) -> bytes:
    """Return the plant's /diagnostics control-loop report after ``steps`` steps (none missed)."""
    values = {'steps': steps, 'published': steps, 'answered': steps, 'missed': 0,
              'latency_p50_ms': 0.1 if steps else float('nan'),
              'latency_p99_ms': 0.2 if steps else float('nan'),
              'latency_max_ms': 0.3 if steps else float('nan')}
    status = DiagnosticStatus(name='plant: control loop', hardware_id='shimmy_ros',
                              values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
    msg = DiagnosticArray(status=[status])
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, S)
    return serialize_message(msg)


class TwoRuns:
    """A recorder that stayed up while one plant was killed and another started (the issue)."""

    def __init__(self, path, second_says=True, seconds=3.0):
        self.w = BagWriter(path)
        qos = [qos_entry(1, 10, 1, 2)]
        for topic, kind in (('/joint_states', 'sensor_msgs/msg/JointState'),
                            ('/start_parameters', 'rcl_interfaces/msg/ParameterEvent'),
                            ('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray')):
            self.w.add_topic(topic, kind, qos)
        self.ts, self.seq = typestore(), {}
        self.w.add_parameters('/plant', RUN_1, T0_NS - S // 2)
        self.w.add_parameters('/controller', {'lambda': LAMBDA}, T0_NS - S // 2)
        self.starts = [T0_NS, T0_NS + int((seconds + 2.0) * S)]
        self.run(self.starts[0], RUN_1, seconds, says=True)
        self.run(self.starts[1], RUN_2, seconds, says=second_says)
        self.w.close()

    def send(self, topic: str, log_ns: int, data: bytes, seq: int) -> None:
        self.w.write(topic, data, log_ns, log_ns, seq)

    def run(self, start_ns: int, values: dict, seconds: float, says: bool) -> None:
        """One plant: its start message, a report before its first step, states, reports."""
        p = ShimmyParams(k=values['k'], tyre_model=values['tyre_model'])
        t, y, delta, torque = simulate_run(p, seconds=seconds, lam=LAMBDA, noise=0.002)
        if says:
            self.send('/start_parameters', start_ns - S // 5,
                      serialize_message(start_event('/plant', values, start_ns - S // 5)), 1)
        self.send('/diagnostics', start_ns - S // 10, loop_report(start_ns - S // 10, 0), 1)
        reports = 0
        for i, ti in enumerate(t):
            ns = start_ns + int(round(ti * S))
            self.send('/joint_states', ns, joint_state_cdr(self.ts, ns, y[i], delta[i],
                                                           torque[i]), i + 1)
            if int(ti) > reports:   # once a second
                reports = int(ti)
                self.send('/diagnostics', ns, loop_report(ns, int(round(ti * 1000))), reports + 1)


def model_re(values: dict) -> float:
    p = ShimmyParams(k=values['k'], tyre_model=values['tyre_model'])
    return float(shimmy_eigenvalue(p, Damper(LAMBDA).linear_gain).real)


def test_each_run_is_compared_with_its_own_plants_parameters(tmp_path):
    """Issue 45: run 2 was compared with k 60000 and the relaxed tyre, with no note."""
    TwoRuns(tmp_path / 'two.mcap')
    for number, values in ((1, RUN_1), (2, RUN_2)):
        run = load_run(tmp_path / 'two.mcap', run_number=number)
        for name, value in values.items():
            assert run.initial[('plant', name)] == value, (number, name, run.initial)
        assert run.initial[('controller', 'lambda')] == LAMBDA   # it stayed up: the same
        assert run.changes == [] and not run.parameters_note
        seg, = segments(run)
        # the model's eigenvalue of this run's parameters, and what the states did: the
        # seed's exact linearisation against a matrix-pencil fit of the recorded signal
        assert seg.predicted['re'] == pytest.approx(model_re(values), abs=1e-9)
        assert seg.measured['ok'] and seg.measured['growth'] == \
            pytest.approx(seg.predicted['re'], abs=0.05), (number, seg.measured, seg.predicted)
    assert model_re(RUN_1) < -0.3 and model_re(RUN_2) > 0.3   # they differ: it shows


def test_each_run_has_its_own_loop_report(tmp_path):
    """Issue 45: run 1 took run 2's first report ('no state answered or missed yet')."""
    TwoRuns(tmp_path / 'two.mcap')
    first, second = (load_run(tmp_path / 'two.mcap', run_number=n) for n in (1, 2))
    assert first.loop['steps'] == 3000 and first.loop['latency_p99_ms'] == 0.2, first.loop
    assert second.loop['steps'] == 3000, second.loop
    r = subprocess.run(SHIMMY + ['report', str(tmp_path / 'two.mcap'), '--run', '1'],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and 'no state answered' not in r.stdout, r.stdout + r.stderr
    assert '3000 of 3000 states answered' in r.stdout and 'nan' not in r.stdout


def test_a_later_run_whose_plant_said_nothing_has_unknown_parameters(tmp_path):
    """Issue 45: without the second plant's parameters, run 2 took run 1's silently."""
    TwoRuns(tmp_path / 'two.mcap', second_says=False)
    run = load_run(tmp_path / 'two.mcap', run_number=2)
    assert ('plant', 'k') not in run.initial and 'plant/k' in run.assumed()
    assert run.initial[('controller', 'lambda')] == LAMBDA
    assert 'its plant said nothing of its parameters' in run.parameters_note
    r = subprocess.run(SHIMMY + ['report', str(tmp_path / 'two.mcap'), '--run', '2', '--json'],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert 'plant/k' in data['assumed_parameters'] and data['parameters_unknown']
    assert not load_run(tmp_path / 'two.mcap', run_number=1).parameters_note


def test_identify_fits_the_run_asked_for_and_says_the_file_holds_two(tmp_path):
    """Issue 45: identify fitted run 1 only, said nothing of run 2, and had no --run."""
    TwoRuns(tmp_path / 'two.mcap')
    for number, values in ((1, RUN_1), (2, RUN_2)):
        r = subprocess.run(SHIMMY + ['identify', str(tmp_path / 'two.mcap'), '--run',
                                     str(number), '--params', 'k', '--json'],
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 0, r.stderr
        assert 'this recording holds 2 runs of the plant' in r.stderr and \
            f'this is run {number} of 2' in r.stderr, r.stderr
        k = json.loads(r.stdout)['segments'][0]['estimates']['k']['value']
        assert k == pytest.approx(values['k'], rel=0.01), (number, k)   # what it ran with
    r = subprocess.run(SHIMMY + ['identify', str(tmp_path / 'two.mcap'), '--run', '3'],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stderr.count('\n') == 1 and \
        'holds 2 run(s) of the plant' in r.stderr, r.stderr


class OneRun(TwoRuns):
    """One plant's run; during it, other nodes start (``during``: (s, node, values))."""

    def __init__(self, path, during=(), seconds=3.0):
        self.w = BagWriter(path)
        for topic, kind in (('/joint_states', 'sensor_msgs/msg/JointState'),
                            ('/start_parameters', 'rcl_interfaces/msg/ParameterEvent'),
                            ('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray')):
            self.w.add_topic(topic, kind, [qos_entry(1, 10, 1, 2)])
        self.ts = typestore()
        self.send('/start_parameters', T0_NS - S // 5, serialize_message(
            start_event('/controller', {'lambda': LAMBDA}, T0_NS - S // 5)), 1)
        for i, (at, node, values) in enumerate(during):
            ns = T0_NS + int(at * S)
            self.send('/start_parameters', ns, serialize_message(start_event(node, values, ns)),
                      i + 2)
        self.run(T0_NS, RUN_1, seconds, says=True)
        self.w.close()


def test_a_plant_that_starts_during_a_run_is_not_that_runs(tmp_path):
    """Another plant's start in the domain (k 30000) did not become this run's parameters."""
    OneRun(tmp_path / 'one.mcap', during=[(1.5, '/plant', RUN_2)])
    run = load_run(tmp_path / 'one.mcap')
    assert run.initial[('plant', 'k')] == 60000.0 and run.changes == []
    assert len(segments(run)) == 1


def test_a_controller_restarted_with_another_gain_during_a_run_cuts_it(tmp_path):
    """A controller that came back with lambda 500 was taken as the run's from its start."""
    OneRun(tmp_path / 'one.mcap', during=[(1.5, '/controller', {'lambda': 500.0})])
    run = load_run(tmp_path / 'one.mcap')
    assert run.initial[('controller', 'lambda')] == LAMBDA
    change, = run.changes
    assert (change.node, change.values) == ('controller', {'lambda': 500.0})
    assert change.t == pytest.approx(1.5, abs=0.01)
    first, second = segments(run)
    assert (first.parameters['lambda'], second.parameters['lambda']) == (LAMBDA, 500.0)
    assert second.changed == {'controller/lambda': [LAMBDA, 500.0]}


def test_each_run_counts_its_own_losses(tmp_path):
    """Run 2 was reported with run 1's messages lost in transit."""
    from shimmy_ros.recording.bag_reader import read_messages
    path, lossy = tmp_path / 'two.mcap', tmp_path / 'lossy.mcap'
    TwoRuns(path)
    w = BagWriter(lossy)
    for topic, kind in (('/joint_states', 'sensor_msgs/msg/JointState'),
                        ('/start_parameters', 'rcl_interfaces/msg/ParameterEvent')):
        w.add_topic(topic, kind, [qos_entry(1, 10, 1, 2)])
    for m in read_messages(path):   # the same, less 7 of run 1's states
        if m.topic == '/joint_states' and m.log_time < T0_NS + 2 * S and 100 <= m.sequence < 107:
            continue
        if m.topic in w.topics:
            w.write(m.topic, m.data, m.log_time, m.publish_time, m.sequence)
    w.close()
    first, second = (load_run(lossy, run_number=n) for n in (1, 2))
    assert first.lost == {'/joint_states': 7} and second.lost == {}, (first.lost, second.lost)


def test_answers_that_never_reached_the_plant_are_an_open_loop(tmp_path):
    """A plant restarted at once got none of the controller's answers, reported as closed."""
    from std_msgs.msg import Float64
    path, ts = tmp_path / 'deaf.mcap', typestore()
    p = ShimmyParams(k=30000.0)
    t, y, delta, applied = simulate_run(p, seconds=3.0, lam=0.0, noise=0.002)   # open loop
    w = BagWriter(path)
    for topic, kind in (('/joint_states', 'sensor_msgs/msg/JointState'),
                        ('/steer_torque', 'std_msgs/msg/Float64')):
        w.add_topic(topic, kind, [qos_entry(1, 10, 1, 2)])
    w.add_parameters('/plant', {'k': 30000.0}, T0_NS)
    w.add_parameters('/controller', {'lambda': LAMBDA}, T0_NS)
    for i, ti in enumerate(t):   # the controller answers every state; the plant applies 0
        ns = T0_NS + int(round(ti * S))
        w.write('/joint_states', joint_state_cdr(ts, ns, y[i], delta[i], applied[i]), ns, ns,
                i + 1)
        w.write('/steer_torque', serialize_message(Float64(data=-LAMBDA * 0.01)), ns + 10 ** 5,
                ns + 10 ** 5, i + 1)
    w.close()
    seg, = segments(load_run(path))
    assert seg.parameters['lambda'] == 0.0 and 'the plant applied none' in seg.note, seg.note
    open_loop = shimmy_eigenvalue(p, 0.0)
    assert seg.predicted['re'] == pytest.approx(open_loop.real, abs=1e-9)
    assert seg.measured['growth'] == pytest.approx(open_loop.real, abs=0.05)   # what it did


def test_two_writers_interleaved_on_one_channel_are_neither_a_run_nor_a_loss(tmp_path):
    """Issue 45: an old recording of two plants at once: one run, 'lost' 3567035 fork_rates."""
    from shimmy_ros.recording.bag_reader import bag_info
    from std_msgs.msg import Float64
    path, ts = tmp_path / 'mixed.mcap', typestore()
    w = BagWriter(path)
    for topic, kind in (('/joint_states', 'sensor_msgs/msg/JointState'),
                        ('/fork_rate', 'std_msgs/msg/Float64')):
        w.add_topic(topic, kind, [qos_entry(1, 10, 1, 2)])   # one publisher when registered
    runs = [simulate_run(ShimmyParams(k=k), seconds=2.0, noise=0.0) for k in (60000.0, 30000.0)]
    for i in range(len(runs[0][0])):
        for j, (first_seq, (t, y, delta, torque)) in enumerate(zip((5000, 1), runs)):
            ns = T0_NS + int(round(t[i] * S)) + j * 1000
            w.write('/joint_states', joint_state_cdr(ts, ns, y[i], delta[i], torque[i]), ns, ns,
                    first_seq + i)
            w.write('/fork_rate', serialize_message(Float64(data=0.0)), ns, ns, first_seq + i)
    w.close()
    assert {t.topic: t.lost for t in bag_info(path)['topics']} == \
        {'/joint_states': 0, '/fork_rate': 0}
    r = subprocess.run(SHIMMY + ['report', str(path)], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2 and r.stderr.count('\n') == 1 and \
        "two publishers' joint states interleave on one channel" in r.stderr, r.stderr


def test_a_snapshot_that_does_not_read_is_left_out(tmp_path):
    """Another writer's shimmy_parameters record that is not JSON crashed the readers."""
    from shimmy_ros.recording.run_params import parameter_snapshots
    from types import SimpleNamespace as Md
    records = [Md(name='shimmy_parameters', metadata={'node': '/rig2/plant', 'time_ns': '5',
                                                      'values': '{"k": 30000.0}'}),
               Md(name='shimmy_parameters', metadata={'node': '/plant', 'values': '{k: 1'}),
               Md(name='shimmy_parameters', metadata={'node': '/plant', 'values': '[1, 2]'}),
               Md(name='shimmy_parameters', metadata={'node': '/plant', 'time_ns': 'soon'})]
    assert parameter_snapshots(records) == [('plant', 5, {'k': 30000.0})]
    assert parameter_snapshots(records, full_names=True) == [('/rig2/plant', 5, {'k': 30000.0})]


def test_a_start_value_of_no_type_says_nothing():
    """A start message whose k is PARAMETER_NOT_SET made k None, and the model fail."""
    from shimmy_ros.recording.run_data import ParameterEvent
    from shimmy_ros.recording.run_params import history, RunSpan
    starts = [ParameterEvent(T0_NS - S, 'plant', {'k': None, 'v': 12.0}, {}, T0_NS - S)]
    out = history([('plant', T0_NS - 2 * S, {'k': 50000.0})], starts, [], RunSpan(T0_NS), T0_NS)
    assert out.initial == {('plant', 'k'): 50000.0, ('plant', 'v'): 12.0}


def test_a_plant_the_recorder_discovered_late_is_a_run_of_its_own(tmp_path):
    """
    A second plant first seen at number 450 (0.45 s of discovery at 1 kHz) was run 1's.

    The recorder writes each publisher to a channel of its own: a later channel of joint
    states is another plant, whatever number the recorder first saw it with. Before, only a
    number back to 100 or below made a run, so run 2 was read as run 1's, with k 60000.
    """
    from shimmy_ros.recording.bag_reader import read_messages
    path, late = tmp_path / 'two.mcap', tmp_path / 'late.mcap'
    TwoRuns(path)
    w = BagWriter(late)
    for topic, kind in (('/joint_states', 'sensor_msgs/msg/JointState'),
                        ('/start_parameters', 'rcl_interfaces/msg/ParameterEvent'),
                        ('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray')):
        w.add_topic(topic, kind, [qos_entry(1, 10, 1, 2)],
                    publisher='aa' * 16 if topic == '/joint_states' else '')
    second = w.add_publisher('/joint_states', [qos_entry(1, 10, 1, 2)], 'bb' * 16)
    w.add_parameters('/plant', RUN_1, T0_NS - S // 2)
    w.add_parameters('/controller', {'lambda': LAMBDA}, T0_NS - S // 2)
    for m in read_messages(path):
        if m.topic != '/joint_states':
            w.write(m.topic, m.data, m.log_time, m.publish_time, m.sequence)
        elif m.log_time < T0_NS + 4 * S:
            w.write('/joint_states', m.data, m.log_time, m.publish_time, m.sequence)
        elif m.sequence >= 450:   # the recorder matched the second plant late
            w.write_channel(second, m.data, m.log_time, m.publish_time, m.sequence)
    w.close()
    first, run2 = (load_run(late, run_number=n) for n in (1, 2))
    assert len(first.plant_runs) == 2, first.plant_runs
    assert first.initial[('plant', 'k')] == 60000.0 and first.t[-1] < 3.0
    assert (run2.initial[('plant', 'k')], run2.initial[('plant', 'tyre_model')]) == \
        (30000.0, 'magic_formula') and not run2.parameters_note
    seg, = segments(run2)
    assert seg.predicted['re'] == pytest.approx(model_re(RUN_2), abs=1e-9)


def test_a_rosbag2_recording_of_two_runs_is_read_one_run_at_a_time(tmp_path):
    """
    A rosbag2 file of two runs is read one run at a time.

    rosbag2 (here rosbags' writer) stores no sequence numbers: two plants one after the other
    on its one channel were one 8 s run with run 1's parameters (model -0.555, measured
    +0.756, no note). A plant's start message in a silence of the states begins a run.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    folder, ts, start = tmp_path / 'bag', typestore(), T0_NS
    with Writer(folder, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        js = w.add_connection('/joint_states', 'sensor_msgs/msg/JointState', typestore=ts)
        sp = w.add_connection('/start_parameters', 'rcl_interfaces/msg/ParameterEvent',
                              typestore=ts)
        w.write(sp, start - S, serialize_message(start_event('/controller', {'lambda': LAMBDA},
                                                             start - S)))
        for values in (RUN_1, RUN_2):
            w.write(sp, start - S // 5, serialize_message(start_event('/plant', values,
                                                                      start - S // 5)))
            p = ShimmyParams(k=values['k'], tyre_model=values['tyre_model'])
            t, y, delta, torque = simulate_run(p, seconds=3.0, lam=LAMBDA, noise=0.002)
            for i, ti in enumerate(t):
                ns = start + int(round(ti * S))
                w.write(js, ns, joint_state_cdr(ts, ns, y[i], delta[i], torque[i]))
            start += 5 * S
    for number, values in ((1, RUN_1), (2, RUN_2)):
        run = load_run(folder, run_number=number)
        assert len(run.plant_runs) == 2 and run.t[-1] < 3.0, (run.plant_runs, run.t[-1])
        assert run.initial[('plant', 'k')] == values['k']
        seg, = segments(run)
        assert seg.predicted['re'] == pytest.approx(model_re(values), abs=1e-9)
        assert seg.measured['growth'] == pytest.approx(seg.predicted['re'], abs=0.05)


def test_a_plant_starting_beside_a_running_one_is_no_new_run():
    """The silence rule: a start while the states go on (a second rig) begins no run."""
    from shimmy_ros.recording.plant_runs import plant_runs
    log = T0_NS + np.arange(3000) * 1_000_000
    log[1500:] += 2 * S   # a 2 s silence at 1.5 s
    assert plant_runs(log, np.zeros(3000), plant_starts=[T0_NS + S]).starts == (T0_NS,)
    assert plant_runs(log, np.zeros(3000), plant_starts=[T0_NS + 2 * S]).starts == \
        (T0_NS, int(log[1500]))


def test_a_latency_that_was_not_measured_is_not_printed(tmp_path):
    """
    A latency that was not measured is not printed.

    A run killed before its plant's first report printed 'p99 nan ms, max nan ms, infx
    inside what is left'; a file with no loop report said the loop was lockstep.
    """
    from shimmy_ros.recording.bag_reader import read_messages
    path, silent = tmp_path / 'short.mcap', tmp_path / 'silent.mcap'
    TwoRuns(path, seconds=0.8)   # no report but the one before the first step
    w = BagWriter(silent)
    for topic, kind in (('/joint_states', 'sensor_msgs/msg/JointState'),
                        ('/start_parameters', 'rcl_interfaces/msg/ParameterEvent')):
        w.add_topic(topic, kind, [qos_entry(1, 10, 1, 2)])
    w.add_parameters('/controller', {'lambda': LAMBDA}, T0_NS - S // 2)
    for m in read_messages(path):   # the same, less /diagnostics
        if m.topic in w.topics:
            w.write(m.topic, m.data, m.log_time, m.publish_time, m.sequence)
    w.close()
    for file, why in ((path, "no state was answered by the plant's last report"),
                      (silent, 'the plant reported no loop')):
        r = subprocess.run(SHIMMY + ['report', str(file), '--run', '1'], capture_output=True,
                           text=True, timeout=60)
        assert r.returncode == 0, r.stderr
        line, = [x for x in r.stdout.splitlines() if x.startswith('delay margin')]
        assert line.endswith(f"this run's latency is unknown: {why}"), line
        assert 'nan' not in line and 'inf' not in line and 'lockstep' not in line, line


def test_two_plants_at_once_each_channel_has_its_own_plants_loop_report(tmp_path):
    """
    Each of two plants at once has its own loop report.

    A plant started alone beside a rig: read with --channel, either plant's states took the
    same loop line (the last report on the one /diagnostics channel, either plant's).
    """
    path, ts = tmp_path / 'both.mcap', typestore()
    w = BagWriter(path)
    qos = [qos_entry(1, 10, 1, 2)]
    gids = {'a': 'aa' * 12 + '01' * 4, 'b': 'bb' * 12 + '01' * 4}   # joint_states' writers
    w.add_topic('/joint_states', 'sensor_msgs/msg/JointState', qos, publisher=gids['a'])
    w.add_topic('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', qos,
                publisher='aa' * 12 + '02' * 4)   # the same participant's, another writer
    chans = {'a': (w.topics['/joint_states'].channel_id, w.topics['/diagnostics'].channel_id),
             'b': (w.add_publisher('/joint_states', qos, gids['b']),
                   w.add_publisher('/diagnostics', qos, 'bb' * 12 + '02' * 4))}
    w.add_parameters('/controller', {'lambda': LAMBDA}, T0_NS - S)
    steps = {'a': 0, 'b': 0}
    for plant, start, k in (('a', T0_NS, 60000.0), ('b', T0_NS + S // 2, 30000.0)):
        t, y, delta, torque = simulate_run(ShimmyParams(k=k), seconds=3.0, lam=LAMBDA,
                                           noise=0.002)
        states, diags = chans[plant]
        for i, ti in enumerate(t):
            ns = start + int(round(ti * S))
            w.write_channel(states, joint_state_cdr(ts, ns, y[i], delta[i], torque[i]), ns, ns,
                            i + 1)
            if i and i % 250 == 0:   # once a second; b has made fewer steps at the end
                steps[plant] = i * (4 if plant == 'a' else 3)
                w.write_channel(diags, loop_report(ns, steps[plant]), ns, ns, i // 250)
    w.close()
    assert steps['a'] != steps['b']
    for plant, (states, _) in chans.items():
        run = load_run(path, channel=states)
        assert run.loop['steps'] == steps[plant], (plant, run.loop, steps)


def test_a_recording_of_a_looped_replay_is_one_run_a_pass(tmp_path):
    """
    Each pass of a looped replay, recorded, is a run.

    A recording of `replay --loop` (one publisher, its numbers going on, the same stamps each
    pass) was one run of 5360 states over 2 s: 'not measured: 11 samples over 0.000 s'.
    """
    path, ts = tmp_path / 'looped.mcap', typestore()
    w = BagWriter(path)
    w.add_topic('/joint_states', 'sensor_msgs/msg/JointState', [qos_entry(1, 10, 1, 2)])
    w.add_parameters('/controller', {'lambda': LAMBDA}, T0_NS - S)
    t, y, delta, torque = simulate_run(ShimmyParams(), seconds=2.0, lam=LAMBDA, noise=0.002)
    seq = 0
    for n in range(3):
        for i, ti in enumerate(t):
            ns = T0_NS + int(round(ti * S))
            seq += 1
            w.write('/joint_states', joint_state_cdr(ts, ns, y[i], delta[i], torque[i]),
                    ns + n * 3 * S, ns + n * 3 * S, seq)
    w.close()
    for number in (1, 2, 3):
        run = load_run(path, run_number=number)
        assert len(run.plant_runs) == 3 and len(run.t) == len(t), (run.plant_runs, len(run.t))
        seg, = segments(run)
        assert seg.measured['ok'] and seg.measured['growth'] == \
            pytest.approx(model_re(RUN_1), abs=0.05), seg.measured
    r = subprocess.run(SHIMMY + ['report', str(path), '--run', '2'], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0 and 'Warning' not in r.stderr, r.stderr
    assert 'the next pass of a looped replay' in r.stdout + r.stderr, r.stdout
