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
``shimmy param list|get|set|describe NODE [NAME] [VALUE]``: ``ros2 param`` without ros2cli.

Same syntax, output wording and exit codes as ``ros2 param`` (Jazzy), over the standard
parameter services of any node: ``Set parameter successful`` / ``Setting parameter failed:
<reason>`` (stderr, exit 0, as ros2cli does), ``Double value is: 60000.0``, ``Node not found``
(stderr, exit 1). Values are parsed as YAML, as ``ros2 param set`` does. Without the ros2
daemon, the node is waited for up to ``--timeout`` seconds (default 5) of discovery.
"""
from __future__ import annotations

import argparse
import sys
import time

from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType
import rclpy
from rclpy.parameter import get_parameter_value
from rclpy.parameter_client import AsyncParameterClient
from shimmy_ros.nodes.discovery import announce_often
from shimmy_ros.nodes.spin import split_ros_args

_TYPE_STRING = {
    ParameterType.PARAMETER_BOOL: 'boolean', ParameterType.PARAMETER_INTEGER: 'integer',
    ParameterType.PARAMETER_DOUBLE: 'double', ParameterType.PARAMETER_STRING: 'string',
    ParameterType.PARAMETER_BYTE_ARRAY: 'byte array',
    ParameterType.PARAMETER_BOOL_ARRAY: 'boolean array',
    ParameterType.PARAMETER_INTEGER_ARRAY: 'integer array',
    ParameterType.PARAMETER_DOUBLE_ARRAY: 'double array',
    ParameterType.PARAMETER_STRING_ARRAY: 'string array',
    ParameterType.PARAMETER_NOT_SET: 'not set',
}
_GET_LABEL = {
    ParameterType.PARAMETER_BOOL: ('Boolean value is:', 'bool_value'),
    ParameterType.PARAMETER_INTEGER: ('Integer value is:', 'integer_value'),
    ParameterType.PARAMETER_DOUBLE: ('Double value is:', 'double_value'),
    ParameterType.PARAMETER_STRING: ('String value is:', 'string_value'),
    ParameterType.PARAMETER_BYTE_ARRAY: ('Byte values are:', 'byte_array_value'),
    ParameterType.PARAMETER_BOOL_ARRAY: ('Boolean values are:', 'bool_array_value'),
    ParameterType.PARAMETER_INTEGER_ARRAY: ('Integer values are:', 'integer_array_value'),
    ParameterType.PARAMETER_DOUBLE_ARRAY: ('Double values are:', 'double_array_value'),
    ParameterType.PARAMETER_STRING_ARRAY: ('String values are:', 'string_array_value'),
}


def absolute_node_name(name: str) -> str:
    return name if name.startswith('/') else '/' + name


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='shimmy param',
                                 description='ros2 param over the standard parameter services')
    sub = ap.add_subparsers(dest='verb', required=True)
    for verb, helptext in (('list', 'Output a list of available parameters'),
                           ('get', 'Get parameter'), ('set', 'Set parameter'),
                           ('describe', 'Show descriptive information about parameters')):
        p = sub.add_parser(verb, help=helptext)
        p.add_argument('node_name', nargs='?' if verb == 'list' else None,
                       help='Name of the ROS node')
        if verb == 'get':
            p.add_argument('parameter_name')
            p.add_argument('--hide-type', action='store_true')
        elif verb == 'set':
            p.add_argument('params_and_values', nargs='+', metavar='name value')
        elif verb == 'describe':
            p.add_argument('parameter_names', nargs='+')
        elif verb == 'list':
            p.add_argument('--param-type', action='store_true')
        p.add_argument('--timeout', type=float, default=5.0,
                       help='Seconds to wait for the node to be discovered (default 5)')
    return ap


def _wait(node, future, timeout: float = 10.0):
    end = time.monotonic() + timeout
    while not future.done() and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    return future.result() if future.done() else None


def _node_names(node) -> set:
    return {(ns.rstrip('/') + '/' + n) for n, ns in node.get_node_names_and_namespaces()}


def _wait_for_node(node, target: str, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if target in _node_names(node):
            return True
        rclpy.spin_once(node, timeout_sec=0.05)
    return target in _node_names(node)


def _targets(args, node):
    """Return the full names of the nodes asked about; None (said as ros2 param does) if absent."""
    if args.verb == 'list' and not args.node_name:
        rclpy.spin_once(node, timeout_sec=min(args.timeout, 1.0))
        return sorted(_node_names(node) - {node.get_fully_qualified_name()})
    target = absolute_node_name(args.node_name)
    if not _wait_for_node(node, target, args.timeout):
        print('Node not found', file=sys.stderr)
        return None
    return [target]


def run(args, node) -> int:
    """Execute a parsed ``shimmy param`` command with ``node``; returns the exit code."""
    targets = _targets(args, node)
    if targets is None:
        return 1
    clients = {t: AsyncParameterClient(node, t) for t in targets}
    for t, client in clients.items():
        if not client.wait_for_services(timeout_sec=args.timeout):
            print(f"Exception while calling service of node '{t}': service not available",
                  file=sys.stderr)
            return 1
    if args.verb == 'list':
        return list_parameters(args, node, clients)
    verb = {'get': get_parameter, 'set': set_parameters, 'describe': describe_parameters}
    return verb[args.verb](args, node, clients[targets[0]])


def list_parameters(args, node, clients: dict) -> int:
    """``list [NODE] [--param-type]``: each node's parameter names (a node per heading)."""
    for t, client in clients.items():
        resp = _wait(node, client.list_parameters())
        if resp is None:
            print(f"Exception while calling service of node '{t}': timeout", file=sys.stderr)
            continue
        if not args.node_name:
            print(f'{t}:')
        names = sorted(resp.result.names)
        types = {}
        if args.param_type:
            d = _wait(node, client.describe_parameters(names))
            types = {x.name: _TYPE_STRING.get(x.type, '?') for x in d.descriptors}
        for n in names:
            print(f'  {n} (type: {types[n]})' if args.param_type else f'  {n}')
    return 0


