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

Thin adapter around :class:`shimmy_ros.physics.model.Simulator` (the physics) and
:class:`shimmy_ros.nodes.stepping.StepScheduler` (when the next step may run: its wall-clock slot,
and the controller's answer to the last state).

Topics (relative names, so namespaces and remapping work):
  publishes  ``joint_states`` (sensor_msgs/JointState), ``fork_rate`` [rad/s], ``tyre_force``
             [N] (std_msgs/Float64), and while subscribed ``king_pin_displacement`` [m] and
             ``fork_angle`` [rad] (readouts of the joint_states positions),
             ``/diagnostics`` (timing, answered/missed, latency) at 1 Hz, off real time
             ``/clock`` (rosgraph_msgs/Clock, the simulated time), and ``robot_description``
             (std_msgs/String, transient local: the URDF of :mod:`shimmy_ros.description`
             for its geometry, again when e, f, m or Izz change)
  subscribes ``steer_torque`` (std_msgs/Float64, N m)
Service ``~/reset`` (std_srvs/Trigger): back to (y0, delta0) at rest, the run goes on.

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
from pathlib import Path
import time
from typing import Optional

from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterEvent
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from shimmy_ros import names
from shimmy_ros import params as table
from shimmy_ros.description import urdf_text
from shimmy_ros.nodes import wire
from shimmy_ros.nodes.graph import warn_of_same_name
from shimmy_ros.nodes.qos import PUBLISHED
from shimmy_ros.nodes.rclpy_internals import raw_publish
from shimmy_ros.nodes.ros_params import declare_from_table, parameter_values
from shimmy_ros.nodes.stepping import StepScheduler, window_percentiles
from shimmy_ros.nodes.topics import offered_qos, publisher, subscription
from shimmy_ros.physics import parameters as model
from shimmy_ros.physics.model import Simulator
from shimmy_ros.recording import cdr
from shimmy_ros.recording.lockstep import LockstepRecording, RUN_KEYS
from shimmy_ros.recording.run import parameter_event
from std_msgs.msg import Float64, String
from std_srvs.srv import Trigger

#: wall-clock period of the timer when steps have no slots (real_time_factor 0) [s]
FREE_RUN_TICK = 1e-3
#: simulated time between two /clock messages off real time [s]
CLOCK_PERIOD = 0.01
#: the parameters the URDF is made from: a change republishes robot_description
GEOMETRY = ('e', 'f', 'm', 'Izz')
#: states between two checks of who listens to the monitor topics (a check costs a third of a
#: publish with no subscriber): a new subscriber gets its first state within this many
LISTENERS_EVERY = 50
#: longest wait for wait_for_matches subscribers before the first step [s]
MATCH_WAIT_S = 20.0
#: and then this long, for the other side of each match [s]
MATCH_SETTLE_S = 0.5


class PlantNode(Node):
    def __init__(self, node_name: str = names.PLANT, autostart: bool = True, history: int = 0,
                 **kwargs):
        super().__init__(node_name, **kwargs)
        #: (stamp ns, y, delta) of the last `history` published states, for an in-process
        #: summary without a subscription (the rig); 0 = keep none
        self.history = collections.deque(maxlen=history) if history else None
        self.values = declare_from_table(self, names.PLANT, self._on_params_changed)
        self._make_physics()
        self._make_topics()
        self._make_counters()
        self._make_timers(autostart)
        self.publish_robot_description()
        warn_of_same_name(self)
        self._log_start()

    def _make_physics(self) -> None:
        """Make the simulator, the publish decimation and the step scheduler."""
        v = self.values
        self.sim = Simulator(table.model_params(v), dt=1.0 / v['rate_hz'],
                             delta0=v['delta0'], y0=v['y0'])
        ratio = v['rate_hz'] / v['publish_rate_hz']
        self.publish_every = max(1, int(round(ratio)))
        if abs(ratio - self.publish_every) > 1e-9:
            self.get_logger().warning(
                f'publish_rate_hz {v["publish_rate_hz"]} does not divide rate_hz '
                f'{v["rate_hz"]}: publishing every {self.publish_every} steps')
        self.scheduler = StepScheduler(self.sim.dt, v['real_time_factor'], v['answer_timeout'],
                                       v['max_catchup_steps'])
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
        if not wire.matches_rclpy(self.wire, names.JOINTS):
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
        self.published = 0           #: states published (fork_rate; the rest while listened to)
        self.listening = (True, True, False, False)   #: see publish_state
        self.step_time_total = 0.0   #: CPU time in steps and publishing [s]
        #: ROS time [ns] of simulated time 0: the wall clock at the start in real time, 0 in
        #: lockstep (so two runs stamp their states alike)
        self.start_ns = 0 if self.lockstep else None
        self.end_step = None         #: stop stepping at this step count (None: never)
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
        if any(k in model.NAMES for k in changed):
            self.sim.set_params(table.model_params(self.values))  # state carries over
        if any(k in GEOMETRY for k in changed):
            self.publish_robot_description()
        if 'delta0' in changed or 'y0' in changed:
            self.sim.delta0, self.sim.y0 = self.values['delta0'], self.values['y0']
        if 'max_catchup_steps' in changed:
            self.scheduler.max_catchup = int(changed['max_catchup_steps'])
        if 'answer_timeout' in changed:
            self.scheduler.answer_timeout = float(changed['answer_timeout'])

    # ---------------------------------------------------------------- inputs
    def _on_torque(self, data: bytes) -> None:
        try:
            T = cdr.float64_value(data)
        except ValueError as exc:
            self.bad_torque_msgs += 1
            self.get_logger().warning(f'ignoring a malformed steer_torque: {exc}',
                                      throttle_duration_sec=1.0)
            return
        if self.recording is not None:
            self.recording.torque(self.stamp_ns(), data)
        now = time.monotonic()
        if not math.isfinite(T):   # an answer all the same: the loop goes on, torque held
            self.bad_torque_msgs += 1
            self.get_logger().warning(
                f'ignoring non-finite steer_torque {T!r} ({self.bad_torque_msgs} so far); '
                'the torque before it is held', throttle_duration_sec=1.0)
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
                            f't={self.sim.time:.3f} s')
        self.get_logger().info(response.message)
        return response

    def reset(self) -> None:
        """Back to (y0, delta0) at rest; simulated time goes on (the ``~/reset`` service)."""
        self.sim.reset()

    def stamp_ns(self) -> int:
        """Return the stamp of the current state [ns] (simulated time from 0 in lockstep)."""
        return (self.start_ns or 0) + self.sim.steps * self.dt_ns

    # ---------------------------------------------------------------- recording
    def record_to(self, path: Path, snapshots: Optional[dict] = None) -> LockstepRecording:
        """
        Record this lockstep run in this process, to ``path`` (refused in real time).

        ``snapshots``: {node full name: {parameter: value}} of other nodes in force at the
        start (the controller's), beside the plant's own. Closed by :meth:`close_recording`.
        """
        if not self.lockstep:
            raise ValueError('the plant records itself in lockstep only: in real time the '
                             'recorder process records the run')
        control = offered_qos(PUBLISHED['control'])
        topics = {pub.topic_name: (names.BY_SHORT[pub.topic_name.rsplit('/', 1)[-1]].type,
                                   [offered_qos(pub.qos_profile)])
                  for pub in (self.pub_joint_states, self.pub_fork_rate, self.pub_tyre_force,
                              self.pub_robot_description)}
        topics[self.sub_steer_torque.topic_name] = (names.STEER_TORQUE.type, [control])
        for topic in (names.PARAMETER_EVENTS, names.DIAGNOSTICS):
            profile = PUBLISHED[topic.qos]   # 'default': a depth, as rclpy takes it
            topics[topic.name] = (topic.type, [offered_qos(
                QoSProfile(depth=profile) if isinstance(profile, int) else profile)])
        self.recording = LockstepRecording(path, topics)
        own = parameter_values(self)
        for node, values in {self.get_fully_qualified_name(): own, **(snapshots or {})}.items():
            self.recording.snapshot(node, values, self.stamp_ns())
        self.sub_parameter_events = subscription(self, names.PARAMETER_EVENTS,
                                                 self._on_parameter_event, raw=True)
        self.publish_robot_description()   # in the file from its start
        return self.recording

    def publish_robot_description(self) -> None:
        """Publish the URDF for the geometry in force (and record it, when recording)."""
        msg = String(data=urdf_text(self.sim.p))
        self.pub_robot_description.publish(msg)
        if self.recording is not None:
            self.recording.message(names.ROBOT_DESCRIPTION.short, self.stamp_ns(),
                                   cdr.string(msg.data))

    def _on_parameter_event(self, data: bytes) -> None:
        if self.recording is None:
            return
        stamp = self.stamp_ns()
        self.recording.parameter_event(stamp, data)
        try:
            event = parameter_event(deserialize_message(data, ParameterEvent))
        except Exception as exc:  # noqa: BLE001 - a bad message is said, the run goes on
            self.get_logger().warning(f'unreadable /parameter_events message: {exc}')
            return
        event.stamp_ns = stamp
        self.parameter_changes.append(event)

    def _record_diagnostics(self) -> None:
        d = self.diagnostics()
        self.recording.diagnostics(self.stamp_ns(), self.get_name(),
                                   {k: d[k] for k in RUN_KEYS}, self.loop_problems(d))

    def close_recording(self) -> Optional[Path]:
        """Finish the plant's own recording (its last counts, summary, indexes); its path."""
        if self.recording is None:
            return None
        self._record_diagnostics()
        rec, self.recording = self.recording, None
        rec.close()
        return rec.path

    def destroy_node(self):
        self.close_recording()
        return super().destroy_node()

    def applied_torque(self) -> float:
        """
        Return the torque for the next step [N m].

        The last one, or 0 once it is older than torque_timeout of simulated time.
        """
        timeout = self.values['torque_timeout']
        if self.torque_time is not None and timeout > 0 and \
                self.sim.time - self.torque_time > timeout:
            if not self.torque_timed_out:
                self.get_logger().warning(
                    f'no steer_torque for {timeout} s: applying 0 N m until one arrives')
                self.torque_timed_out = True
            return 0.0
        return self.torque

    # ---------------------------------------------------------------- stepping
    def _await_matches(self) -> None:
        """Start once fork_rate has wait_for_matches subscribers (or the wait is over)."""
        want = self.values['wait_for_matches']
        have = self.pub_fork_rate.get_subscription_count()
        # the controller's answers reach us, and a recorder (want >= 2) has the monitor
        # topics too, or its file would start a few states late
        matched = have >= want and self.sub_steer_torque.get_publisher_count() >= 1 and \
            (want < 2 or min(self.pub_joint_states.get_subscription_count(),
                             self.pub_tyre_force.get_subscription_count()) >= want - 1)
        now = time.monotonic()
        if not matched and now < self._match_deadline:
            return
        if matched and self._matched_at is None:
            # matching is seen from each side on its own: the subscribers learn of this
            # publisher a moment after it learns of them, and drop what comes before
            self._matched_at = now
        if matched and now < self._matched_at + MATCH_SETTLE_S:
            return
        self._match_timer.cancel()
        if not matched:
            self.get_logger().warning(f'{have} of {want} fork_rate subscribers after '
                                      f'{MATCH_WAIT_S:g} s: starting anyway')
        self.start()

    def _on_timer(self) -> None:
        self._run(time.monotonic())

    def start(self) -> None:
        if not self.started:
            self.started = True
            self.timer.reset()
            self._run(time.monotonic())

    def stop_at(self, sim_time: float) -> None:
        """Stop stepping once simulated time reaches sim_time [s] (the rig's duration)."""
        self.end_step = int(round(sim_time / self.sim.dt))

    def run_until(self, sim_time: float, on_finished=None) -> None:
        """
        Step on until simulated time reaches ``sim_time`` [s], then call ``on_finished()``.

        A stretch of a test (:mod:`shimmy_ros.testing`): the plant starts, or goes on from
        where the last stretch stopped, with the state and the last torque it had.
        """
        self.stop_at(sim_time)
        self.on_finished = on_finished
        self.end_wall = None
        if not self.started:
            self.start()
        else:
            self.timer.reset()
            self._run(time.monotonic())

    @property
    def finished(self) -> bool:
        return self.end_step is not None and self.sim.steps >= self.end_step

    def _run(self, now: float) -> None:
        """
        Take every step that may run now.

        Those whose slot has come, each after the answer to the state before it (or after the wait
        for it is over).
        """
        sched = self.scheduler
        if sched.t0 is None:
            # slots on the timer's own schedule, so a tick never comes just before its slot
            nxt = self.timer.time_until_next_call() if sched.wall_dt else None
            nominal = now + 1e-9 * nxt - sched.wall_dt if nxt is not None else now
            sched.start(min(now, nominal))
            if self.start_ns is None:
                self.start_ns = self.get_clock().now().nanoseconds
        t_cpu = time.perf_counter()
        for _ in range(sched.max_catchup):
            if self.finished:
                self.timer.cancel()
                if self.end_wall is None:
                    self.end_wall = now
                    self._publish_diagnostics()   # the final counts, for the recording
                    done, self.on_finished = self.on_finished, None
                    if done is not None:
                        done()
                break
            if not sched.may_step(now):
                break
            published = self._step()
            sched.stepped(now)
            if published:
                sched.state_published(time.monotonic())
            if sched.waiting:
                break   # the torque callback takes the next step
            now = time.monotonic()
        if self.recording is not None:
            stamp = self.stamp_ns()
            if stamp >= self.recording.next_diagnostics_ns:
                self._record_diagnostics()
            self.recording.maybe_flush(stamp)
        self.step_time_total += time.perf_counter() - t_cpu

    def _step(self) -> bool:
        """
        One physics step with the applied torque.

        True if its state was published (every publish_every-th). No pacing, no waiting:
        :meth:`_run` decides when.
        """
        try:
            state = self.sim.step(self.applied_torque())
        except (ValueError, OverflowError, ZeroDivisionError):
            state = (math.nan,)   # blew up inside the step (math.sin(inf)): as non-finite
        if not all(map(math.isfinite, state)):
            self.state_resets += 1
            self.get_logger().error(
                f'state became non-finite at t={self.sim.time:.3f} s; reset to initial '
                f'state ({self.state_resets} so far)')
            self.sim.reset()
        if self.sim.steps % self.publish_every:
            return False
        self.publish_state()
        return True

    def publish_state(self) -> None:
        """Publish the current state (start_ns is set: :meth:`_run` runs first)."""
        y, y_dot, delta, delta_dot, Y = self.sim.full
        stamp_ns = self.start_ns + self.sim.steps * self.dt_ns
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        if self.pub_clock is not None and self.sim.steps % self.clock_every == 0:
            self.pub_clock.publish(ClockMsg(clock=TimeMsg(sec=sec, nanosec=nanosec)))
        position, velocity = [y, delta], [y_dot, delta_dot]
        effort = [-self.sim.p.k * y, self.sim.torque]
        if self.wire is not None:   # the same bytes rclpy would send, packed directly
            rate, tyre = cdr.float64(delta_dot), cdr.float64(Y)
            joint = self.wire.pack(sec, nanosec, position, velocity, effort)
        else:
            rate, tyre = Float64(data=delta_dot), Float64(data=Y)
            joint = JointState(name=list(names.JOINTS), position=position, velocity=velocity,
                               effort=effort)
            joint.header.stamp = TimeMsg(sec=sec, nanosec=nanosec)
        self.publish_fork_rate(rate)   # first: the controller waits on it
        # the monitor topics and the readouts of joint_states positions go out only while
        # someone listens (a publish costs 2 us with no subscriber, ~25 us with one in
        # another process; the check 0.7 us, so it is made every LISTENERS_EVERY states);
        # the plant's own recording has them all
        if self.published % LISTENERS_EVERY == 0:
            self.listening = tuple(pub.get_subscription_count() > 0 for pub in (
                self.pub_joint_states, self.pub_tyre_force, self.pub_displacement,
                self.pub_fork_angle))
        to_joint_states, to_tyre_force, to_displacement, to_fork_angle = self.listening
        if to_joint_states:
            self.pub_joint_states.publish(joint)
        if to_tyre_force:
            self.pub_tyre_force.publish(tyre)
        if self.recording is not None:
            if self.wire is None:
                rate, joint, tyre = map(serialize_message, (rate, joint, tyre))
            self.recording.state(stamp_ns, rate, joint, tyre)
        if to_displacement:
            self.pub_displacement.publish(cdr.float64(y))
        if to_fork_angle:
            self.pub_fork_angle.publish(cdr.float64(delta))
        if self.history is not None:
            self.history.append((stamp_ns, y, delta))
        self.published += 1

    # ---------------------------------------------------------------- diagnostics
    def diagnostics(self) -> dict:
        steps = max(1, self.sim.steps)
        t0 = self.scheduler.t0
        wall = ((self.end_wall or time.monotonic()) - t0) if t0 is not None else 0.0
        d = {'sim_time_s': self.sim.time, 'wall_s': wall,
             'speed': self.sim.time / wall if wall > 0 else math.nan,
             'steps': self.sim.steps, 'published': self.published,
             'real_time_factor': self.scheduler.real_time_factor}
        d.update(self.scheduler.counts())
        d.update({f'window_{k}': v for k, v in self._last_window.items()})
        d.update({
            'slipped_s': self.scheduler.slipped_s,
            'mean_step_us': 1e6 * self.step_time_total / steps,
            'torque_Nm': self.sim.torque,
            'bad_torque_msgs': self.bad_torque_msgs,
            'state_resets': self.state_resets,
        })
        return d

    def loop_problems(self, d: dict) -> list:
        """Say what is wrong with the control loop, from :meth:`diagnostics` (empty: nothing)."""
        problems = []
        if d['missed']:
            problems.append(f'{d["missed"]} states unanswered')
        if d['slips']:
            problems.append(f'{d["slips"]} slips')
        if self.scheduler.late_steps:
            problems.append(f'{self.scheduler.late_steps} steps late')
        if d['bad_torque_msgs']:
            problems.append(f'{d["bad_torque_msgs"]} steer_torque messages dropped (malformed '
                            'or not finite)')
        if d['state_resets']:
            problems.append(f'{d["state_resets"]} resets of a state that became non-finite')
        return problems

    def _publish_diagnostics(self) -> None:
        w = window_percentiles(self.scheduler.latency.take_window())
        self._last_window = {'latency_p50_ms': 1e3 * w['p50'], 'latency_p99_ms': 1e3 * w['p99'],
                             'latency_max_ms': 1e3 * w['max']}
        d = self.diagnostics()
        problems = self.loop_problems(d)
        status = DiagnosticStatus(
            level=DiagnosticStatus.WARN if problems else DiagnosticStatus.OK,
            name=f'{self.get_name()}: control loop',
            message='; '.join(problems) if problems else 'every state answered, on time',
            hardware_id='shimmy_ros')
        status.values = [KeyValue(key=k, value=f'{v:.6g}' if isinstance(v, float) else str(v))
                         for k, v in d.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.pub_diagnostics.publish(msg)


def main(args=None) -> int:
    from shimmy_ros.nodes.spin import run_nodes
    return run_nodes(lambda: [PlantNode()], args)


if __name__ == '__main__':
    from shimmy_ros.nodes.spin import exit_program
    exit_program(main())
