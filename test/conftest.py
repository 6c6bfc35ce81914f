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
Test session set-up: a ROS domain of its own, loopback-only discovery, rclpy helpers.

The domain id is chosen before rclpy is imported, by taking an exclusive lock on
/tmp/shimmy_ros_domain_<id>.lock (:mod:`shimmy_ros.testing.domains`, as the plugin's
fixture does for each test): two test sessions running at once on one machine never share
a domain, so their nodes never see each other.
"""
from contextlib import contextmanager
import os
import sys
import threading
import time

# before numpy is imported by anything: one BLAS thread (see shimmy_ros/__init__.py)
for _var in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_var, '1')
# bytecode cached as Python caches it by default (__pycache__, ignored by git), in this
# process and the ones the tests start: with PYTHONDONTWRITEBYTECODE set (as on this
# machine) each of the suite's several hundred Python processes (the rig, the shimmy
# command, ros2, pytest in pytest) compiled this package, the ROS command line and the test
# files from source again: 4.5% of the suite's CPU, by py-spy over the whole run
sys.dont_write_bytecode = False
os.environ.pop('PYTHONDONTWRITEBYTECODE', None)


def _claim_domain():
    from shimmy_ros.testing.domains import claim_domain  # no ROS import
    return claim_domain()


def _announce_often():
    from shimmy_ros.nodes.discovery import announce_often  # no ROS import
    announce_often()


#: held until the session ends
_DOMAIN = _claim_domain()
os.environ['ROS_DOMAIN_ID'] = str(_DOMAIN.domain_id)
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('RCUTILS_LOGGING_BUFFERED_STREAM', '1')
_announce_often()   # as the executables do: Fast DDS participants announced every 0.5 s

from hypothesis import HealthCheck, Phase, settings  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
import rclpy  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from shimmy_ros.nodes.qos import RECORD_QOS_RELIABLE  # noqa: E402

#: tests that measure the rig against the wall clock (rates, latencies, answered states,
#: windows of real time) or start many ROS processes at once. Under pytest-xdist they are
#: one group (``--dist loadgroup``): one worker runs them one after another, each one rerun
#: up to twice if it fails (a stall of this shared VM), while the other workers run the rest
#: at idle priority (SCHED_IDLE), on whatever CPU the real-time tests leave.
REALTIME_MODULES = {'test_cli', 'test_foxglove', 'test_hosts', 'test_loop', 'test_nodes',
                    'test_processes', 'test_recording', 'test_robustness', 'test_ros_tools',
                    'test_wild_replays', 'test_bad_outputs',
                    # lockstep, but each step's answer is waited for 100 ms of wall time, and
                    # two of its tests run two rigs side by side (-n 2) themselves
                    'test_testing', 'test_fixture_limits'}
#: fixtures that run nodes in this process: their tests are real-time ones wherever they are
REALTIME_FIXTURES = {'spinner', 'loop', 'single_threaded', 'rig_file', 'shimmy_rig'}
#: module fixtures that cost seconds to tens of seconds of computing (a design and its
#: self-check, the damper's plane, orbits, the guide's recordings): under xdist each worker
#: that runs a test taking one makes it again, so a module's computing tests that take one
#: are a group of their own, run by one worker (a design was made twice a run: 45 CPU-s)
SHARED_FIXTURES = {'designed', 'plane', 'lambda_curve', 'workdir', 'free_orbits', 'saturated',
                   'free_rig'}


#: Hypothesis's profiles (HYPOTHESIS_PROFILE=long for a long run): ``ci``, the default, a few
#: examples each, drawn the same way every run (a failure reproduces; the suite keeps its
#: time; the regression cases are the tests' @example), a failure reported as found, not
#: shrunk (shrinking a failure of a command taking 0.3 s took minutes); ``long``, many, new
#: ones each run, shrunk to the simplest (keep it as an @example). A test sets only what
#: differs (a share of max_examples where its examples are dear).
settings.register_profile('ci', max_examples=10, deadline=None, derandomize=True,
                          print_blob=True, suppress_health_check=[HealthCheck.too_slow],
                          phases=(Phase.explicit, Phase.reuse, Phase.generate))
settings.register_profile('long', max_examples=400, deadline=None, derandomize=False,
                          print_blob=True, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get('HYPOTHESIS_PROFILE', 'ci'))


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.module.__name__ in REALTIME_MODULES or \
                REALTIME_FIXTURES.intersection(item.fixturenames):
            item.add_marker(pytest.mark.realtime)
            item.add_marker(pytest.mark.xdist_group('realtime'))
            item.add_marker(pytest.mark.flaky(reruns=2, reruns_delay=10))
        elif SHARED_FIXTURES.intersection(item.fixturenames):
            item.add_marker(pytest.mark.xdist_group(f'shares-{item.module.__name__}'))


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_protocol(item, nextitem):
    """
    Under xdist, run a computing test at idle priority and a real-time test at normal.

    An idle-priority process runs only when no other wants the CPU, and gives it up at once
    when one wakes (SCHED_IDLE: the plant's 1 ms slots, a lockstep answer's wait): the
    computing tests fill the CPU the real-time ones leave, and never delay them. The policy
    is the thread's; the processes and threads a test starts inherit it.
    """
    if os.environ.get('PYTEST_XDIST_WORKER'):
        realtime = item.get_closest_marker('realtime') is not None
        os.sched_setscheduler(0, os.SCHED_OTHER if realtime else os.SCHED_IDLE,
                              os.sched_param(0))


def pytest_terminal_summary(terminalreporter):
    """
    Say where and why each rerun test failed before its rerun.

    pytest-rerunfailures names a rerun test only; a failure that a rerun hides would
    otherwise leave no trace to tell a stall of the machine from a race of the test.
    """
    reruns = terminalreporter.stats.get('rerun', [])
    if reruns:
        terminalreporter.section('why the rerun tests failed first')
    for report in reruns:
        crash = getattr(report.longrepr, 'reprcrash', None)
        where = f'{crash.path}:{crash.lineno}: ' if crash else ''
        said = crash.message if crash else (str(report.longrepr).splitlines() or [''])[-1]
        terminalreporter.write_line(f'{report.nodeid}: {where}{said}'[:2000])


@pytest.fixture(scope='session')
def ros():
    """Initialise rclpy once for the session."""
    rclpy.init()
    yield
    rclpy.try_shutdown()


@pytest.fixture(autouse=True)
def _rclpy_down_for_the_shimmy_rig(request):
    """
    Put the worker's session rclpy (:func:`ros`) down for a test of the shimmy_rig fixture.

    The fixture initialises rclpy itself, in a domain of its own, and refuses to start where
    it is up already (as in a user's suite); under xdist a worker may have run a test of
    ``ros`` before. It is brought up again after, for the tests that follow.
    """
    was_up = 'shimmy_rig' in request.fixturenames and rclpy.ok()
    if was_up:
        rclpy.shutdown()
    yield
    if was_up and not rclpy.ok():
        rclpy.init()


class Spinner:
    """An executor spun from the test thread."""

    def __init__(self, executor):
        self.executor = executor
        self.nodes = []

    def add(self, node):
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def spin_until(self, predicate, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.01)
        return predicate()

    def wait_future(self, future, timeout: float = 10.0):
        assert self.spin_until(future.done, timeout), 'service call timed out'
        return future.result()

    def close(self):
        self.executor.shutdown()
        for node in self.nodes:
            node.destroy_node()


@pytest.fixture
def spinner(ros):
    """
    Spin nodes under the executables' own executor (spin.make_executor: the EventsExecutor).

    It answers every state on a loaded machine, where rclpy's SingleThreadedExecutor, with a
    plant, a controller and a probe in one process, misses some and the physics drifts.
    """
    from shimmy_ros.nodes.spin import make_executor
    s = Spinner(make_executor()[0])
    yield s
    s.close()


@pytest.fixture
def single_threaded(ros):
    """
    Spin nodes under rclpy's SingleThreadedExecutor.

    For a storm of service calls within one process: the EventsExecutor of rclpy 7.1.6 takes
    a burst of requests late enough that the services' keep-last queues drop some.
    """
    s = Spinner(SingleThreadedExecutor())
    yield s
    s.close()


@pytest.fixture
def loop(spinner):
    """Return the spinner, by the name the loop tests use for it."""
    return spinner


class JointProbe(Node):
    """Collects joint_states: stamp [s], y, delta, delta_dot, torque."""

    def __init__(self, name='probe', topic='joint_states', **kwargs):
        super().__init__(name, **kwargs)
        self.rows = []
        self.create_subscription(JointState, topic, self._cb, RECORD_QOS_RELIABLE)

    def _cb(self, msg):
        s = msg.header.stamp
        self.rows.append((s.sec + 1e-9 * s.nanosec, msg.position[0], msg.position[1],
                          msg.velocity[1], msg.effort[1]))

    def array(self):
        return np.array(self.rows)


def spin_sim_for(spinner, probe, seconds):
    """
    Spin until `probe` (a JointProbe) has `seconds` more of simulated time.

    Waiting on simulated rather than wall time keeps a test's windows the same length on a
    loaded machine, where the real-time plant falls behind.
    """
    assert spinner.spin_until(lambda: probe.rows, 10.0), 'no joint_states arrived'
    t_end = probe.rows[-1][0] + seconds
    assert spinner.spin_until(lambda: probe.rows[-1][0] >= t_end, 10.0 * seconds + 10.0)


@contextmanager
def background(spinner):
    """Spin the executor in a thread (for subprocesses talking to in-process nodes)."""
    stop = threading.Event()

    def loop():
        while not stop.is_set():
            spinner.executor.spin_once(timeout_sec=0.01)
    th = threading.Thread(target=loop, daemon=True)
    th.start()
    try:
        yield
    finally:
        stop.set()
        th.join(5)


def record_rig(folder) -> tuple:
    """Record a 3 s run of the rig as a user makes it: `shimmy rig` (recorder in a process)."""
    import subprocess
    import sys
    out = folder / 'run.mcap'
    r = subprocess.run([sys.executable, '-m', 'shimmy_ros.cli.main', 'rig', '--ros-args',
                        '-p', 'duration:=3', '-p', f'output:={out}'],
                       capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    assert out.exists(), r.stdout + r.stderr
    return out, r.stdout


@pytest.fixture(scope='session')
def rig_file(tmp_path_factory):
    """
    Record one 3 s rig run, shared by the tests that read a recording: (path, stdout).

    A test of the run's own timing records one of its own (:func:`record_rig`): a rerun of
    it then measures a new run, where this one would hand it the same run again.
    """
    return record_rig(tmp_path_factory.mktemp('rig'))


def report_json(path, *args) -> dict:
    """`shimmy report FILE --json [ARGS]` run as a user runs it (exit 0 asserted), parsed."""
    import json
    import subprocess
    import sys
    r = subprocess.run([sys.executable, '-m', 'shimmy_ros.cli.main', 'report', str(path),
                        '--json', *args],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)
