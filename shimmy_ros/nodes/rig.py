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
The rig: plant + controller composed in one process and one executor, recorded to MCAP.

``shimmy rig --ros-args -p duration:=10 -p k:=60000 -p lambda:=573.9`` (or
``ros2 run shimmy_ros rig ...``): every ``-p`` goes to the node that declares it. The run
ends by itself after ``duration`` seconds of simulated time (0: at Ctrl-C) and prints a
summary: parameters, final amplitudes, and the run report's table (each segment between
parameter changes: measured growth rate and frequency of the shimmy mode beside the model's
eigenvalue). With ``record`` (default true) a recorder runs beside the rig in a process of
its own (so it has a core of its own); the plant starts stepping once the recorder's
subscriptions have matched, so the file holds the run from its first step. With
``foxglove:=true`` a Foxglove bridge (:mod:`shimmy_ros.nodes.foxglove_bridge`) runs beside it too.
"""
from __future__ import annotations

from pathlib import Path
import signal
import subprocess
import sys
import threading
import time
from typing import Optional

import numpy as np
from rcl_interfaces.msg import ParameterEvent
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from shimmy_ros import params as table
from shimmy_ros.nodes.controller import ControllerNode
from shimmy_ros.nodes.plant import PlantNode
from shimmy_ros.nodes.recorder import READY_LINE, STOPPED_LINE
from shimmy_ros.nodes.ros_params import declare_from_table
from shimmy_ros.nodes.spin import split_ros_args
from shimmy_ros.physics import parameters as model
from shimmy_ros.physics.modes import envelope_amplitude
from shimmy_ros.recording.bag import default_output, output_problem, unique_path, UnusableFile
from shimmy_ros.recording.report import Change, load_run, lost_text, RunData, segments, table_text

RECORDER_WAIT_S = 20.0
#: after a signal, how long the recorder may take to stop on its own before it is told [s]
RECORDER_OWN_STOP_S = 3.0


#: states the rig keeps in memory for its summary when it does not record (10 min at 1 kHz)
HISTORY = 600_000


class RunMonitor(Node):
    """
    The rig's own node: its parameters, and the run's parameter changes.

    The states come from the plant object itself (no 1 kHz subscription in the executor
    that also closes the control loop).
    """

    def __init__(self, node_name: str = 'rig', **kwargs):
        super().__init__(node_name, **kwargs)
        self.values = declare_from_table(self, 'rig', lambda c: self.values.update(c))
        self.events = []    # (stamp ns, node, {name: value})
        self.create_subscription(ParameterEvent, '/parameter_events', self._on_event, 100)

    def _on_event(self, msg: ParameterEvent) -> None:
        node = msg.node.rsplit('/', 1)[-1]
        if msg.changed_parameters and node in ('plant', 'controller'):
            self.events.append((msg.stamp.sec * 1_000_000_000 + msg.stamp.nanosec, node,
                                {p.name: parameter_value_to_python(p.value)
                                 for p in msg.changed_parameters}))

    def run_data(self, initial: dict, rows) -> RunData:
        """Build the RunData the report reads from a file, from rows (stamp ns, y, delta)."""
        run = RunData(initial=dict(initial))
        if rows:
            arr = np.array(rows, dtype=float)
            run.t0_ns = int(arr[0, 0])
            run.t = (arr[:, 0] - run.t0_ns) * 1e-9
            run.y, run.delta = arr[:, 1], arr[:, 2]
        run.changes = [Change((s - run.t0_ns) * 1e-9, n, v) for s, n, v in sorted(self.events)]
        return run


#: the controller's parameters the summary names beside the model's
CONTROLLER_SHOWN = ('lambda', 'torque_limit')


def parameters_text(plant_values: dict, controller_values: dict) -> str:
    """Name the model's and the damper's parameters in force, with their units."""
    shown = [(table.BY_NODE[('plant', n)], plant_values[n]) for n in model.NAMES] + \
        [(table.BY_NODE[('controller', n)], controller_values[n]) for n in CONTROLLER_SHOWN]
    return ', '.join(f'{row.name}={value:g} {row.unit}'.rstrip() if isinstance(value, float)
                     else f'{row.name}={value}' for row, value in shown)


def summary_text(plant: PlantNode, controller: ControllerNode, run: RunData,
                 source: str) -> str:
    lines = [f'shimmy rig: {plant.sim.time:.3f} s simulated in {plant.sim.steps} steps of '
             f'{plant.sim.dt * 1e3:g} ms; {len(run.t)} joint states in {source}']
    lines.append('parameters at the end: ' + parameters_text(plant.values, controller.values))
    if len(run.t) < 2:
        lines.append('no data received')
        return '\n'.join(lines)
    y_end, delta_end = (envelope_amplitude(run.t, x, 0.5) for x in (run.y, run.delta))
    lines.append(f'final amplitudes (last 0.5 s): y {y_end:.4g} m, delta {delta_end:.4g} rad')
    segs = segments(run)
    lines.append(table_text(segs))
    last = segs[-1]
    re = last.predicted['re']
    verdict = 'marginally stable' if abs(re) < 1e-3 else \
        'unstable (shimmy grows)' if re > 0 else 'stable (shimmy decays)'
    if last.measured and last.measured['ok']:
        lines.append(f'last segment: measured growth {last.measured["growth"]:+.4f} 1/s, model '
                     f'{last.predicted["re"]:+.4f} 1/s: {verdict}')
    elif last.measured:
        lines.append(f'last segment: the fork angle is not one mode (fit quality '
                     f'{last.measured["quality"]:.2f}): no growth measured; model '
                     f'{last.predicted["re"]:+.4f} 1/s: {verdict}')
    lines.extend(loop_lines(plant.diagnostics()))
    if lost_text(run.lost, run.states_before_first):
        lines.append(lost_text(run.lost, run.states_before_first))
    if run.damage is not None:
        lines.extend(f'recording: {line}' for line in run.damage.lines(run.first_log_ns))
    return '\n'.join(lines)


def loop_lines(d: dict) -> list:
    """Say the control loop's counts and latency, and the timing, from plant diagnostics."""
    decided = d['answered'] + d['missed']
    pct = f' ({d["answered_pct"]:.2f}%)' if decided else ''
    lines = [f'control loop: {d["answered"]} of {decided} states answered{pct}, '
             f'{d["missed"]} missed; latency state -> torque p50 {d["latency_p50_ms"]:.3f} ms, '
             f'p99 {d["latency_p99_ms"]:.3f} ms, max {d["latency_max_ms"]:.3f} ms']
    if d['real_time_factor'] == 1.0:
        lines.append(f'timing: {d["on_time_pct"]:.2f}% of steps within 1 ms of their slot; '
                     f'mean lateness {d["mean_lateness_ms"]:.3f} ms, max '
                     f'{d["max_lateness_ms"]:.1f} ms; {d["slips"]} slips; mean step + publish '
                     f'{d["mean_step_us"]:.0f} us')
    else:
        lines.append(f'timing: lockstep, real_time_factor {d["real_time_factor"]:g}: '
                     f'{d["sim_time_s"]:.3f} s simulated in {d["wall_s"]:.3f} s '
                     f'({d["speed"]:.1f}x real time); mean step + publish '
                     f'{d["mean_step_us"]:.0f} us')
    return lines


