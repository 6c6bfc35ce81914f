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
The package under the real ROS 2 tools, as a ROS user drives it.

That is: colcon build, ros2 run, ros2 launch (Python and XML), ros2 param / topic / service,
and shimmy param beside them.

Needs the `ros2` command line: from ../shared/ros2-jazzy-tools (`.ci/run` installs it into
the venv when that folder is there) or a ROS 2 Jazzy install. Skipped, with that reason,
where neither exists.
"""
from concurrent.futures import ThreadPoolExecutor
import json
import os
from pathlib import Path
import re
import shutil
import subprocess
import sys
import time

from conftest import report_json
import pytest
from shimmy_ros.linear.linearise import shimmy_eigenvalue
from shimmy_ros.model.parameters import ShimmyParams
from support import Proc, SHIMMY
import yaml

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
LAM = 573.9


def _tool(name):
    here = BIN / name
    return str(here) if here.exists() else shutil.which(name)


ROS2, COLCON = _tool('ros2'), _tool('colcon')
pytestmark = pytest.mark.skipif(
    ROS2 is None or COLCON is None,
    reason='the ros2 command line or colcon is not installed here: run '
           '../shared/ros2-jazzy-tools/install .venv/bin/python (as .ci/run does), or '
           'source a ROS 2 Jazzy install')


@pytest.fixture(scope='module')
def ws(tmp_path_factory):
    """Build this package with colcon; return the environment of its sourced install/setup.bash."""
    top = tmp_path_factory.mktemp('ws')
    env = dict(os.environ)
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(
        p for p in (env.get('AMENT_PREFIX_PATH'), sys.prefix) if p)
    r = subprocess.run([COLCON, 'build', '--base-paths', str(ROOT), '--build-base',
                        str(top / 'build'), '--install-base', str(top / 'install')],
                       cwd=top, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    out = subprocess.run(['bash', '-c', f'source {top}/install/setup.bash && env -0'],
                         env=env, capture_output=True, timeout=60).stdout
    built = dict(kv.split('=', 1) for kv in out.decode().split('\0') if '=' in kv)
    built['PATH'] = f'{BIN}{os.pathsep}{built.get("PATH", "")}'
    ws = {'env': built, 'share': top / 'install' / 'shimmy_ros' / 'share' / 'shimmy_ros'}
    yield ws
    ros2(ws, 'daemon', 'stop')   # the CLI's daemon of this test domain: not left behind


def ros2(ws, *args, timeout=60):
    return subprocess.run([ROS2, *args], env=ws['env'], capture_output=True, text=True,
                          timeout=timeout)


def start(ws, *args):
    """``ros2 ARGS`` running in a process group of its own: a stop reaches its children."""
    return Proc([ROS2, *args], env=ws['env'], group=True)


def wait_for_node(ws, name, timeout=30.0):
    """Until the CLI's daemon (which ros2 param asks) sees the node."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        r = ros2(ws, 'node', 'list')
        if name in r.stdout.split():
            return True
        time.sleep(0.5)
    return False


def test_colcon_build_and_ros2_pkg_executables(ws):
    r = ros2(ws, 'pkg', 'executables', 'shimmy_ros')
    assert r.returncode == 0, r.stderr
    for exe in ('plant', 'controller', 'rig', 'recorder', 'replay', 'foxglove'):
        assert f'shimmy_ros {exe}' in r.stdout
    for f in ('rig.launch.py', 'rig.launch.xml', 'replay.launch.py'):
        assert (ws['share'] / 'launch' / f).exists()
    layout = json.loads((ws['share'] / 'config' / 'foxglove' / 'shimmy.json').read_text())
    assert 'configById' in layout and 'layout' in layout


