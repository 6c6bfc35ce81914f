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
The rig's damper: its two parameters, its law, and what the linearisation sees of it.

``T = -sat(lambda * delta_dot, torque_limit)`` (seed section 10, with the damper's
saturation). One object, :class:`Damper`, for the controller node
(:mod:`shimmy_ros.nodes.controller`), the offline simulation, the batch runs, the orbit
continuation and the basin of the straight run. Its fields are the two rows of the
controller's parameters in the table (:mod:`shimmy_ros.table`), declared here as the model's
are in :mod:`shimmy_ros.model.parameters`. Floats or numpy arrays (a batch of dampers).
"""
from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any, Dict

import numpy as np
from shimmy_ros.model.arrays import Real
from shimmy_ros.model.parameters import parameter, ParameterInfo, ShimmyParams


def damping_torque(delta_dot: Real, lam: Real, torque_limit: Real) -> Real:
    """T [N m] = -lam * delta_dot [rad/s], saturated to +/- torque_limit [N m]."""
    T = -lam * delta_dot
    if isinstance(T, np.ndarray) or isinstance(torque_limit, np.ndarray):
        return np.clip(T, -torque_limit, torque_limit)
    return min(max(T, -torque_limit), torque_limit)


@dataclass(frozen=True)
class Damper:
    """
    The rig's damper: ``T = -sat(lam * delta_dot, torque_limit)``.

    ``lam`` [N m s/rad] is the gain (the parameter ``lambda``), ``torque_limit`` [N m] the
    most torque it gives. Either may be a numpy array (a batch of dampers).
    """

    lam: Any = parameter(0.0, 'N m s/rad', 'Damping gain of T = -lambda * delta_dot', 0.0, 1e6,
                         name='lambda', search=(0.0, 1e4))
    torque_limit: Any = parameter(2000.0, 'N m', 'Saturation of the damping torque', 0.0, 1e6,
                                  search=(1.0, 1e3), linear=False)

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
        """Return a copy with some fields changed (by field name: lam, torque_limit)."""
        return replace(self, **changes)

    def with_values(self, values: Dict[str, Any]) -> 'Damper':
        """Return a copy with the parameters of ``values`` changed (by table name: lambda)."""
        return replace(self, **{FIELD[n]: v for n, v in values.items() if n in FIELD})

    def value(self, name: str) -> Real:
        """Return a parameter by its table name ('lambda' or 'torque_limit')."""
        return getattr(self, FIELD[name])

    def as_dict(self) -> dict:
        """Return {table name: value} of both parameters."""
        return {n: getattr(self, f) for n, f in FIELD.items()}

    @classmethod
    def of(cls, values: Dict[str, Any]) -> 'Damper':
        """Make the damper of a parameter dict (the controller's; unknown keys ignored)."""
        return cls().with_values(values)


#: the damper's parameters by their table names, and the field each is
FIELD = {f.metadata['info'].name or f.name: f.name for f in fields(Damper)}
#: its parameters' names, in the table's order
NAMES = tuple(FIELD)
#: what is known of each, by table name
INFO: Dict[str, ParameterInfo] = {f.metadata['info'].name or f.name: f.metadata['info']
                                  for f in fields(Damper)}
DEFAULT = Damper()
#: the damper's parameters that the straight run's linearisation sees: its gain alone (a
#: small swing never reaches the limit)
LINEAR = tuple(n for n, i in INFO.items() if i.linear)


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
