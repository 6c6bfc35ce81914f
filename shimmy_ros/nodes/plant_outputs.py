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
What the plant sends (:class:`PlantOutputs`, a part of PlantNode): its state, its URDF, its loop.

Every state goes out on ``fork_rate`` first (the controller waits on it), then on
``joint_states`` and ``tyre_force`` and the readouts while someone listens, packed straight
into CDR (:mod:`shimmy_ros.wire.cdr`); off real time also ``/clock``. The URDF for the
geometry in force on ``robot_description``; the loop's counts on ``/diagnostics``.
"""
from __future__ import annotations

import math
import time

from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from shimmy_ros import names
from shimmy_ros.nodes.stepping import window_percentiles
from shimmy_ros.views.urdf import urdf_text
from shimmy_ros.wire import cdr
from std_msgs.msg import Float64, String

#: states between two checks of who listens to the monitor topics (a check costs a third of a
#: publish with no subscriber): a new subscriber gets its first state within this many
LISTENERS_EVERY = 50


class PlantOutputs:
    """The plant's publishing: state, robot description, diagnostics."""

    def publish_robot_description(self) -> None:
        """Publish the URDF for the geometry in force (and record it, when recording)."""
        msg = String(data=urdf_text(self.sim.p))
        self.pub_robot_description.publish(msg)
        if self.recording is not None:
            self.recording.message(names.ROBOT_DESCRIPTION.short, self.stamp_ns(),
                                   cdr.string(msg.data))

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
            self.history.append((stamp_ns, y, delta, y_dot))
        self.published += 1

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
