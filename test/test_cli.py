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

"""The executables through `shimmy`, and `shimmy param` as `ros2 param` does it."""
import os
import re
import shutil
import subprocess
import sys
import time

from conftest import background
import pytest
from shimmy_ros.nodes.controller import ControllerNode
from shimmy_ros.nodes.discovery import PROFILE_VARIABLES
from shimmy_ros.nodes.plant import PlantNode
from shimmy_ros.nodes.rig import FIRST_STEP

SHIMMY = [shutil.which('shimmy')] if shutil.which('shimmy') else \
    [sys.executable, '-m', 'shimmy_ros.cli.main']


def shimmy(*args, timeout=60):
    return subprocess.run(SHIMMY + list(args), capture_output=True, text=True, timeout=timeout,
                          env=os.environ.copy())


@pytest.fixture
def live_nodes(spinner):
    plant = spinner.add(PlantNode())
    controller = spinner.add(ControllerNode())
    with background(spinner):
        yield plant, controller


def test_param_set_get_describe_list_like_ros2_param(live_nodes):
    plant, controller = live_nodes
    r = shimmy('param', 'set', '/controller', 'lambda', '573.9')
    assert (r.returncode, r.stdout.strip()) == (0, 'Set parameter successful'), r.stderr
    assert controller.values['lambda'] == 573.9
    r = shimmy('param', 'set', '/plant', 'k', '100000')  # YAML integer, accepted for a double
    assert r.stdout.strip() == 'Set parameter successful', r.stderr
    r = shimmy('param', 'get', '/plant', 'k')
    assert (r.returncode, r.stdout.strip()) == (0, 'Double value is: 100000.0')
    r = shimmy('param', 'get', 'plant', 'tyre_model')
    assert r.stdout.strip() == 'String value is: relaxed'
    r = shimmy('param', 'set', '/plant', 'sigma', '0')
    assert r.returncode == 0 and r.stdout == ''
    assert r.stderr.startswith('Setting parameter failed:') and 'sigma' in r.stderr
    assert plant.sim.p.sigma == 0.2
    r = shimmy('param', 'describe', '/plant', 'k')
    assert r.returncode == 0
    assert 'Parameter name: k\n  Type: double\n  Description: Lateral king-pin spring ' \
           'stiffness [N/m]\n  Constraints:\n    Min value: 1.0\n    Max value: 10000000.0' \
           in r.stdout
    r = shimmy('param', 'list', '/controller')
    names = r.stdout.split()
    assert {'lambda', 'torque_limit', 'enabled'} <= set(names)
    assert r.stdout.startswith('  ')


def test_param_on_a_missing_node_says_node_not_found():
    r = shimmy('param', 'get', '/no_such_node', 'k', '--timeout', '1')
    assert (r.returncode, r.stderr.strip()) == (1, 'Node not found')


def test_shimmy_plant_is_the_plant_executable_with_ros_args(spinner):
    proc = subprocess.Popen(SHIMMY + ['plant', '--ros-args', '-p', 'k:=30000',
                                      '-r', '__node:=plant_cli'],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        r = None
        for _ in range(3):
            r = shimmy('param', 'get', '/plant_cli', 'k', '--timeout', '10')
            if r.returncode == 0:
                break
            time.sleep(1)
        assert r.stdout.strip() == 'Double value is: 30000.0', r.stderr
    finally:
        proc.terminate()
        out, _ = proc.communicate(timeout=20)
    assert proc.returncode in (0, -15), out
    assert 'Traceback' not in out


def test_rig_runs_for_duration_and_prints_a_summary():
    r = shimmy('rig', '--ros-args', '-p', 'duration:=2.5', '-p', 'lambda:=573.9',
               '-p', 'record:=false', timeout=120)
    assert r.returncode == 0, r.stderr
    out = r.stdout
    assert 'shimmy rig: 2.500 s simulated in 2500 steps' in out
    assert 'lambda=573.9' in out and 'k=60000' in out
    assert 'final amplitudes' in out and 'growth err' in out
    line = next(ln for ln in out.splitlines() if ln.startswith('last segment'))
    growth = float(line.split('measured growth')[1].split()[0])
    assert growth == pytest.approx(-1.367, rel=0.1)
    # the verdict is the measurement's, over the segment measured; the model beside it
    assert ': stable (shimmy decays); model -1.3673 1/s' in line and ' over 0.000 to ' in line


def test_a_rigs_recorder_is_discovered_in_well_under_fast_dds_default_3_s(tmp_path):
    """
    The rig steps once its recorder has matched its topics: ~0.5 s later, not ~3 s later.

    Run without this suite's profile in the environment: the executable sets its own
    (:mod:`shimmy_ros.nodes.discovery`; without it 6 of 6 start-ups here took 2.9 s).
    """
    env = {k: v for k, v in os.environ.items() if k not in PROFILE_VARIABLES}
    for _ in range(2):
        r = subprocess.run(SHIMMY + ['rig', '--ros-args', '-p', 'duration:=0.2', '-p',
                                     f'output:={tmp_path / "first.mcap"}'],
                           capture_output=True, text=True, timeout=120, env=env)
        assert r.returncode == 0, r.stderr
        stamps = {what: float(m.group(1)) for what in ('recording', FIRST_STEP)
                  for m in [re.search(rf'\[(\d+\.\d+)\] \[\w+\]: {what}', r.stderr)]}
        assert stamps[FIRST_STEP] - stamps['recording'] < 2.0, r.stderr


def test_unknown_command_is_a_usage_error():
    r = shimmy('fly')
    assert r.returncode == 2 and 'unknown command' in r.stderr


@pytest.mark.parametrize('sig', ['SIGINT', 'SIGTERM'])
def test_executables_end_cleanly_on_a_signal_while_stepping(sig):
    import signal
    for exe in ('plant', 'rig'):
        proc = subprocess.Popen(SHIMMY + [exe, '--ros-args', '-p', 'duration:=0',
                                          '-p', 'record:=false'],
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        time.sleep(2.0)
        proc.send_signal(getattr(signal, sig))
        out, _ = proc.communicate(timeout=20)
        assert proc.returncode == 0, out
        assert 'Traceback' not in out, out
