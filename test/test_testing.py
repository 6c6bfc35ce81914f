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
The pytest plugin as a user meets it: test files outside this repository, run by pytest.

Every file here is written to a temporary folder and run by pytest in a subprocess, so
nothing of ``test/`` (no conftest) is imported: the ``shimmy_rig`` fixture comes from the
installed package's entry point alone. The user guide's example must pass as it is printed
from a clean ``pip install`` in a new venv, the broken controllers must fail with their
reasons, two identical tests must write identical recordings (also side by side under
``-n 2``), and nothing may be left running.
"""
from pathlib import Path
import re
import subprocess
import sys
import time
from xml.etree import ElementTree

from clean_install import clean_venv
import pytest
from shimmy_ros.testing import harness

ROOT = Path(__file__).resolve().parents[1]
GUIDE = ROOT / 'docs' / 'testing.md'   # the user guide's chapter on the fixture
MARKER = 'shimmy-hang-marker'

BROKEN = '''
"""Controllers that must fail, each with its reason."""
import signal
import subprocess
import sys
import time

import pytest
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from std_msgs.msg import Float64

LAM = 573.9


class Broken(Node):
    def __init__(self, gain=LAM, dead_after=None, delay=0.0, hang_after=None, answer=None):
        super().__init__('broken_damper')
        self.gain, self.dead_after = gain, dead_after
        self.delay, self.hang_after, self.answer = delay, hang_after, answer
        self.pub = self.create_publisher(Float64, 'steer_torque', qos_profile_sensor_data)
        self.create_subscription(Float64, 'fork_rate', self.on_rate, qos_profile_sensor_data)

    def on_rate(self, msg):
        now = self.get_clock().now().nanoseconds * 1e-9
        if self.dead_after is not None and now > self.dead_after:
            return
        if self.hang_after is not None and now > self.hang_after:
            time.sleep(3600)
        if self.delay:
            time.sleep(self.delay)
        torque = -self.gain * msg.data if self.answer is None else self.answer
        self.pub.publish(Float64(data=torque))


def test_wrong_sign(shimmy_rig):
    shimmy_rig.add_node(Broken(gain=-LAM))
    shimmy_rig.run(3.0).assert_growth(lam=LAM)


def test_dead_after_one_second(shimmy_rig):
    shimmy_rig.add_node(Broken(dead_after=1.0))
    shimmy_rig.run(5.0).assert_answered()


@pytest.mark.shimmy_rig(answer_timeout=0.005)
def test_too_slow(shimmy_rig):
    shimmy_rig.add_node(Broken(delay=0.02))
    shimmy_rig.run(0.1).assert_answered()


@pytest.mark.shimmy_rig(timeout=3)
def test_hangs(shimmy_rig):
    shimmy_rig.add_node(Broken(hang_after=0.5))
    shimmy_rig.run(5.0)


def test_nan_torque(shimmy_rig):
    shimmy_rig.add_node(Broken(answer=float('nan')))
    shimmy_rig.run(1.0).assert_answered()


def test_huge_torque(shimmy_rig):
    shimmy_rig.add_node(Broken(answer=1e300))
    shimmy_rig.run(1.0).assert_decays()


@pytest.mark.parametrize('seconds', [0, -1, float('nan'), 'one'])
def test_bad_run_length(shimmy_rig, seconds):
    shimmy_rig.add_node(Broken())
    shimmy_rig.run(seconds)


def test_unknown_parameter(shimmy_rig):
    shimmy_rig.set_parameters(nope=1.0)


@pytest.mark.shimmy_rig(timeout=20)
def test_an_executable_that_exits_at_once(shimmy_rig):
    shimmy_rig.start_process([sys.executable, '-c', 'import sys; sys.exit(3)'], name='quits')
    shimmy_rig.run(1.0)


HANG = ("import signal, subprocess, sys, time; signal.signal(signal.SIGINT, signal.SIG_IGN); "
        "subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(600)', "
        "'MARKER-child']); time.sleep(600)")


@pytest.mark.shimmy_rig(timeout=3)
def test_an_executable_that_never_joins_and_ignores_sigint(shimmy_rig):
    shimmy_rig.start_process([sys.executable, '-c', HANG, 'MARKER'], name='hang')
    shimmy_rig.run(1.0)
'''.replace('MARKER', MARKER)

TWINS = '''
"""Two identical tests: their recordings must be identical, byte for byte."""
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from std_msgs.msg import Float64


class Damper(Node):
    def __init__(self):
        super().__init__('controller')
        self.declare_parameter('lambda', 300.0)
        self.pub = self.create_publisher(Float64, 'steer_torque', qos_profile_sensor_data)
        self.create_subscription(Float64, 'fork_rate', self.on_rate, qos_profile_sensor_data)

    def on_rate(self, msg):
        lam = self.get_parameter('lambda').value
        self.pub.publish(Float64(data=-lam * msg.data))


def twin(rig):
    rig.add_node(Damper())
    first = rig.run(2.0)
    rig.set_parameters('controller', {'lambda': 600.0})
    rig.kick(delta0=0.02)
    second = rig.run(2.0)
    for stretch in (first, second):
        stretch.assert_answered()
        assert stretch.loop.published == stretch.loop.answered + stretch.loop.missed
    second.assert_growth(lam=600.0)


def test_twin_a(shimmy_rig):
    twin(shimmy_rig)


def test_twin_b(shimmy_rig):
    twin(shimmy_rig)
'''


BETWEEN = '''
"""Issue 36: the fixture between stretches, and a refusal that must not poison the session."""
import os
import signal
import sys

import pytest
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from std_msgs.msg import Float64

LAM = 573.9
CONTROLLER = (
    "import rclpy; from rclpy.node import Node; from std_msgs.msg import Float64; "
    "from rclpy.qos import qos_profile_sensor_data as q; rclpy.init(); n = Node('controller'); "
    "pub = n.create_publisher(Float64, 'steer_torque', q); "
    "n.create_subscription(Float64, 'fork_rate', lambda m: pub.publish(Float64(data=-573.9 * "
    "m.data)), q); rclpy.spin(n)")


class MyDamper(Node):
    def __init__(self):
        super().__init__('my_damper')
        self.declare_parameter('gain', 0.0)
        self.pub = self.create_publisher(Float64, 'steer_torque', qos_profile_sensor_data)
        self.create_subscription(Float64, 'fork_rate', self.on_rate, qos_profile_sensor_data)

    def on_rate(self, msg):
        self.pub.publish(Float64(data=-self.get_parameter('gain').value * msg.data))


@pytest.mark.shimmy_rig(kk=1.0)
def test_a_refused_marker(shimmy_rig):
    pass


@pytest.mark.shimmy_rig(k=-5.0)
def test_a_refused_value(shimmy_rig):
    pass


@pytest.mark.parametrize('timeout', [pytest.param(t, marks=pytest.mark.shimmy_rig(timeout=t))
                                     for t in (0, -5, float('nan'), 'abc')])
def test_a_refused_timeout(shimmy_rig, timeout):
    pass


@pytest.mark.shimmy_rig(30000.0)
def test_a_positional_marker_argument(shimmy_rig):
    pass


def test_each_stretch_is_measured_alone_and_a_users_node_cuts(shimmy_rig):
    node = shimmy_rig.add_node(MyDamper())
    first = shimmy_rig.run(3.0)
    first.assert_growth(lam=0.0)
    shimmy_rig.set_parameters(node, gain=LAM)
    second = shimmy_rig.run(3.0)
    assert second.segments[0].t_start == pytest.approx(3.0, abs=2e-3)
    assert second.segments[0].changed == {'my_damper/gain': [0.0, LAM]}
    second.assert_growth(lam=LAM)
    third = shimmy_rig.run(3.0)              # no change: still its own seconds only
    assert third.segments[0].t_start == pytest.approx(6.0, abs=2e-3)
    third.assert_growth(lam=LAM)


def test_parameters_and_a_kick_before_the_first_run(shimmy_rig):
    shimmy_rig.set_parameters(k=70000.0)
    shimmy_rig.kick(delta0=0.02)
    node = shimmy_rig.add_node(MyDamper())
    shimmy_rig.set_parameters(node, gain=LAM)
    stretch = shimmy_rig.run(3.0)
    assert stretch.plant['k'] == 70000.0 and abs(stretch.delta[0]) > 0.015
    stretch.assert_growth(lam=LAM)


@pytest.mark.shimmy_rig(timeout=20)
def test_a_controller_process_killed_mid_test(shimmy_rig):
    proc = shimmy_rig.start_process([sys.executable, '-c', CONTROLLER], name='ctl')
    shimmy_rig.run(1.0).assert_answered()
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    shimmy_rig.run(1.0).assert_answered()


@pytest.mark.shimmy_rig(timeout=5)
def test_a_stretch_longer_than_the_timeout(shimmy_rig):
    shimmy_rig.add_node(MyDamper())
    shimmy_rig.run(100000.0)
'''


def guide_example() -> str:
    """Return the user guide's complete test file, as printed."""
    text = GUIDE.read_text()
    start = text.index('A complete test file, as you would copy it (`test_my_damper.py`):')
    block = re.search(r'```python\n(.*?)```', text[start:], re.S)
    return block.group(1)


