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
One stretch of a test run and what it says: the report's segments, the loop's figures, checks.

:class:`Stretch` is what :meth:`shimmy_ros.testing.RigHarness.run` returns. Its checks raise
``AssertionError`` with a message that says what happened in the seed's terms: the growth
measured against the model's, or how many states went unanswered and since when.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import Optional

import numpy as np
from shimmy_ros import table
from shimmy_ros.linear.linearise import shimmy_eigenvalue
from shimmy_ros.linear.sampled_loop import sampled_roots
from shimmy_ros.model.control import whole_steps
from shimmy_ros.model.parameters import STRING_TYRES


@dataclass
class Loop:
    """The control loop over one stretch: what the plant counted (lockstep: no clock in it)."""

    published: int            #: states the plant published
    answered: int             #: states answered in time (before answer_timeout, wall clock)
    missed: int               #: states whose answer did not come in time
    last_answer_s: Optional[float]   #: simulated time of the last torque received [s]
    latency_p50_ms: float     #: state -> torque, over the run so far (wall clock) [ms]
    latency_p99_ms: float
    latency_max_ms: float
    wall_s: float             #: wall time of the stretch [s]
    answer_timeout_s: float   #: the plant's wait for each answer [s, wall clock]
    dropped_torques: int = 0  #: answers the plant dropped: not finite, or malformed
    state_resets: int = 0     #: times the state became non-finite and was reset

    @property
    def decided(self) -> int:
        return self.answered + self.missed

    def health(self) -> str:
        """Say what the plant had to do about the controller's answers ('' when nothing)."""
        said = []
        if self.dropped_torques:
            said.append(f'the plant dropped {self.dropped_torques} steer_torque answers that '
                        'were not finite numbers (NaN, inf) or not Float64')
        if self.state_resets:
            said.append(f'the state became non-finite and was reset {self.state_resets} times '
                        '(a torque far beyond any rig, 1e300 N m?)')
        return '; '.join(said)


