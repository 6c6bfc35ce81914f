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

The rooms, from the bottom up (a module imports only from its own floor and those below;
below ``nodes`` nothing imports ROS):

1. ``model`` (parameters, tyres, damper, equations, integrator, batches) and ``wire`` (the
   wire formats: CDR layouts, message definitions);
2. ``linear`` (the linear analysis: eigenvalues, sweeps, margins, modes, the string tyre's
   exact roots);
3. ``nonlinear`` (orbits, folds, regions, basins, the damper's design);
4. ``identification`` (parameters from a recording, with their intervals);
5. ``names`` (topics, joints, nodes) and ``table`` (the parameter table);
6. ``recording`` (MCAP files: writer, readers, runs, the report) and ``study`` (batches of
   runs, their tables);
7. ``views`` (figures, animations, the URDF, Foxglove scenes and playback);
8. ``nodes`` (the ROS nodes);
9. ``cli`` (the commands and the generated files) and ``testing`` (the pytest plugin).

The wire formats are taken from ``wire`` only, and ``recording`` draws nothing. No module
imports another module's ``_private`` name, and no imports go round in a circle. No module
is over 500 lines, no function over 60, no class over 300.
"""
import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / 'shimmy_ros'
LAYER = {'model': 1, 'wire': 1, 'linear': 2, 'nonlinear': 3, 'identification': 4,
         'names': 5, 'table': 5, 'recording': 6, 'study': 6, 'views': 7, 'nodes': 8, 'cli': 9,
         'testing': 9}
ROS = ('rclpy', 'rcl_interfaces', 'std_msgs', 'sensor_msgs', 'std_srvs', 'diagnostic_msgs',
       'rosgraph_msgs', 'builtin_interfaces')
MAX_LINES, MAX_CLASS_LINES, MAX_MODULE_LINES = 60, 300, 500
#: the wire formats' modules: imported from shimmy_ros.wire, nowhere else
WIRE_MODULES = ('cdr', 'msgdefs', 'strict_json')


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


def upward(modules) -> list:
    """Say every import of ``modules`` [(name, path, tree)] from a floor above its own."""
    found = []
    for module, path, tree in modules:
        for line, imported, names in _imports(tree):
            targets = [imported] + [f'{imported}.{n}' for n in names]
            layer = max(_layer(t) for t in targets)
            if imported.startswith('shimmy_ros') and layer > _layer(module):
                found.append(f'{path.name}:{line} {module} imports {imported}')
    return found


def test_no_module_imports_from_a_layer_above_its_own():
    assert upward(_modules()) == []


@pytest.mark.parametrize('module, source', [
    ('shimmy_ros.model.equations', 'from shimmy_ros.linear import string_roots\n'),
    ('shimmy_ros.linear.stability', 'def f():\n    from shimmy_ros.nonlinear import orbits\n'),
    ('shimmy_ros.nonlinear.folds', 'import shimmy_ros.identification.fit\n'),
    ('shimmy_ros.identification.fit', 'from shimmy_ros import table\n'),
    ('shimmy_ros.model.batch', 'from shimmy_ros import names\n'),
])
def test_the_check_finds_an_upward_import_it_is_given(module, source):
    """The floors' check fails on an upward import, also a lazy one inside a function."""
    found = upward([(module, Path('given.py'), ast.parse(source))])
    assert len(found) == 1 and module in found[0], found


def _graph() -> dict:
    """Return {module: the package's modules it imports} (those inside functions too)."""
    known = {m for m, _, _ in _modules()}
    graph = {}
    for module, _, tree in _modules():
        out = set()
        for _, imported, names in _imports(tree):
            out |= {t for t in [imported] + [f'{imported}.{n}' for n in names] if t in known}
        graph[module] = out - {module}
    return graph


def circles(graph: dict) -> list:
    """Return each import circle of ``graph`` once (as a sorted tuple of its modules)."""
    found, state = set(), {}

    def visit(node, path):
        state[node] = 'open'
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 'open':
                found.add(tuple(sorted(path[path.index(nxt):])))
            elif nxt not in state:
                visit(nxt, path + [nxt])
        state[node] = 'done'
    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    return sorted(found)


def test_no_imports_go_round_in_a_circle():
    assert circles({'a': {'b'}, 'b': {'a'}, 'c': {'a'}}) == [('a', 'b')]   # the check works
    assert circles(_graph()) == []


def test_modules_are_short_enough_to_find_your_way_in():
    long = [f'{path.relative_to(PACKAGE)}: {len(path.read_text().splitlines())} lines'
            for _, path, _ in _modules() if len(path.read_text().splitlines()) > MAX_MODULE_LINES]
    assert long == []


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


def _module_aliases(tree) -> set:
    """Return the names a module binds to our modules (``from shimmy_ros.x import y as z``)."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or '').startswith('shimmy_ros'):
            out |= {a.asname or a.name for a in node.names if not a.name.startswith('_')}
        elif isinstance(node, ast.Import):
            out |= {a.asname for a in node.names if a.asname and a.name.startswith('shimmy_ros')}
    return out


def _private_uses(tree) -> list:
    """Return (line, 'alias._name') where a module reads a private name through an alias."""
    aliases = _module_aliases(tree)
    return [(node.lineno, f'{node.value.id}.{node.attr}') for node in ast.walk(tree)
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
            and node.value.id in aliases and node.attr.startswith('_')
            and not node.attr.startswith('__')]


def test_no_module_reads_a_private_name_of_another_through_its_module():
    private = [f'{path.name}:{line} {used}' for _, path, tree in _modules()
               for line, used in _private_uses(tree)]
    assert private == []


def test_the_private_read_check_finds_one_it_is_given():
    tree = ast.parse('from shimmy_ros.linear import loop_delay as ld\nx = ld._finite(1.0)\n')
    assert _private_uses(tree) == [(2, 'ld._finite')]


def test_functions_are_short_enough_to_hold_in_view():
    long = [f'{path.name}:{node.lineno} {node.name}: {node.end_lineno - node.lineno + 1} lines'
            for _, path, tree in _modules() for node in ast.walk(tree)
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
            and node.end_lineno - node.lineno + 1 > MAX_LINES]
    assert long == []


def test_classes_are_short_enough_to_hold_in_view():
    long = [f'{path.name}:{node.lineno} class {node.name}: {node.end_lineno - node.lineno + 1} '
            'lines' for _, path, tree in _modules() for node in ast.walk(tree)
            if isinstance(node, ast.ClassDef)
            and node.end_lineno - node.lineno + 1 > MAX_CLASS_LINES]
    assert long == []


def test_the_wire_formats_come_from_their_layer_only():
    """The CDR layouts and message definitions live in wire/ and are imported from there."""
    assert sorted(p.stem for p in (PACKAGE / 'wire').glob('*.py') if p.stem != '__init__') == \
        sorted(WIRE_MODULES)
    elsewhere = [f'{path.name}:{line} {imported}' for _, path, tree in _modules()
                 for line, imported, names in _imports(tree)
                 if imported.startswith('shimmy_ros')
                 and not imported.startswith('shimmy_ros.wire')
                 and (imported.rsplit('.', 1)[-1] in WIRE_MODULES or
                      set(names) & set(WIRE_MODULES))]
    strays = [str(p) for p in PACKAGE.rglob('*.py') if p.stem in WIRE_MODULES
              and p.parent.name != 'wire']
    assert elsewhere == [] and strays == []


def test_recording_draws_nothing():
    """recording/ (files, runs, the report) imports no view: figures and scenes sit above it."""
    drawn = [f'{path.name}:{line} {imported}' for module, path, tree in _modules()
             if module.startswith('shimmy_ros.recording')
             for line, imported, _ in _imports(tree)
             if imported.startswith('shimmy_ros.views') or imported.split('.')[0] in
             ('matplotlib', 'foxglove', 'PIL')]
    assert drawn == []


def test_every_json_the_package_writes_is_strict():
    """JSON is written through wire/strict_json (NaN and Infinity as null), never json.dumps."""
    loose = [f'{path.name}:{node.lineno}' for module, path, tree in _modules()
             if module != 'shimmy_ros.wire.strict_json' for node in ast.walk(tree)
             if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
             and node.value.id == 'json' and node.attr in ('dumps', 'dump', 'JSONEncoder')]
    assert loose == []


def test_strict_json_refuses_what_strict_parsers_reject():
    """A NaN or an Infinity, bare or in numpy, is written null; the check is shown one to catch."""
    import json
    import numpy as np
    from shimmy_ros.wire import strict_json
    text = strict_json.dumps({'a': float('nan'), 'b': [np.float64('-inf'), 1.5],
                              'c': np.array([np.nan, 2.0]), 'd': np.int64(3)})
    assert json.loads(text, parse_constant=lambda c: pytest.fail(c)) == \
        {'a': None, 'b': [None, 1.5], 'c': [None, 2.0], 'd': 3}
    with pytest.raises(ValueError):
        strict_json.encoder().encode(float('nan'))
