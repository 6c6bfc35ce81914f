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
The simulated rig in lockstep around a controller under test, in the test's own process.

:class:`RigHarness` is what the ``shimmy_rig`` fixture gives a test. It owns a plant
(:class:`shimmy_ros.nodes.plant.PlantNode`, ``real_time_factor`` 0: each step waits for the
answer to the state before it), an executor, the processes a test starts, and the run's
recording, written by the plant itself (:mod:`shimmy_ros.recording.lockstep`: simulated time,
the same bytes from run to run). A test adds its controller (:meth:`RigHarness.add_node` for a
node object in this process, :meth:`RigHarness.start_process` for an executable), runs
stretches of simulated time (:meth:`RigHarness.run`), and between them sets parameters
(:meth:`RigHarness.set_parameters`) or kicks the plant (:meth:`RigHarness.kick`).
"""
from __future__ import annotations

import contextlib
import os
from pathlib import Path
import signal
import subprocess
import threading
import time
from typing import Optional

from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
from shimmy_ros import names
from shimmy_ros.model.start import START
from shimmy_ros.nodes.children import interrupt_and_wait
from shimmy_ros.nodes.plant import PlantNode
from shimmy_ros.nodes.spin import make_executor
from shimmy_ros.recording.report import segments
from shimmy_ros.recording.run_data import clipped, run_from_states
from shimmy_ros.testing import limits
from shimmy_ros.testing.parameters import ParameterAccess
from shimmy_ros.testing.stretch import Loop, Stretch

#: longest wait for a controller to subscribe to fork_rate and publish steer_torque [s]
START_TIMEOUT_S = 30.0
#: after a process's controller has matched, how long its side gets to see the plant [s]
PROCESS_SETTLE_S = 0.5
#: how long a stopped process gets to end on SIGINT before it is killed [s]
STOP_TIMEOUT_S = 5.0
#: how long past the timeout the alarm waits for a callback that never returns [s]: the
#: plant takes no step past the timeout and the spin loop stops there; only a callback
#: that blocks (the controller's) is still running then
ALARM_SLACK_S = 1.0


class RigTimeout(AssertionError):
    """A stretch did not finish within the fixture's timeout (wall clock)."""


