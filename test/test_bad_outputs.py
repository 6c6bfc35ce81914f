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
Outputs that cannot be written.

Refused before the run; a write that fails during the run stops the recording cleanly, keeps what
was flushed, and ends the rig with code 1.
"""
import os
import resource
import shutil
import subprocess
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import pytest
from shimmy_ros.nodes.plant import PlantNode
from shimmy_ros.recording.bag_reader import bag_info
from shimmy_ros.recording.run import load_run
from support import SHIMMY


@pytest.mark.parametrize('command', ['rig', 'recorder'])
@pytest.mark.parametrize('output', ['/proc/nope/x.mcap', '/etc/hostname/x.mcap'])
def test_an_output_that_cannot_be_written_is_refused_before_the_run(command, output):
    t0 = time.monotonic()
    r = subprocess.run(SHIMMY + [command, '--ros-args', '-p', f'output:={output}'],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stdout + r.stderr
    assert 'cannot ' in r.stderr and output in r.stderr and 'Traceback' not in r.stderr
    assert 'plant running' not in r.stderr   # nothing started
    assert time.monotonic() - t0 < 20


def _limited(limit):
    return lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))


def test_file_size_limit_stops_the_recording_and_the_rig_says_so(tmp_path):
    out = tmp_path / 'big.mcap'
    r = subprocess.run(SHIMMY + ['rig', '--ros-args', '-p', 'duration:=8', '-p',
                                 f'output:={out}', '-p', 'flush_period:=0.2'],
                       capture_output=True, text=True, timeout=180, preexec_fn=_limited(300_000))
    assert r.returncode == 1, r.stdout + r.stderr
    words = 'recording stopped: File too large (EFBIG)'
    assert words in r.stdout and words in r.stderr   # the summary and the recorder's log
    kept = int(r.stdout.split('; kept ')[1].split(' messages')[0])
    assert kept > 1000 and 'Traceback' not in r.stderr
    # what was flushed stays readable: info and report read it
    info = bag_info(out)
    assert info['messages'] >= kept and not info['complete']
    assert len(load_run(out).t) > 300


def test_a_full_file_stops_the_plants_own_lockstep_recording_not_the_process(tmp_path):
    """In lockstep the plant writes the file: a failed write ends the run with the reason."""
    out = tmp_path / 'lockstep.mcap'
    r = subprocess.run(SHIMMY + ['rig', '--ros-args', '-p', 'duration:=30', '-p',
                                 'real_time_factor:=0.0', '-p', f'output:={out}'],
                       capture_output=True, text=True, timeout=180,
                       preexec_fn=_limited(1_500_000))
    assert r.returncode == 1, r.stdout + r.stderr
    assert 'recording stopped: File too large (EFBIG)' in r.stdout, r.stdout
    assert 'Traceback' not in r.stderr, r.stderr
    kept = int(r.stdout.split('; kept ')[1].split(' messages')[0])
    assert kept > 10_000                                # flushed every 5 s of simulated time
    assert bag_info(out)['messages'] >= kept           # and readable up to there


@pytest.mark.skipif(os.geteuid() != 0, reason='mounting a tiny tmpfs needs root')
def test_disk_full_stops_the_recording_and_the_rig_says_so(tmp_path):
    small = tmp_path / 'small'
    small.mkdir()
    mount = ['mount', '-t', 'tmpfs', '-o', 'size=300k', 'tmpfs', str(small)]
    if shutil.which('mount') is None or subprocess.run(mount, capture_output=True).returncode:
        pytest.skip('mount -t tmpfs is not permitted here')
    try:
        out = small / 'x.mcap'
        r = subprocess.run(SHIMMY + ['rig', '--ros-args', '-p', 'duration:=8', '-p',
                                     f'output:={out}', '-p', 'flush_period:=0.2'],
                           capture_output=True, text=True, timeout=180)
        assert r.returncode == 1, r.stdout + r.stderr
        assert 'recording stopped: No space left on device (ENOSPC)' in r.stdout, r.stdout
        assert bag_info(out)['messages'] > 1000
    finally:
        subprocess.run(['umount', str(small)])


def test_a_removed_folder_stops_the_recorder_with_error_on_diagnostics(spinner, tmp_path):
    folder = tmp_path / 'runs'
    out = folder / 'x.mcap'
    plant = spinner.add(PlantNode())
    errors = []

    def on_diag(msg):
        errors.extend(s.message for s in msg.status
                      if s.level == DiagnosticStatus.ERROR and s.name.endswith('recording'))
    plant.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 10)
    proc = subprocess.Popen(SHIMMY + ['recorder', '--ros-args', '-p', f'output:={out}', '-p',
                                      'flush_period:=0.2'],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert spinner.spin_until(
            lambda: plant.pub_joint_states.get_subscription_count() >= 1, 20.0)
        spinner.spin_for(1.0)
        shutil.rmtree(folder)
        assert spinner.spin_until(lambda: proc.poll() is not None, 20.0), 'recorder kept going'
        spinner.spin_for(0.2)
    finally:
        if proc.poll() is None:
            proc.kill()
    stdout, stderr = proc.communicate(timeout=10)
    assert proc.returncode == 1, stdout + stderr
    assert 'was removed during the run' in stderr and 'Traceback' not in stderr, stderr
    assert errors and 'recording stopped' in errors[0], errors