@dataclass
class Stretch:
    """``seconds`` of simulated time from ``t_start``: the states, the report, the loop."""

    t_start: float            #: simulated time at the start [s]
    t_end: float              #: and at the end [s]
    t: np.ndarray             #: state stamps [s] (every published state of the stretch)
    y: np.ndarray             #: king-pin displacement [m]
    delta: np.ndarray         #: fork angle [rad]
    segments: list            #: the report's segments inside it (shimmy_ros.recording.report)
    loop: Loop
    plant: dict               #: the plant's parameters at the end {name: value}
    recording: Path           #: the MCAP file of the whole test run (flushed up to here)
    #: what else happened: each process of the test that ended, its exit code and its log
    notes: list = field(default_factory=list)

    @property
    def seconds(self) -> float:
        return self.t_end - self.t_start

    @property
    def speed(self) -> float:
        """Return the simulated seconds per wall second over this stretch."""
        return self.seconds / self.loop.wall_s if self.loop.wall_s > 0 else math.inf

    # ------------------------------------------------------------------ what was measured
    def measured_segments(self) -> list:
        """Return the segments with a measured mode (one decaying or growing mode, fit >= 0.95)."""
        return [s for s in self.segments if s.measured and s.measured['ok']]

    @property
    def growth(self) -> Optional[float]:
        """Return the measured growth rate [1/s] of the shimmy mode (longest measured segment)."""
        segs = self.measured_segments()
        if not segs:
            return None
        return max(segs, key=lambda s: s.t_end - s.t_start).measured['growth']

    def model_growth(self, lam: float) -> float:
        """
        Return the model's growth rate [1/s] with T = -lam delta_dot, this plant's values.

        With a loop_delay injected, the delayed loop's as the plant steps it (the delay in
        whole steps, :func:`shimmy_ros.linear.sampled_loop.sampled_roots`); its jitter and lost
        answers are not in the model.
        """
        p = table.model_params(self.plant)
        dt = 1.0 / float(self.plant.get('rate_hz', 1000.0))
        steps = whole_steps(float(self.plant.get('loop_delay', 0.0)), dt)
        if steps and lam > 0 and p.tyre_model not in STRING_TYRES:
            return float(sampled_roots(p, lam, steps, dt, count=12).shimmy.real)
        return float(complex(shimmy_eigenvalue(p, lam)).real)

    def injected(self) -> str:
        """Say what faults of the loop the plant injects; empty where none."""
        p = self.plant
        parts = []
        if p.get('loop_delay'):
            parts.append(f'loop_delay {1e3 * p["loop_delay"]:g} ms')
        if p.get('loop_delay_jitter'):
            parts.append(f'its jitter +-{1e3 * p["loop_delay_jitter"]:g} ms')
        if p.get('answer_loss'):
            parts.append(f'{100 * p["answer_loss"]:g}% of the answers lost')
        if not parts:
            return ''
        seed = f' (loop_seed {p.get("loop_seed", 0)})' if len(parts) > 1 or \
            not p.get('loop_delay') else ''
        return 'injected: ' + ', '.join(parts) + seed

    # ------------------------------------------------------------------ checks
    def _where(self) -> str:
        p = self.plant
        health = self.loop.health()
        injected = self.injected()
        return (f'{self.t_start:.3f}-{self.t_end:.3f} s at k={p["k"]:g} N/m, v={p["v"]:g} m/s, '
                f'sigma={p["sigma"]:g} m; recording {self.recording}'
                + (f'; {injected}' if injected else '')
                + (f'; {health}' if health else '') + ''.join(f'; {n}' for n in self.notes))

    def assert_answered(self, fraction: float = 1.0) -> None:
        """Check that at least ``fraction`` of the states got their answer in time."""
        loop = self.loop
        if loop.decided == 0:
            raise AssertionError(f'no state was published in {self._where()}')
        usable = loop.answered - min(loop.answered, loop.dropped_torques)
        if usable >= fraction * loop.decided:
            return
        if loop.answered >= fraction * loop.decided:   # answered, but not with torques
            said = f'all {loop.decided} states were answered' if not loop.missed else \
                f'{loop.answered} of {loop.decided} states were answered'
            raise AssertionError(
                f'{said}, but {loop.dropped_torques} of the answers were not finite numbers '
                f'(NaN or inf): the plant dropped them and held the torque before, in '
                f'{self._where()}')
        last = 'no answer at all' if loop.last_answer_s is None else \
            f'the last answer came at t = {loop.last_answer_s:.3f} s'
        gone = f'{self.notes[0]}: ' if self.notes else ''   # the controller's process, say
        raise AssertionError(
            f'{gone}{loop.missed} of {loop.decided} states unanswered within '
            f'{loop.answer_timeout_s * 1e3:g} ms ({last}; latency p99 {loop.latency_p99_ms:.3f} '
            f'ms, max {loop.latency_max_ms:.3f} ms) in {self._where()}')

    def assert_growth(self, lam: float, rel: float = 0.05, abs_: float = 0.02) -> None:
        """
        Check that the shimmy mode grows or decays as the model says with T = -lam delta_dot.

        ``lam`` [N m s/rad]; the measured growth [1/s] must be within ``rel`` of the model's,
        or ``abs_`` [1/s] of it (near zero).
        """
        model = self.model_growth(lam)
        measured = self._measured_or_fail(f'; the model says {model:+.4f} 1/s for '
                                          f'T = -{lam:g} delta_dot')
        if abs(measured - model) <= max(rel * abs(model), abs_):
            return
        verdict = 'grows' if measured > 0 else 'decays'
        raise AssertionError(
            f'the shimmy mode {verdict} at {measured:+.4f} 1/s, the model says {model:+.4f} 1/s '
            f'for T = -{lam:g} delta_dot (off by {abs(measured - model):.4f} 1/s, allowed '
            f'{max(rel * abs(model), abs_):.4f}) in {self._where()}')

    def assert_decays(self, faster_than: float = 0.0) -> None:
        """Check that the shimmy mode decays: measured growth below ``-faster_than`` [1/s]."""
        measured = self._measured_or_fail(f'; it must decay faster than {-faster_than:+.4f} 1/s')
        if measured < -faster_than:
            return
        raise AssertionError(
            f'the shimmy mode grows at {measured:+.4f} 1/s (must decay faster than '
            f'{-faster_than:+.4f} 1/s); without control the model gives '
            f'{self.model_growth(0.0):+.4f} 1/s, in {self._where()}')

    def swing(self) -> tuple:
        """Return the (first, last) swing of delta [rad]: max |delta| over 0.5 s at each end."""
        if len(self.t) < 2:
            return math.nan, math.nan
        window = min(0.5, 0.25 * (self.t[-1] - self.t[0]))
        first = self.t <= self.t[0] + window
        last = self.t >= self.t[-1] - window
        return float(np.max(np.abs(self.delta[first]))), float(np.max(np.abs(self.delta[last])))

    def _measured_or_fail(self, expected: str = '') -> float:
        growth = self.growth
        if growth is not None:
            return growth
        first, last = self.swing()
        span = max(self.seconds - min(0.5, 0.25 * self.seconds), 1e-9)
        trend = math.log(last / first) / span if first > 0 and last > 0 else math.nan
        why = '; '.join(s.behaviour_note or s.note or f'not one mode (fit quality '
                        f'{s.measured["quality"]:.2f})' if s.measured else s.behaviour
                        for s in self.segments) or 'no segment'
        raise AssertionError(
            f'no shimmy mode could be measured ({why}): the fork angle swung {first:.4g} rad at '
            f'the start and {last:.4g} rad at the end (about {trend:+.3f} 1/s){expected}, in '
            f'{self._where()}')
