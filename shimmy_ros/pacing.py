"""Wall-clock pacing of a fixed-step simulation (pure Python, no ROS).

Stepping (:class:`shimmy_ros.model.Simulator`) knows nothing of time on the wall; this class
only answers "how many steps are due now?". A late timer callback catches up with at most
``max_catchup`` steps per call (the rest stays due for the next call, so simulated time keeps
tracking real time); a backlog longer than ``max_backlog_s`` is given up (the simulation
slips, counted), which is what happens when the machine is suspended or overloaded for long.
A lockstep or faster-than-real-time driver simply does not use this class.
"""
from __future__ import annotations

import math


class WallClockPacer:
    def __init__(self, dt: float, max_catchup: int = 50, max_backlog_s: float = 0.5):
        self.dt = float(dt)
        self.max_catchup = int(max_catchup)
        self.max_backlog_steps = max(self.max_catchup, int(math.ceil(max_backlog_s / dt)))
        self.t0 = None        #: wall time [s] of simulated time 0
        self.done = 0         #: steps handed out so far
        self.overruns = 0     #: calls that had more steps due than max_catchup
        self.slips = 0        #: times the backlog was given up
        self.slipped_s = 0.0  #: simulated time given up in total [s]
        self.max_due = 0      #: largest number of steps due in one call
        self.calls = 0        #: calls that ran at least one step
        self.lateness_sum = 0.0  #: sum over those calls of how late the first due step was [s]
        self.lateness_max = 0.0

    def start(self, now: float) -> None:
        self.t0 = float(now)
        self.done = 0

    def due(self, now: float) -> int:
        """Number of steps to run now (0..max_catchup)."""
        if self.t0 is None:
            self.start(now)
        n = int(math.floor((now - self.t0) / self.dt + 1e-9)) - self.done
        if n <= 0:
            return 0
        self.max_due = max(self.max_due, n)
        late = now - (self.t0 + (self.done + 1) * self.dt)
        self.calls += 1
        self.lateness_sum += late
        self.lateness_max = max(self.lateness_max, late)
        if n > self.max_backlog_steps:
            lost = n - self.max_catchup
            self.t0 += lost * self.dt
            self.slips += 1
            self.slipped_s += lost * self.dt
            n = self.max_catchup
        elif n > self.max_catchup:
            self.overruns += 1
            n = self.max_catchup
        self.done += n
        return n

    @property
    def mean_lateness(self) -> float:
        """Mean delay of a step behind its wall-clock time [s]."""
        return self.lateness_sum / self.calls if self.calls else 0.0

    def pacing_error(self, now: float) -> float:
        """Wall time minus the wall time the current simulated step belongs to [s] (>= 0 late)."""
        if self.t0 is None:
            return 0.0
        return now - (self.t0 + self.done * self.dt)
