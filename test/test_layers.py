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
The house rules of the package, read from its source: layers, public names, short functions.

Layers: ``physics`` < ``names``, ``params``, ``plots``, ``description`` < ``recording``,
``study``, ``animation`` < ``nodes`` < ``cli``, ``testing``;
a module imports only from its own layer and those below. Below ``nodes`` nothing imports
ROS. No module imports another module's ``_private`` name. No function is over 60 lines.
"""
import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / 'shimmy_ros'
LAYER = {'physics': 1, 'names': 2, 'params': 2, 'plots': 2, 'description': 2, 'recording': 3,
         'study': 3, 'animation': 3,
         'nodes': 4, 'cli': 5, 'testing': 5}
ROS = ('rclpy', 'rcl_interfaces', 'std_msgs', 'sensor_msgs', 'std_srvs', 'diagnostic_msgs',
       'rosgraph_msgs', 'builtin_interfaces')
MAX_LINES = 60


def _modules():
    for path in sorted(PACKAGE.rglob('*.py')):
        name = '.'.join(path.relative_to(PACKAGE.parent).with_suffix('').parts)
        yield name, path, ast.parse(path.read_text())


def _layer(module: str) -> int:
    parts = module.split('.')
    return LAYER.get(parts[1], 0) if len(parts) > 1 and parts[0] == 'shimmy_ros' else 0


def _imports(tree):
    """(line, module, names) of every import, also those inside functions."""
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            yield node.lineno, node.module, [a.name for a in node.names]
        elif isinstance(node, ast.Import):
            for a in node.names:
                yield node.lineno, a.name, []


def test_every_module_has_a_layer():
    assert [m for m, _, _ in _modules() if m != 'shimmy_ros.__init__' and not _layer(m)] == []


def test_no_module_imports_from_a_layer_above_its_own():
    upward = []
    for module, path, tree in _modules():
        for line, imported, names in _imports(tree):
            targets = [imported] + [f'{imported}.{n}' for n in names]
            layer = max(_layer(t) for t in targets)
            if imported.startswith('shimmy_ros') and layer > _layer(module):
                upward.append(f'{path.name}:{line} {module} imports {imported}')
    assert upward == []


def test_below_the_nodes_nothing_imports_ros():
    found = [f'{path.name}:{line} imports {imported}' for module, path, tree in _modules()
             if _layer(module) < LAYER['nodes']
             for line, imported, _ in _imports(tree) if imported.split('.')[0] in ROS]
    assert found == []


def test_no_module_imports_a_private_name_of_another():
    private = [f'{path.name}:{line} {imported}.{n}' for _, path, tree in _modules()
               for line, imported, names in _imports(tree)
               if imported.startswith('shimmy_ros')
               for n in names if n.startswith('_') and not n.startswith('__')]
    assert private == []


def test_functions_are_short_enough_to_hold_in_view():
    long = [f'{path.name}:{node.lineno} {node.name}: {node.end_lineno - node.lineno + 1} lines'
            for _, path, tree in _modules() for node in ast.walk(tree)
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
            and node.end_lineno - node.lineno + 1 > MAX_LINES]
    assert long == []
