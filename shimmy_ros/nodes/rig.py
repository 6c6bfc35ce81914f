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
eigenvalue). With ``record`` (default true) the run is recorded: in real time by a recorder
beside the rig in a process of its own (so it has a core of its own; the plant starts
stepping once the recorder's subscriptions have matched, so the file holds the run from
its first step); in lockstep by the plant itself, in this process, stamped with simulated
time (:mod:`shimmy_ros.recording.lockstep`: a recorder process would cost the loop four
deliveries to another process a step, most of its speed). With
``foxglove:=true`` a Foxglove bridge (:mod:`shimmy_ros.nodes.foxglove_bridge`) runs beside
it too. Every ROS wire of the composed rig is made in :class:`Rig`; its children are
:mod:`shimmy_ros.nodes.children`.
"""
from __future__ import annotations

import math
from pathlib import Path
import sys
import time
from typing import Optional

import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from shimmy_ros import names, table
from shimmy_ros.linear.modes import envelope_amplitude
from shimmy_ros.model import control, parameters
from shimmy_ros.nodes.children import BridgeProcess, RecorderProcess
from shimmy_ros.nodes.controller import ControllerNode
from shimmy_ros.nodes.descriptors import declare_from_table, parameter_values
from shimmy_ros.nodes.graph import refuse_second_rig
from shimmy_ros.nodes.plant import PlantNode
from shimmy_ros.nodes.start_parameters import publish_start_parameters
from shimmy_ros.nodes.topics import subscription
from shimmy_ros.recording.bag import default_output, output_problem, unique_path
from shimmy_ros.recording.delay_report import delay_lines, model_faults
from shimmy_ros.recording.report import domain_lines, loop_lines, lost_text, segments, table_text
from shimmy_ros.recording.run import load_run
from shimmy_ros.recording.run_data import parameter_event, run_from_states, RunData
from shimmy_ros.recording.salvage import UnusableFile

#: longest wait for the recorder to match the plant's topics before the first step [s]
RECORDER_WAIT_S = 20.0
#: longest wait for plant and controller to see each other before the first step [s]
LOOP_MATCH_WAIT_S = 20.0
#: the words of the line logged when the plant takes its first step (a test waits for it)
FIRST_STEP = 'first step'
#: after the last step, how long the last messages get to arrive [s]
DRAIN_S = 0.1
#: states the rig keeps in memory for its summary when it does not record (10 min at 1 kHz)
HISTORY = 600_000


class RunMonitor(Node):
    """
    The rig's own node: its parameters, and the run's parameter changes.

    The states come from the plant object itself (no 1 kHz subscription in the executor
    that also closes the control loop).
    """

    def __init__(self, node_name: str = names.RIG, **kwargs):
        super().__init__(node_name, **kwargs)
        self.values = declare_from_table(self, names.RIG, self._on_params_changed)
        self.events = []    # (stamp ns, node, {name: value})
        subscription(self, names.PARAMETER_EVENTS, self._on_event)
        #: latched: a rig that starts beside this one knows it is alive (graph.refuse_second_rig)
        self.pub_start_parameters, self.start_event = publish_start_parameters(self)

    def _on_params_changed(self, changed: dict) -> None:
        self.values.update(changed)

    def _on_event(self, msg) -> None:
        e = parameter_event(msg)
        if e.changed and e.node in names.LOOP_NODES:
            self.events.append((e.stamp_ns, e.node, e.changed))

    def run_data(self, initial: dict, rows) -> RunData:
        """Build the RunData the report reads from a file, from rows (stamp ns, y, delta)."""
        return run_from_states(initial, rows, self.events)


#: the controller's parameters the summary names beside the model's
CONTROLLER_SHOWN = tuple(n for n in control.NAMES if ('controller', n) in table.BY_NODE)
#: the loop's parameters the plant holds (loop_delay), shown beside the model's
PLANT_LOOP_SHOWN = tuple(n for n in control.NAMES if ('plant', n) in table.BY_NODE)


def parameters_text(plant_values: dict, controller_values: dict) -> str:
    """Name the model's and the damper's parameters in force, with their units."""
    shown = [(table.BY_NODE[('plant', n)], plant_values[n])
             for n in parameters.NAMES + PLANT_LOOP_SHOWN] + \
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
    lines.extend(last_segment_lines(segs[-1]))
    lines.extend(loop_lines(plant.diagnostics()))
    if lost_text(run.lost, run.states_before_first):
        lines.append(lost_text(run.lost, run.states_before_first))
    lines.extend(domain_lines(run, segs))
    lines.extend(delay_lines(run, segs, plant.diagnostics()))
    if run.damage is not None:
        lines.extend(f'recording: {line}' for line in run.damage.lines(run.first_log_ns))
    return '\n'.join(lines)


def growth_verdict(growth: float) -> str:
    """Say what a shimmy growth rate [1/s] means for the straight run."""
    return 'marginally stable' if abs(growth) < 1e-3 else \
        'unstable (shimmy grows)' if growth > 0 else 'stable (shimmy decays)'


def model_text(last) -> str:
    """Say the model's root beside a measurement, and whether it describes the run."""
    re = last.predicted['re']
    if not math.isfinite(re):
        return next((n for n in last.note.split('; ') if n.startswith('no model root')),
                    'no model root')
    said = f'model {re:+.4f} 1/s'
    faults = model_faults(last.delay)
    if faults:
        return f"{said}, the nominal loop's, which does not describe this run: {faults}"
    if last.measured and last.measured['ok'] and \
            growth_verdict(re) != growth_verdict(last.measured['growth']):
        return f'{said}: the model disagrees ({growth_verdict(re)})'
    return said


