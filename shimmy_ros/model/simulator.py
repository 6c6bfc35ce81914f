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
The plant's physics stepped one fixed step at a time (:class:`Simulator`), and offline runs.

What the real-time plant node steps, with no notion of wall clock: the full state, live
parameter changes, resets. :func:`simulate` runs it as fast as possible. No ROS.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
from shimmy_ros.model.arrays import Vector
from shimmy_ros.model.control import Damper, DelayLine
from shimmy_ros.model.control import DEFAULT as DEFAULT_DAMPER
from shimmy_ros.model.equations import (DELTA_DOT, DYNAMIC_STATES, full_states,
                                        nonholonomic_solution, to_dynamic, to_full, Y_FORCE)
from shimmy_ros.model.integrator import Integrator
from shimmy_ros.model.parameters import RELAXED_TYRES, ShimmyParams, STEP, STRING_TYRES
from shimmy_ros.model.string_tyre import Patch


def simulate(p: ShimmyParams, duration: float, dt: float = STEP, delta0: float = 0.01,
             y0: float = 0.0, damper: Damper = DEFAULT_DAMPER,
             delta_dot0: float = 0.0, y_dot0: float = 0.0, Y0: float = 0.0,
             seed: Any = 0) -> tuple:
    """
    Offline nonlinear simulation with the damper's torque, as fast as possible.

    The damper is the controller's by default (no gain; its torque limit, 2000 N m), as
    the rig runs it.

    The plant's own :class:`Simulator` and its integrator, stepped on the dynamic state as
    plain floats (what :meth:`Simulator.step` does, less its full state a step: the full
    states are built once at the end, as arrays). ``delta_dot0`` [rad/s]: a kick with a
    rate as well (the studies' kick). The damper's loop delay, its jitter and lost answers
    as the plant applies them (:class:`DelayLine`, the faults drawn from ``seed``, the
    plant's ``loop_seed``, an int). Returns (t [s], states (N, 5)).
    """
    sim = Simulator(p, dt=dt, delta0=delta0, y0=y0, delta_dot0=delta_dot0, y_dot0=y_dot0, Y0=Y0)
    n = int(round(duration / dt))
    line = DelayLine(damper.delay_steps(dt), damper.jitter_steps(dt), float(damper.loss),
                     seed)   # the loop's delay (each answer held so long) and its faults
    if p.tyre_model in STRING_TYRES:   # the patch's force is not a state: the plant's steps
        torque = damper.torque
        rows, torques = [list(sim.full)], [0.0]
        for _ in range(n):
            T = line.push(torque(sim.full[DELTA_DOT])) if damper.lam != 0.0 else 0.0
            rows.append(list(sim.step(T)))
            torques.append(T)
        return np.arange(n + 1) * sim.dt, np.array(rows)
    comps = DYNAMIC_STATES[p.tyre_model]
    rate = comps.index(DELTA_DOT)
    step = sim.integrator.step
    dyn = [sim.full[i] for i in comps]
    rows, torques = [dyn], [0.0]
    if damper.lam == 0.0:   # no gain: T = 0 throughout (the law's value, without calling it)
        for _ in range(n):
            dyn = step(dyn, 0.0)
            rows.append(dyn)
        torques = [0.0] * (n + 1)
    else:
        torque = damper.torque
        for _ in range(n):
            T = line.push(torque(dyn[rate]))
            dyn = step(dyn, T)
            rows.append(dyn)
            torques.append(T)
    return np.arange(n + 1) * sim.dt, full_states(np.array(rows), np.array(torques), p)