def test_ros2_run_foxglove_serves_and_ends_cleanly(ws):
    bridge = start(ws, 'run', 'shimmy_ros', 'foxglove', '--ros-args', '-p', 'port:=0')
    try:
        assert wait_for_node(ws, '/foxglove'), bridge.stop()
        r = ros2(ws, 'param', 'get', '/foxglove', 'host')
        assert 'String value is: 127.0.0.1' in r.stdout, r.stdout + r.stderr
    finally:
        log = bridge.stop()
    assert bridge.returncode == 0 and 'Traceback' not in log, log
    assert re.search(r'Foxglove WebSocket on ws://127\.0\.0\.1:\d+', log), log


def test_ros2_launch_rig_with_foxglove_starts_the_bridge(ws):
    launch = start(ws, 'launch', 'shimmy_ros', 'rig.launch.py', 'record:=false',
                   'foxglove:=true', 'port:=0')
    try:
        # the whole rig up (a stop while the plant is still importing is not this test's
        # subject: its KeyboardInterrupt would be printed as a traceback)
        for node in ('/foxglove', '/plant', '/controller'):
            assert wait_for_node(ws, node), launch.stop()
    finally:
        log = launch.stop()
    assert launch.returncode == 0 and 'Traceback' not in log, log
    assert re.search(r'\[foxglove-\d+\]: process has finished cleanly', log), log


def test_ros2_run_plant_with_a_parameters_file_and_the_topic_service_param_tools(ws, tmp_path):
    plant = start(ws, 'run', 'shimmy_ros', 'plant', '--ros-args', '--params-file',
                  str(ws['share'] / 'config' / 'shimmy.yaml'), '-p', 'k:=30000')
    try:
        assert wait_for_node(ws, '/plant'), plant.stop()
        r = ros2(ws, 'topic', 'echo', '--once', '/joint_states', 'sensor_msgs/msg/JointState')
        assert r.returncode == 0 and 'fork_steer' in r.stdout, r.stdout + r.stderr
        hz = start(ws, 'topic', 'hz', '/fork_rate')
        # its third report (one a second, once it has messages), not a fixed wait
        end = time.monotonic() + 30.0
        while time.monotonic() < end and hz.output.count('average rate') < 3:
            time.sleep(0.1)
        rates = [float(x) for x in re.findall(r'average rate: ([\d.]+)', hz.stop())]
        assert rates and 900 < rates[-1] < 1100, rates
        r = ros2(ws, 'service', 'call', '/plant/reset', 'std_srvs/srv/Trigger')
        assert r.returncode == 0 and 'success=True' in r.stdout, r.stdout + r.stderr
        r = ros2(ws, 'param', 'dump', '/plant')
        assert r.returncode == 0, r.stderr
        dump = tmp_path / 'plant.yaml'
        dump.write_text(r.stdout)
        assert yaml.safe_load(r.stdout)['/plant']['ros__parameters']['k'] == 30000.0
        r = ros2(ws, 'param', 'load', '/plant', str(dump))
        assert r.returncode == 0 and 'Set parameter k successful' in r.stdout, r.stdout
    finally:
        out = plant.stop()
    assert 'Traceback' not in out, out
    # the dump is a parameters file a plant starts from
    plant = start(ws, 'run', 'shimmy_ros', 'plant', '--ros-args', '--params-file', str(dump))
    try:
        assert wait_for_node(ws, '/plant'), plant.stop()
        r = ros2(ws, 'param', 'get', '/plant', 'k')
        assert 'Double value is: 30000.0' in r.stdout, r.stdout + r.stderr
    finally:
        out = plant.stop()
    assert 'refused' not in out and 'Traceback' not in out, out