def matched_or_given_up(matched: bool, wait_until: float, node, what: str) -> bool:
    """Say if ``what`` has matched, or (with a warning) if the wait for it is over."""
    if not matched and time.monotonic() > wait_until:
        node.get_logger().warning(f'{what} not matched after {RECORDER_WAIT_S:g} s; '
                                  'starting anyway')
        return True
    return matched


class Recording:
    """The recorder process beside the rig."""

    def __init__(self, path: Path, args: list, use_sim_time: bool = False):
        self.path = path
        self.failure = None   #: the recorder's words when its recording stopped early
        cmd = [sys.executable, '-m', 'shimmy_ros.nodes.recorder'] + \
            (split_ros_args(args)[1] or ['--ros-args']) + ['-p', f'output:={self.path}'] + \
            (['-p', 'use_sim_time:=true'] if use_sim_time else [])
        self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                     text=True)
        self.ready = threading.Event()
        threading.Thread(target=self._watch, daemon=True).start()

    def _watch(self) -> None:
        for line in self.proc.stdout:
            if line.startswith(READY_LINE):
                self.ready.set()
            elif line.startswith(STOPPED_LINE):
                self.failure = line[len(STOPPED_LINE):].strip()
            else:
                sys.stdout.write(line)

    def problem(self) -> Optional[str]:
        """Why the recording is not going on (None while it is)."""
        if self.failure:
            return self.failure
        if not self.alive():
            return (f'recording stopped: the recorder exited with code {self.proc.returncode} '
                    f'(its messages are above); {self.path} holds what it had flushed')
        return None

    def alive(self) -> bool:
        return self.proc.poll() is None

    def finish(self, timeout: float = 30.0, signalled: bool = False) -> bool:
        """
        SIGINT the recorder and wait for it to close the file cleanly.

        ``signalled``: the rig was stopped by a signal, which a Ctrl-C in a terminal also
        sent to the recorder (same process group); it gets a moment to end on that one
        first, since a second SIGINT in the middle of its clean-up would only race it.
        """
        interrupt_and_wait(self.proc, timeout, RECORDER_OWN_STOP_S if signalled else 0.0)
        return self.path.exists()


class Bridge:
    """The Foxglove bridge beside the rig (``foxglove:=true``), in a process of its own."""

    def __init__(self, args: list):
        cmd = [sys.executable, '-m', 'shimmy_ros.nodes.foxglove_bridge'] + \
            (split_ros_args(args)[1] or ['--ros-args'])
        self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL)

    def finish(self, timeout: float = 10.0, signalled: bool = False) -> None:
        """SIGINT the bridge and wait for it (as :meth:`Recording.finish`)."""
        interrupt_and_wait(self.proc, timeout, RECORDER_OWN_STOP_S if signalled else 0.0)