class Simulator:
    """
    The plant's physics, stepped one fixed step at a time; no notion of wall clock.

    ``state`` is always the full state (y, y_dot, delta, delta_dot, Y). Parameters may be
    changed between steps (:meth:`set_params`): the state carries over unchanged, except
    that switching to the no-slip tyre puts y_dot and Y on the constraint (they are no longer
    free there).
    """

    def __init__(self, p: ShimmyParams, dt: float, delta0: float = 0.01, y0: float = 0.0,
                 delta_dot0: float = 0.0, y_dot0: float = 0.0, Y0: float = 0.0):
        self.dt = float(dt)
        self._use(p)
        #: the start state (model.start.START): its full state [m, m/s, rad, rad/s, N]
        self.y0, self.y_dot0, self.delta0 = float(y0), float(y_dot0), float(delta0)
        self.delta_dot0, self.Y0 = float(delta_dot0), float(Y0)
        self.steps = 0
        self.torque = 0.0
        self.full: list = []   #: the full state (y, y_dot, delta, delta_dot, Y) as floats
        #: the string tyre's leading-edge deflection [m], king pin travel [m], aligning moment
        #: [N m] (0 for the other tyres)
        self.eta1 = self.travel = self.Mz = 0.0
        self.reset()

    @property
    def time(self) -> float:
        """Return the simulated time since start [s] (exact multiple of dt)."""
        return self.steps * self.dt

    @property
    def state(self) -> np.ndarray:
        """Return a copy of the full state as an array: y, y_dot, delta, delta_dot, Y."""
        return np.array(self.full)

    @state.setter
    def state(self, value: Vector) -> None:
        """Set the full state; the string tyre's patch starts undeformed at its pose."""
        self.full = [float(v) for v in value]
        if self.p.tyre_model in STRING_TYRES:
            self._lay_new_patch()

    def _lay_new_patch(self) -> None:
        y, _, delta = self.full[:3]
        self.integrator.patch = Patch(self.p, self.travel, y, delta)
        self.eta1 = self.Mz = self.full[Y_FORCE] = 0.0

    @property
    def dynamic(self) -> list:
        """Return the dynamic state as floats (the string tyre's: with eta1 and the travel)."""
        if self.p.tyre_model in STRING_TYRES:
            return self.full[:4] + [self.eta1, self.travel]
        return [self.full[i] for i in self._dynamic]

    def initial_state(self) -> np.ndarray:
        full = np.array([self.y0, self.y_dot0, self.delta0, self.delta_dot0, self.Y0])
        return to_full(to_dynamic(full, self.p.tyre_model), 0.0, self.p)

    def reset(self) -> None:
        """
        Back to the start state (y0, y_dot0, delta0, delta_dot0, Y0); time goes on.

        Every part of the state is finite after it, for every tyre: the string tyre's
        travel, which a blown-up step can leave non-finite, starts again at 0 (the patch is
        laid anew at it; the road has no origin the physics depends on).
        """
        if not math.isfinite(self.travel):
            self.travel = 0.0
        self.state = self.initial_state()

    def _use(self, p: ShimmyParams) -> None:
        """Take the parameters ``p``: their integrator and which states are dynamic."""
        self.p = p
        self.integrator = Integrator(p, self.dt)
        self._relaxed = p.tyre_model in RELAXED_TYRES
        self._dynamic = DYNAMIC_STATES[p.tyre_model]

    def set_params(self, p: ShimmyParams) -> None:
        """
        Take new parameters between steps; the state goes on.

        The string tyre keeps its patch and leading edge through changes of its parameters
        (a new ``a`` lays at the new spacing from now on); it starts undeformed when the
        tyre model changes to it (the brush tyre's too, from the string tyre and back).
        """
        same_patch = self.p.tyre_model == p.tyre_model   # string <-> brush: laid anew
        patch = self.integrator.patch
        self._use(p)
        if p.tyre_model in STRING_TYRES and same_patch:
            self.integrator.patch = patch
            self.full[Y_FORCE], self.Mz = self.integrator.forces(self.dynamic)
            return
        self.state = to_full(to_dynamic(self.state, p.tyre_model), self.torque, p)

    def step(self, T: float = 0.0) -> list:
        """
        Advance one step of dt with torque T [N m] held; returns the new full state.

        As a list of floats (``full``; :attr:`state` is the same as an array): the real-time
        loop reads it a step at a time, where an array costs more than the physics. A step
        that blows up (a torque far beyond any rig, 1e300 N m) gives a non-finite state and
        still advances time, for every tyre: :meth:`reset` takes it from there.
        """
        self.torque = T = float(T)
        try:
            self._advance(T)
        except (ValueError, OverflowError, ZeroDivisionError):
            # blown up inside the step (the no-slip tyre's sqrt of a negative, math.sin(inf)):
            # a non-finite state like the other tyres', and the step is taken all the same
            self.full = [math.nan] * 5
        self.steps += 1
        return self.full

    def _advance(self, T: float) -> None:
        """Integrate one step with torque T [N m] held, into ``full`` (may raise)."""
        if self._relaxed:   # the dynamic state is the full state
            self.full = self.integrator.step(self.full, T)
        elif self.integrator.patch is not None:
            new = self.integrator.step(self.full[:4] + [self.eta1, self.travel], T)
            self.eta1, self.travel = new[4], new[5]
            Y, self.Mz = self.integrator.last_forces
            self.full = new[:4] + [Y]
        else:
            full = self.full
            y, delta, delta_dot = self.integrator.step([full[i] for i in self._dynamic], T)
            y_dot, _, _, Y = nonholonomic_solution(y, delta, delta_dot, T, self.p, math)
            self.full = [y, y_dot, delta, delta_dot, Y]