def run_pytest(python, folder: Path, files: dict, *options) -> dict:
    """Write ``files`` into ``folder``, run pytest there; {test name: failure text or ''}."""
    for name, text in files.items():
        (folder / name).write_text(text)
    xml = folder / 'report.xml'
    cmd = [str(python), '-m', 'pytest', '-q', '-p', 'no:cacheprovider', f'--junitxml={xml}',
           f'--basetemp={folder / "tmp"}', *options, *files]
    done = subprocess.run(cmd, cwd=folder, capture_output=True, text=True, timeout=600)
    assert xml.exists(), done.stdout + done.stderr
    out = {}
    for case in ElementTree.parse(xml).getroot().iter('testcase'):
        failure = case.find('failure')
        if failure is None:
            failure = case.find('error')
        out[case.get('name')] = '' if failure is None else failure.get('message', '') + \
            (failure.text or '')
    return out


def alive(marker: str) -> list:
    ps = subprocess.run(['ps', '-eo', 'pid,args'], capture_output=True, text=True).stdout
    return [line for line in ps.splitlines() if marker in line and 'ps -eo' not in line]


def test_broken_controllers_fail_with_their_reasons_and_leave_nothing_running(tmp_path):
    t0 = time.monotonic()
    results = run_pytest(sys.executable, tmp_path, {'test_broken.py': BROKEN})
    # the one that exits at once is said at once, not after its 20 s wait (with the others'
    # waits: 3 + 3 + 3 s and a few seconds of start-up each)
    assert time.monotonic() - t0 < 60
    wrong = results['test_wrong_sign']
    assert 'the model says -1.36' in wrong and ('grows at +' in wrong or 'about +' in wrong)
    dead = results['test_dead_after_one_second']
    assert re.search(r'(39\d\d) of 4999 states unanswered', dead), dead
    assert 'the last answer came at t = 1.0' in dead
    slow = results['test_too_slow']
    assert re.search(r'(\d+) of \1 states unanswered within 5 ms', slow), slow
    hang = results['test_hangs']
    assert 'did not reach t = 5.000 s within the timeout of 3 s' in hang, hang
    assert 'it is at t = 0.5' in hang
    never = results['test_an_executable_that_never_joins_and_ignores_sigint']
    assert 'no controller in the loop after 3 s' in never and 'fork_rate' in never, never
    assert alive(MARKER) == []
    nan = results['test_nan_torque']
    assert re.search(r'all (\d+) states were answered, but \1 of the answers were not finite '
                     r'numbers \(NaN or inf\): the plant dropped them', nan), nan
    huge = results['test_huge_torque']
    assert re.search(r'the state became non-finite and was reset \d+ times', huge), huge
    for arg in ('0', '-1', 'nan', 'one'):
        bad = results[f'test_bad_run_length[{arg}]']
        assert 'run(seconds): a number of simulated seconds > 0' in bad, (arg, bad)
    assert "/plant has no parameter 'nope'" in results['test_unknown_parameter']
    quits = results['test_an_executable_that_exits_at_once']
    assert 'a process ended before the loop closed' in quits and 'exited with code 3' in quits