def get_parameter(args, node, client) -> int:
    """``get NODE NAME [--hide-type]``: its value, labelled with its type as ros2 param does."""
    resp = _wait(node, client.get_parameters([args.parameter_name]))
    if resp is None or not resp.values:
        print('Parameter not set', file=sys.stderr)
        return 1
    pv = resp.values[0]
    if pv.type == ParameterType.PARAMETER_NOT_SET:
        print('Parameter not set.')
        return 0
    label, field = _GET_LABEL[pv.type]
    value = getattr(pv, field)
    if not isinstance(value, (bool, int, float, str)):
        value = list(value)
    print(value if args.hide_type else f'{label} {value}')
    return 0


def set_parameters(args, node, client) -> int:
    """``set NODE NAME VALUE [NAME VALUE ...]``: values parsed as YAML; each result said."""
    pv = args.params_and_values
    if len(pv) % 2:
        print('Parameters must be provided as name/value pairs: name value [name value ...]. '
              f'Got {len(pv)} argument(s).', file=sys.stderr)
        return 1
    pairs = list(zip(pv[::2], pv[1::2]))
    msgs = [ParameterMsg(name=n, value=get_parameter_value(string_value=v)) for n, v in pairs]
    for (name, text), msg in zip(pairs, msgs):
        why = unsendable(msg.value)
        if why:   # rclpy would fail to serialize it (ros2 param shows a traceback here)
            kind = _declared_type(node, client, name)
            print(f'Setting parameter failed: cannot set {name} to {text}: '
                  f'{f"not {_a(kind)} ({why})" if kind else why}', file=sys.stderr)
            return 1
    resp = _wait(node, client.set_parameters(msgs))
    if resp is None:
        print('Setting parameter failed: no response from the node', file=sys.stderr)
        return 1
    for (name, _), result in zip(pairs, resp.results):
        ok = result.successful
        msg = 'Set parameter successful' if ok else 'Setting parameter failed'
        if result.reason:
            msg += ': ' + result.reason
        if len(pairs) > 1:
            msg = f'{name}: {msg}'
        print(msg, file=sys.stdout if ok else sys.stderr)
    return 0


_INT64 = (-2 ** 63, 2 ** 63 - 1)


def unsendable(pv) -> str:
    """Say why a ParameterValue made from YAML cannot be sent ('' if it can)."""
    if pv.type == ParameterType.PARAMETER_INTEGER and \
            not _INT64[0] <= pv.integer_value <= _INT64[1]:
        return f'{pv.integer_value} is outside the 64-bit integer range'
    if pv.type == ParameterType.PARAMETER_INTEGER_ARRAY and \
            any(not _INT64[0] <= v <= _INT64[1] for v in pv.integer_array_value):
        return 'an element is outside the 64-bit integer range'
    if pv.type == ParameterType.PARAMETER_STRING and not isinstance(pv.string_value, str):
        kind = type(pv.string_value)
        what = {dict: 'a YAML mapping', bytes: 'binary data'}.get(kind, f'a {kind.__name__}')
        return f'{what} is not a parameter value'
    return ''


def _a(noun: str) -> str:
    return ('an ' if noun[:1] in 'aeiou' else 'a ') + noun


def _declared_type(node, client, name: str) -> str:
    """Return the declared type of the node's parameter ``name`` ('' if it cannot be had)."""
    resp = _wait(node, client.describe_parameters([name]), timeout=3.0)
    if resp is None or not resp.descriptors or resp.descriptors[0].type == 0:
        return ''
    return _TYPE_STRING.get(resp.descriptors[0].type, '')


def describe_parameters(args, node, client) -> int:
    """``describe NODE NAME...``: type, description and constraints, as ros2 param prints them."""
    resp = _wait(node, client.describe_parameters(args.parameter_names))
    if resp is None:
        print('Exception while calling service: timeout', file=sys.stderr)
        return 1
    for d in resp.descriptors:
        print('Parameter name:', d.name)
        print('  Type:', _TYPE_STRING.get(d.type, '?'))
        if d.description:
            print('  Description:', d.description)
        print('  Constraints:')
        if d.read_only:
            print('    Read only: true')
        ranges = list(d.floating_point_range) + list(d.integer_range)
        if ranges:
            print('    Min value:', ranges[0].from_value)
            print('    Max value:', ranges[0].to_value)
            if ranges[0].step:
                print('    Step:', ranges[0].step)
        if d.additional_constraints:
            print('    Additional constraints:', d.additional_constraints)
    return 0


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    argv, ros_args = split_ros_args(argv)
    args = _parser().parse_args(argv)
    announce_often()   # found by the running nodes in ~0.5 s, not at their next 3 s
    rclpy.init(args=['shimmy_param'] + ros_args)
    node = rclpy.create_node(f'shimmy_param_{int(time.time() * 1e3) % 100000000}',
                             start_parameter_services=False)
    try:
        return run(args, node)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
