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
Recordings from the wild, replayed: to ROS at a rate, and to Foxglove, or one clear line.

The corpus is :mod:`wild_corpus`'s. Every file is replayed whole (every message, in log-time
order) or refused in one line, never with a traceback.
"""
import re
import signal
import time

from conftest import background, JointProbe
import pytest
from recordings import T0_NS
from shimmy_ros.recording.bag_reader import bag_info
from support import Proc, SHIMMY
from wild_corpus import build_corpus, CORPUS, rig_run


@pytest.fixture(scope='module')
def corpus(tmp_path_factory):
    return build_corpus(tmp_path_factory.mktemp('wild'), rig_run())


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