DELAYED = '''
"""Issue 39: a user's controller with the loop's delay, and with lost answers."""
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from std_msgs.msg import Float64

LAM = 573.9


class MyDamper(Node):
    def __init__(self):
        super().__init__('my_damper')
        self.pub = self.create_publisher(Float64, 'steer_torque', qos_profile_sensor_data)
        self.create_subscription(Float64, 'fork_rate', self.on_rate, qos_profile_sensor_data)

    def on_rate(self, msg):
        self.pub.publish(Float64(data=-LAM * msg.data))


def test_with_a_delay(shimmy_rig):
    shimmy_rig.add_node(MyDamper())
    shimmy_rig.set_parameters(loop_delay=0.06)
    run = shimmy_rig.run(4.0)
    run.assert_growth(lam=LAM, rel=0.01)
    assert run.injected() == 'injected: loop_delay 60 ms'


def test_with_lost_answers(shimmy_rig):
    shimmy_rig.add_node(MyDamper())
    shimmy_rig.set_parameters(loop_delay=0.06, answer_loss=0.6, loop_seed=3)
    shimmy_rig.run(4.0).assert_growth(lam=LAM, rel=0.001, abs_=0.0001)
'''


def test_the_fixture_between_stretches_and_after_a_refusal(tmp_path):
    """Issue 36: each refusal fails its own test only; stretches, early sets, failure texts."""
    results = run_pytest(sys.executable, tmp_path, {'test_between.py': BETWEEN,
                                                    'test_delayed.py': DELAYED})
    # issue 39: the delay is in the model the growth is checked against; what was injected
    # is in the failure text
    assert results['test_with_a_delay'] == '', results['test_with_a_delay']
    lost = results['test_with_lost_answers']
    assert 'injected: loop_delay 60 ms, 60% of the answers lost (loop_seed 3)' in lost, lost
    assert 'kk' in results['test_a_refused_marker'], results
    assert 'k must be > 0 [N/m], got -5.0' in results['test_a_refused_value'], results
    # issue 45: each timeout refused with its reason, where it was given (not 60 s, not
    # setitimer's error); a positional argument is not ignored
    for arg, said in (('0', 'got 0'), ('-5', 'got -5'), ('nan', 'got nan'),
                      ('abc', "a number, got 'abc'")):
        refused = results[f'test_a_refused_timeout[{arg}]']
        assert '@pytest.mark.shimmy_rig(timeout=...): the timeout' in refused and \
            said in refused and 'itimer' not in refused, (arg, refused)
    positional = results['test_a_positional_marker_argument']
    assert 'takes keyword arguments only' in positional and '30000.0' in positional, positional
    for name in ('test_each_stretch_is_measured_alone_and_a_users_node_cuts',
                 'test_parameters_and_a_kick_before_the_first_run'):
        assert results[name] == '', (name, results[name])
    killed = results['test_a_controller_process_killed_mid_test']
    assert 'exited with code -9 (log ' in killed and 'ctl.log' in killed, killed
    assert 'states unanswered' in killed
    longer = results['test_a_stretch_longer_than_the_timeout']
    assert 'the controller answered up to the last step: the stretch is longer than the ' \
        'timeout allows' in longer, longer
    assert 'blocks its callback' not in longer


