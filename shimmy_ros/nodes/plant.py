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
Plant node: integrates the shimmy model and publishes its state, in real time or lockstep.

The physics is :class:`shimmy_ros.model.simulator.Simulator`; when the next step may run (its
wall-clock slot, the controller's answer to the last state) is
:class:`shimmy_ros.nodes.stepping.StepScheduler`. The node itself is its ROS wiring (this
module: parameters, publishers, the torque subscription, the reset service) and three parts
of its own: the physics stepping and its monitors (:mod:`.plant_stepping`), what it publishes
(:mod:`.plant_outputs`) and its own lockstep recording (:mod:`.plant_recording`).

Topics (relative names, so namespaces and remapping work):
  publishes  ``joint_states`` (sensor_msgs/JointState), ``fork_rate`` [rad/s], ``tyre_force``
             [N] (std_msgs/Float64), and while subscribed ``king_pin_displacement`` [m] and
             ``fork_angle`` [rad] (readouts of the joint_states positions),
             ``/diagnostics`` (timing, answered/missed, latency) at 1 Hz, off real time
             ``/clock`` (rosgraph_msgs/Clock, the simulated time), and ``robot_description``
             (std_msgs/String, transient local: the URDF of :mod:`shimmy_ros.views.urdf`
             for its geometry, again when e, f, m or Izz change), ``start_parameters``
             (rcl_interfaces/ParameterEvent, transient local: every parameter at the start)
  subscribes ``steer_torque`` (std_msgs/Float64, N m)
Service ``~/reset`` (std_srvs/Trigger): back to the start state (y0, y_dot0, delta0,
delta_dot0, Y0), the run goes on.

In lockstep the plant can record the run itself (:meth:`PlantNode.record_to`, what the rig
does there): the bytes it sends and the torques it receives go straight into an MCAP file
stamped with simulated time (:mod:`shimmy_ros.recording.lockstep`), no recorder process.

Stepping is event-driven, all in the executor's thread: a wall-clock timer takes the steps
whose slot has come, and the torque callback takes the next one as soon as the answer it
waited for is in (lockstep runs entirely on answers: one round trip per step).
"""
from __future__ import annotations

import collections
import math
import time
from typing import Optional

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from shimmy_ros import names, table
from shimmy_ros.model import parameters
from shimmy_ros.model.control import Damper, DelayLine
from shimmy_ros.model.simulator import Simulator
from shimmy_ros.model.start import START, START_UNITS
from shimmy_ros.nodes import cdr_check
from shimmy_ros.nodes.descriptors import declare_from_table, StartupRefused
from shimmy_ros.nodes.graph import warn_of_same_name
from shimmy_ros.nodes.plant_outputs import PlantOutputs
from shimmy_ros.nodes.plant_recording import PlantRecording
from shimmy_ros.nodes.plant_stepping import MATCH_WAIT_S, PlantStepping
from shimmy_ros.nodes.rclpy_internals import raw_publish
from shimmy_ros.nodes.start_parameters import publish_start_parameters
from shimmy_ros.nodes.stepping import StallClock, StepScheduler
from shimmy_ros.nodes.throttle import LogThrottle
from shimmy_ros.nodes.topics import publisher, subscription
from shimmy_ros.recording.lockstep import LockstepRecording
from shimmy_ros.wire import cdr
from std_srvs.srv import Trigger

#: wall-clock period of the timer when steps have no slots (real_time_factor 0) [s]
FREE_RUN_TICK = parameters.STEP
#: simulated time between two /clock messages off real time [s]
CLOCK_PERIOD = 0.01
#: the parameters the URDF is made from: a change republishes robot_description
GEOMETRY = ('e', 'f', 'm', 'Izz')
#: the loop's faults the plant injects: a change resizes its line of answers
LOOP_FAULTS = ('loop_delay', 'loop_delay_jitter', 'answer_loss')


class PlantNode(PlantStepping, PlantOutputs, PlantRecording, Node):
    def __init__(self, node_name: str = names.PLANT, autostart: bool = True, history: int = 0,
                 **kwargs):
        super().__init__(node_name, **kwargs)
        #: (stamp ns, y, delta, y_dot) of the last `history` published states, for an in-process
        #: summary without a subscription (the rig); 0 = keep none
        self.history = collections.deque(maxlen=history) if history else None
        self.values = declare_from_table(self, names.PLANT, self._on_params_changed)
        self._make_physics()
        self._make_topics()
        self._make_counters()
        self._make_timers(autostart)
        self.publish_robot_description()
        #: this start's parameters, latched: a recorder has them whenever it starts
        self.pub_start_parameters, _ = publish_start_parameters(self)
        warn_of_same_name(self)
        self._log_start()

    def _make_physics(self) -> None:
        """Make the simulator, the publish decimation and the step scheduler."""
        values = self.values
        self.sim = Simulator(table.model_params(values), dt=1.0 / values['rate_hz'],
                             **{name: values[name] for name in START})
        try:
            self.publish_every = table.publish_every(values['rate_hz'], values['publish_rate_hz'])
        except ValueError as exc:   # 300 Hz published 333 states a second
            raise StartupRefused(f'{self.get_fully_qualified_name()}: refused start-up '
                                 f'parameters: {exc}') from None
        self.delay_line = DelayLine(*self._loop_faults(values), seed=int(values['loop_seed']))
        self.scheduler = StepScheduler(self.sim.dt, values['real_time_factor'],
                                       values['answer_timeout'], values['max_catchup_steps'])
        # lockstep: a stop of the whole process (a busy machine) does not count as the
        # controller's lateness
        self.stall_clock = StallClock() if self.scheduler.lockstep else None
        self.scheduler.stopped_since = self.stall_clock.since if self.stall_clock else None
        self.dt_ns = int(round(self.sim.dt * 1e9))   #: the step in stamp units [ns]
        #: /clock goes out every CLOCK_PERIOD of simulated time (every node that uses sim
        #: time takes each one in a Python callback: at every step that would cost more
        #: than the step itself)
        self.clock_every = max(1, int(round(CLOCK_PERIOD / self.sim.dt)))

    def _make_topics(self) -> None:
        """Make the publishers, the torque subscription, the reset service, the packed state."""
        self.pub_joint_states = publisher(self, names.JOINT_STATES)
        self.pub_displacement = publisher(self, names.KING_PIN_DISPLACEMENT)
        self.pub_fork_angle = publisher(self, names.FORK_ANGLE)
        self.pub_fork_rate = publisher(self, names.FORK_RATE)
        self.pub_tyre_force = publisher(self, names.TYRE_FORCE)
        self.pub_diagnostics = publisher(self, names.DIAGNOSTICS)
        self.pub_robot_description = publisher(self, names.ROBOT_DESCRIPTION)
        self.pub_clock = publisher(self, names.CLOCK) if self.lockstep else None
        # raw: the torque is read from its 12 bytes (a Float64 object costs more than the step),
        # and a lockstep recording stores the bytes as they came
        self.sub_steer_torque = subscription(self, names.STEER_TORQUE, self._on_torque,
                                             raw=True)
        self.recording: Optional[LockstepRecording] = None
        self.create_service(Trigger, f'~/{names.RESET}', self._on_reset)
        #: the control loop's publish (raw bytes; the wire fallback's objects go the public way)
        self.publish_fork_rate = raw_publish(self.pub_fork_rate)
        self.wire = cdr.JointStateWire(names.JOINTS)
        if not cdr_check.matches_rclpy(self.wire, names.JOINTS):
            self.get_logger().warning('packed CDR differs from rclpy serialization here: '
                                      'publishing message objects (slower)')
            self.wire = None
            self.publish_fork_rate = self.pub_fork_rate.publish

    def _make_counters(self) -> None:
        self.torque = 0.0            #: last commanded torque [N m]
        self.torque_time = None      #: simulated time it arrived [s]
        self.torque_timed_out = False
        self.bad_torque_msgs = 0
        self.state_resets = 0        #: non-finite states recovered by a reset
        self.log_throttle = LogThrottle()   #: a line a second about bad answers and resets
        self.published = 0           #: states published (fork_rate; the rest while listened to)
        self.listening = (True, True, False, False)   #: see publish_state
        self.step_time_total = 0.0   #: CPU time in steps and publishing [s]
        #: ROS time [ns] of simulated time 0: the wall clock at the start in real time, 0 in
        #: lockstep (so two runs stamp their states alike)
        self.start_ns = 0 if self.lockstep else None
        self.end_step = None         #: stop stepping at this step count (None: never)
        self.wall_deadline = None    #: and at this time.monotonic() [s] (run_until; None: never)
        self.end_wall = None         #: monotonic time the last step ran [s]
        self.on_finished = None      #: called once when end_step is reached (run_until)
        #: parameter changes seen while recording: ParameterEvent (stamp = simulated time)
        self.parameter_changes = []
        self._last_window = {}

    def _make_timers(self, autostart: bool) -> None:
        """Make the stepping timer (held until start() where it must wait) and diagnostics'."""
        # a steady clock: stepping follows the wall clock even when the node uses sim time
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        period = self.scheduler.wall_dt or FREE_RUN_TICK
        self.timer = self.create_timer(period, self._on_timer, clock=steady)
        self.started = autostart
        if autostart and self.values['wait_for_matches'] > 0:
            self.started = False
            self._match_deadline = time.monotonic() + MATCH_WAIT_S
            self._matched_at = None
            self._match_timer = self.create_timer(0.01, self._await_matches, clock=steady)
        if not self.started:
            self.timer.cancel()  # start() begins stepping (the rig waits for its recorder)
        self.diag_timer = self.create_timer(1.0, self._publish_diagnostics, clock=steady)

    def _log_start(self) -> None:
        rtf = self.values['real_time_factor']
        mode = 'real time' if not self.lockstep else \
            f'lockstep, real_time_factor {rtf:g}' + \
            (' (as fast as the loop goes)' if rtf == 0 else '')
        p = self.sim.p
        self.get_logger().info(
            f'plant running ({mode}): {p.tyre_model} tyre, k={p.k:g} N/m, '
            f'v={p.v:g} m/s, sigma={p.sigma:g} m, step {self.sim.dt*1e3:g} ms')

    @property
    def lockstep(self) -> bool:
        """Off real time: /clock, stamps from 0, every step waits for its answer."""
        return self.scheduler.lockstep

    # ---------------------------------------------------------------- parameters
    def _on_params_changed(self, changed: dict) -> None:
        self.values.update(changed)
        if any(k in parameters.NAMES for k in changed):
            self.sim.set_params(table.model_params(self.values))  # state carries over
        if any(k in GEOMETRY for k in changed):
            self.publish_robot_description()
        for name in START:   # the start state: taken at the next reset
            if name in changed:
                setattr(self.sim, name, float(self.values[name]))
        if 'max_catchup_steps' in changed:
            self.scheduler.max_catchup = int(changed['max_catchup_steps'])
        if 'answer_timeout' in changed:
            self.scheduler.answer_timeout = float(changed['answer_timeout'])
        if any(k in changed for k in LOOP_FAULTS):
            self._set_loop_delay()
        if 'loop_seed' in changed:
            self.delay_line.rng.seed(int(changed['loop_seed']))

    def _loop_faults(self, values: dict) -> tuple:
        """Return (delay, jitter) in whole steps and the share of answers lost."""
        damper, dt = Damper.of(values), self.sim.dt
        return damper.delay_steps(dt), damper.jitter_steps(dt), float(damper.loss)

    def _set_loop_delay(self) -> None:
        """Hold each answer loop_delay longer, in whole steps, and say how it was taken."""
        steps, jitter, loss = self._loop_faults(self.values)
        self.delay_line.resize(steps, jitter, loss)
        extra = (f', jitter +-{jitter} steps' if jitter else '') + \
            (f', {100 * loss:g}% of the answers lost' if loss else '')
        self.get_logger().info(f'loop_delay {self.values["loop_delay"]:g} s: each answer '
                               f'applied {steps} steps ({steps * self.sim.dt * 1e3:g} ms) '
                               f'later{extra}')

    # ---------------------------------------------------------------- inputs
    def _on_torque(self, data: bytes) -> None:
        try:
            T = cdr.float64_value(data)
        except ValueError as exc:
            self.bad_torque_msgs += 1
            if self.log_throttle.due('malformed'):
                self.get_logger().warning(f'ignoring a malformed steer_torque: {exc}')
            return
        if self.recording is not None:
            self.recording.torque(self.stamp_ns(), data)
        now = time.monotonic()
        if not math.isfinite(T):   # an answer all the same: the loop goes on, torque held
            self.bad_torque_msgs += 1
            if self.log_throttle.due('non-finite'):   # one line a second: rclpy's costs 2 ms
                self.get_logger().warning(
                    f'ignoring non-finite steer_torque {T!r} ({self.bad_torque_msgs} so far); '
                    'the torque before it is held')
            if self.scheduler.torque_arrived(now) and self.started:
                self._run(now)
            return
        self.torque = T
        self.torque_time = self.sim.time
        self.torque_timed_out = False
        if self.scheduler.torque_arrived(now) and self.started:
            self._run(now)   # the step that waited for this answer

    def _on_reset(self, request, response):
        self.reset()
        response.success = True
        response.message = (f'reset to y0={self.sim.y0} m, delta0={self.sim.delta0} rad at '
                            f't={self.sim.time:.3f} s' + start_text(self.sim))
        self.get_logger().info(response.message)
        return response

    def reset(self) -> None:
        """Back to the start state; simulated time goes on (the ``~/reset`` service)."""
        self.sim.reset()

    def stamp_ns(self) -> int:
        """Return the stamp of the current state [ns] (simulated time from 0 in lockstep)."""
        return (self.start_ns or 0) + self.sim.steps * self.dt_ns

    def destroy_node(self):
        self.close_recording()
        if self.stall_clock is not None:
            self.stall_clock.close()
        return super().destroy_node()

    def applied_torque(self) -> float:
        """
        Return the torque for the next step [N m].

        The answer in force loop_delay ago (:class:`shimmy_ros.model.control.DelayLine`): the
        last one then, or 0 once it was older than torque_timeout of simulated time.
        """
        return self.delay_line.push(self._answer_now())

    def _answer_now(self) -> float:
        """Return the answer in force now: the last, or 0 once older than torque_timeout."""
        timeout = self.values['torque_timeout']
        if self.torque_time is not None and timeout > 0 and \
                self.sim.time - self.torque_time > timeout:
            if not self.torque_timed_out:
                self.get_logger().warning(
                    f'no steer_torque for {timeout} s: applying 0 N m until one arrives')
                self.torque_timed_out = True
            return 0.0
        return self.torque


def main(args=None) -> int:
    from shimmy_ros.nodes.spin import run_nodes
    return run_nodes(lambda: [PlantNode()], args)


def start_text(sim: Simulator) -> str:
    """Name the parts of the start state beyond y0 and delta0 that are not 0 ('' if none)."""
    rest = [f'{name}={getattr(sim, name):g} {START_UNITS[name]}' for name in START
            if name not in ('y0', 'delta0') and getattr(sim, name)]
    return f' (with {", ".join(rest)})' if rest else ''


if __name__ == '__main__':
    from shimmy_ros.nodes.spin import exit_program
    exit_program(main())
