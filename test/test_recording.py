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

"""Recording to MCAP, read back by two independent readers; replay; killed recorder; report."""
from pathlib import Path
import signal
import subprocess
import time

from conftest import JointProbe, record_rig, report_json, spin_sim_for
from mcap.reader import make_reader
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from shimmy_ros.linear.linearise import shimmy_eigenvalue
from shimmy_ros.model.parameters import ShimmyParams
from shimmy_ros.nodes.controller import ControllerNode
from shimmy_ros.nodes.plant import PlantNode
from shimmy_ros.nodes.recorder import RecorderNode
from shimmy_ros.nodes.rig import FIRST_STEP
from shimmy_ros.recording.bag import BagWriter
from shimmy_ros.recording.bag_reader import bag_info, info_text, read_messages
from shimmy_ros.recording.report import report_dict, segments
from shimmy_ros.recording.run import load_run
from std_msgs.msg import Float64
from support import assert_the_loop_kept_up, Proc, SHIMMY
import yaml

RIG_TOPICS = ['/joint_states', '/fork_rate', '/tyre_force', '/steer_torque']


def test_rig_records_every_message_at_the_full_rate(tmp_path):
    path, stdout = record_rig(tmp_path)   # its own run: a rerun measures a new one
    counts = {t.topic: t.count for t in bag_info(path)['topics']}
    # 3 s at 1 kHz: every published state is in the file, none dropped
    for topic in RIG_TOPICS[:3]:
        assert counts[topic] == 3000, (topic, counts, where_lost(path, topic))
    # the loop answers its states, by the plant's own count, missing only where the machine
    # stalled it; the recorder's best-effort copy of the answers may lose some (10% when the
    # machine is busy)
    assert_the_loop_kept_up(stdout)
    assert counts['/steer_torque'] >= 2400, counts
    # the readouts repeat joint_states: not recorded unless asked for
    assert '/fork_angle' not in counts and '/king_pin_displacement' not in counts
    assert '/diagnostics' in counts and '/rosout' in counts
    assert f'3000 joint states in {path}' in stdout
    assert 'growth err' in stdout  # the report table is printed at the end


def where_lost(path, topic: str) -> str:
    """Say which of a topic's samples a recording lacks, by the publisher's sequence numbers."""
    seqs = sorted(m.sequence for m in read_messages(path, {topic}))
    runs = [(a + 1, b - a - 1) for a, b in zip(seqs, seqs[1:]) if b - a > 1]
    return (f'{len(seqs)} samples, sequence {seqs[:1]}..{seqs[-1:]}; missing (first, how '
            f'many): {runs[:10]}')


def test_file_read_with_mcap_crc_validation(rig_file):
    path, _ = rig_file
    with open(path, 'rb') as fh:
        reader = make_reader(fh, validate_crcs=True)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        for schema in summary.schemas.values():
            assert schema.encoding == 'ros2msg'
            assert schema.name.count('/') == 2 and '/msg/' in schema.name
        js = next(s for s in summary.schemas.values() if s.name == 'sensor_msgs/msg/JointState')
        text = js.data.decode()
        assert text.startswith('# This is a message that holds data')
        assert '\n' + '=' * 80 + '\nMSG: std_msgs/Header\n' in text
        assert '\n' + '=' * 80 + '\nMSG: builtin_interfaces/Time\n' in text
        for ch in summary.channels.values():
            assert ch.message_encoding == 'cdr'
            qos = yaml.safe_load(ch.metadata['offered_qos_profiles'])
            assert isinstance(qos, list) and qos and 'reliability' in qos[0]
            assert ch.metadata['topic_type_hash'].startswith('RIHS01_')
        fork_rate = next(c for c in summary.channels.values() if c.topic == '/fork_rate')
        assert yaml.safe_load(fork_rate.metadata['offered_qos_profiles'])[0]['reliability'] \
            == 'best_effort'
        n = 0
        stats = summary.statistics.channel_message_counts
        for schema, channel, message in reader.iter_messages():
            assert message.log_time >= message.publish_time > 0  # receive after send
            n += 1
        assert n == sum(stats.values())
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        info = yaml.safe_load(meta['rosbag2']['serialized_metadata'])
        bag = info['rosbag2_bagfile_information']
        assert bag['storage_identifier'] == 'mcap' and bag['message_count'] == n
        assert 'shimmy_parameters' in meta