def test_identical_tests_write_identical_recordings_side_by_side(tmp_path):
    results = run_pytest(sys.executable, tmp_path, {'test_twins.py': TWINS,
                                                    'test_my_damper.py': guide_example()},
                         '-n', '2')
    assert set(results.values()) == {''}, results
    a, b = (tmp_path / 'tmp').rglob('test_twin_a0/shimmy/shimmy.mcap'), \
        (tmp_path / 'tmp').rglob('test_twin_b0/shimmy/shimmy.mcap')
    a, b = next(a).read_bytes(), next(b).read_bytes()
    assert len(a) > 50_000 and a == b


def test_the_plugin_works_from_a_clean_pip_install(tmp_path, tmp_path_factory):
    """The guide's test file, as printed, passes where the package is only pip-installed."""
    python = clean_venv(tmp_path_factory)
    work = tmp_path / 'elsewhere'
    work.mkdir()
    results = run_pytest(python, work, {'test_my_damper.py': guide_example()})
    assert set(results) == {'test_damps_at_the_models_rate',
                            'test_below_the_critical_gain_shimmy_grows',
                            'test_kicked_again_on_a_softer_spring',
                            'test_an_executable_controller'} and set(results.values()) == {''}, \
        results


def test_the_timeout_alarm_is_the_timeout_when_rclpy_wraps_it(monkeypatch):
    """
    An alarm that rings inside rclpy's C++ comes back as pybind11's RuntimeError: a timeout.

    Seen under load: "RuntimeError: Unable to convert call argument '0' to Python object"
    instead of the fixture's timeout text.
    """
    monkeypatch.setattr(harness, 'ALARM_SLACK_S', 0.05)

    class Rig:
        timeout = 0.0

        def _timeout_text(self, target):
            return f'waited for {target:g} s'
    with pytest.raises(harness.RigTimeout, match='waited for 3 s'):
        with harness.RigHarness._alarm(Rig(), 3.0):
            try:
                time.sleep(5.0)
            except harness.RigTimeout:   # what pybind11 makes of it
                raise RuntimeError('Unable to convert call argument') from None
