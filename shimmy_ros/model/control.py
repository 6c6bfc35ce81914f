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
The rig's damper: its parameters, its law, the loop's delay, and what the linearisation sees.

``T(t) = -sat(lambda * delta_dot(t - loop_delay), torque_limit)`` (seed section 10, with the
damper's saturation and the loop's delay). One object, :class:`Damper`, for the controller
node (:mod:`shimmy_ros.nodes.controller`), the offline simulation, the batch runs, the orbit
continuation and the basin of the straight run. Its fields are rows of the parameter table
(:mod:`shimmy_ros.table`), declared here as the model's are in
:mod:`shimmy_ros.model.parameters`: ``lambda`` and ``torque_limit`` the controller's,
``loop_delay`` the plant's (the plant applies each answer that late). Floats or numpy arrays
(a batch of dampers).

The delay is taken in whole steps of the plant: ``round(loop_delay / dt)``, half a step
rounding up (:meth:`Damper.delay_steps`). At 0 the plant applies, over each step, the answer
to the state that began it (held over the step: worth half a step of delay by itself); at
``d`` steps, the answer to the state ``d`` steps before that.
"""
from __future__ import annotations

import collections
from dataclasses import dataclass, fields, replace
import random
from typing import Any, Dict, Optional

import numpy as np
from shimmy_ros.model.arrays import Real
from shimmy_ros.model.parameters import parameter, ParameterInfo, ShimmyParams


def damping_torque(delta_dot: Real, lam: Real, torque_limit: Real) -> Real:
    """T [N m] = -lam * delta_dot [rad/s], saturated to +/- torque_limit [N m]."""
    T = -lam * delta_dot
    if isinstance(T, np.ndarray) or isinstance(torque_limit, np.ndarray):
        return np.clip(T, -torque_limit, torque_limit)
    return min(max(T, -torque_limit), torque_limit)


def whole_steps(seconds: Real, dt: float) -> Any:
    """Return ``seconds`` [s] in whole steps of ``dt`` (the nearest, half rounding up)."""
    steps = np.floor(np.asarray(seconds, dtype=float) / dt + 0.5 + 1e-9).astype(int)
    return int(steps) if steps.ndim == 0 else steps


@dataclass(frozen=True)
class Damper:
    """
    The rig's damper: ``T = -sat(lam * delta_dot(t - delay), torque_limit)``.

    ``lam`` [N m s/rad] is the gain (the parameter ``lambda``), ``torque_limit`` [N m] the
    most torque it gives, ``delay`` [s] the loop's delay (``loop_delay``). Any may be a numpy
    array (a batch of dampers).
    """

    lam: Any = parameter(0.0, 'N m s/rad', 'Damping gain of T = -lambda * delta_dot', 0.0, 1e6,
                         name='lambda', search=(0.0, 1e4))
    torque_limit: Any = parameter(2000.0, 'N m', 'Saturation of the damping torque', 0.0, 1e6,
                                  search=(1.0, 1e3), linear=False)
    delay: Any = parameter(0.0, 's', "The loop's delay: each step the plant applies the answer "
                           'to the state it published this long before, in whole steps (the '
                           'nearest; half a step rounds up); in real time it adds to the '
                           "loop's own latency", 0.0, 1.0, name='loop_delay', search=(0.0, 0.5),
                           linear=False, node='plant')
    jitter: Any = parameter(0.0, 's', "The loop delay's jitter, for testing a controller: each "
                            'answer is applied up to this much earlier or later than '
                            'loop_delay, uniformly in whole steps (seeded by loop_seed; never '
                            'before its state)', 0.0, 1.0, name='loop_delay_jitter',
                            linear=False, node='plant')
    loss: Any = parameter(0.0, '', 'The share of answers lost, for testing a controller: each '
                          'is dropped with this chance and the last torque held (seeded by '
                          'loop_seed)', 0.0, 1.0, name='answer_loss', linear=False, node='plant')

    def delay_steps(self, dt: float) -> Any:
        """Return the delay in whole steps of ``dt`` [s] (the nearest, half rounding up)."""
        return whole_steps(self.delay, dt)

    def jitter_steps(self, dt: float) -> Any:
        """Return the delay's jitter in whole steps of ``dt`` [s], as :meth:`delay_steps`."""
        return whole_steps(self.jitter, dt)

    def torque(self, delta_dot: Real) -> Any:
        """Return T [N m] for the fork rate ``delta_dot`` [rad/s]: a float, or an array."""
        return damping_torque(delta_dot, self.lam, self.torque_limit)

    @property
    def linear_gain(self) -> Real:
        """
        Return the law's gain about the straight run [N m s/rad]: what the linearisation sees.

        ``lam`` wherever the damper gives any torque at all (torque_limit > 0: a small
        delta_dot never saturates it); 0 for a damper limited to no torque.
        """
        if isinstance(self.lam, np.ndarray) or isinstance(self.torque_limit, np.ndarray):
            return np.where(np.asarray(self.torque_limit) > 0, self.lam, 0.0)
        return self.lam if self.torque_limit > 0 else 0.0

    def with_(self, **changes: Any) -> 'Damper':
        """Return a copy with some fields changed (by field name: lam, torque_limit, delay)."""
        return replace(self, **changes)

    def with_values(self, values: Dict[str, Any]) -> 'Damper':
        """Return a copy with the parameters of ``values`` changed (by table name: lambda)."""
        return replace(self, **{FIELD[n]: v for n, v in values.items() if n in FIELD})

    def value(self, name: str) -> Real:
        """Return a parameter by its table name ('lambda', 'torque_limit', 'loop_delay')."""
        return getattr(self, FIELD[name])

    def as_dict(self) -> dict:
        """Return {table name: value} of its parameters."""
        return {n: getattr(self, f) for n, f in FIELD.items()}

    @classmethod
    def of(cls, values: Dict[str, Any]) -> 'Damper':
        """Make the damper of a parameter dict (the loop's; unknown keys ignored)."""
        return cls().with_values(values)


