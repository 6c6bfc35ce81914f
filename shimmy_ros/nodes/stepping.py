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
When the plant takes its next step, and how the control loop around it is doing (no ROS).

The plant publishes state n and the controller answers it with a torque; step n+1 uses
that torque. :class:`StepScheduler` decides when step n+1 may run, from two things:

* **its slot on the wall clock**: step k is due at ``t0 + k * dt / real_time_factor``
  (``real_time_factor`` 1.0 = real time, 4.0 = four times faster, 0 = no slots: as fast as
  the loop goes). A late plant catches up at most ``max_catchup`` steps per call; a backlog
  longer than ``max_backlog_s`` is given up (a *slip*: the machine was suspended or
  overloaded), which keeps simulated time tracking the wall clock.
* **the controller's answer to the last state**: a step waits for it, bounded. In real
  time the wait ends half a step after the step's slot (so a step is never more than half
  a step late for it); off real time (lockstep) it ends ``answer_timeout`` wall seconds
  after the state was published. An answer that does not come in time is *missed*: the step
  runs with the last torque held, and the plant stops waiting until an answer arrives
  again, so a dead (or not yet started) controller neither hangs nor delays the plant. In
  lockstep an answer that comes after its deadline all the same (a controller in the
  plant's own executor that blocked it meanwhile) is applied but counted missed, and *late*.
  The lockstep wait counts only time this process ran: where the plant is given a
  :class:`StallClock` (the plant node makes one in lockstep), the seconds it saw the whole
  process stopped since the state went out (a busy machine that takes every thread away,
  SIGSTOP) are added to the deadline. The run is delayed but not changed, so a lockstep
  run stays the same run under load, while a controller that blocks the executor
  (computing, sleeping, waiting for hardware) is as late as ever: the clock's thread runs
  meanwhile.

An *answer* is the first torque that arrives after a state was published and before the
next step (``std_msgs/Float64`` carries no stamp, so arrival order is the identity; a
controller that answers every state it receives, as ours does, is matched exactly).
Latency is measured from the state's publication to its answer's arrival.

Times are seconds on one monotonic clock, passed in by the caller (testable without one).
"""
from __future__ import annotations

from collections import deque
import math
import threading
import time
from typing import Callable, Optional
import weakref

#: the stall clock's tick [s], and the gap past its tick that counts as a stop [s]: longer
#: than the interpreter's switch interval (5 ms), the longest the tick waits for the GIL
#: while the executor's thread computes
STALL_TICK_S, STALL_GAP_S = 0.002, 0.02


class StallClock:
    """
    When this whole process was stopped, seen by a thread of its own.

    The thread sleeps :data:`STALL_TICK_S` at a time; a wake more than :data:`STALL_GAP_S`
    late means no thread of the process ran meanwhile: a stop, kept with its end. A callback
    that blocks another thread (a slow controller) does not stop this one. A stop not yet
    over for the thread (the process just resumed, the thread not yet run) counts too, so a
    look right after a stop sees it.
    """

    def __init__(self) -> None:
        self.last = time.monotonic()   #: the thread's last tick [s]
        self._stops: deque = deque(maxlen=256)   #: (end [s], length [s]), the latest
        self._lock = threading.Lock()
        self._stop = threading.Event()
        # the thread holds the clock weakly: a clock dropped without close() ends it too
        self._thread = threading.Thread(target=_watch, args=(weakref.ref(self), self._stop),
                                        name='shimmy-stall-clock', daemon=True)
        self._thread.start()

    @staticmethod
    def _stop_in(gap: float) -> float:
        late = gap - STALL_TICK_S
        return late if late > STALL_GAP_S else 0.0

    def since(self, t: float) -> float:
        """Return the seconds [s] this process was stopped after time ``t`` (monotonic clock)."""
        with self._lock:
            done = 0.0
            for end, length in reversed(self._stops):   # in order of their ends: the
                if end <= t:                            # ones after t only (every look
                    break                               # of the plant asks)
                done += length
            return done + self._stop_in(time.monotonic() - max(self.last, t))

    def tick(self) -> None:
        """Tick (the thread's): keep the stop since the last tick, if there was one."""
        with self._lock:
            now = time.monotonic()
            stopped = self._stop_in(now - self.last)
            if stopped:
                self._stops.append((now, stopped))
            self.last = now

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)


def _watch(clock_ref, stop: threading.Event) -> None:
    """Tick the stall clock every STALL_TICK_S until it is closed or dropped (its thread)."""
    while not stop.wait(STALL_TICK_S):
        clock = clock_ref()
        if clock is None:
            return
        clock.tick()
        del clock


class LatencyStats:
    """
    Latencies [s] in 1 us bins up to 100 ms (and one overflow bin).

    Exact percentiles at constant memory for any run length, and a window of the latest values for
    live reports.
    """

    BIN_S = 1e-6
    BINS = 100_000

    def __init__(self, window: bool = True):
        self.hist = [0] * (self.BINS + 1)
        self.count = 0
        self.max = 0.0
        #: values since the last :meth:`take_window` (None: no window kept)
        self.window: list | None = [] if window else None

    def add(self, seconds: float) -> None:
        i = int(seconds / self.BIN_S)
        self.hist[i if 0 <= i < self.BINS else (self.BINS if i >= 0 else 0)] += 1
        self.count += 1
        if seconds > self.max:
            self.max = seconds
        if self.window is not None:
            self.window.append(seconds)

    def percentile(self, q: float) -> float:
        """Return the q-th percentile [s] (0 < q <= 100), to the bin (1 us); NaN when empty."""
        if not self.count:
            return math.nan
        rank = max(1, math.ceil(q / 100.0 * self.count))
        seen = 0
        for i, c in enumerate(self.hist):
            seen += c
            if seen >= rank:
                return min((i + 1) * self.BIN_S, self.max) if i < self.BINS else self.max
        return self.max

    def take_window(self) -> list:
        w, self.window = self.window or [], []
        return w

    def summary(self) -> dict:
        """p50, p99, max [s] over the whole run."""
        return {'p50': self.percentile(50), 'p99': self.percentile(99), 'max': self.max,
                'count': self.count}


def window_percentiles(values: list) -> dict:
    """p50, p99, max [s] of a list of latencies (NaN when empty)."""
    if not values:
        return {'p50': math.nan, 'p99': math.nan, 'max': math.nan}
    s = sorted(values)
    pick = lambda q: s[min(len(s) - 1, max(0, math.ceil(q / 100 * len(s)) - 1))]  # noqa: E731
    return {'p50': pick(50), 'p99': pick(99), 'max': s[-1]}


class StepScheduler:
    def __init__(self, dt: float, real_time_factor: float = 1.0, answer_timeout: float = 0.1,
                 max_catchup: int = 50, max_backlog_s: float = 0.5,
                 stopped_since: Optional[Callable[[float], float]] = None):
        self.dt = float(dt)                     #: simulated step [s]
        self.real_time_factor = float(real_time_factor)
        self.answer_timeout = float(answer_timeout)
        self.max_catchup = int(max_catchup)
        self.max_backlog_s = float(max_backlog_s)
        self.t0 = None            #: wall time of simulated time 0 [s]
        self.done = 0             #: steps taken since t0
        # the control loop
        self.published = 0        #: states published
        self.answered = 0         #: states answered in time
        self.missed = 0           #: states whose answer did not come in time
        self.extra = 0            #: torques that answered no pending state (late or repeated)
        self.late = 0             #: lockstep: answers applied after their deadline (missed)
        self.latency = LatencyStats()
        self.pending_since = None  #: publication time of the state awaiting its answer
        self.deadline = math.inf
        #: lockstep: the seconds this process was stopped after a time (StallClock.since)
        self.stopped_since = stopped_since
        self.free_run = False     #: after a miss: no waiting until an answer comes again
        # timeliness
        self.on_time = 0          #: steps started within 1 ms of their slot
        self.late_steps = 0       #: steps started later than that
        self.lateness_sum = 0.0
        self.lateness_max = 0.0
        self.slips = 0            #: backlogs given up
        self.slipped_s = 0.0      #: simulated time given up in total [s]

    # ------------------------------------------------------------------ pacing
    @property
    def lockstep(self) -> bool:
        return self.real_time_factor != 1.0

    @property
    def wall_dt(self) -> float:
        """Wall time of one step [s] (0 = no pacing)."""
        return self.dt / self.real_time_factor if self.real_time_factor > 0 else 0.0

    def start(self, now: float) -> None:
        self.t0 = float(now)
        self.done = 0

    def slot(self, k: int) -> float:
        """Wall time [s] at which step k (1, 2, ...) is due."""
        return self.t0 + k * self.wall_dt

    def steps_due(self, now: float) -> int:
        """Count the steps whose slot has come and that have not run (no side effect)."""
        if self.t0 is None:
            self.start(now)
        if self.wall_dt == 0.0:
            return self.max_catchup
        return int(math.floor((now - self.t0) / self.wall_dt + 1e-9)) - self.done

    def _give_up_backlog(self, due: int) -> None:
        backlog = due * self.wall_dt
        if self.wall_dt and backlog > self.max_backlog_s:
            lost = due - 1
            self.t0 += lost * self.wall_dt
            self.slips += 1
            self.slipped_s += lost * self.dt

    # ------------------------------------------------------------------ the loop
    def may_step(self, now: float) -> bool:
        """
        Say if the next step may run now; counts a miss when the wait is over.

        It may when its slot has come, and its torque is in or the wait for it is over.
        """
        due = self.steps_due(now)
        if due <= 0:
            return False
        if self.pending_since is not None:
            self._look()
            if now < self.deadline and not self.free_run:
                return False
            self.missed += 1
            self.pending_since = None
            self.free_run = True
        self._give_up_backlog(due)
        return True

    def stepped(self, now: float) -> None:
        """Note that a step has run (its timeliness is recorded against its slot)."""
        self.done += 1
        if self.wall_dt:
            late = now - self.slot(self.done)
            if late <= 1e-3:
                self.on_time += 1
            else:
                self.late_steps += 1
            self.lateness_sum += max(late, 0.0)
            self.lateness_max = max(self.lateness_max, late)
        else:
            self.on_time += 1

    def state_published(self, now: float) -> None:
        """Note that the state the next step needs an answer to has gone out."""
        self.published += 1
        self.pending_since = now
        if self.lockstep:
            self.deadline = now + self.answer_timeout
        else:   # real time: half a step past the next step's slot (or past now, when late)
            self.deadline = max(self.slot(self.done + 1), now) + 0.5 * self.wall_dt

    def _look(self) -> None:
        """Lockstep: the plant looks for its answer; its wait is the time this process ran."""
        if self.lockstep and self.stopped_since is not None:
            self.deadline = self.pending_since + self.answer_timeout + \
                self.stopped_since(self.pending_since)

    @property
    def waiting(self) -> bool:
        """Say if the next step waits for the answer to the last state (not after a miss)."""
        return self.pending_since is not None and not self.free_run

    def awaiting_answer(self, now: float) -> bool:
        """Say if the answer to the last state is still awaited now (a look, as may_step's)."""
        if not self.waiting:
            return False
        self._look()
        return now < self.deadline

    def torque_arrived(self, now: float) -> bool:
        """Note that a torque has arrived; True if it answers the pending state."""
        self.free_run = False
        if self.pending_since is None:
            self.extra += 1
            return False
        self._look()
        self.latency.add(now - self.pending_since)
        if self.lockstep and now > self.deadline:
            self.missed += 1
            self.late += 1
        else:
            self.answered += 1
        self.pending_since = None
        return True

    # ------------------------------------------------------------------ reports
    @property
    def steps_timed(self) -> int:
        return self.on_time + self.late_steps

    def counts(self) -> dict:
        lat = self.latency.summary()
        decided = self.answered + self.missed
        timed = max(1, self.steps_timed)
        return {
            'published': self.published,
            'answered': self.answered,
            'missed': self.missed,
            'extra_torques': self.extra,
            'late_answers': self.late,
            'answered_pct': 100.0 * self.answered / decided if decided else math.nan,
            'latency_p50_ms': 1e3 * lat['p50'],
            'latency_p99_ms': 1e3 * lat['p99'],
            'latency_max_ms': 1e3 * lat['max'],
            'steps_on_time': self.on_time,
            'steps_late': self.late_steps,
            'on_time_pct': 100.0 * self.on_time / timed if self.steps_timed else math.nan,
            'mean_lateness_ms': 1e3 * self.lateness_sum / timed,
            'max_lateness_ms': 1e3 * self.lateness_max,
            'slips': self.slips,
        }
