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
The parameters of the nodes around a test's plant (:class:`ParameterAccess`, part of RigHarness).

Set on the plant, on a node object of the test's process, or on a node of another process
by its name (over the standard parameter services, as ``ros2 param set`` does); and read,
at the loop's start, from every loop node, for the recording's snapshot of what was in
force.
"""
from __future__ import annotations

from typing import Any, Callable, Optional, Union

import numpy as np
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from shimmy_ros import names
from shimmy_ros.nodes.descriptors import parameter_values

#: longest wait for a parameter change to reach the plant [s]
PARAMETER_TIMEOUT_S = 10.0


class ParameterAccess:
    """Setting and reading parameters of the plant and the nodes a test runs with it."""

    # what the harness it is a part of has (declared for the type checker only)
    plant: Any                          #: the PlantNode
    nodes: list                         #: the test's nodes in this process
    _clients: dict                      #: parameter clients by node name
    _spin_for: Callable[..., None]      #: spin until a predicate holds, or fail saying what
    loop_ready: bool                    #: the loop is closed and recorded (the first run())

    def set_parameters(self, node: Union[str, Node] = names.PLANT, values: Optional[dict] = None,
                       **params: Any) -> None:
        """
        Set parameters of the plant (default), a node object, or a node by name.

        ``values`` for names that are Python keywords: ``set_parameters('controller',
        {'lambda': 300.0})``. All of one call are set at once (atomically: one change, one
        cut of the report's segments, at one stamp, naming what changed); a value set to
        what it already is is no change, and a call that changes nothing cuts nothing.
        Returns once the change has reached the plant (it is then in the recording, and
        the report's segments are cut there: a change of any node but the package's own
        beside the loop). Before the first :meth:`run`, once it is set: the recording
        starts with the values then in force. A refused value raises ValueError with the
        node's reason.
        """
        self.set_parameters_at_once(node, dict(values or {}, **params), changed_only=True)

    def set_parameters_at_once(self, node: Union[str, Node], params: dict,
                               changed_only: bool = True) -> None:
        """
        Set ``params`` {name: value} of ``node`` in one atomic set; wait for it to be recorded.

        ``changed_only``: leave out the values that are what they already are (with none
        left, nothing is set). A kick sets its start state whole, so it always cuts.
        """
        before = len(self.plant.parameter_changes)
        # numpy's numbers as Python's (rclpy refused np.int64(9) with a raw TypeError)
        params = {k: v.item() if isinstance(v, np.generic) else v for k, v in params.items()}
        if isinstance(node, str):   # a node of this process by its name, if there is one
            node = next((n for n in [self.plant] + self.nodes
                         if node in (n.get_name(), n.get_fully_qualified_name())), node)
        if isinstance(node, Node):
            short = node.get_name()
            unknown = [k for k in params if not node.has_parameter(k)]
            if unknown:
                raise ValueError(f'{node.get_fully_qualified_name()} has no parameter '
                                 f'{", ".join(map(repr, unknown))} (it has: '
                                 f'{", ".join(sorted(node.get_parameters_by_prefix("")))})')
            if changed_only:
                params = _changes({k: node.get_parameter(k).value for k in params}, params)
            if not params:
                return
            try:
                result = node.set_parameters_atomically(
                    [Parameter(k, value=v) for k, v in params.items()])
            except ParameterException as exc:   # of another type
                raise ValueError(f'{node.get_fully_qualified_name()}: {exc}') from None
            refused = _refusals(params, result)
        else:
            short = node.rsplit('/', 1)[-1]
            if changed_only:
                params = _changes(self._get_remote(node, list(params)), params)
            if not params:
                return
            refused = self._set_remote(node, params)
        if refused:
            raise ValueError('parameters refused: ' + refused)
        if not self.loop_ready:   # nothing records changes yet: the start will hold them
            return

        def recorded() -> bool:   # this change's event (not another node's)
            return any(e.node == short and set(params) <= set(e.changed)
                       for e in self.plant.parameter_changes[before:])
        self._spin_for(recorded, PARAMETER_TIMEOUT_S,
                       f'the change of {", ".join(params)} to reach the plant')

    def _client(self, node: str) -> AsyncParameterClient:
        """Return the parameter client of a node in another process (made once, on the plant)."""
        full = node if node.startswith('/') else '/' + node
        if full not in self._clients:
            self._clients[full] = AsyncParameterClient(self.plant, full)
        client = self._clients[full]
        self._spin_for(client.services_are_ready, PARAMETER_TIMEOUT_S,
                       f'the parameter services of {full}')
        return client

    def _set_remote(self, node: str, params: dict) -> str:
        future = self._client(node).set_parameters_atomically(
            [Parameter(k, value=v) for k, v in params.items()])
        self._spin_for(future.done, PARAMETER_TIMEOUT_S, f'{node} to set its parameters')
        return _refusals(params, future.result().result)

    def _get_remote(self, node: str, keys: list) -> dict:
        """Return {name: value} of parameters of a node in another process (None: not set)."""
        future = self._client(node).get_parameters(keys)
        self._spin_for(future.done, PARAMETER_TIMEOUT_S, f'the parameters of {node}')
        return {k: parameter_value_to_python(v) for k, v in zip(keys, future.result().values)}

    def _snapshots(self) -> dict:
        """Return the parameters in force of every node of this process, for the recording."""
        return {node.get_fully_qualified_name(): parameter_values(node) for node in self.nodes}

    def _remote_snapshots(self) -> dict:
        """Return the parameters of a loop node (``controller``) in another process, if any."""
        local = {n.get_fully_qualified_name() for n in self.nodes + [self.plant]}
        out = {}
        for name, ns in self.plant.get_node_names_and_namespaces():
            full = ns.rstrip('/') + '/' + name
            if name not in names.LOOP_NODES or full in local:
                continue
            client = self._client(full)
            listed = client.list_parameters()
            self._spin_for(listed.done, PARAMETER_TIMEOUT_S, f'the parameters of {full}')
            keys = list(listed.result().result.names)
            got = client.get_parameters(keys)
            self._spin_for(got.done, PARAMETER_TIMEOUT_S, f'the parameters of {full}')
            out[full] = {k: parameter_value_to_python(v)
                         for k, v in zip(keys, got.result().values)}
        return out


def _refusals(params: dict, result) -> str:
    """Say why an atomic set was refused, with the node's reason ('' when it was not)."""
    if result.successful:
        return ''
    return f'{", ".join(params)}: {result.reason}'


def _changes(now: dict, params: dict) -> dict:
    """Return the part of ``params`` that differs from ``now`` (both {name: value})."""
    return {k: v for k, v in params.items() if not _same(now.get(k), v)}


def _same(old: Any, new: Any) -> bool:
    """Say if a parameter's value ``new`` is the one it has (50000 is 50000.0, True not 1)."""
    if isinstance(old, bool) or isinstance(new, bool):
        return type(old) is type(new) and old == new
    if isinstance(old, (int, float)) and isinstance(new, (int, float)):
        return float(old) == float(new)
    return type(old) is type(new) and old == new
