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
Recordings from the wild: odd files written by other writers, against every reader.

The corpus (built here, once per session) holds one rig's run written by the `mcap`
library's raw Writer, `mcap_ros2` and `rosbags`, in the ways files come from the wild:
out of log-time order, with two channels on one topic, as JSON, without a schema, with
payloads cut short, ROS 1 type names, NaN and inf samples, stamps that never advance, a
stamp jump, no parameters. Every command on every file gives a right answer, or one clear
line with exit 1 (the usable part was used) or 2 (nothing usable), never a traceback; and
where there is an answer it is the rig's.
"""
import json
import math
import random
import re
import signal
import time

from cli_runs import run_tool
from conftest import background, JointProbe
import numpy as np
import pytest
from recordings import (joint_state_cdr, joint_state_json, RawFile, simulate_run, T0_NS, typestore,
                        write_rosbag2, write_run)
from shimmy_ros.physics.model import shimmy_eigenvalue, ShimmyParams
from shimmy_ros.recording.bag import bag_info
from support import Proc, SHIMMY

#: the rig of issue 21's first item
P = ShimmyParams(k=72000.0, sigma=0.25, C=45000.0)
TYRE = ('--set', f'sigma={P.sigma}', '--set', f'C={P.C}')


@pytest.fixture(scope='module')
def run():
    """3 s of the rig at 1 kHz with 1% sensor noise: (t, y, delta, torque)."""
    return simulate_run(P, seconds=3.0, rate=1000.0, seed=21)


def _nan_every(x, n, value=math.nan):
    x = np.array(x, dtype=float)
    x[::n] = value
    return x


def _build(name: str, path, run):
    """Write corpus file ``name`` at ``path`` (a folder for the rosbag2 one)."""
    t, y, d, T = run
    n = len(t)
    if name == 'plain':
        write_run(path, t, y, d, T)
    elif name == 'shuffled':
        order = list(range(n))
        random.Random(5).shuffle(order)
        write_run(path, t, y, d, T, order=order)
    elif name == 'reversed':
        write_run(path, t, y, d, T, order=range(n - 1, -1, -1))
    elif name == 'nan_1_in_100':
        write_run(path, t, _nan_every(y, 100), _nan_every(d, 100), T)
    elif name == 'inf_1_in_100':
        write_run(path, t, _nan_every(y, 100, math.inf), _nan_every(d, 100, -math.inf), T)
    elif name == 'all_nan':
        write_run(path, t, y * math.nan, d * math.nan, T)
    elif name == 'zero_stamps':
        write_run(path, t, y, d, T, stamp=lambda i: 0)
    elif name == 'stamp_jump':   # 3e8 s of nothing in the middle (a clock that jumped)
        write_run(path, t, y, d, T, stamp=lambda i: T0_NS + int(round(t[i] * 1e9)) +
                  (300_000_000 * 10 ** 9 if i >= n // 2 else 0))
    elif name == 'rosbags':
        write_rosbag2(path, t, y, d, T)
    else:
        _build_raw(name, path, run)


def _build_raw(name, path, run):
    """Write the layouts only a raw writer makes: channels, encodings, schemas, payloads."""
    t, y, d, T = run
    ts = typestore()
    f = RawFile(path)
    stamp = [T0_NS + int(round(ti * 1e9)) for ti in t]
    if name == 'two_counters':   # one rig, two publishers counting on their own
        sid = f.schema('sensor_msgs/msg/JointState')
        chans = (f.channel('/joint_states', sid), f.channel('/joint_states', sid))
        for i in range(len(t)):
            f.message(chans[i % 2], stamp[i], joint_state_cdr(ts, stamp[i], y[i], d[i], T[i]),
                      (1 if i % 2 == 0 else 5001) + i // 2)
    elif name == 'two_rigs':     # two rigs, k = 72000 and k = 30000, on one topic
        other = simulate_run(P.with_(k=30000.0), seconds=3.0, rate=1000.0, seed=22)
        sid = f.schema('sensor_msgs/msg/JointState')
        for rig, ch in ((run, f.channel('/joint_states', sid)),
                        (other, f.channel('/joint_states', sid))):
            for i, ti in enumerate(rig[0]):
                ns = T0_NS + int(round(ti * 1e9))
                f.message(ch, ns, joint_state_cdr(ts, ns, rig[1][i], rig[2][i], rig[3][i]),
                          i + 1)
    elif name == 'json':         # Foxglove-style: JSON messages, a jsonschema schema
        sid = f.schema('sensor_msgs/msg/JointState', 'jsonschema', b'{"type": "object"}')
        ch = f.channel('/joint_states', sid, 'json')
        for i in range(len(t)):
            f.message(ch, stamp[i], joint_state_json(stamp[i], y[i], d[i], T[i]), i + 1)
    elif name in ('no_schema', 'unknown_encoding'):
        ch = f.channel('/joint_states', 0) if name == 'no_schema' else \
            f.channel('/joint_states', f.schema('sensor_msgs/msg/JointState'), 'protobuf')
        for i in range(len(t)):
            f.message(ch, stamp[i], joint_state_cdr(ts, stamp[i], y[i], d[i], T[i]), i + 1)
    elif name in ('cut_payloads', 'ros1_names'):
        type_name = 'sensor_msgs/JointState' if name == 'ros1_names' else \
            'sensor_msgs/msg/JointState'
        sid = f.schema(type_name, data=_ros2msg('sensor_msgs/msg/JointState'))
        ch = f.channel('/joint_states', sid)
        for i in range(len(t)):
            data = joint_state_cdr(ts, stamp[i], y[i], d[i], T[i])
            if name == 'cut_payloads' and i % 10 == 5:
                data = data[:20]
            f.message(ch, stamp[i], data, i + 1)
    elif name == 'mcap_ros2':    # mcap_ros2's own writer and encoder
        f.close()
        _write_mcap_ros2(path, run)
        return
    f.close()


def _ros2msg(type_name):
    from recordings import ros2msg
    return ros2msg(type_name)


def _write_mcap_ros2(path, run):
    from mcap_ros2.writer import Writer
    t, y, d, T = run
    with open(path, 'wb') as fh:
        w = Writer(fh)
        schema = w.register_msgdef('sensor_msgs/msg/JointState',
                                   _ros2msg('sensor_msgs/msg/JointState').decode())
        for i, ti in enumerate(t):
            ns = T0_NS + int(round(ti * 1e9))
            w.write_message('/joint_states', schema, {
                'header': {'stamp': {'sec': ns // 10 ** 9, 'nanosec': ns % 10 ** 9},
                           'frame_id': ''},
                'name': ['king_pin_lateral', 'fork_steer'], 'position': [y[i], d[i]],
                'velocity': [0.0, 0.0], 'effort': [0.0, T[i]]}, log_time=ns, publish_time=ns,
                sequence=i + 1)
        w.finish()


#: each file, and what a report of it must say: the rig's growth, or exit 2 with these words
CORPUS = {
    'plain': 'rig', 'shuffled': 'rig', 'reversed': 'rig', 'mcap_ros2': 'rig', 'rosbags': 'rig',
    'json': 'rig', 'ros1_names': 'rig', 'nan_1_in_100': 'rig', 'inf_1_in_100': 'rig',
    'stamp_jump': 'rig', 'cut_payloads': 'rig',
    'two_counters': 'two publishers', 'two_rigs': 'two publishers',
    'no_schema': 'no schema', 'unknown_encoding': 'protobuf',
    'zero_stamps': 'no time base', 'all_nan': 'not measured',
}


@pytest.fixture(scope='module')
def corpus(run, tmp_path_factory):
    top = tmp_path_factory.mktemp('wild')
    files = {}
    for name in CORPUS:
        path = top / (name if name == 'rosbags' else f'{name}.mcap')
        _build(name, path, run)
        files[name] = path
    return files


def test_the_corpus_is_written_by_other_writers(corpus):
    from mcap.reader import make_reader
    libraries = set()
    for name, path in corpus.items():
        mcap_file = next(path.glob('*.mcap')) if path.is_dir() else path
        with open(mcap_file, 'rb') as fh:
            libraries.add(make_reader(fh).get_header().library.split()[0])
    assert 'shimmy_ros' not in libraries and len(libraries) >= 3, libraries


@pytest.mark.parametrize('name', list(CORPUS))
def test_report_is_the_rig_or_one_clear_line(corpus, name):
    rc, out, err = run_tool('report', corpus[name], '--json')
    expect = CORPUS[name]
    assert 'Traceback' not in out + err
    if expect == 'rig':
        assert rc in (0, 1), err
        seg = json.loads(out)['segments'][0]
        # the measured mode is the rig's (the model beside it is the defaults': the files
        # hold no parameters, and the report says so)
        model = complex(shimmy_eigenvalue(P))
        assert seg['measured'] and seg['measured']['ok'], seg
        assert seg['measured']['growth'] == pytest.approx(model.real, abs=0.05), (name, seg)
        assert seg['measured']['omega'] == pytest.approx(model.imag, rel=0.01), (name, seg)
        lines = err.splitlines()
        assert rc == (1 if lines else 0) and all(str(corpus[name]) in ln for ln in lines), err
    elif expect == 'not measured':
        assert rc == 0 and expect in json.loads(out)['segments'][0]['note'], out
    else:
        assert rc == 2 and len(err.splitlines()) == 1 and expect in err, err


def test_info_on_every_file_names_its_topics_and_encodings(corpus):
    for name, path in corpus.items():
        rc, out, err = run_tool('info', path)
        assert rc == 0 and 'Traceback' not in out + err, (name, err)
        assert 'Topic: /joint_states' in out, (name, out)
        encoding = {'json': 'json', 'unknown_encoding': 'protobuf'}.get(name, 'cdr')
        assert f'Serialization Format: {encoding}' in out, (name, out)
        # two publishers counting on their own lose nothing (the gaps were counted per topic)
        assert 'Lost' not in out, (name, out)


@pytest.mark.parametrize('name', list(CORPUS))
def test_identify_is_the_rig_or_one_clear_line(corpus, name):
    # k alone, the tyre known (the files hold no parameters: the defaults would be assumed)
    rc, out, err = run_tool('identify', corpus[name], '--params', 'k', *TYRE, '--json')
    assert 'Traceback' not in out + err
    if CORPUS[name] == 'rig':
        assert rc in (0, 1), (name, err)
        k = json.loads(out)['segments'][0]['estimates']['k']
        assert k['value'] == pytest.approx(P.k, rel=0.02) and k['stderr'] > 0, (name, k)
        assert k['ci95'][0] < k['value'] < k['ci95'][1]
    else:
        assert rc == 2 and len(err.splitlines()) == 1, (name, err)


def test_one_sample_in_100_nan_the_rig_is_found_within_2_percent(corpus):
    rc, out, err = run_tool('identify', corpus['nan_1_in_100'], '--json')
    assert rc == 0, err
    seg = json.loads(out)['segments'][0]
    for name in ('k', 'sigma', 'C'):
        e = seg['estimates'][name]
        assert e['value'] == pytest.approx(getattr(P, name), rel=0.02), (name, e)
        assert e['stderr'] > 0
    assert any('30 non-finite samples' in w for w in seg['warnings']), seg['warnings']
    rc, out, err = run_tool('identify', corpus['nan_1_in_100'])   # the text output too
    assert rc == 0 and 'k      = ' in out and 'non-finite' in out, out + err


def test_two_rigs_on_one_topic_are_refused_and_each_can_be_chosen(corpus):
    rc, out, err = run_tool('identify', corpus['two_rigs'], '--params', 'k', *TYRE)
    assert rc == 2 and '--channel' in err and '2 channels' in err, err
    for channel, k in ((1, P.k), (2, 30000.0)):
        rc, out, err = run_tool('identify', corpus['two_rigs'], '--params', 'k', *TYRE,
                                '--json', '--channel', str(channel))
        assert rc == 0, err
        assert json.loads(out)['segments'][0]['estimates']['k']['value'] == \
            pytest.approx(k, rel=0.02)
    rc, out, err = run_tool('report', corpus['two_rigs'], '--channel', '9')
    assert rc == 2 and 'channels with them: 1 (/joint_states), 2 (/joint_states)' in err, err


def test_a_file_without_parameters_says_the_defaults_were_assumed(corpus):
    rc, out, err = run_tool('report', corpus['plain'])
    assert rc == 0 and "parameters not in the recording, the table's defaults assumed: " \
        'plant/k' in out, out


@pytest.fixture(scope='module')
def replays(corpus):
    """`shimmy replay FILE --rate 20 --delay 0` of every file, all at once; their results."""
    procs = {name: Proc(SHIMMY + ['replay', str(path), '--rate', '20', '--delay', '0'])
             for name, path in corpus.items()}
    return {name: (p.wait(timeout=120), p.returncode) for name, p in procs.items()}


@pytest.mark.parametrize('name', list(CORPUS))
def test_replay_plays_every_message_or_names_what_it_cannot(corpus, replays, name):
    out, rc = replays[name]
    assert 'Traceback' not in out, out
    if name in ('no_schema', 'unknown_encoding'):
        assert rc == 1 and 'not replaying /joint_states' in out, out
        return
    m = re.search(r'replayed (\d+) messages', out)
    assert rc == 0 and m, out
    # every message, in whatever order the file has them
    assert int(m.group(1)) == bag_info(corpus[name])['messages'], out
    if name == 'stamp_jump':   # 3e8 s of silence are not waited for
        assert 'silent for 3e+08 s: replaying 10 s of it' in out, out


@pytest.mark.parametrize('name', list(CORPUS))
def test_replay_to_foxglove_serves_or_says_why_and_ends_on_sigterm(corpus, name):
    server = Proc(SHIMMY + ['replay', str(corpus[name]), '--foxglove', '--port', '0'])
    try:
        server.wait_for(r'serving \d+ messages', timeout=60)
    except AssertionError:   # it ended: nothing it can serve, said in one line
        out = server.wait(timeout=10)
        assert name in ('no_schema', 'unknown_encoding'), out
        assert server.returncode == 2 and len(out.splitlines()) == 1, out
        assert 'no messages to play' in out and 'Traceback' not in out, out
        return
    server.signal(signal.SIGTERM)   # as `kill` or a service manager ends it
    out = server.wait(timeout=30)
    assert 'Traceback' not in out and 'Callback failed' not in out, out
    assert server.returncode == 0 and re.search(r'sent \d+ messages', out), out


def test_a_shuffled_file_is_replayed_in_log_time_order(corpus, spinner):
    probe = spinner.add(JointProbe('wild_probe'))
    proc = Proc(SHIMMY + ['replay', str(corpus['shuffled']), '--rate', '2',
                          '--wait-for-subscribers', '--delay', '0.5'])
    with background(spinner):
        out = proc.wait(timeout=120)
        time.sleep(0.5)
    # every message published (the replay's count), each in log-time order as it arrived
    # (at 2 kHz a loaded machine's Python subscriber may drop a few from its 1 s history)
    assert proc.returncode == 0 and 'replayed 3000 messages' in out, out
    stamps = [r[0] for r in probe.rows]
    assert len(stamps) > 2900 and stamps == sorted(stamps), (len(stamps), out)
    assert stamps[-1] == pytest.approx(T0_NS * 1e-9 + 3.0, abs=1e-3)   # to the last one