def last_segment_lines(last) -> list:
    """
    Say how the run ended: the last segment's mode, orbit or transition, against the model.

    The verdict is the measurement's, over the segment it was measured on; where nothing was
    measured it is unknown. The model stands beside it, and says where it does not describe
    the run (answers lost, jitter) or disagrees.
    """
    re = last.predicted['re']
    straight = f'the straight run is {"stable" if re < 0 else "unstable"} (model {re:+.4f} 1/s)' \
        if math.isfinite(re) else 'no model root for the straight run'
    if last.behaviour == 'orbit':
        return [f'last segment: {last.behaviour_note}; {straight}']
    if last.behaviour == 'transition':
        return [f'last segment: not settled: {last.behaviour_note}; {straight}']
    if last.measured and last.measured['ok']:
        growth = last.measured['growth']
        return [f'last segment: measured growth {growth:+.4f} 1/s over {last.t_start:.3f} to '
                f'{last.t_end:.3f} s: {growth_verdict(growth)}; {model_text(last)}']
    if last.measured:
        return [f'last segment: the fork angle is not one mode (fit quality '
                f'{last.measured["quality"]:.2f}): no growth measured, verdict unknown; '
                f'{model_text(last)}']
    return []


def recording_path(values: dict) -> Optional[Path]:
    """
    Return the file the rig records to (None: record:=false).

    Refused before anything runs (SystemExit, exit code 2) if it cannot be written.
    """
    if not values['record']:
        return None
    out = values['output']
    path = unique_path(Path(out)) if out else default_output()
    problem = output_problem(path)
    if problem:
        raise SystemExit(f'shimmy rig: cannot record to {path}: {problem}')
    return path