def interrupt_and_wait(proc: subprocess.Popen, timeout: float, own_stop_s: float = 0.0) -> None:
    """
    SIGINT a child process and wait for it to end; kill it after ``timeout`` seconds.

    ``own_stop_s``: first wait that long for it to end on a Ctrl-C that reached it too (a
    terminal signals the whole process group), since a second SIGINT in the middle of its
    clean-up would only race it.
    """
    if own_stop_s:
        try:
            proc.wait(timeout=own_stop_s)
        except subprocess.TimeoutExpired:
            pass
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def main(args=None) -> int:
    from shimmy_ros.nodes.spin import run_nodes
    args = list(sys.argv if args is None else args)
    nodes = {}
    state = {'recording': None, 'wait_until': None, 'drain_until': None, 'failed': None}

    def make():
        nodes['monitor'] = monitor = RunMonitor()
        path = None
        if monitor.values['record']:   # refused before anything runs
            out = monitor.values['output']
            path = unique_path(Path(out)) if out else default_output()
            problem = output_problem(path)
            if problem:
                raise SystemExit(f'shimmy rig: cannot record to {path}: {problem}')
        nodes['plant'] = plant = PlantNode(autostart=False, history=HISTORY)
        sim_time = [Parameter('use_sim_time', value=True)] if plant.lockstep else []
        for node in (monitor, plant):   # off real time every node runs on /clock
            node.set_parameters(sim_time)
        if monitor.values['foxglove']:
            state['bridge'] = Bridge(args)
        if path is not None:
            state['recording'] = Recording(path, args, plant.lockstep)
            state['wait_until'] = time.monotonic() + RECORDER_WAIT_S
        nodes['controller'] = ControllerNode(parameter_overrides=sim_time)
        state['match_wait_until'] = time.monotonic() + RECORDER_WAIT_S
        nodes['initial'] = {('plant', k): v for k, v in nodes['plant'].values.items()}
        nodes['initial'].update({('controller', k): v
                                 for k, v in nodes['controller'].values.items()})
        return [monitor, nodes['plant'], nodes['controller']]

    def loop_ready() -> bool:
        """Plant and controller see each other (the first state gets its answer)."""
        plant, controller = nodes['plant'], nodes['controller']
        matched = plant.pub_rate.get_subscription_count() >= 1 and \
            plant.torque_sub.get_publisher_count() >= 1 and \
            controller.rate_sub.get_publisher_count() >= 1 and \
            controller.pub.get_subscription_count() >= 1
        return matched_or_given_up(matched, state['match_wait_until'], plant,
                                   'plant and controller')

    def recorder_ready() -> bool:
        plant, rec = nodes['plant'], state['recording']
        if rec is None:
            return True
        matched = rec.ready.is_set() and plant.pub_joint.get_subscription_count() >= 1 and \
            plant.pub_rate.get_subscription_count() >= 2
        return matched_or_given_up(matched, state['wait_until'], plant, 'recorder')

    def until(_executor) -> bool:
        plant, duration = nodes['plant'], nodes['monitor'].values['duration']
        rec = state['recording']
        if rec is not None and state['failed'] is None and rec.problem():
            state['failed'] = rec.problem()   # no recording: the run ends here, code 1
            plant.get_logger().error(state['failed'])
            return True
        if not plant.started:
            if loop_ready() and recorder_ready():
                plant.start()
            return False
        if duration <= 0:
            return False
        if plant.end_step != int(round(duration / plant.sim.dt)):
            plant.stop_at(duration)  # (again if duration was changed live)
        if plant.finished and state['drain_until'] is None:
            state['drain_until'] = time.monotonic() + 0.1  # let the last messages arrive
        return state['drain_until'] is not None and time.monotonic() > state['drain_until']

    def on_exit(_nodes) -> int:
        if state.get('bridge') is not None:
            state['bridge'].finish(signalled=not rclpy.ok())
        rec = state['recording']
        run, source = None, 'this process'
        if rec is not None and rec.finish(signalled=not rclpy.ok()):
            try:
                run, source = load_run(rec.path), str(rec.path)
            except (UnusableFile, OSError, ValueError) as exc:
                print(f'cannot read the recording {rec.path}: {exc}', file=sys.stderr)
        if run is None or len(run.t) == 0:
            run = nodes['monitor'].run_data(nodes['initial'], list(nodes['plant'].history))
            source = 'this process'
        print(summary_text(nodes['plant'], nodes['controller'], run, source), flush=True)
        if state['failed']:
            print(state['failed'], flush=True)
            return 1
        if rec is not None:
            print(f'recording: {rec.path}  (shimmy report {rec.path} --plot run.png; '
                  f'shimmy replay {rec.path})', flush=True)
        return 0

    # a Ctrl-C reaches the recorder too (same process group): it closes its file itself
    return run_nodes(make, args, until=until, on_exit=on_exit)


if __name__ == '__main__':
    sys.exit(main())