def test_ros2_launch_rig_closes_the_loop_tunes_live_and_stops_cleanly(ws, tmp_path):
    out_file = tmp_path / 'launched.mcap'
    launch = start(ws, 'launch', 'shimmy_ros', 'rig.launch.py', f'lambda:={LAM}',
                   'delta0:=0.05', f'output:={out_file}')
    try:
        assert wait_for_node(ws, '/controller'), launch.stop()
        # the plant steps once controller and recorder have matched, which on a loaded
        # machine can take seconds: the 4 s at the first lambda count from its first state
        first = ros2(ws, 'topic', 'echo', '--once', '/joint_states',
                     'sensor_msgs/msg/JointState', timeout=60)   # typed: waits for it
        assert first.returncode == 0, first.stdout + first.stderr + launch.stop()
        time.sleep(4.0)
        r = ros2(ws, 'param', 'set', '/controller', 'lambda', '1000.0')
        assert r.stdout.strip() == 'Set parameter successful', r.stdout + r.stderr
        r = ros2(ws, 'param', 'set', '/plant', 'sigma', '0.0')   # refused, with the reason
        # the real tool's words for a refusal, on stderr (its exit code is 0 even then)
        assert r.stderr.startswith('Setting parameter failed: Parameter sigma out of range'), \
            r.stdout + r.stderr
        time.sleep(4.0)
    finally:
        log = launch.stop()
    assert launch.returncode == 0 and 'Traceback' not in log, log
    for name in ('plant', 'controller', 'recorder'):
        assert re.search(rf'\[{name}-\d+\]: process has finished cleanly', log), log
    data = report_json(out_file)
    assert data['complete'] and data['states_before_first'] == 0
    lost = data['lost_messages']
    # the reliable monitor topics lose nothing; the control topics are best effort by design
    # (a late sample is worse than none for the loop), and the recorder's copy of them may
    # lose a few when the machine is loaded (CI: 128 of ~9000 fork_rate once)
    assert not lost.get('/joint_states') and not lost.get('/tyre_force'), lost
    states = data['control_loop']['answered'] + data['control_loop']['missed']
    assert all(n < 0.05 * states for n in lost.values()), lost
    by_lam = {s['parameters']['lambda']: s for s in data['segments'] if s['measured']}
    for lam in (LAM, 1000.0):
        model = shimmy_eigenvalue(ShimmyParams(), lam)
        assert by_lam[lam]['measured']['ok'], data['segments']
        # (real time over DDS: a busy machine lags the answer and damps less, -1.07 against
        # -1.37 1/s once under the whole suite's load, as test_nodes saw too)
        assert by_lam[lam]['measured']['growth'] == pytest.approx(model.real, rel=0.25)


def test_ros2_launch_xml_front_end_and_show_args(ws):
    r = ros2(ws, 'launch', 'shimmy_ros', 'rig.launch.py', '--show-args')
    assert r.returncode == 0 and "'lambda':" in r.stdout and 'Damping gain' in r.stdout
    assert "'namespace':" in r.stdout and "'params_file':" in r.stdout
    assert "'foxglove':" in r.stdout
    launch = start(ws, 'launch', 'shimmy_ros', 'rig.launch.xml', 'lambda:=200.0',
                   'record:=false', 'namespace:=xmlrig')
    try:
        assert wait_for_node(ws, '/xmlrig/controller'), launch.stop()
        r = ros2(ws, 'param', 'get', '/xmlrig/controller', 'lambda')
        assert 'Double value is: 200.0' in r.stdout, r.stdout + r.stderr
        assert wait_for_node(ws, '/xmlrig/plant')
        assert '/xmlrig/recorder' not in ros2(ws, 'node', 'list').stdout.split()
    finally:
        log = launch.stop()
    assert launch.returncode == 0 and 'Traceback' not in log, log


#: the calls, stage by stage: those of a stage change nothing another of it reads (refused
#: sets change nothing), so they run at once; a stage starts when the one before has ended
CALLS = [[('get', '/controller', 'lambda'), ('set', '/plant', 'sigma', '0.0'),
          ('set', '/plant', 'rate_hz', '500.0'), ('set', '/controller', 'lambda', 'abc'),
          ('get', '/plant', 'nope'), ('describe', '/plant', 'k'),
          ('describe', '/plant', 'tyre_model'), ('list', '/controller'),
          ('get', '/nobody', 'k')],
         [('set', '/controller', 'lambda', '300.0')],
         [('get', '/controller', 'lambda')]]
