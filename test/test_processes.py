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

"""Processes come and go: a controller killed and restarted, SIGTERM, a second plant."""
import asyncio
from pathlib import Path
import signal
import subprocess
import sys
import time
import warnings

from conftest import report_json
import numpy as np
import pytest
from rclpy.parameter import Parameter
from shimmy_ros.linear.linearise import shimmy_eigenvalue
from shimmy_ros.model.parameters import ShimmyParams
from shimmy_ros.nodes.launch_signals import signal_children_without_reaping
from shimmy_ros.nodes.plant import PlantNode
from shimmy_ros.nodes.recorder import RecorderNode
from shimmy_ros.nodes.rig import FIRST_STEP
from shimmy_ros.recording.bag_reader import bag_info
from support import Proc, SHIMMY, stop_all

LAM = 573.9


def _controller():
    return subprocess.Popen(SHIMMY + ['controller', '--ros-args', '-p', f'lambda:={LAM}'],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def test_controller_killed_and_restarted_open_loop_between_and_the_report_shows_it(
        loop, tmp_path):
    spinner = loop   # the executables' executor: every state answered while a controller is
    out = tmp_path / 'gone.mcap'
    rec = spinner.add(RecorderNode(parameter_overrides=[Parameter('output', value=str(out))]))
    plant = spinner.add(PlantNode(parameter_overrides=[Parameter('delta0', value=0.05)]))
    ctl = _controller()
    try:
        assert spinner.spin_until(lambda: plant.scheduler.answered > 100, 30.0), 'no answers'
        spinner.spin_for(3.0)
        ctl.send_signal(signal.SIGKILL)   # gone without a word: the torque times out
        ctl.wait(10)
        spinner.spin_for(2.5)
        assert plant.torque_timed_out and plant.applied_torque() == 0.0
        last_answer = plant.torque_time   # [s] simulated: the killed controller's last
        ctl = _controller()
        assert spinner.spin_until(lambda: not plant.torque_timed_out, 30.0), 'not back'
        first_answer = plant.torque_time   # [s] the restarted one's first
        spinner.spin_for(3.5)
    finally:
        ctl.kill()
        ctl.wait(10)
    plant.timer.cancel()
    spinner.spin_for(0.2)
    rec.close()
    segs = report_json(out)['segments']
    p = ShimmyParams()
    closed, open_ = shimmy_eigenvalue(p, LAM), shimmy_eigenvalue(p, 0.0)
    kinds = [(s['parameters']['lambda'], bool(s['note'])) for s in segs]
    # ... open loop until the first answer, closed, open (killed), closed (restarted)
    i = kinds.index((LAM, False))
    assert kinds[i:i + 3] == [(LAM, False), (0.0, True), (LAM, False)], kinds
    first, gone, back = segs[i:i + 3]
    assert 'controller gone' in gone['note'] and gone['predicted']['re'] == \
        pytest.approx(open_.real, abs=1e-9)
    # from the last answer to the first of the restarted controller, as the plant saw them
    # (how long a process takes to start and be discovered is the machine's, not asserted);
    # the recorder stamps on arrival, the plant in simulated time: they differ by the loop's
    # lateness, far less than the torque_timeout (0.5 s) a boundary at the timeout would be off
    assert gone['t_end'] - gone['t_start'] == pytest.approx(first_answer - last_answer, abs=0.1)
    assert gone['t_end'] - gone['t_start'] > 2.0
    for s in (first, back):
        assert s['measured']['ok'] and s['measured']['quality'] > 0.95, s
        assert s['measured']['growth'] == pytest.approx(closed.real, rel=0.05), s
    r = subprocess.run(SHIMMY + ['report', str(out)], capture_output=True, text=True,
                       timeout=60)
    assert f'segment {i + 2}: no steer_torque: controller gone, open loop' in r.stdout


def _exit_code_when_signalled_after_its_end() -> int:
    """
    Return the exit code asyncio reports for a child signalled after it ended by itself.

    A terminal's Ctrl-C under ``ros2 launch``, made certain: the child has ended (a zombie)
    and its watcher has not yet reaped it when the signal is sent. A SafeChildWatcher reaps
    from the event loop, so the loop is kept from running until then.
    """
    async def run() -> int:
        loop = asyncio.get_running_loop()
        watcher = asyncio.SafeChildWatcher()
        watcher.attach_loop(loop)
        asyncio.set_child_watcher(watcher)
        try:
            ended = loop.create_future()

            class Child(asyncio.SubprocessProtocol):
                def process_exited(self):
                    ended.set_result(None)

            transport, _ = await loop.subprocess_exec(Child, sys.executable, '-c', 'pass')
            stat = Path(f'/proc/{transport.get_pid()}/stat')
            deadline = time.monotonic() + 30.0
            while stat.read_text().rsplit(')', 1)[1].split()[0] != 'Z':
                assert time.monotonic() < deadline, 'the child did not end'
                time.sleep(0.01)   # not awaited: the watcher must not reap it yet
            transport.send_signal(signal.SIGINT)
            await asyncio.wait_for(ended, 30.0)
            code = transport.get_returncode()
            transport.close()
            return code
        finally:
            asyncio.set_child_watcher(None)
            watcher.close()
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', DeprecationWarning)   # the watchers, from 3.12 on
        return asyncio.run(run())


@pytest.mark.skipif(sys.platform != 'linux', reason='reads /proc for the zombie state')
def test_ros2_launch_signalling_a_node_that_ended_reports_its_exit_code(monkeypatch):
    transport = asyncio.base_subprocess.BaseSubprocessTransport
    for name in ('send_signal', 'terminate', 'kill'):   # restored after the test
        monkeypatch.setattr(transport, name, getattr(transport, name))
    if sys.version_info < (3, 13):
        # the bug the fix is for (CPython gh-87744): the poll in Popen.send_signal reaps it
        assert _exit_code_when_signalled_after_its_end() == 255
    assert signal_children_without_reaping() == (sys.version_info < (3, 13))
    assert _exit_code_when_signalled_after_its_end() == 0


def crashed(stderr: str) -> bool:
    """Say if a process's stderr shows an exception: its own, or one the executor logged."""
    # the executor logs an exception raised inside a callback as
    # "[FATAL] ... Exception in 'timers' callback:" and "Error occurred at: File ..."
    return any(s in stderr for s in ('Traceback', 'FATAL', 'Exception in', 'Error occurred'))


@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGINT])
def test_a_signal_ends_every_executable_cleanly(tmp_path, sig):
    out = tmp_path / 'term.mcap'
    procs = {name: subprocess.Popen(SHIMMY + [name] + args, stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True)
             for name, args in (('recorder', ['--ros-args', '-p', f'output:={out}']),
                                ('plant', []), ('controller', []))}
    time.sleep(4.0)
    for p in procs.values():
        assert p.poll() is None
        p.send_signal(sig)
    for name, p in procs.items():
        stdout, stderr = p.communicate(timeout=30)
        assert p.returncode == 0 and not crashed(stderr), (name, stderr)
    info = bag_info(out)
    assert info['complete'] and info['messages'] > 1000
    rig = Proc(SHIMMY + ['rig', '--ros-args', '-p', 'duration:=0', '-p',
                         f'output:={tmp_path / "rig.mcap"}'])
    rig.wait_for(FIRST_STEP, timeout=60)
    time.sleep(2.0)   # two seconds of the loop: a segment whose growth is measured
    rig.signal(sig)
    output = rig.wait(timeout=60)
    assert rig.returncode == 0 and 'growth err' in output and not crashed(output), output
    assert bag_info(tmp_path / 'rig.mcap')['complete']


