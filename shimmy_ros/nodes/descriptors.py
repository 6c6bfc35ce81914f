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
ROS side of the parameter table: descriptors, declaration and validation callbacks.

Every node declares its rows of :data:`shimmy_ros.table.TABLE` through
:func:`declare_from_table`, which gives each a descriptor (type, unit, range, read-only),
accepts integers for float parameters (``-p k:=30000`` on the command line, ``ros2 param
set /plant k 30000`` at run time, both of which ROS would otherwise refuse as INTEGER),
refuses bad values with a reason (the range check is rclpy's own, from the descriptor; the
rest is :func:`shimmy_ros.table.validate`). Start-up values (``-p``, ``--params-file``)
that are out of range, of the wrong type or of a name no shimmy node has (a typo) are
refused before the node runs: :class:`StartupRefused` names each with its reason, and the
executables exit 2 with that message.
"""
from __future__ import annotations

from typing import Callable, List

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.parameter import Parameter
from shimmy_ros import table
from shimmy_ros.nodes.rclpy_internals import startup_overrides

_ROS_TYPE = {float: ParameterType.PARAMETER_DOUBLE, int: ParameterType.PARAMETER_INTEGER,
             bool: ParameterType.PARAMETER_BOOL, str: ParameterType.PARAMETER_STRING,
             list: ParameterType.PARAMETER_STRING_ARRAY}


def descriptor(p: table.Param) -> ParameterDescriptor:
    d = ParameterDescriptor(name=p.name, type=_ROS_TYPE[p.type],
                            description=p.full_description(), read_only=p.read_only)
    if p.type is float and p.min is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(p.min),
                                                     to_value=float(p.max), step=0.0)]
    elif p.type is int and p.min is not None:
        d.integer_range = [IntegerRange(from_value=int(p.min), to_value=int(p.max), step=1)]
    constraint = p.constraint_text()
    if constraint:
        d.additional_constraints = constraint
    return d


def _coerce_list(parameters: List[Parameter]) -> List[Parameter]:
    out = []
    for prm in parameters:
        row = table.BY_NAME.get(prm.name)  # float-typed names are unique in the table
        if row is not None and row.type is float and prm.type_ == Parameter.Type.INTEGER:
            prm = Parameter(prm.name, Parameter.Type.DOUBLE, float(prm.value))
        out.append(prm)
    return out


#: start-up names that are not ours but belong to ROS itself
_ROS_OWN = ('use_sim_time', 'start_type_description_service', 'qos_overrides.')


class StartupRefused(SystemExit):
    """Bad start-up parameters; str() names each with its reason (exit code 2)."""


def declare_from_table(node, kind: str,
                       on_change: Callable[[dict], None] | None = None) -> dict:
    """
    Declare the parameters of ``kind`` on ``node``; returns {name: value}.

    ``on_change(changed)`` is called after a successful set with {name: new value}.
    Bad start-up values raise :class:`StartupRefused` before anything is declared.
    """
    rows = table.for_node(kind)
    check_startup_values(node, kind, rows)
    for row in rows:
        node.declare_parameter(row.name, row.default, descriptor(row))
    names = {row.name for row in rows}

    def validate(parameters: List[Parameter]) -> SetParametersResult:
        for prm in parameters:
            if not prm.name:   # rclpy would create a parameter named '' (undeclared names
                reason = "a parameter needs a name: '' is not one"   # are refused by rclpy)
                node.get_logger().warning(f'rejected a parameter named {prm.name!r}: {reason}')
                return SetParametersResult(successful=False, reason=reason)
            if prm.name not in names:
                continue
            reason = table.validate(prm.name, prm.value, kind)
            if reason is not None:
                node.get_logger().warning(f'rejected {prm.name} = {prm.value!r}: {reason}')
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    node.add_pre_set_parameters_callback(_coerce_list)
    node.add_on_set_parameters_callback(validate)
    if on_change is not None:
        def post(parameters: List[Parameter]) -> None:
            changed = {p.name: _plain(p.value) for p in parameters if p.name in names}
            if changed:
                on_change(changed)
        node.add_post_set_parameters_callback(post)
    return {row.name: _plain(node.get_parameter(row.name).value) for row in rows}


def check_startup_values(node, kind: str, rows) -> None:
    """
    Check the start-up overrides of ``node`` (``-p``, ``--params-file``) against the table.

    Integers for float rows become floats; every value out of range, of the wrong type or of a
    name no shimmy node has (a typo) is named with its reason in one :class:`StartupRefused`.
    Names of the other nodes' rows are fine: a '/**' section of a parameters file, or the rig's
    one process, gives every node all of them.
    """
    overrides = startup_overrides(node)
    problems = []
    for row in rows:
        if row.name in overrides:
            raw = overrides[row.name].value
            value = table.coerce(row, raw)
            reason = table.validate(row.name, value, kind)
            if reason is not None:
                problems.append(f'{row.name}:={raw!r}: {reason}')
                del overrides[row.name]
            else:
                overrides[row.name] = Parameter(row.name, value=value)
    for name in overrides:
        if name not in table.BY_NAME and not name.startswith(_ROS_OWN):
            problems.append(f'{name}: no such parameter (this node has: '
                            f'{", ".join(r.name for r in rows)})')
    if problems:
        raise StartupRefused(f'{node.get_fully_qualified_name()}: refused start-up '
                             'parameters: ' + '; '.join(problems))


def _plain(value):
    return list(value) if isinstance(value, (list, tuple)) else value


def parameter_values(node) -> dict:
    """Return every parameter of a node in this process {name: value} (a snapshot's values)."""
    return {name: p.value for name, p in node.get_parameters_by_prefix('').items()}
