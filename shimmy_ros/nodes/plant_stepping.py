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
When the plant steps (:class:`PlantStepping`, a part of PlantNode): its loop, event-driven.

All in the executor's thread: a wall-clock timer takes the steps whose slot has come
(:class:`shimmy_ros.nodes.stepping.StepScheduler` says which), and the torque callback takes
the next one as soon as the answer it waited for is in; lockstep runs entirely on answers.
A step integrates the physics (:class:`shimmy_ros.model.simulator.Simulator`) with the torque
applied, resets a state that became non-finite, and publishes every publish_every-th.
"""
from __future__ import annotations

import math
import time
from typing import Optional

#: longest wait for wait_for_matches subscribers before the first step [s]
MATCH_WAIT_S = 20.0
#: and then this long, for the other side of each match [s]
MATCH_SETTLE_S = 0.5


class PlantStepping:
    """The plant's stepping loop: start, stop, run until a time, one step."""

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

    def run_until(self, sim_time: float, on_finished=None,
                  wall_deadline: Optional[float] = None) -> None:
        """
        Step on until simulated time reaches ``sim_time`` [s], then call ``on_finished()``.

        A stretch of a test (:mod:`shimmy_ros.testing`): the plant starts, or goes on from
        where the last stretch stopped, with the state and the last torque it had.
        ``wall_deadline``: a ``time.monotonic()`` [s] past which no step is taken; the plant
        then stops where it is and calls ``on_finished()`` all the same (:attr:`finished`
        says which): in lockstep the steps run in the answers' callbacks, one after the
        other, and nothing else would end them.
        """
        self.stop_at(sim_time)
        self.on_finished = on_finished
        self.wall_deadline = wall_deadline
        self.end_wall = None
        if not self.started:
            self.start()
        else:
            self.timer.reset()
            self._run(time.monotonic())

    @property
    def finished(self) -> bool:
        return self.end_step is not None and self.sim.steps >= self.end_step

    def last_answer_awaited(self) -> bool:
        """Say if the answer to the last state published is still awaited (and not given up)."""
        return self.scheduler.awaiting_answer(time.monotonic())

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
            if self.wall_deadline is not None and now > self.wall_deadline:
                self._stop_at_deadline()
                break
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

    def _say_reset(self) -> None:
        """
        Log the reset of a non-finite state: one line a second at most (wall clock).

        A torque of 1e300 N m blows up every step: throttled before rclpy is asked
        (:mod:`shimmy_ros.nodes.throttle`; rclpy's own throttle costs 2 ms a call).
        """
        if not self.log_throttle.due('reset'):
            return
        self.get_logger().error(
            f'state became non-finite at t={self.sim.time:.3f} s; reset to initial '
            f'state ({self.state_resets} so far)')

    def _stop_at_deadline(self) -> None:
        """Stop stepping at the wall deadline of run_until; say so to its on_finished."""
        self.timer.cancel()   # and no answer that comes later steps on: the deadline stays
        done, self.on_finished = self.on_finished, None
        if done is not None:
            done()

    def _step(self) -> bool:
        """
        One physics step with the applied torque.

        True if its state was published (every publish_every-th). No pacing, no waiting:
        :meth:`_run` decides when.
        """
        state = self.sim.step(self.applied_torque())   # a blown-up step: non-finite
        if not all(map(math.isfinite, state)):
            self.state_resets += 1
            self._say_reset()
            self.sim.reset()
        if self.sim.steps % self.publish_every:
            return False
        self.publish_state()
        return True