#: pairs of calls (ros2 param, shimmy param) running at once: each is a process start-up
PAIRS_AT_ONCE = 3


def _both(ws, call) -> tuple:
    """(ros2 param's, shimmy param's) (exit code, stdout, stderr) of one call, run at once."""
    pair = [subprocess.Popen(cmd + ['param', *call], env=ws['env'], text=True,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE)
            for cmd in ([ROS2], SHIMMY)]
    outs = [p.communicate(timeout=60) for p in pair]
    return tuple((p.returncode, out, err) for p, (out, err) in zip(pair, outs))


def test_shimmy_param_says_what_ros2_param_says(ws):
    """Its README promise: same words on stdout and stderr, same exit codes."""
    launch = start(ws, 'launch', 'shimmy_ros', 'rig.launch.py', 'record:=false')
    try:
        assert wait_for_node(ws, '/controller'), launch.stop()
        with ThreadPoolExecutor(PAIRS_AT_ONCE) as pool:
            for stage in CALLS:
                for call, (real, ours) in zip(stage, pool.map(lambda c: _both(ws, c), stage)):
                    assert ours == real, call
    finally:
        launch.stop()


ROS2_RUN_TEST = """
def test_a_controller_started_by_ros2_run(shimmy_rig):
    shimmy_rig.start_process(['ros2', 'run', 'shimmy_ros', 'controller', '--ros-args',
                              '-p', 'lambda:=573.9', '-p', 'use_sim_time:=true'])
    run = shimmy_rig.run(4.0)
    run.assert_answered()
    run.assert_growth(lam=573.9)
    assert run.segments[0].parameters['lambda'] == 573.9   # read from the running node
"""


def test_the_pytest_fixture_takes_a_controller_by_ros2_run(ws, tmp_path):
    (tmp_path / 'test_ros2_run.py').write_text(ROS2_RUN_TEST)
    r = subprocess.run([sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider',
                        'test_ros2_run.py'], cwd=tmp_path, env=ws['env'], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0 and '1 passed' in r.stdout, r.stdout[-3000:] + r.stderr[-2000:]


def _installed(ws, package):
    r = ros2(ws, 'pkg', 'prefix', package)
    return r.returncode == 0


def test_ros2_launch_rviz_true_without_rviz_says_so_and_the_rig_runs(ws):
    if _installed(ws, 'rviz2') and _installed(ws, 'robot_state_publisher'):
        pytest.skip('RViz is installed here: test_ros2_launch_rviz_true_shows_the_rig runs it')
    launch = start(ws, 'launch', 'shimmy_ros', 'rig.launch.py', 'record:=false', 'rviz:=true')
    try:
        for node in ('/plant', '/controller'):
            assert wait_for_node(ws, node), launch.stop()
    finally:
        log = launch.stop()
    assert launch.returncode == 0 and 'Traceback' not in log, log
    assert 'rviz:=true:' in log and 'not installed here' in log, log
    assert (ws['share'] / 'urdf' / 'shimmy_rig.urdf').exists()
    assert (ws['share'] / 'config' / 'rviz' / 'shimmy.rviz').exists()


def test_ros2_launch_rviz_true_shows_the_rig(ws):
    if not (_installed(ws, 'rviz2') and _installed(ws, 'robot_state_publisher')):
        pytest.skip('RViz (rviz2) and robot_state_publisher are not installed here (a full ROS '
                    '2 Jazzy install has them): nothing to show the rig in')
    launch = start(ws, 'launch', 'shimmy_ros', 'rig.launch.py', 'record:=false', 'rviz:=true')
    try:
        assert wait_for_node(ws, '/robot_state_publisher'), launch.stop()
        r = ros2(ws, 'topic', 'echo', '--once', '/tf', timeout=30)
        assert 'fork' in r.stdout and 'carriage' in r.stdout, r.stdout + r.stderr
    finally:
        launch.stop()