#: the damper's parameters by their table names, and the field each is
FIELD = {f.metadata['info'].name or f.name: f.name for f in fields(Damper)}
#: its parameters' names, in the table's order
NAMES = tuple(FIELD)
#: the law's own parameters (the controller's), without the loop's delay (the plant's)
LAW = tuple(f.metadata['info'].name or f.name for f in fields(Damper)
            if f.metadata['info'].node is None)
#: what is known of each, by table name
INFO: Dict[str, ParameterInfo] = {f.metadata['info'].name or f.name: f.metadata['info']
                                  for f in fields(Damper)}
DEFAULT = Damper()
#: the damper's parameters that the straight run's linearisation sees: its gain alone (a
#: small swing never reaches the limit)
LINEAR = tuple(n for n, i in INFO.items() if i.linear)


class DelayLine:
    """
    The answers of the loop, held ``steps`` steps before the plant applies them.

    Each step the plant pushes the answer now in force (the last that arrived, or the held
    one) and applies what comes out: the one pushed ``steps`` steps before. Before that
    many answers were pushed, 0 N m comes out (the loop had answered nothing yet). A change
    of ``steps`` keeps the newest answers. For testing a controller, ``jitter`` steps move
    each read up to that many steps either way (never before its state), and ``loss``
    drops that share of the answers pushed (the last one is pushed again), both drawn from
    ``seed``.
    """

    def __init__(self, steps: int = 0, jitter: int = 0, loss: float = 0.0, seed: int = 0):
        self.steps, self.jitter, self.loss = int(steps), int(jitter), float(loss)
        self.line: collections.deque = collections.deque(maxlen=self.steps + self.jitter + 1)
        self.rng = random.Random(seed)
        self.pushed = 0
        self.lost = 0                #: answers dropped so far

    def resize(self, steps: int, jitter: Optional[int] = None,
               loss: Optional[float] = None) -> None:
        """Make the delay ``steps`` steps (and the jitter, the loss), the newest answers kept."""
        self.steps = int(steps)
        self.jitter = self.jitter if jitter is None else int(jitter)
        self.loss = self.loss if loss is None else float(loss)
        size = self.steps + self.jitter + 1
        old = list(self.line)[-size:]
        self.line = collections.deque(old, maxlen=size)

    def push(self, answer: float) -> float:
        """Push the answer in force now and return the one to apply [N m]."""
        if self.loss and self.line and self.rng.random() < self.loss:
            answer = self.line[-1]   # lost: the last one held
            self.lost += 1
        self.line.append(answer)
        self.pushed += 1
        depth = self.steps
        if self.jitter:
            depth = max(0, depth + self.rng.randint(-self.jitter, self.jitter))
        if depth >= len(self.line) or depth >= self.pushed:
            return 0.0
        return self.line[-1 - depth]

    def clear(self) -> None:
        """Forget every answer (a reset: the loop starts again)."""
        self.line.clear()


def with_value(p: ShimmyParams, damper: Damper, name: str, value: Real) -> tuple:
    """
    Return (ShimmyParams, Damper) with the loop's parameter ``name`` at ``value``.

    ``name`` is a model parameter or one of the damper's (NAMES); ``value`` a float or an
    array (a batch). What every analysis that sweeps, maps or continues "a parameter of the
    loop" calls, so none of them spells a parameter's name.
    """
    if name in FIELD:
        return p, damper.with_values({name: value})
    return p.with_(**{name: value}), damper


def value_of(p: ShimmyParams, damper: Damper, name: str) -> Real:
    """Return the loop's parameter ``name`` (the model's or the damper's)."""
    return damper.value(name) if name in FIELD else getattr(p, name)