class Rig:
    """
    The composed rig's run: its nodes and children, when it starts, and when it ends.

    Plant, controller and the rig's own node share one executor (:func:`run_nodes`); the
    recorder and the Foxglove bridge are processes beside it. The plant's first step waits
    until plant and controller see each other and the recorder has matched every topic
    (each wait bounded); the run ends after ``duration`` s of simulated time, when the
    recording fails, or at Ctrl-C.
    """

    def __init__(self, args: list):
        self.args = args
        self.monitor: Optional[RunMonitor] = None
        self.plant: Optional[PlantNode] = None
        self.controller: Optional[ControllerNode] = None
        self.recorder: Optional[RecorderProcess] = None
        self.path: Optional[Path] = None   #: the recording (by the recorder or the plant)
        self.bridge: Optional[BridgeProcess] = None
        self.initial = {}            #: {(node, name): value} at the start
        self.failed = None           #: why the recording stopped during the run
        self.drain_until = None      #: monotonic time the run ends, after its last step
        self.loop_wait_until = self.recorder_wait_until = None

    # ------------------------------------------------------------------ start
    def make_nodes(self) -> list:
        """Make the rig's nodes and its children beside them: every ROS wire of the rig is here."""
        self.monitor = RunMonitor()
        path = recording_path(self.monitor.values)
        # before its plant is in the graph, or a file begun
        refuse_second_rig(self.monitor, self.monitor.start_event)
        self.plant = PlantNode(autostart=False, history=HISTORY)
        # off real time every node runs on /clock, the recorder too
        sim_time = [Parameter('use_sim_time', value=True)] if self.plant.lockstep else []
        for node in (self.monitor, self.plant):
            node.set_parameters(sim_time)
        if self.monitor.values['foxglove']:
            self.bridge = BridgeProcess(self.args)
        self.path = path
        if path is not None and not self.plant.lockstep:
            self.recorder = RecorderProcess(path, self.args)
            self.recorder_wait_until = time.monotonic() + RECORDER_WAIT_S
        self.controller = ControllerNode(parameter_overrides=sim_time)
        if path is not None and self.plant.lockstep:
            self.plant.record_to(path, {self.controller.get_fully_qualified_name():
                                        parameter_values(self.controller)})
        self.loop_wait_until = time.monotonic() + LOOP_MATCH_WAIT_S
        self.initial = {(names.PLANT, k): v for k, v in self.plant.values.items()}
        self.initial.update({(names.CONTROLLER, k): v for k, v in self.controller.values.items()})
        return [self.monitor, self.plant, self.controller]

    def _matched_or_given_up(self, matched: bool, wait_until: float, wait_s: float,
                             what: str) -> bool:
        """Say if ``what`` has matched, or (with a warning) if the wait for it is over."""
        if not matched and time.monotonic() > wait_until:
            self.plant.get_logger().warning(f'{what} not matched after {wait_s:g} s; '
                                            'starting anyway')
            return True
        return matched

    def loop_ready(self) -> bool:
        """Say if plant and controller see each other (the first state gets its answer)."""
        plant, controller = self.plant, self.controller
        matched = plant.pub_fork_rate.get_subscription_count() >= 1 and \
            plant.sub_steer_torque.get_publisher_count() >= 1 and \
            controller.sub_fork_rate.get_publisher_count() >= 1 and \
            controller.pub_steer_torque.get_subscription_count() >= 1
        return self._matched_or_given_up(matched, self.loop_wait_until, LOOP_MATCH_WAIT_S,
                                         'plant and controller')

    def recorder_ready(self) -> bool:
        """Say if the recorder has matched the plant's topics (or there is none)."""
        if self.recorder is None:
            return True
        matched = self.recorder.ready.is_set() and \
            self.plant.pub_joint_states.get_subscription_count() >= 1 and \
            self.plant.pub_fork_rate.get_subscription_count() >= 2
        return self._matched_or_given_up(matched, self.recorder_wait_until, RECORDER_WAIT_S,
                                         'recorder')

    # ------------------------------------------------------------------ run
    def until(self, _executor) -> bool:
        """Between spins: start the plant when all is matched; True when the run is over."""
        if self._recording_failed():
            return True
        if not self.plant.started:
            if self.loop_ready() and self.recorder_ready():
                self.plant.start()
                # the start-up's end, said: until here nothing is simulated or recorded
                self.plant.get_logger().info(f'{FIRST_STEP}: the waits for the controller '
                                             'and the recorder are over')
            return False
        return self._duration_over()

    def _recording_failed(self) -> bool:
        """Say if the recording stopped during the run: the run ends here then (exit code 1)."""
        if self.failed is not None:
            return False
        if self.recorder is not None:
            self.failed = self.recorder.problem()
        elif self.plant.recording is not None:
            self.failed = self.plant.recording.failure
        if self.failed:
            self.plant.get_logger().error(self.failed)
        return self.failed is not None

    def _duration_over(self) -> bool:
        duration = self.monitor.values['duration']
        if duration <= 0:
            return False
        if self.plant.end_step != int(round(duration / self.plant.sim.dt)):
            self.plant.stop_at(duration)  # (again if duration was changed live)
        if self.plant.finished and self.drain_until is None:
            # let the last messages reach the recorder's process (the plant's own recording
            # has them all)
            self.drain_until = time.monotonic() + (DRAIN_S if self.recorder is not None else 0)
        # and the last state's answer come (or its wait end), so the run's last torque and
        # counts do not depend on whether a poll came between it and its state
        return self.drain_until is not None and time.monotonic() > self.drain_until and \
            not self.plant.last_answer_awaited()

    # ------------------------------------------------------------------ end
    def on_exit(self, _nodes) -> int:
        """Stop the children, read the recording back and print the summary; the exit code."""
        # a Ctrl-C reaches the children too (same process group): they end by themselves
        from shimmy_ros.nodes.spin import ended_by_signal
        signalled = ended_by_signal() or not rclpy.ok()
        if self.bridge is not None:
            self.bridge.finish(signalled=signalled)
        run, source = self._finished_run(signalled)
        print(summary_text(self.plant, self.controller, run, source), flush=True)
        if self.failed:
            print(self.failed, flush=True)
            return 1
        if self.path is not None:
            path = self.path
            print(f'recording: {path}  (shimmy report {path} --plot run.png; '
                  f'shimmy replay {path})', flush=True)
        return 0

    def _finished_run(self, signalled: bool) -> tuple:
        """
        (RunData, source): the recorder's file read back, else the states kept in memory.

        The plant's own recording (lockstep) holds what memory holds: it is not read back.
        """
        rec = self.recorder
        if self.plant.close_recording() is not None:
            return self.monitor.run_data(self.initial, list(self.plant.history)), \
                f'this process (recorded to {self.path})'
        if rec is not None and rec.finish(signalled=signalled):
            try:
                run = load_run(self.path)
                if len(run.t):
                    return run, str(self.path)
            except (UnusableFile, OSError, ValueError) as exc:
                print(f'cannot read the recording {self.path}: {exc}', file=sys.stderr)
        return self.monitor.run_data(self.initial, list(self.plant.history)), 'this process'


def main(args=None) -> int:
    from shimmy_ros.nodes.spin import run_nodes
    rig = Rig(list(sys.argv if args is None else args))
    return run_nodes(rig.make_nodes, rig.args, until=rig.until, on_exit=rig.on_exit)


if __name__ == '__main__':
    from shimmy_ros.nodes.spin import exit_program
    exit_program(main())