class RigHarness(ParameterAccess):
    """
    The plant in lockstep and everything a test starts around it.

    ``workdir``: where the recording (``shimmy.mcap``) and the processes' logs go;
    ``plant_parameters``: the plant's parameters at start-up (any of the table's,
    read-only ones too: ``rate_hz``, ``tyre_model``, ...); ``timeout``: the longest wall
    time one :meth:`run` may take [s].
    """

    def __init__(self, workdir: Path, plant_parameters: Optional[dict] = None,
                 timeout: float = 60.0):
        self.workdir = Path(workdir)
        self.workdir.mkdir(parents=True, exist_ok=True)
        self.timeout = limits.timeout_seconds(timeout, 'RigHarness(timeout=...)')
        #: the longest wait for the controller at the first run() [s]
        self.start_timeout = min(START_TIMEOUT_S, self.timeout)
        self.path = self.workdir / 'shimmy.mcap'
        overrides = dict(plant_parameters or {})
        overrides.setdefault('real_time_factor', 0.0)
        if overrides['real_time_factor'] == 1.0:
            raise ValueError('the shimmy_rig fixture runs in lockstep: real_time_factor 1.0 '
                             '(real time) is for the rig')
        self.plant = PlantNode(autostart=False, history=10_000_000, parameter_overrides=[
            Parameter(k, value=v) for k, v in overrides.items()] + [
            Parameter('use_sim_time', value=True)])
        self.executor = make_executor()[0]
        self.executor.add_node(self.plant)
        self.nodes: list = []
        self.processes: list = []
        self.loop_ready = False
        self.initial: dict = {}   #: {(node, name): value} when the loop started
        self._clients: dict = {}  #: parameter clients of nodes in other processes
        self._logs: list = []
        self._wall_start = time.monotonic()   #: when the stretch running now began (wall)
        self._stretch_start = 0.0             #: and where (simulated time) [s]
        self._changes_seen = 0                #: parameter changes up to the last stretch

    # ------------------------------------------------------------------ the controller
    def add_node(self, node: Node, use_sim_time: bool = True) -> Node:
        """Spin ``node`` (a controller, an observer, ...) with the plant, in this process."""
        if use_sim_time:
            node.set_parameters([Parameter('use_sim_time', value=True)])
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def start_process(self, cmd: list, env: Optional[dict] = None,
                      name: Optional[str] = None) -> subprocess.Popen:
        """
        Start an executable (``ros2 run pkg node ...`` or any command) in the test's domain.

        Its output goes to ``workdir/NAME.log``; it is stopped (SIGINT, then SIGKILL) with its
        whole process group when the test ends. Pass ``--ros-args -p use_sim_time:=true`` if
        the node uses ROS time: in lockstep /clock is simulated time.
        """
        name = name or Path(str(cmd[0])).name
        log = open(self.workdir / f'{name}.log', 'w')
        self._logs.append(log)
        full_env = dict(os.environ, **(env or {}))
        full_env['ROS_DOMAIN_ID'] = str(self.plant.context.get_domain_id())
        full_env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        full_env.setdefault('PYTHONUNBUFFERED', '1')
        proc = subprocess.Popen([str(c) for c in cmd], stdin=subprocess.DEVNULL, stdout=log,
                                stderr=subprocess.STDOUT, env=full_env, start_new_session=True)
        proc.log_path = self.workdir / f'{name}.log'   # type: ignore[attr-defined]  # its log
        self.processes.append(proc)
        return proc

    # ------------------------------------------------------------------ between stretches
    def kick(self, delta0: Optional[float] = None, y0: Optional[float] = None,
             **start: float) -> None:
        """
        Put the plant back at a start state, as ``/plant/reset`` does: any full state.

        ``delta0`` [rad], ``y0`` [m], and ``y_dot0`` [m/s], ``delta_dot0`` [rad/s], ``Y0`` [N]
        (:mod:`shimmy_ros.model.start`); those not given keep the plant's values. They are
        set as the plant's parameters first, all five in one set, so the recording has one
        parameter change here, at the stamp of the kick, and the report starts one segment
        at the kick (naming the values that changed; none, for a kick to the same state).
        """
        unknown = set(start) - set(START)
        if unknown:
            raise ValueError(f'kick: {", ".join(sorted(unknown))} is not a part of the start '
                             f'state (one of {", ".join(START)})')
        given = {**start, **({'delta0': delta0} if delta0 is not None else {}),
                 **({'y0': y0} if y0 is not None else {})}
        values = self.plant.values
        # the whole start state in one set: one cut, at the kick's stamp, even where no
        # value changed (the state did)
        self.set_parameters_at_once(names.PLANT, {name: float(given.get(name, values[name]))
                                                  for name in START}, changed_only=False)
        self.plant.reset()

    # ------------------------------------------------------------------ running
    def run(self, seconds: float) -> Stretch:
        """
        Run ``seconds`` of simulated time and return what happened in them.

        The first stretch waits for the controller (it must subscribe to ``fork_rate`` and
        publish ``steer_torque``). Fails (:class:`RigTimeout`) when the stretch takes more than
        the fixture's timeout of wall time.
        """
        # numpy's numbers too; 1e308 refused, and less than a step
        seconds = limits.run_seconds(seconds, self.plant.sim.dt)
        if not self.loop_ready:
            self._wait_for_the_loop()
        t_start = self.plant.sim.time
        before = self._counts()
        done = Future()
        wall = self._wall_start = time.monotonic()
        self._stretch_start = t_start
        with self._alarm(t_start + seconds):
            self.plant.run_until(t_start + seconds, lambda: done.set_result(True),
                                 wall_deadline=wall + self.timeout)
            self._spin_future(done, t_start + seconds)
            if not self.plant.finished:   # stopped at the deadline
                raise RigTimeout(self._timeout_text(t_start + seconds))
            self._drain_last_answer()
        wall = time.monotonic() - wall
        assert self.plant.recording is not None   # the harness records every run
        self.plant.recording.flush()
        return self._stretch(t_start, before, wall)

    def _wait_for_the_loop(self) -> None:
        """Wait until plant and controller see each other; then start the recording."""
        plant = self.plant

        def matched() -> bool:
            return plant.pub_fork_rate.get_subscription_count() >= 1 and \
                plant.sub_steer_torque.get_publisher_count() >= 1
        if not self._spin_until(lambda: matched() or self._exited(), self.start_timeout) or \
                not matched():
            raise AssertionError(self._no_loop_text())
        if self.processes:
            self._spin_until(lambda: False, PROCESS_SETTLE_S)
        snapshots = {**self._remote_snapshots(), **self._snapshots()}
        plant.record_to(self.path, snapshots)
        snapshots[plant.get_fully_qualified_name()] = dict(plant.values)
        self.initial = {(full.rsplit('/', 1)[-1], k): v for full, values in snapshots.items()
                        for k, v in values.items()}
        self.loop_ready = True

    def _exited(self) -> bool:
        """Say if a process the test started has ended (it will never be the controller)."""
        return any(p.poll() is not None for p in self.processes)

    def _no_loop_text(self) -> str:
        plant = self.plant
        missing = []
        if plant.pub_fork_rate.get_subscription_count() < 1:
            missing.append('nothing subscribes to fork_rate (the plant publishes it best '
                           'effort: a reliable subscription never matches; use '
                           'rclpy.qos.qos_profile_sensor_data)')
        if plant.sub_steer_torque.get_publisher_count() < 1:
            missing.append('nothing publishes steer_torque (std_msgs/Float64)')
        dead = [f'{" ".join(p.args)} exited with code {p.returncode} (log {p.log_path}: '
                f'{_tail(p.log_path)})' for p in self.processes if p.poll() is not None]
        when = ': a process ended before the loop closed' if dead else \
            f' after {self.start_timeout:g} s'
        return f'no controller in the loop{when}: ' + '; '.join(missing + dead)

    def _counts(self) -> tuple:
        s, plant = self.plant.scheduler, self.plant
        return s.published, s.answered, s.missed, plant.bad_torque_msgs, plant.state_resets

    def _spin_future(self, done: Future, target: float) -> None:
        deadline = time.monotonic() + self.timeout
        while not done.done():
            left = deadline - time.monotonic()
            if left <= 0:
                raise RigTimeout(self._timeout_text(target))
            self.executor.spin_until_future_complete(done, timeout_sec=min(left, 1.0))

    def _drain_last_answer(self) -> None:
        """Wait (answer_timeout at most) for the answer to the stretch's last state."""
        sched = self.plant.scheduler
        self._spin_until(lambda: sched.pending_since is None, sched.answer_timeout)

    def _timeout_text(self, target: float) -> str:
        sim = self.plant.sim
        last = self.plant.torque_time
        answer = 'no answer yet' if last is None else f'the last answer came at t = {last:.3f} s'
        head = (f'the rig did not reach t = {target:.3f} s within the timeout of '
                f'{self.timeout:g} s wall time: it is at t = {sim.time:.3f} s; {answer}')
        wall = time.monotonic() - self._wall_start
        ran = sim.time - self._stretch_start
        if last is not None and sim.time - last <= max(0.01, 10 * sim.dt) and ran > 0:
            # the controller kept answering: the stretch is longer than the timeout allows
            speed = ran / max(wall, 1e-9)
            need = (target - self._stretch_start) / speed
            return (f'{head}, so the controller answered up to the last step: the stretch is '
                    f'longer than the timeout allows (at {speed:.1f} simulated s per wall s '
                    f'it needs about {need:.0f} s of wall time); give '
                    '@pytest.mark.shimmy_rig(timeout=...) or the ini option '
                    'shimmy_rig_timeout more, or run a shorter stretch')
        return f'{head}. A controller that blocks its callback blocks the loop' + \
            ''.join(f'; {said}' for said in self._exits())

    @contextlib.contextmanager
    def _alarm(self, target: float):
        """Interrupt a callback that never returns, at the timeout (main thread only)."""
        if threading.current_thread() is not threading.main_thread():
            yield
            return

        rang = []

        def ring(_signum, _frame):
            rang.append(self._timeout_text(target))
            raise RigTimeout(rang[0])
        previous = signal.signal(signal.SIGALRM, ring)
        signal.setitimer(signal.ITIMER_REAL, self.timeout + ALARM_SLACK_S)
        try:
            yield
        except RigTimeout:
            raise
        except Exception as exc:
            # rclpy's C++ turns an exception raised while it converts a callback's
            # argument into "RuntimeError: Unable to convert call argument": still ours
            if rang:
                raise RigTimeout(rang[0]) from exc
            raise
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)

    def _spin_until(self, predicate, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > end:
                return False
            self.executor.spin_once(timeout_sec=0.01)
        return True

    def _spin_for(self, predicate, timeout: float, what: str) -> None:
        if not self._spin_until(predicate, timeout):
            raise AssertionError(f'waited {timeout:g} s for {what}')

    # ------------------------------------------------------------------ the stretch
    def _stretch(self, t_start: float, before: tuple, wall: float) -> Stretch:
        plant = self.plant
        published, answered, missed, dropped, resets = (a - b for a, b in
                                                        zip(self._counts(), before))
        lat = plant.scheduler.latency.summary()
        loop = Loop(published=published, answered=answered, missed=missed,
                    last_answer_s=plant.torque_time, latency_p50_ms=1e3 * lat['p50'],
                    latency_p99_ms=1e3 * lat['p99'], latency_max_ms=1e3 * lat['max'],
                    wall_s=wall, answer_timeout_s=plant.scheduler.answer_timeout,
                    dropped_torques=dropped, state_resets=resets)
        t_end = plant.sim.time
        # measured over the stretch alone: a segment that began in an earlier stretch is cut
        # at this one's start
        run = self._run_data()
        # the changes since the last stretch ended are what changed at this one's start; its
        # states are those stamped after t_start (the one stamped t_start is the last of the
        # stretch before, and a kick between them changed the state after it was published)
        part = clipped(run, t_start + 0.5 * plant.sim.dt, t_end, earlier=self._changes_seen)
        self._changes_seen = len(run.changes)
        return Stretch(t_start=t_start, t_end=t_end, t=part.t, y=part.y, delta=part.delta,
                       segments=segments(part), loop=loop, plant=dict(plant.values),
                       recording=self.path, notes=self._exits())

    def _run_data(self):
        """Return the run so far, as the report reads it from a recording (from memory here)."""
        events = [(e.stamp_ns, e.node, e.changed) for e in self.plant.parameter_changes
                  if e.changed and e.node not in names.BESIDE_LOOP]   # as the report cuts
        # t = 0 at simulated time 0 (lockstep stamps from 0): t is the recording's stamps
        return run_from_states(self.initial, list(self.plant.history), events,
                               t0_ns=self.plant.start_ns or 0)

    def _exits(self) -> list:
        """Say each process the test started that has ended, with its exit code and log."""
        return [f'{" ".join(map(str, p.args))} exited with code {p.returncode} (log '
                f'{p.log_path}: {_tail(p.log_path)})' for p in self.processes
                if p.poll() is not None]

    # ------------------------------------------------------------------ the end
    def close(self) -> None:
        """Stop the processes (and their groups), destroy the nodes, finish the recording."""
        for proc in self.processes:
            if proc.poll() is None:
                interrupt_and_wait(proc, STOP_TIMEOUT_S, group=True)
            else:
                _kill_group(proc)   # what it left behind
        for log in self._logs:
            log.close()
        self.plant.close_recording()
        for node in self.nodes:
            with contextlib.suppress(Exception):
                self.executor.remove_node(node)
        self.executor.shutdown()
        # the test's nodes too, not only the plant: a node left alive keeps its DDS
        # participant, and the next test (in the domain just given back, often the same)
        # would find its controller there and close its loop with it
        for node in self.nodes:
            with contextlib.suppress(Exception):
                node.destroy_node()
        self.plant.destroy_node()


def _kill_group(proc: subprocess.Popen) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, signal.SIGKILL)


def _tail(path: Path, lines: int = 5) -> str:
    try:
        text = Path(path).read_text(errors='replace').strip().splitlines()
    except OSError:
        return 'no log'
    return ' | '.join(text[-lines:]) or 'empty'