def test_a_second_plant_of_the_same_name_is_told_it_collides():
    plants = [Proc(SHIMMY + ['plant']), Proc(SHIMMY + ['plant'])]
    told_line = 'another node named /plant is running'
    end = time.monotonic() + 60.0   # discovery of the other: seconds on a loaded machine
    while time.monotonic() < end and not any(told_line in p.output for p in plants):
        time.sleep(0.1)
    outs = stop_all(plants)
    told = [o for o in outs if told_line in o]
    assert told, outs
    assert 'ROS_DOMAIN_ID' in told[0] and '__ns:=' in told[0]


def test_a_recorder_restarted_on_a_new_file_both_files_whole_and_the_late_start_named(
        spinner, tmp_path):
    plant = spinner.add(PlantNode())
    files = [tmp_path / 'first.mcap', tmp_path / 'second.mcap']
    for path in files:
        rec = subprocess.Popen(SHIMMY + ['recorder', '--ros-args', '-p', f'output:={path}'],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        assert spinner.spin_until(
            lambda: plant.pub_joint_states.get_subscription_count() >= 1, 20.0)
        spinner.spin_for(2.5)
        rec.send_signal(signal.SIGINT)
        while rec.poll() is None:
            spinner.spin_for(0.1)
        assert rec.returncode == 0, rec.stderr.read()
        assert spinner.spin_until(
            lambda: plant.pub_joint_states.get_subscription_count() == 0, 10.0)
    for path in files:
        data = report_json(path)
        assert data['complete'] and data['segments'][0]['measured']['ok']
    # the second file starts well into the plant's run, and says so
    assert data['states_before_first'] > 2000
    r = subprocess.run(SHIMMY + ['report', str(files[1])], capture_output=True, text=True,
                       timeout=60)
    assert 'before the recorder matched the plant' in r.stdout


def _group_left(pgid: int) -> list:
    """Return the processes of a group still running (zombies waiting to be reaped left out)."""
    left = []
    for stat in Path('/proc').glob('[0-9]*/stat'):
        try:
            fields = stat.read_text().rsplit(')', 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid and fields[0] != 'Z':
            left.append(int(stat.parent.name))
    return left


def test_a_rig_killed_with_sigkill_takes_its_recorder_and_its_file_holds_one_run(tmp_path):
    """Issue 36: the orphaned recorder went on, and recorded the next rig into the file."""
    killed, after = tmp_path / 'killed.mcap', tmp_path / 'after.mcap'
    rig = Proc(SHIMMY + ['rig', '--ros-args', '-p', 'duration:=0', '-p', f'output:={killed}'],
               group=True)
    rig.wait_for(FIRST_STEP, timeout=60)
    time.sleep(2.0)
    assert len(_group_left(rig.proc.pid)) == 2           # the rig and its recorder
    rig.proc.kill()                                       # SIGKILL, as the OOM killer sends
    rig.proc.wait(timeout=10)
    end = time.monotonic() + 5.0
    while _group_left(rig.proc.pid) and time.monotonic() < end:
        time.sleep(0.1)
    assert not _group_left(rig.proc.pid), rig.output
    assert 'is gone: ending as at Ctrl-C' in rig.output
    size = killed.stat().st_size
    second = Proc(SHIMMY + ['rig', '--ros-args', '-p', 'duration:=2', '-p', f'output:={after}'])
    assert 'recording: ' in second.wait(timeout=90)
    assert killed.stat().st_size == size                  # nothing of the second run in it
    data = report_json(killed)
    assert data['plant_runs'] == 1 and len(data['segments']) == 1, data['segments']


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_a_signal_to_the_rigs_pid_alone_ends_it_and_its_recorder_at_once(tmp_path, sig):
    """Issue 45: to the pid alone (not the group) it took 3.1 s; SIGHUP gave rc -1, no summary."""
    out = tmp_path / 'alone.mcap'
    rig = Proc(SHIMMY + ['rig', '--ros-args', '-p', 'duration:=0', '-p', f'output:={out}'],
               group=True)
    rig.wait_for(FIRST_STEP, timeout=60)
    time.sleep(1.5)
    t0 = time.monotonic()
    rig.proc.send_signal(sig)                 # the rig's pid alone: its recorder is not told
    output = rig.wait(timeout=60)
    took = time.monotonic() - t0
    assert rig.returncode == 0 and 'growth err' in output and not crashed(output), output
    assert took < 2.5, f'{took:.2f} s to end'   # 3.1 s when the recorder waited for its own
    assert bag_info(out)['complete'] and not _group_left(rig.proc.pid)


def _plant(*params) -> Proc:
    """Start a plant that waits for its controller and the recorder (every state in the file)."""
    args = ['-p', 'wait_for_matches:=2'] + [a for p in params for a in ('-p', p)]
    return Proc(SHIMMY + ['plant', '--ros-args'] + args)


def test_a_plant_restarted_beside_a_recorder_that_stayed_has_its_own_parameters(tmp_path):
    """Issue 45: run 2 was reported with run 1's parameters (k 60000, the relaxed tyre)."""
    from shimmy_ros.recording.run import load_run
    out = tmp_path / 'two.mcap'
    rec = Proc(SHIMMY + ['recorder', '--ros-args', '-p', f'output:={out}'])
    ctl = Proc(SHIMMY + ['controller', '--ros-args', '-p', 'lambda:=300.0'])
    plant = _plant()
    try:
        plant.wait_for('plant running', timeout=30)
        time.sleep(3.0)
        plant.proc.kill()   # SIGKILL: the recorder and the controller stay up
        plant.proc.wait(timeout=10)
        time.sleep(1.5)
        plant = _plant('k:=30000.0', 'tyre_model:=magic_formula', 'delta0:=0.05')
        plant.wait_for('plant running', timeout=30)
        time.sleep(2.5)
    finally:
        stop_all([plant, ctl, rec])
    first, second = (load_run(out, run_number=n) for n in (1, 2))
    assert len(first.plant_runs) == 2, first.plant_runs
    assert (first.initial[('plant', 'k')], first.initial[('plant', 'tyre_model')]) == \
        (60000.0, 'relaxed')
    assert first.initial[('controller', 'lambda')] == second.initial[('controller', 'lambda')] \
        == 300.0
    # each run's loop line is its own plant's last report: states answered, a latency
    assert first.loop['answered'] > 1000 and second.loop['answered'] > 500, \
        (first.loop, second.loop)
    assert first.loop['steps'] > second.loop['steps'] > 0
    data = report_json(out, '--run', '2')
    if ('plant', 'k') not in second.initial:
        # the second plant's latched start_parameters did not reach the recorder (seen now
        # and then here, an open defect): never run 1's parameters, but "unknown", said
        assert 'unknown' in second.parameters_note and data['parameters_unknown'], \
            (second.parameters_note, data.get('parameters_unknown'))
        return
    assert (second.initial[('plant', 'k')], second.initial[('plant', 'tyre_model')],
            second.initial[('plant', 'delta0')]) == (30000.0, 'magic_formula', 0.05)
    assert not second.parameters_note
    p = ShimmyParams(k=30000.0, tyre_model='magic_formula')
    assert data['segments'][0]['predicted']['re'] == \
        pytest.approx(shimmy_eigenvalue(p, 300.0).real, abs=1e-6)


def test_a_second_rig_in_the_domain_is_refused_in_one_line_and_the_first_runs_on(tmp_path):
    """Issue 45: rig B beside rig A: both ran, each plant took both controllers' torques."""
    from shimmy_ros.recording.run import load_run
    a, b = tmp_path / 'a.mcap', tmp_path / 'b.mcap'
    first = Proc(SHIMMY + ['rig', '--ros-args', '-p', 'duration:=4', '-p', f'output:={a}'])
    first.wait_for('plant running', timeout=60)   # A's nodes are up (1.5 s in the issue)
    second = Proc(SHIMMY + ['rig', '--ros-args', '-p', 'duration:=2', '-p', f'output:={b}',
                            '-p', 'k:=30000.0'])
    out = second.wait(timeout=60)
    assert second.returncode == 2 and len(out.splitlines()) == 1, out
    assert 'another rig is running in ROS domain' in out and '/plant' in out and \
        'ROS_DOMAIN_ID=' in out and 'Traceback' not in out, out
    assert not b.exists()   # refused before anything was begun
    assert 'recording: ' in first.wait(timeout=90) and first.returncode == 0, first.output
    data = report_json(a)
    # losses are real ones (best effort under load), not two writers' numbers: 3567035
    assert data['plant_runs'] == 1 and all(n < 400 for n in data['lost_messages'].values()), \
        data
    counts = {t.topic: t.count for t in bag_info(a)['topics']}
    # one controller's answers: one torque per fork rate (12093 against 6747 states in the
    # issue), and none came to the plant unasked (the other controller's)
    assert counts['/steer_torque'] <= counts['/fork_rate'], counts
    loop = load_run(a).loop
    assert loop['answered'] > 0 and loop['extra_torques'] == 0, loop


def test_two_plants_at_once_are_two_channels_never_one_run(tmp_path):
    """Issue 45: both plants' states were read as one run, and 'lost' 3567035 fork_rates."""
    from mcap.reader import make_reader
    from shimmy_ros.recording.run import load_run
    out = tmp_path / 'both.mcap'
    rec = Proc(SHIMMY + ['recorder', '--ros-args', '-p', f'output:={out}'])
    plants = [Proc(SHIMMY + ['plant']), Proc(SHIMMY + ['plant', '--ros-args', '-p', 'k:=30000.0'])]
    try:
        for p in plants:
            p.wait_for('plant running', timeout=30)
        time.sleep(3.0)
    finally:
        stop_all(plants + [rec])
    with open(out, 'rb') as fh:
        summary = make_reader(fh).get_summary()
    channels = [ch for ch in summary.channels.values() if ch.topic == '/joint_states']
    assert len(channels) == 2 and len({ch.metadata['publisher_gid'] for ch in channels}) == 2
    r = subprocess.run(SHIMMY + ['report', str(out)], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2 and 'channels of joint states at the same time' in r.stderr and \
        '--channel ID' in r.stderr, r.stdout + r.stderr
    ks, loops = set(), []
    for ch in channels:
        run = load_run(out, channel=ch.id)
        assert len(run.plant_runs) == 1 and run.lost == {}, (run.plant_runs, run.lost)
        assert np.all(np.diff(run.t) > 0)   # one plant's states, never interleaved
        ks.add(run.initial[('plant', 'k')])
        loops.append(run.loop['steps'])
    assert ks == {60000.0, 30000.0}
    # each its own plant's loop report (/diagnostics a channel per publisher), not one for both
    assert len(set(loops)) == 2 and min(loops) > 0, loops


def test_of_two_rigs_that_start_at_once_the_later_gives_way(ros):
    """
    Of two rigs started at the same instant, one runs.

    Each heard the other's start message: both were
    refused ('another rig is running') where neither ran (1 of 3 tries). The later gives way.
    """
    import rclpy
    from rclpy.node import Node
    from shimmy_ros.nodes.graph import refuse_second_rig
    from shimmy_ros.nodes.start_parameters import publish_start_parameters
    first = Node('rig')
    first_pub, first_event = publish_start_parameters(first)
    time.sleep(0.01)
    second = Node('rig')
    second_pub, second_event = publish_start_parameters(second)
    try:
        refuse_second_rig(first, first_event, listen_s=2.0)   # the other is later: it runs
        with pytest.raises(SystemExit, match='another rig is running'):
            refuse_second_rig(second, second_event, listen_s=5.0)
    finally:
        for node in (first, second):
            node.destroy_node()
    assert rclpy.ok()