def test_file_read_with_rosbags_strict_cdr(rig_file):
    from rosbags.highlevel import AnyReader
    path, _ = rig_file
    counts = {}
    with AnyReader([Path(path)]) as reader:
        for conn, ts, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)  # strict: raises on a size mismatch
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            if conn.topic == '/joint_states':
                assert list(msg.name) == ['king_pin_lateral', 'fork_steer']
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
    assert counts == {t.topic: t.count for t in bag_info(path)['topics'] if t.count}
    assert qos['/fork_rate'][0].reliability.name == 'BEST_EFFORT'


def test_writer_never_overwrites(tmp_path):
    p = tmp_path / 'a.mcap'
    p.write_bytes(b'old run')
    with pytest.raises(FileExistsError):
        BagWriter(p)
    assert p.read_bytes() == b'old run'


def test_recorder_output_that_exists_goes_to_a_new_name(ros, tmp_path):
    p = tmp_path / 'run.mcap'
    p.write_bytes(b'old run')
    rec = RecorderNode(parameter_overrides=[Parameter('output', value=str(p))])
    try:
        assert rec.path == tmp_path / 'run_1.mcap'
    finally:
        rec.destroy_node()
    assert p.read_bytes() == b'old run' and (tmp_path / 'run_1.mcap').exists()


def test_an_output_that_is_a_folder_or_a_device_is_refused_not_renamed_beside_it(ros, tmp_path):
    """
    output:=runs (a folder) recorded to runs_1 beside it, output:=/dev/null to /dev/null_1.

    The refusals the guide lists (docs/run.md): each before anything starts, saying why.
    """
    from shimmy_ros.nodes.rig import recording_path

    def refusal(out):
        with pytest.raises(SystemExit) as e:
            recording_path({'record': True, 'output': str(out)})
        return str(e.value)
    assert refusal(tmp_path).endswith('a folder: give the file to write in it '
                                      '(output:=FOLDER/run.mcap)')
    assert not (tmp_path.parent / f'{tmp_path.name}_1').exists()
    assert 'not a regular file' in refusal('/dev/null') and not Path('/dev/null_1').exists()
    (tmp_path / 'f').write_text('a file')
    # was 'the file exists (a recording is never overwritten)': the folder is the file
    assert refusal(tmp_path / 'f' / 'x.mcap').endswith(f'{tmp_path / "f"} is a file, not a folder')
    assert 'Not a directory' in refusal(tmp_path / 'f' / 'sub' / 'x.mcap')
    assert refusal('/proc/x.mcap').startswith('shimmy rig: cannot record to /proc/x.mcap: ')
    (tmp_path / 'run.mcap').write_bytes(b'old run')    # a file: never overwritten
    assert recording_path({'record': True, 'output': str(tmp_path / 'run.mcap')}) == \
        tmp_path / 'run_1.mcap'
    with pytest.raises(SystemExit, match='cannot write .*: a folder'):
        RecorderNode(parameter_overrides=[Parameter('output', value=str(tmp_path))])


# ------------------------------------------------------------------------------ replay

