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
Recordings from the wild, read and analysed: every command on every file of the corpus.

The corpus (:mod:`wild_corpus`) holds one rig's run written by other writers in the ways
files come from the wild. Every command on every file gives a right answer, or one clear
line with exit 1 (the usable part was used) or 2 (nothing usable), never a traceback; and
where there is an answer it is the rig's. No ROS and no wall clock here: these run beside
the other tests; the replays are in ``test_wild_replays``.
"""
import json

from cli_runs import run_tool
import pytest
from shimmy_ros.linear.linearise import shimmy_eigenvalue
from wild_corpus import build_corpus, CORPUS, P, rig_run, TYRE


@pytest.fixture(scope='module')
def corpus(tmp_path_factory):
    return build_corpus(tmp_path_factory.mktemp('wild'), rig_run())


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
