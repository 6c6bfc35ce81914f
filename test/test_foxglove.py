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
`shimmy foxglove` and `shimmy replay --foxglove` against a Foxglove client that is not ours.

The client is @foxglove/ws-protocol (npm) in a Node script (foxglove_client.js), with
@foxglove/rosmsg to parse the advertised schemas and @foxglove/rosmsg2-serialization to
decode the CDR. The npm packages are installed into a temporary folder once per session;
without node, npm or the registry the tests skip and say why. The rig and the bridge run as
the user runs them: separate processes.
"""
import json
from pathlib import Path
import re
import subprocess
import time

from conftest import JointProbe
from foxglove_clients import Client, install_npm_client, run_client, SlowClient
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from shimmy_ros.linear.linearise import shimmy_eigenvalue
from shimmy_ros.linear.modes import measure_shimmy
from shimmy_ros.model.parameters import ShimmyParams
from shimmy_ros.recording.bag_reader import read_messages
from support import assert_the_loop_kept_up, SHIMMY, shimmy

HERE = Path(__file__).resolve().parent
LAM = 573.9
P = ShimmyParams()


@pytest.fixture(scope='session')
def node_modules(tmp_path_factory):
    """Install the npm client packages into a temporary folder (skip if that cannot be done)."""
    modules, why_not = install_npm_client(tmp_path_factory.mktemp('npm'))
    if modules is None:
        pytest.skip(why_not)
    return modules


@pytest.fixture
def rig_and_bridge():
    """`shimmy rig` (no recording, until stopped) and `shimmy foxglove` on a free port."""
    rig = shimmy('rig', '--ros-args', '-p', 'duration:=0.0', '-p', 'record:=false')
    bridge = shimmy('foxglove', '--ros-args', '-p', 'port:=0')
    port = int(bridge.wait_for(r'Foxglove WebSocket on ws://127\.0\.0\.1:(\d+)').group(1))
    bridge.wait_for(r'offering service /plant/reset')
    yield rig, bridge, f'ws://127.0.0.1:{port}'
    bridge.stop()
    rig.stop()


def _steps_without_gaps(messages):
    stamps = np.array([int(e['t']) for e in messages])
    return stamps, np.diff(stamps)


def test_channels_schemas_and_full_rate_messages_as_the_plant_published(
        node_modules, rig_and_bridge, spinner):
    rig, bridge, url = rig_and_bridge
    probe = spinner.add(JointProbe())
    spinner.spin_until(lambda: len(probe.rows) > 100, 20.0)
    client = Client(node_modules, url, [
        {'op': 'subscribe', 'topics': ['/joint_states', '/fork_angle']},
        {'op': 'sleep', 's': 5.0}])
    while client.proc.poll() is None:
        spinner.spin_for(0.05)
    client.wait()
    spinner.spin_for(0.3)
    advertised = {c['topic']: c for e in client.of('advertise') for c in e['channels']}
    for topic, type_name in (('/joint_states', 'sensor_msgs/msg/JointState'),
                             ('/fork_angle', 'std_msgs/msg/Float64'),
                             ('/steer_torque', 'std_msgs/msg/Float64'),
                             ('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray'),
                             ('/parameter_events', 'rcl_interfaces/msg/ParameterEvent')):
        ch = advertised[topic]
        assert (ch['encoding'], ch['schemaEncoding'], ch['schemaName']) == \
            ('cdr', 'ros2msg', type_name)
        assert ch['schemaParses'] is True, ch
    assert not client.of('error')
    joints = client.messages('/joint_states')
    stamps, steps = _steps_without_gaps(joints)
    # 5 s at the full rate, no gaps: every step of the plant, 1 ms apart
    assert len(joints) > 4500 and np.all(steps == 1_000_000), np.unique(steps)
    # the log time is the message's own stamp (simulated time), and the decoded values are
    # the ones an rclpy subscriber got from the plant
    base = int(joints[0]['t'])   # (the probe's stamps are float seconds: steps from here)
    by_step = {round((r[0] - base * 1e-9) * 1e3): r for r in probe.rows}
    for e in joints:
        s = e['msg']['header']['stamp']
        assert int(e['t']) == s['sec'] * 1_000_000_000 + s['nanosec']
        row = by_step[(int(e['t']) - base) // 1_000_000]
        assert e['msg']['name'] == ['king_pin_lateral', 'fork_steer']
        assert e['msg']['position'] == [row[1], row[2]]
        assert e['msg']['velocity'][1] == row[3] and e['msg']['effort'][1] == row[4]
    # fork_angle (no header) is logged at the simulated time of its step: delta of that state
    delta_at = {int(e['t']): e['msg']['position'][1] for e in joints}
    angles = client.messages('/fork_angle')
    assert len(angles) > 4500
    same = [delta_at[int(e['t'])] == e['msg']['data'] for e in angles if int(e['t']) in delta_at]
    # (it is stamped when it arrives: on a busy machine one in thirty lands a step late)
    assert len(same) > 4400 and np.mean(same) > 0.95
    # the server's time follows the rig's simulated time
    times = [int(e['t']) for e in client.of('time')]
    assert len(times) > 50 and times == sorted(times)
    assert stamps[0] - 50_000_000 <= times[-1] <= stamps[-1] + 50_000_000


def test_lambda_set_from_foxglove_damps_sigma_refused_reset_called(
        node_modules, rig_and_bridge, spinner):
    rig, bridge, url = rig_and_bridge
    watched = ['/controller.lambda', '/plant.sigma', '/plant.k']
    client = Client(node_modules, url, [
        {'op': 'subscribe', 'topics': ['/fork_angle', '/steer_torque']},
        {'op': 'getParameters', 'names': [], 'id': 'all'},
        {'op': 'subscribeParameterUpdates', 'names': watched},
        # back to the initial kick, 2 s for the shimmy mode to stand out, then damped (the
        # undamped rig grows 0.35 1/s from its start: on a busy machine, past a radian by now)
        {'op': 'callService', 'name': '/plant/reset', 'request': {}},
        {'op': 'waitForResponse', 'name': '/plant/reset', 's': 10.0},
        {'op': 'sleep', 's': 2.0},
        {'op': 'setParameters', 'id': 'lam',
         'parameters': [{'name': '/controller.lambda', 'value': LAM, 'type': 'float64'}]},
        {'op': 'sleep', 's': 3.0},
        {'op': 'setParameters', 'id': 'sigma',
         'parameters': [{'name': '/plant.sigma', 'value': 0.0, 'type': 'float64'}]},
        {'op': 'callService', 'name': '/plant/reset', 'hex': '00'},   # not CDR: refused
        # k set by a `ros2 param set`-like client meanwhile, pushed to this one
        {'op': 'waitForParameter', 'name': '/plant.k', 'value': 65000.0, 's': 30.0}])
    # a change made elsewhere (as `ros2 param set` makes it) shows up in the panel: made
    # once the refused sigma says the damped stretch is over
    client.first('parameterValues', timeout=60, id='sigma')
    helper = spinner.add(JointProbe('test_param_client', topic='unused'))
    pc = AsyncParameterClient(helper, '/plant')
    assert spinner.spin_until(pc.services_are_ready, 10.0)
    res = spinner.wait_future(pc.set_parameters([Parameter('k', value=65000.0)]))
    assert res.results[0].successful
    while client.proc.poll() is None:
        spinner.spin_for(0.05)
    client.wait()
    assert not client.of('error'), client.of('error')
    # the Parameters panel lists both nodes' parameters with their values and types
    listed = {p['name']: p for p in client.first('parameterValues', id='all')['parameters']}
    assert listed['/controller.lambda']['value'] == 0.0
    assert listed['/controller.lambda'].get('type') == 'float64'
    assert listed['/plant.k']['value'] == 60000.0 and listed['/plant.tyre_model']['value'] == \
        'relaxed'
    # lambda set through the controller's own parameter service
    answer = client.first('parameterValues', id='lam')['parameters']
    assert answer == [{'name': '/controller.lambda', 'type': 'float64', 'value': LAM}]
    # ... and the forwarded fork angle decays as the model says from the first damped step
    torques = [(int(e['t']), e['msg']['data']) for e in client.messages('/steer_torque')]
    t_switch = next(t for t, T in torques if T != 0.0)
    angles = np.array([(int(e['t']), e['msg']['data']) for e in client.messages('/fork_angle')])
    t = (angles[:, 0] - t_switch) * 1e-9
    sel = (t > 0.05) & (t < 2.5)
    mode = measure_shimmy(t[sel], angles[sel, 1])
    model = shimmy_eigenvalue(P, LAM)
    assert mode.growth < 0 and mode.growth == pytest.approx(model.real, rel=0.1)
    assert mode.omega == pytest.approx(model.imag, rel=0.02)
    # an out-of-range sigma is refused with the plant's reason, the value stays
    status = [s for s in client.of('status') if 'sigma' in s['message']]
    assert len(status) == 1 and status[0]['level'] == 2, client.of('status')
    assert 'out of range' in status[0]['message'] and '0.001' in status[0]['message']
    assert client.first('parameterValues', id='sigma')['parameters'] == \
        [{'name': '/plant.sigma', 'type': 'float64', 'value': 0.2}]
    res = spinner.wait_future(pc.get_parameters(['sigma']))
    assert res.values[0].double_value == 0.2
    assert 'refused from Foxglove: /plant.sigma: Parameter sigma out of range' in \
        bridge.output
    # the reset service, from the Service Call panel's side
    reset = client.first('serviceResponse')
    assert reset['name'] == '/plant/reset' and reset['msg']['success'] is True
    assert 'reset' in reset['msg']['message']
    failed = client.first('serviceFailure')
    assert failed['name'] == '/plant/reset' and 'not a CDR' in failed['message'], failed
    # updates pushed to the subscribed panel: lambda (from here), k (from elsewhere)
    pushed = [p for e in client.of('parameterValues') if e.get('id') is None
              for p in e['parameters']]
    assert {'name': '/plant.k', 'type': 'float64', 'value': 65000.0} in pushed
    assert {'name': '/controller.lambda', 'type': 'float64', 'value': LAM} in pushed


def test_replay_seek_to_the_middle_and_play_at_2x(node_modules, rig_file):
    recording, _ = rig_file
    recorded = [m for m in read_messages(recording) if m.topic == '/joint_states']
    times = [m.log_time for m in recorded]
    mid = (times[0] + times[-1]) // 2
    server = shimmy('replay', str(recording), '--foxglove', '--port', '0')
    try:
        port = server.wait_for(r'on ws://127\.0\.0\.1:(\d+) with playback').group(1)
        client = run_client(node_modules, f'ws://127.0.0.1:{port}', [
            {'op': 'subscribe', 'topics': ['/joint_states']},
            {'op': 'sleep', 's': 0.5},   # paused at the start: nothing yet
            {'op': 'count'},
            {'op': 'playback', 'command': 'play', 'speed': 2.0, 'seek': str(mid), 'id': 'go'},
            {'op': 'sleep', 's': 0.5},
            {'op': 'playback', 'command': 'pause', 'speed': 2.0, 'seek': None, 'id': 'stop'},
            {'op': 'sleep', 's': 0.3}])
    finally:
        out = server.stop()
    assert 'Traceback' not in out, out
    assert client.first('counts')['counts'] == {}
    state = client.first('playbackState', id='go')
    assert (state['status'], state['speed'], state['didSeek']) == (0, 2.0, True)
    assert int(state['t']) == mid
    assert client.first('playbackState', id='stop')['status'] == 1
    got = [int(e['t']) for e in client.messages('/joint_states')]
    # the recording's messages from that point, in order, none left out
    i0 = next(i for i, t in enumerate(times) if t >= mid)
    assert got == times[i0:i0 + len(got)]
    assert [e['msg']['position'][1] for e in client.messages('/joint_states')][:50] == \
        [_delta(recorded[i].data) for i in range(i0, i0 + 50)]
    # 0.5 s of wall time at 2x: about 1 s of the recording, then paused
    span = (got[-1] - got[0]) * 1e-9
    assert 0.7 < span < 1.3, span


def test_replay_at_100x_every_message_reaches_a_client_beside_five_that_never_read(
        node_modules, rig_file):
    recording, _ = rig_file
    topics = ['/joint_states', '/fork_rate', '/tyre_force', '/steer_torque']
    counts = {t: sum(1 for m in read_messages(recording) if m.topic == t) for t in topics}
    server = shimmy('replay', str(recording), '--foxglove', '--port', '0')
    try:
        port = server.wait_for(r'on ws://127\.0\.0\.1:(\d+) with playback').group(1)
        url = f'ws://127.0.0.1:{port}'
        idle = [SlowClient(url, topics) for _ in range(5)]   # subscribed, and never read
        client = run_client(node_modules, url, [
            {'op': 'subscribe', 'topics': topics}, {'op': 'sleep', 's': 0.5},
            {'op': 'playback', 'command': 'play', 'speed': 100.0, 'seek': None, 'id': 'go'},
            {'op': 'sleep', 's': 3.0}, {'op': 'count'}])
    finally:
        out = server.stop()
    got = client.first('counts')['counts']
    assert got == counts, (got, counts)   # none of it lost to the idle ones' backlog
    assert 'Callback failed' not in out and 'Traceback' not in out, out
    assert len(idle) == 5


def _delta(data):
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    return deserialize_message(bytes(data), JointState).position[1]


def test_ten_clients_one_slow_the_rest_and_the_loop_keep_full_rate(node_modules, rig_and_bridge):
    rig, bridge, url = rig_and_bridge
    # every 1 kHz topic, ~330 kB/s: it has to fill the kernel's send buffer for this socket
    # (up to tcp_wmem's max) before the server's backlog for it fills and drops
    slow = SlowClient(url, ['/joint_states', '/fork_rate', '/tyre_force', '/steer_torque',
                            '/fork_angle', '/king_pin_displacement'])
    wmem_max = int(Path('/proc/sys/net/ipv4/tcp_wmem').read_text().split()[2])
    stall = 3.0 + 1.5 * wmem_max / 330e3
    if stall > 60:
        pytest.skip(f'tcp_wmem max {wmem_max} B: the slow client would need {stall:.0f} s')
    t0 = time.monotonic()
    time.sleep(1.0)
    # (quiet: each client counts its messages and the steps between their log times, and
    # prints only that, so that nine clients printing 2000 messages a second to this process
    # do not load the machine the loop runs on; the decoded messages are checked above)
    others = [Client(node_modules, url, [
        {'op': 'quiet', 'topics': ['/joint_states', '/fork_rate']},
        {'op': 'subscribe', 'topics': ['/joint_states', '/fork_rate']},
        {'op': 'sleep', 's': 5.0}]) for _ in range(9)]
    for c in others:
        c.wait()
    time.sleep(max(0.0, stall - (time.monotonic() - t0)))
    late = slow.stamps_for(4.0)
    out = bridge.stop()
    for c in others:
        assert not c.of('error'), c.of('error')
        done = c.first('done')
        # 5 s of every step, 1 ms apart, none skipped
        steps = done['steps']['/joint_states']
        assert list(steps) == ['1000000'] and steps['1000000'] > 4500, steps
        assert done['counts']['/joint_states'] == steps['1000000'] + 1
        assert c.of('counts') == [] and done['counts']['/fork_rate'] > 4500
    # the slow one was not waited for: what it reads now skips what its backlog dropped
    assert len(late) > 0 and np.max(np.diff(late)) > 10_000_000, np.diff(late).max()
    assert 'Traceback' not in out
    # the rig answered its states meanwhile, missing only where the machine stalled it
    assert_the_loop_kept_up(rig.stop())


def test_bad_client_input_is_refused_and_the_bridge_keeps_serving(node_modules, rig_and_bridge):
    rig, bridge, url = rig_and_bridge
    bad = run_client(node_modules, url, [
        {'op': 'sendText', 'text': '{"op": "subscribe", "subscriptions": '
                                   '[{"id": 7, "channelId": 99999}]}'},
        {'op': 'sendText', 'text': '{this is not json'},
        {'op': 'sendText', 'text': '{"op": "unsubscribe", "subscriptionIds": [12345]}'},
        {'op': 'sendBinary', 'hex': 'ff00112233'},
        {'op': 'setParameters', 'id': 'typ',
         'parameters': [{'name': '/controller.lambda', 'value': 'fast'}]},
        {'op': 'setParameters', 'id': 'who', 'parameters': [{'name': '/nobody.k', 'value': 1}]},
        {'op': 'setParameters', 'id': 'obj',
         'parameters': [{'name': '/plant.k', 'value': {'a': 1}}]},
        {'op': 'sleep', 's': 0.5},
        {'op': 'subscribe', 'topics': ['/joint_states']},
        {'op': 'sleep', 's': 1.0}])
    messages = [s['message'] for s in bad.of('status')]
    assert any('lambda' in m and 'type' in m.lower() for m in messages), messages
    assert any('/nobody.k' in m and 'no such node' in m for m in messages), messages
    assert any('/plant.k' in m for m in messages), messages
    assert bad.first('parameterValues', id='typ')['parameters'] == \
        [{'name': '/controller.lambda', 'type': 'float64', 'value': 0.0}]
    assert len(bad.messages('/joint_states')) > 500   # the same connection is still served
    huge = run_client(node_modules, url, [{'op': 'sendText', 'text': 'x' * 100},
                                          {'op': 'sleep', 's': 0.2},
                                          {'op': 'sendHuge', 'mb': 80},
                                          {'op': 'sleep', 's': 1.0}])
    assert huge.of('close'), 'a message over the size limit ends that connection'
    after = run_client(node_modules, url, [{'op': 'subscribe', 'topics': ['/joint_states']},
                                           {'op': 'sleep', 's': 1.0}])
    assert len(after.messages('/joint_states')) > 500
    out = bridge.stop()
    assert 'Traceback' not in out
    assert 'refused from Foxglove: /controller.lambda' in out
    assert re.search(r'(?i)invalid message', out), out[-3000:]


def test_shipped_layout_shows_the_rig_topics_parameters_and_diagnostics():
    from shimmy_ros import table as params
    from shimmy_ros.wire.msgdefs import full_text
    layout = json.loads((HERE.parent / 'config' / 'foxglove' / 'shimmy.json').read_text())
    assert set(layout) >= {'configById', 'layout', 'globalVariables', 'userNodes',
                           'playbackConfig'}
    panels = layout['configById']

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node['first']) + \
            leaves(node['second'])
    assert sorted(leaves(layout['layout'])) == sorted(panels)   # every panel placed, once
    kinds = {k.split('!')[0] for k in panels}
    assert kinds == {'Plot', 'Parameters', 'DiagnosticSummary', 'CallService', '3D'}
    view = next(c for k, c in panels.items() if k.startswith('3D!'))
    urdf = next(layer for layer in view['layers'].values()
                if layer['layerId'] == 'foxglove.Urdf')
    assert urdf['sourceType'] == 'topic' and urdf['topic'] == '/robot_description'
    assert view['followTf'] == 'base' and view['topics']['/shimmy/scene']['visible']
    forwarded = {'/' + t.lstrip('/') for t in params.BY_NODE[('foxglove', 'topics')].default}
    assert '/robot_description' in forwarded
    types = {'/fork_angle': 'std_msgs/msg/Float64',
             '/king_pin_displacement': 'std_msgs/msg/Float64',
             '/steer_torque': 'std_msgs/msg/Float64',
             '/joint_states': 'sensor_msgs/msg/JointState'}
    plotted = []
    for key, cfg in panels.items():
        if not key.startswith('Plot!'):
            continue
        paths = [p['value'] for p in cfg['paths']] + \
            ([cfg['xAxisPath']['value']] if cfg['xAxisVal'] == 'custom' else [])
        for path in paths:
            m = re.fullmatch(r'(/\w+)\.(\w+)(\[\d\])?', path)
            topic, field = m.group(1), m.group(2)
            assert topic in forwarded, path
            assert re.search(rf'^\w+(\[\])? {field}\b', full_text(types[topic]), re.M), path
            plotted.append(path)
    assert {'/fork_angle.data', '/king_pin_displacement.data', '/steer_torque.data'} <= \
        set(plotted)
    phase = next(c for c in panels.values() if c.get('xAxisVal') == 'custom')
    # delta (the steer joint's position) against y (the lateral joint's): JOINTS order
    assert phase['xAxisPath']['value'] == '/joint_states.position[0]'
    assert [p['value'] for p in phase['paths']] == ['/joint_states.position[1]']
    diag = next(c for k, c in panels.items() if k.startswith('DiagnosticSummary!'))
    assert diag['topicToRender'] == '/diagnostics' and '/diagnostics' in forwarded
    call = next(c for k, c in panels.items() if k.startswith('CallService!'))
    assert call['serviceName'] == '/' + params.BY_NODE[('foxglove', 'services')].default[0]


def test_rig_with_foxglove_true_starts_the_bridge_beside_it_and_ends_it(node_modules):
    rig = shimmy('rig', '--ros-args', '-p', 'duration:=6.0', '-p', 'record:=false',
                 '-p', 'foxglove:=true', '-p', 'port:=0')
    port = rig.wait_for(r'Foxglove WebSocket on ws://127\.0\.0\.1:(\d+)').group(1)
    # once the bridge has found the plant (discovery takes a while on a busy machine), a
    # second of the rig at the full rate
    client = run_client(node_modules, f'ws://127.0.0.1:{port}', [
        {'op': 'subscribe', 'topics': ['/joint_states']},
        {'op': 'waitFor', 'topic': '/joint_states', 's': 20.0}, {'op': 'count'},
        {'op': 'sleep', 's': 1.0}])
    assert client.first('counts')['counts'].get('/joint_states'), 'no joint state in 20 s'
    assert len(client.messages('/joint_states')) > 800
    out = rig.wait(timeout=60)
    assert rig.returncode == 0, out
    assert 'control loop:' in out and 'foxglove: forwarded /joint_states' in out, out
    assert 'Traceback' not in out


def test_max_rate_hz_limits_each_channel_and_changes_live(node_modules, spinner):
    rig = shimmy('rig', '--ros-args', '-p', 'duration:=0.0', '-p', 'record:=false')
    bridge = shimmy('foxglove', '--ros-args', '-p', 'port:=0', '-p', 'max_rate_hz:=50.0')
    try:
        port = bridge.wait_for(r'Foxglove WebSocket on ws://127\.0\.0\.1:(\d+)').group(1)
        url = f'ws://127.0.0.1:{port}'
        # once both channels flow (discovery takes seconds on a busy machine), 2.5 s of them
        plan = [{'op': 'subscribe', 'topics': ['/joint_states', '/fork_angle']},
                {'op': 'waitFor', 'topic': '/joint_states', 's': 30.0},
                {'op': 'waitFor', 'topic': '/fork_angle', 's': 30.0},
                {'op': 'sleep', 's': 0.5}, {'op': 'count'}, {'op': 'sleep', 's': 2.0}]
        limited = run_client(node_modules, url, plan)
        helper = spinner.add(JointProbe('test_rate_client', topic='unused'))
        pc = AsyncParameterClient(helper, '/foxglove')
        assert spinner.spin_until(pc.services_are_ready, 10.0)
        res = spinner.wait_future(pc.set_parameters([Parameter('max_rate_hz', value=-1.0)]))
        assert not res.results[0].successful and 'max_rate_hz' in res.results[0].reason
        res = spinner.wait_future(pc.set_parameters([Parameter('max_rate_hz', value=0.0)]))
        assert res.results[0].successful
        full = run_client(node_modules, url, plan)
    finally:
        bridge.stop()
        rig.stop()
    for topic in ('/joint_states', '/fork_angle'):
        t = np.array([int(e['t']) for e in limited.messages(topic)[5:]]) * 1e-9
        # 50 a second, evenly: every 20th step
        assert np.median(np.diff(t)) == pytest.approx(0.02, abs=0.0015), topic
        # 2.5 s (fewer when a loaded machine runs the rig behind real time: steps are counted)
        assert 50 <= len(t) <= 130, len(t)
        _, steps = _steps_without_gaps(full.messages(topic)[5:])
        # every step again (fork_angle has no stamp: its step is told from when it was sent,
        # which can land it one step off now and then: one in forty on a busy machine)
        assert len(steps) > 1000 and np.sum(steps) == 1_000_000 * len(steps)
        assert np.mean(steps == 1_000_000) >= (1.0 if topic == '/joint_states' else 0.95)


def test_server_time_is_simulated_time_in_lockstep_too(node_modules):
    rig = shimmy('rig', '--ros-args', '-p', 'duration:=0.0', '-p', 'record:=false',
                 '-p', 'real_time_factor:=0.0')
    bridge = shimmy('foxglove', '--ros-args', '-p', 'port:=0')
    try:
        port = bridge.wait_for(r'Foxglove WebSocket on ws://127\.0\.0\.1:(\d+)').group(1)
        client = run_client(node_modules, f'ws://127.0.0.1:{port}', [
            {'op': 'quiet', 'topics': ['/fork_angle']},
            {'op': 'subscribe', 'topics': ['/joint_states', '/fork_angle']},
            {'op': 'sleep', 's': 1.5}])
    finally:
        bridge.stop()
        rig.stop()
    stamps = [int(e['t']) for e in client.messages('/joint_states')]
    times = [int(e['t']) for e in client.of('time')]
    # lockstep stamps count from 0 (simulated time), faster than the wall clock
    assert len(stamps) > 500 and stamps == sorted(stamps) and stamps[-1] < 3600 * 10 ** 9
    assert (stamps[-1] - stamps[0]) * 1e-9 > 1.5
    assert times and all(t < 3600 * 10 ** 9 for t in times) and times == sorted(times)


def test_host_other_than_loopback_warns_and_a_bad_address_is_refused():
    open_bridge = shimmy('foxglove', '--ros-args', '-p', 'port:=0', '-p', 'host:=0.0.0.0')
    try:
        open_bridge.wait_for(r'Foxglove WebSocket on ws://0\.0\.0\.0:\d+')
        warning = open_bridge.wait_for(r'WARN.*serving on 0\.0\.0\.0: other machines')
        assert warning
    finally:
        out = open_bridge.stop()
    assert 'Traceback' not in out
    r = subprocess.run(SHIMMY + ['foxglove', '--ros-args', '-p', 'host:=no.such.host.invalid',
                                 '-p', 'port:=0'], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and 'Traceback' not in r.stderr, r.stdout + r.stderr
    assert 'cannot serve on no.such.host.invalid' in r.stdout + r.stderr


def test_replay_foxglove_of_a_missing_or_empty_file_is_one_line_and_exit_2(tmp_path):
    from shimmy_ros.recording.bag import BagWriter
    empty = tmp_path / 'empty.mcap'
    BagWriter(empty).close()
    for path, words in ((tmp_path / 'none.mcap', 'no such file'), (empty, 'no messages')):
        r = subprocess.run(SHIMMY + ['replay', str(path), '--foxglove', '--port', '0'],
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 2 and 'Traceback' not in r.stderr, r.stderr
        assert len(r.stderr.splitlines()) == 1 and str(path) in r.stderr, r.stderr
        assert words in r.stderr, r.stderr


def _compose(transforms, child):
    """Return the pose (4x4) of ``child`` in ``base`` from foxglove.FrameTransforms entries."""
    by_child = {t['child_frame_id']: t for t in transforms}
    pose = np.eye(4)
    while child in by_child:
        t = by_child[child]
        q, p = t['rotation'], t['translation']
        yaw = 2 * np.arctan2(q['z'], q['w'])
        m = np.eye(4)
        m[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
        m[:3, 3] = [p['x'], p['y'], p['z']]
        pose = m @ pose
        child = t['parent_frame_id']
    return pose


def test_the_3d_panel_gets_the_urdf_and_transforms_equal_to_its_kinematics(
        node_modules, rig_and_bridge):
    """Transforms, URDF and scene from a real client: the wheel where the URDF puts it."""
    import io

    from shimmy_ros.model.geometry import contact_point
    import yourdfpy
    _, _, url = rig_and_bridge
    client = Client(node_modules, url, [
        {'op': 'subscribe', 'topics': ['/joint_states', '/tf', '/shimmy/scene',
                                       '/robot_description']},
        {'op': 'sleep', 's': 3.0}])
    client.wait()
    msgs = client.of('message')
    states = {int(e['t']): e['msg'] for e in msgs if e['topic'] == '/joint_states'}
    tfs = [e for e in msgs if e['topic'] == '/tf']
    scenes = [e for e in msgs if e['topic'] == '/shimmy/scene']
    urdf = [e['msg']['data'] for e in msgs if e['topic'] == '/robot_description']
    assert len(urdf) == 1 and len(tfs) > 1000 and len(scenes) > 30
    robot = yourdfpy.URDF.load(io.StringIO(urdf[0]))
    compared = 0
    for e in tfs[::50]:
        state = states.get(int(e['t']))
        if state is None:
            continue
        y, delta = state['position']
        robot.update_cfg({'king_pin_lateral': y, 'fork_steer': delta})
        wheel = _compose(e['msg']['transforms'], 'wheel')
        assert np.allclose(wheel, robot.get_transform('wheel', 'base'), atol=1e-9)
        assert np.allclose(wheel[:2, 3], contact_point(y, delta, 1.0), atol=1e-9)
        compared += 1
    assert compared > 10
    scene = next(e for e in reversed(scenes) if int(e['t']) in states)
    arrow, trace = scene['msg']['entities']
    pos = arrow['arrows'][0]['pose']['position']
    state = states[int(scene['t'])]
    assert np.allclose([pos['x'], pos['y']], contact_point(*state['position'], 1.0), atol=1e-9)
    assert len(trace['lines'][0]['points']) > 100


def test_replay_sends_the_urdf_and_the_transforms_of_the_recorded_states(node_modules, rig_file):
    """Replay to Foxglove: /robot_description from the file, /tf from its states."""
    from shimmy_ros.model.geometry import contact_point
    recording, _ = rig_file
    recorded = {m.log_time: m for m in read_messages(recording) if m.topic == '/joint_states'}
    server = shimmy('replay', str(recording), '--foxglove', '--port', '0')
    try:
        port = server.wait_for(r'on ws://127\.0\.0\.1:(\d+) with playback').group(1)
        client = run_client(node_modules, f'ws://127.0.0.1:{port}', [
            {'op': 'subscribe', 'topics': ['/robot_description', '/tf', '/shimmy/scene']},
            {'op': 'sleep', 's': 0.3},   # the URDF, latched, came before the states: seek
            {'op': 'playback', 'command': 'play', 'speed': 1.0, 'seek': str(min(recorded)),
             'id': 'go'},
            {'op': 'sleep', 's': 1.0}])
    finally:
        out = server.stop()
    assert 'Traceback' not in out, out
    urdf = client.messages('/robot_description')
    assert urdf and '<robot name="shimmy_rig">' in urdf[0]['msg']['data']
    tfs = client.messages('/tf')
    assert len(tfs) > 300 and client.messages('/shimmy/scene')
    for e in tfs[::40]:
        state = recorded[int(e['t'])]   # stamped at the state's log time
        y, delta = _positions(state.data)
        wheel = _compose(e['msg']['transforms'], 'wheel')
        assert np.allclose(wheel[:2, 3], contact_point(y, delta, 1.0), atol=1e-9)


def _positions(data):
    from shimmy_ros.wire.cdr import joint_state
    return tuple(joint_state(data)[2][:2])