def _replay_into_subscriber(spinner, path, rate, topic='/tyre_force'):
    """`shimmy replay` in a process of its own, into a fresh subscriber in this one."""
    from conftest import JointProbe
    sink = spinner.add(JointProbe('sink', topic='unused'))
    got = []
    sink.create_subscription(Float64, topic,
                             lambda m, info: got.append((m.data, info['received_timestamp'])),
                             10000)
    proc = subprocess.Popen(SHIMMY + ['replay', str(path), '--rate', str(rate), '--topics', topic,
                                      '--wait-for-subscribers', '--delay', '0.5'],
                            stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    assert spinner.spin_until(lambda: proc.poll() is not None, 90.0), 'replay did not end'
    spinner.spin_for(0.3)
    out = proc.stdout.read()
    assert proc.returncode == 0 and 'Traceback' not in out, out
    line = next(ln for ln in out.splitlines() if ln.startswith('replayed '))
    median = float(line.split('median ')[1].split(' ms')[0])
    assert median < 1.0, line  # the replay itself keeps to the schedule
    return got


@pytest.mark.parametrize('rate', [1.0, 4.0])
def test_replay_same_messages_same_order_timing_scaled(single_threaded, rig_file, rate):
    spinner = single_threaded   # the sink reads each message's receive time (message info)
    path, _ = rig_file
    recorded = [(float(np.frombuffer(m.data[4:12], '<f8')[0]), m.log_time)
                for m in read_messages(path, topics={'/tyre_force'})]
    got = _replay_into_subscriber(spinner, path, rate)
    assert [g[0] for g in got] == [r[0] for r in recorded]  # same messages, same order
    rec_t = (np.array([r[1] for r in recorded]) - recorded[0][1]) * 1e-9 / rate
    got_t = (np.array([g[1] for g in got]) - got[0][1]) * 1e-9
    offset = got_t - rec_t
    err = np.abs(offset - np.median(offset))  # (the first message is as late as any other)
    # on arrival: this VM stalls every thread for up to ~60 ms a few times a minute (a plain
    # 1 ms sleep loop shows it), and DDS delivery adds its own; judge the bulk
    assert np.median(err) < 0.001 and np.percentile(err, 75) < 0.005, \
        (np.median(err), np.percentile(err, 75), err.max())
    assert got_t[-1] == pytest.approx(rec_t[-1], rel=0.02, abs=0.08)


def test_replay_cli_options_map_to_parameters():
    from shimmy_ros.cli.replay import cli_to_ros_args
    args = cli_to_ros_args(['r.mcap', '--rate', '4', '--loop', '--start-offset', '1.5',
                            '--topics', '/fork_*'])
    assert args == ['--ros-args', '-p', 'file:=r.mcap', '-p', 'rate:=4.0', '-p', 'loop:=true',
                    '-p', 'start_offset:=1.5', '-p', 'topics:=["/fork_*"]']
    # only the options given: the replay node's own defaults (the table's) hold for the rest
    assert cli_to_ros_args(['r.mcap']) == ['--ros-args', '-p', 'file:=r.mcap']
    assert cli_to_ros_args(['r.mcap', '--wait-for-subscribers', '--delay', '0.5'])[3:] == \
        ['-p', 'delay:=0.5', '-p', 'wait_for_subscribers:=true']


# ------------------------------------------------------------------------------ killed recorder

def test_recorder_killed_with_sigkill_still_replays_and_reports(single_threaded, tmp_path):
    spinner = single_threaded   # the sink reads each message's receive time (message info)
    out = tmp_path / 'killed.mcap'
    proc = subprocess.Popen(SHIMMY + ['recorder', '--ros-args', '-p', f'output:={out}',
                                      '-p', 'flush_period:=0.5'],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        plant = spinner.add(PlantNode())
        spinner.spin_until(lambda: plant.pub_joint_states.get_subscription_count() >= 1,
                           20.0)
        t_start = plant.sim.time
        spinner.spin_for(3.0)
        t_kill = plant.sim.time
        proc.send_signal(signal.SIGKILL)
        # the replay's sink hears only the replay, and this process's executor serves the
        # sink alone (a single-threaded executor takes one message per wait)
        spinner.executor.remove_node(plant)
        spinner.nodes.remove(plant)
        plant.destroy_node()
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    info = bag_info(out)
    assert not info['complete']  # no summary, no footer
    counts = {t.topic: t.count for t in info['topics']}
    # everything up to the last flush (at most flush_period + one flush timer tick lost)
    assert counts['/joint_states'] >= (t_kill - t_start - 0.7) * 1000
    run = load_run(out)
    segs = segments(run)
    assert len(segs) == 1 and segs[0].measured['growth'] == pytest.approx(0.3462, abs=0.01)
    got = _replay_into_subscriber(spinner, out, 2.0)
    rec = [float(np.frombuffer(m.data[4:12], '<f8')[0])
           for m in read_messages(out, topics={'/tyre_force'})]
    assert [g[0] for g in got] == rec[len(rec) - len(got):], (len(got), len(rec))
    assert len(got) == counts['/tyre_force']


def test_replay_waits_for_a_subscriber_before_the_first_message(spinner, rig_file):
    """--wait-for-subscribers: started before anyone listens, it loses nothing."""
    path, _ = rig_file
    recorded = [float(np.frombuffer(m.data[4:12], '<f8')[0])
                for m in read_messages(path, topics={'/tyre_force'})]
    proc = Proc(SHIMMY + ['replay', str(path), '--rate', '4', '--topics', '/tyre_force',
                          '--wait-for-subscribers', '--delay', '0.5'])
    try:
        proc.wait_for(r'waiting for a subscriber on /tyre_force')
        time.sleep(1.0)
        assert proc.alive() and not any('replayed' in ln for ln in proc.lines), proc.output
        sink = spinner.add(JointProbe('late_sink', topic='unused'))
        got = []
        sink.create_subscription(Float64, '/tyre_force', lambda m: got.append(m.data), 10000)
        assert spinner.spin_until(lambda: not proc.alive(), 90.0), proc.output
        spinner.spin_for(0.3)
    finally:
        proc.stop()
    assert proc.returncode == 0, proc.output
    assert got == recorded


def test_replay_does_not_wait_on_a_topic_the_file_has_no_message_on(spinner, tmp_path):
    """A channel with no message (a topic nobody published) is not waited on for ever."""
    from recordings import RawFile
    path = tmp_path / 'one_topic.mcap'
    f = RawFile(path)
    busy = f.channel('/tyre_force', f.schema('std_msgs/msg/Float64'))
    f.channel('/silent', f.schema('std_msgs/msg/Float64'))
    values = [0.5 * i for i in range(20)]
    for i, v in enumerate(values):
        f.message(busy, 1_700_000_000_000_000_000 + i * 10_000_000,
                  b'\x00\x01\x00\x00' + np.float64(v).tobytes(), i + 1)
    f.close()
    sink = spinner.add(JointProbe('silent_sink', topic='unused'))
    got = []
    sink.create_subscription(Float64, '/tyre_force', lambda m: got.append(m.data), 1000)
    proc = Proc(SHIMMY + ['replay', str(path), '--wait-for-subscribers', '--delay', '0.5'])
    try:
        assert spinner.spin_until(lambda: not proc.alive(), 60.0), proc.output
        spinner.spin_for(0.3)
    finally:
        proc.stop()
    assert proc.returncode == 0, proc.output
    assert got == values and 'waiting for a subscriber on /silent' not in proc.output


# ------------------------------------------------------------------------------ report

def test_report_splits_at_a_live_lambda_change(spinner, tmp_path):
    out = tmp_path / 'tuned.mcap'
    rec = spinner.add(RecorderNode(parameter_overrides=[Parameter('output', value=str(out))]))
    spinner.spin_for(0.3)
    plant = spinner.add(PlantNode())
    spinner.add(ControllerNode())
    probe = spinner.add(JointProbe())
    spin_sim_for(spinner, probe, 3.0)
    client = AsyncParameterClient(rec, '/controller')
    res = spinner.wait_future(client.set_parameters([Parameter('lambda', value=573.9)]))
    assert res.results[0].successful
    spin_sim_for(spinner, probe, 3.0)
    plant.timer.cancel()
    spinner.spin_for(0.2)
    rec.close()
    data = report_json(out)
    segs = data['segments']
    assert len(segs) == 2
    assert [s['parameters']['lambda'] for s in segs] == [0.0, 573.9]
    assert segs[0]['parameters'] == {'k': 60000.0, 'v': 10.0, 'sigma': 0.2, 'lambda': 0.0,
                                     'torque_limit': 2000.0, 'tyre_model': 'relaxed',
                                     'loop_delay': 0.0}
    assert [s['behaviour'] for s in segs] == ['mode', 'mode']
    assert segs[0]['orbit'] is None and segs[0]['transition'] is None
    p = ShimmyParams()
    for s, lam in zip(segs, (0.0, 573.9)):
        pred = shimmy_eigenvalue(p, lam)
        assert s['predicted']['re'] == pytest.approx(pred.real, abs=1e-6)
        assert s['predicted']['im'] == pytest.approx(pred.imag, abs=1e-6)
        assert s['measured']['growth'] == pytest.approx(pred.real, rel=0.05)
        assert s['measured']['omega'] == pytest.approx(pred.imag, rel=0.01)
    assert segs[0]['measured']['growth'] > 0 > segs[1]['measured']['growth']
    assert segs[0]['t_end'] == segs[1]['t_start'] and segs[0]['t_start'] < 0.5
    png = tmp_path / 'run.png'
    r = subprocess.run(SHIMMY + ['report', str(out), '--plot', str(png)], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0 and 'growth err' in r.stdout
    assert png.stat().st_size > 20000
    r = subprocess.run(SHIMMY + ['info', str(out)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0
    count = next(t.count for t in bag_info(out)['topics'] if t.topic == '/joint_states')
    assert count > 5000 and f'Topic: /joint_states | Type: sensor_msgs/msg/JointState | Count: ' \
        f'{count} |' in r.stdout, r.stdout
    assert report_dict(out, load_run(out), segments(load_run(out)))['complete']


def test_report_on_a_missing_file_is_a_clear_error(tmp_path):
    r = subprocess.run(SHIMMY + ['report', str(tmp_path / 'none.mcap')], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2 and 'Traceback' not in r.stderr and 'none.mcap' in r.stderr


def test_rig_stopped_with_ctrl_c_still_finishes_its_recording(tmp_path):
    out = tmp_path / 'ctrlc.mcap'
    proc = Proc(SHIMMY + ['rig', '--ros-args', '-p', 'duration:=0', '-p', f'output:={out}'],
                group=True)
    proc.wait_for(FIRST_STEP, timeout=60)
    time.sleep(1.0)   # a second of the loop: ~6000 messages
    proc.signal(signal.SIGINT)  # what Ctrl-C in a terminal does: the whole group
    text = proc.wait(timeout=60)
    assert proc.returncode == 0 and 'Traceback' not in text, text
    info = bag_info(out)
    assert info['complete'] and info['messages'] > 1000
    assert f'joint states in {out}' in text


def test_replay_of_a_missing_file_is_a_clear_error(tmp_path):
    r = subprocess.run(SHIMMY + ['replay', str(tmp_path / 'none.mcap')], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2 and 'no such file' in r.stderr and 'Traceback' not in r.stderr


def _synthetic(path, n=100, period_ns=5_000_000):
    """Write a small recording with the project's writer: /fork_angle = 0, 1, 2, ..."""
    import struct
    w = BagWriter(path)
    from shimmy_ros.recording.bag import qos_entry
    w.add_topic('/fork_angle', 'std_msgs/msg/Float64', [qos_entry(1, 10, 1, 2)])
    t0 = 1_000_000_000_000
    for i in range(n):
        w.write('/fork_angle', b'\x00\x01\x00\x00' + struct.pack('<d', float(i)),
                t0 + i * period_ns, t0 + i * period_ns)
    w.close()


def test_replay_start_offset_and_loop(spinner, tmp_path):
    from conftest import JointProbe
    from shimmy_ros.nodes.replay import ReplayNode
    path = tmp_path / 'small.mcap'
    _synthetic(path)  # 100 messages over 0.5 s
    sink = spinner.add(JointProbe('sink', topic='unused'))
    got = []
    sink.create_subscription(Float64, '/fork_angle', lambda m: got.append(m.data), 1000)
    replay = spinner.add(ReplayNode(parameter_overrides=[
        Parameter('file', value=str(path)), Parameter('start_offset', value=0.25),
        Parameter('loop', value=True), Parameter('delay', value=1.0)]))
    assert spinner.spin_until(lambda: replay.loops >= 2, 20.0)
    replay.stop()
    spinner.spin_for(0.2)
    assert got[:50] == [float(i) for i in range(50, 100)]  # skipped the first 0.25 s
    assert got[50:100] == [float(i) for i in range(50, 100)]  # and went round again


def test_recorder_subscribes_to_an_unknown_topic_once_discovery_shows_it(spinner, tmp_path):
    from rclpy.node import Node
    from std_msgs.msg import String
    out = tmp_path / 'chatter.mcap'
    rec = spinner.add(RecorderNode(parameter_overrides=[
        Parameter('output', value=str(out)), Parameter('topics', value=['/chatter'])]))
    talker = spinner.add(Node('talker'))
    pub = talker.create_publisher(String, '/chatter', 10)
    for i in range(30):
        pub.publish(String(data=f'hello {i}'))
        spinner.spin_for(0.1)
    rec.close()
    topics = {t.topic: t for t in bag_info(out)['topics']}
    assert topics['/chatter'].type == 'std_msgs/msg/String'
    assert 10 <= topics['/chatter'].count <= 30  # from the first discovery poll on


def test_messages_lost_in_transit_are_counted_from_sequence_gaps(tmp_path):
    """
    A gap in a publisher's sequence numbers is a loss, named by info, report and JSON.

    A topic with two publishers (interleaved numbers) is not judged.
    """
    import struct

    from shimmy_ros.recording.bag import qos_entry
    path = tmp_path / 'gappy.mcap'
    w = BagWriter(path)
    w.add_topic('/tyre_force', 'std_msgs/msg/Float64', [qos_entry(1, 10, 1, 2)])
    w.add_topic('/rosout_like', 'std_msgs/msg/Float64', [qos_entry(1, 10, 1, 2)] * 2)
    w.add_topic('/joint_states', 'sensor_msgs/msg/JointState', [qos_entry(1, 10, 1, 2)])
    from shimmy_ros.wire.cdr import JointStateWire
    joints = JointStateWire(['king_pin_lateral', 'fork_steer'])
    t0 = 1_000_000_000_000
    sent = [s for s in range(1, 201) if not 50 <= s < 57 and s != 120]   # 8 lost
    for i, seq in enumerate(sent):
        data = b'\x00\x01\x00\x00' + struct.pack('<d', float(seq))
        w.write('/tyre_force', data, t0 + i * 1_000_000, t0 + i * 1_000_000, seq)
        w.write('/rosout_like', data, t0 + i * 1_000_000, t0 + i * 1_000_000, seq * 3)
        js = joints.pack(1000, i * 1_000_000, [0.0, 0.01 * np.cos(17 * i * 1e-3)], [0, 0], [0, 0])
        w.write('/joint_states', js, t0 + i * 1_000_000, t0 + i * 1_000_000, i + 1)
    w.close()
    topics = {t.topic: t for t in bag_info(path)['topics']}
    assert topics['/tyre_force'].lost == 8 and topics['/rosout_like'].lost == 0
    assert 'Lost: 8' in info_text(path)
    assert load_run(path).lost == {'/tyre_force': 8}
    r = subprocess.run(SHIMMY + ['report', str(path)], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0 and 'lost between publisher and recording' in r.stdout and \
        '/tyre_force 8' in r.stdout, r.stdout + r.stderr
    assert report_json(path)['lost_messages'] == {'/tyre_force': 8}


def test_a_file_with_two_runs_of_the_plant_is_read_one_run_at_a_time(tmp_path):
    """Issue 36: a second rig recorded into a file was read as one run with the first's."""
    from recordings import joint_state_cdr, RawFile, simulate_run, T0_NS, typestore
    t, y, delta, torque = simulate_run(ShimmyParams(), seconds=3.0)
    ts, path = typestore(), tmp_path / 'two.mcap'
    f = RawFile(path)
    ch = f.channel('/joint_states', f.schema('sensor_msgs/msg/JointState'))
    for start_s, count in ((0.0, len(t)), (10.0, len(t) // 2)):   # a new writer counts from 1
        for i in range(count):
            ns = T0_NS + int(round((start_s + t[i]) * 1e9))
            f.message(ch, ns, joint_state_cdr(ts, ns, y[i], delta[i], torque[i]), i + 1)
    f.close()
    first, second = (load_run(path, run_number=n) for n in (1, 2))
    assert len(first.plant_runs) == 2
    assert len(first.t) == len(t) and len(second.t) == len(t) // 2
    assert second.t[0] == 0.0 and second.t[-1] == pytest.approx(t[len(t) // 2 - 1] - t[0])
    r = subprocess.run(SHIMMY + ['report', str(path)], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0 and 'this recording holds 2 runs of the plant' in r.stdout
    assert 'controller gone' not in r.stdout and len(segments(first)) == 1
    r = subprocess.run(SHIMMY + ['report', str(path), '--run', '3'], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2 and 'holds 2 run(s) of the plant' in r.stderr


def test_the_report_names_every_parameter_changed_at_a_cut():
    """Issue 36: a live switch to magic_formula cut the run into two identical-looking rows."""
    from recordings import simulate_run, T0_NS
    from shimmy_ros.recording.report import table_text
    from shimmy_ros.recording.run_data import run_from_states
    t, y, delta, _ = simulate_run(ShimmyParams(), seconds=3.0)
    rows = [(T0_NS + int(round(ti * 1e9)), yi, di) for ti, yi, di in zip(t, y, delta)]
    events = [(T0_NS + int(1.5e9), 'plant', {'tyre_model': 'magic_formula', 'k': 61000.0})]
    segs = segments(run_from_states({('plant', 'tyre_model'): 'relaxed'}, rows, events))
    assert len(segs) == 2 and segs[0].changed == {}
    assert segs[1].changed == {'plant/k': [60000.0, 61000.0],
                               'plant/tyre_model': ['relaxed', 'magic_formula']}
    assert 'segment 2 starts where plant/k 60000 -> 61000, plant/tyre_model relaxed -> ' \
        'magic_formula' in table_text(segs)


def test_a_recording_of_a_replay_has_the_runs_parameters(tmp_path):
    """Issue 45: the new file had no parameters: 24 of 32 columns used lambda 0, not 573.9."""
    from recordings import joint_state_cdr, simulate_run, T0_NS, typestore
    from shimmy_ros.recording.bag import qos_entry
    t, y, delta, torque = simulate_run(ShimmyParams(), seconds=2.0, lam=573.9, delta0=0.05)
    old, new, ts = tmp_path / 'old.mcap', tmp_path / 'new.mcap', typestore()
    w = BagWriter(old)
    w.add_topic('/joint_states', 'sensor_msgs/msg/JointState', [qos_entry(1, 10, 1, 2)])
    w.add_parameters('/plant', {'k': 60000.0, 'v': 10.0}, T0_NS - 10 ** 9)
    w.add_parameters('/controller', {'lambda': 573.9}, T0_NS - 10 ** 9)
    for i, ti in enumerate(t):
        ns = T0_NS + int(round(ti * 1e9))
        w.write('/joint_states', joint_state_cdr(ts, ns, y[i], delta[i], torque[i]), ns, ns,
                i + 1)
    w.close()
    rec = Proc(SHIMMY + ['recorder', '--ros-args', '-p', f'output:={new}'])
    try:
        replay = Proc(SHIMMY + ['replay', str(old), '--wait-for-subscribers', '--delay', '0.5'])
        out = replay.wait(timeout=60)
        assert replay.returncode == 0, out
        time.sleep(0.3)
    finally:
        rec.stop()
    data = report_json(new)
    seg, = data['segments']
    assert seg['parameters']['lambda'] == 573.9 and 'controller/lambda' not in \
        data['assumed_parameters'], data
    model = shimmy_eigenvalue(ShimmyParams(), 573.9)
    assert seg['predicted']['re'] == pytest.approx(model.real, abs=1e-9)
    assert seg['measured']['growth'] == pytest.approx(model.real, abs=0.05), seg
    assert 'the parameter snapshots of 2 nodes sent first on /start_parameters' in out, out


def test_a_replay_keeps_each_recorded_publisher_a_writer_of_its_own(tmp_path):
    """A replayed file of two runs (a channel each) was one writer: re-recorded as one run."""
    from test_runs import RUN_2, TwoRuns
    from shimmy_ros.recording.bag import qos_entry

    class TwoChannels(TwoRuns):   # as this recorder writes it: each plant's own channel
        def send(self, topic, log_ns, data, seq):
            if topic == '/joint_states' and log_ns >= self.starts[1] - 10 ** 9:
                if not hasattr(self, 'second'):
                    self.second = self.w.add_publisher(topic, [qos_entry(1, 10, 1, 2)], 'b' * 32)
                self.w.write_channel(self.second, data, log_ns, log_ns, seq)
                return
            super().send(topic, log_ns, data, seq)

    old, new = tmp_path / 'two.mcap', tmp_path / 'again.mcap'
    TwoChannels(old)
    assert len(load_run(old).plant_runs) == 2
    rec = Proc(SHIMMY + ['recorder', '--ros-args', '-p', f'output:={new}'])
    try:
        replay = Proc(SHIMMY + ['replay', str(old), '--rate', '4', '--wait-for-subscribers',
                                '--delay', '0.5', '--topics', '/joint_states',
                                '/start_parameters'])
        assert 'replayed' in replay.wait(timeout=60) and replay.returncode == 0, replay.output
        time.sleep(0.3)
    finally:
        rec.stop()
    second = load_run(new, run_number=2)
    assert len(second.plant_runs) == 2
    assert second.initial[('plant', 'k')] == RUN_2['k'], second.initial


def test_a_recording_of_a_replay_from_an_offset_has_the_parameters_in_force_there(tmp_path):
    """
    A replay from an offset carries the parameters set before it.

    Replayed from 1.5 s of a run whose lambda was set from 0 to 573.9 at 1 s, the new file
    was reported with lambda 0: the set before the offset was skipped with the states.
    """
    from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterEvent, ParameterValue
    from recordings import joint_state_cdr, simulate_run, T0_NS, typestore
    from rclpy.serialization import serialize_message
    from shimmy_ros.recording.bag import qos_entry
    t, y, delta, torque = simulate_run(ShimmyParams(), seconds=3.0, lam=573.9, delta0=0.05)
    old, new, ts = tmp_path / 'old.mcap', tmp_path / 'new.mcap', typestore()
    w = BagWriter(old)
    w.add_topic('/joint_states', 'sensor_msgs/msg/JointState', [qos_entry(1, 10, 1, 2)])
    w.add_topic('/parameter_events', 'rcl_interfaces/msg/ParameterEvent',
                [qos_entry(1, 1000, 1, 2)])
    w.add_parameters('/plant', {'k': 60000.0, 'v': 10.0}, T0_NS - 10 ** 9)
    w.add_parameters('/controller', {'lambda': 0.0}, T0_NS - 10 ** 9)
    event = ParameterEvent(node='/controller', changed_parameters=[ParameterMsg(
        name='lambda', value=ParameterValue(type=3, double_value=573.9))])
    event.stamp.sec, event.stamp.nanosec = divmod(T0_NS + 10 ** 9, 10 ** 9)
    w.write('/parameter_events', serialize_message(event), T0_NS + 10 ** 9, T0_NS + 10 ** 9, 1)
    for i, ti in enumerate(t):
        ns = T0_NS + int(round(ti * 1e9))
        w.write('/joint_states', joint_state_cdr(ts, ns, y[i], delta[i], torque[i]), ns, ns,
                i + 1)
    w.close()
    first = segments(load_run(old))
    assert [s.parameters['lambda'] for s in first] == [0.0, 573.9]   # as recorded
    rec = Proc(SHIMMY + ['recorder', '--ros-args', '-p', f'output:={new}'])
    try:
        replay = Proc(SHIMMY + ['replay', str(old), '--start-offset', '1.5',
                                '--wait-for-subscribers', '--delay', '0.5'])
        out = replay.wait(timeout=60)
        assert replay.returncode == 0, out
        time.sleep(0.3)
    finally:
        rec.stop()
    seg, = segments(load_run(new))
    assert seg.parameters['lambda'] == 573.9, seg.parameters
    assert seg.predicted['re'] == pytest.approx(shimmy_eigenvalue(ShimmyParams(), 573.9).real,
                                                abs=1e-9)
