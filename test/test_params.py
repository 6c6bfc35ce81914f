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

"""The parameter table, the generated YAML file and reference tables, and start-up overrides."""
import pathlib
import subprocess
import sys

import pytest
import rclpy
from rclpy.parameter import Parameter
from shimmy_ros import names, table
from shimmy_ros.cli import generate
from shimmy_ros.model.parameters import ShimmyParams
from shimmy_ros.nodes.controller import ControllerNode
from shimmy_ros.nodes.plant import PlantNode
import yaml

ROOT = pathlib.Path(__file__).resolve().parents[1]
YAML = ROOT / 'config' / 'shimmy.yaml'


def test_yaml_file_is_generated_from_the_table():
    assert YAML.read_text() == generate.yaml_text(), \
        'config/shimmy.yaml is stale: python -m shimmy_ros.cli.generate write'
    data = yaml.safe_load(YAML.read_text())
    assert data['/plant']['ros__parameters']['k'] == 60000.0
    assert data['/controller']['ros__parameters']['lambda'] == 0.0


def test_reference_parameter_table_is_generated_from_the_table():
    assert generate.markdown_table() in (ROOT / generate.REFERENCE).read_text(), \
        'the reference parameter table is stale: python -m shimmy_ros.cli.generate write'


def test_reference_topic_table_is_generated_from_the_names():
    reference = (ROOT / generate.REFERENCE).read_text()
    assert '<!-- topics table: generated -->\n' + generate.topics_table() in reference, \
        'the reference topic table is stale: python -m shimmy_ros.cli.generate write'
    for t in names.TOPICS:   # every topic of the rig, with its type
        assert f'| `{t.name}` | {t.type.replace("/msg/", "/")} |' in reference, t.name


def test_write_regenerates_every_generated_file_and_nothing_else(tmp_path):
    files = sorted({name for name, _, _ in generate.GENERATED})
    for name in files:
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        text = (ROOT / name).read_text()
        if name == generate.REFERENCE:   # stale tables: write puts the current ones back
            text = text.replace('| `fork_rate` |', '| `fork_rate_old` |')
            text = text.replace('| plant | `k` |', '| plant | `k_old` |')
        (tmp_path / name).write_text(text)
    written = generate.write_generated(tmp_path)
    assert sorted(written) == sorted(str(tmp_path / n) for n in files)
    for name in files:
        assert (tmp_path / name).read_text() == (ROOT / name).read_text(), name


def test_every_row_belongs_to_a_node_of_the_package():
    assert {p.node for p in table.TABLE} <= set(names.NODES)
    assert table.NODES == names.NODES


def test_defaults_are_the_model_defaults():
    d = ShimmyParams()
    for name in ('m', 'Izz', 'e', 'f', 'C', 'k', 'v', 'sigma', 'tyre_model'):
        assert table.BY_NAME[name].default == getattr(d, name)
    for p in table.TABLE:
        assert table.validate(p.name, p.default) is None, p.name
        assert p.description


@pytest.mark.parametrize('name, value, words', [
    ('k', -1.0, 'k must be > 0'), ('sigma', 0.0, 'sigma must be > 0'),
    ('v', 0.0, 'v must be > 0'), ('k', 'stiff', 'must be a number'),
    ('tyre_model', 'pneumatic', 'must be one of'), ('k', float('nan'), 'finite'),
    ('k', 2e7, 'above the maximum'), ('enabled', 1, 'type bool'),
    ('tyre_contact_half_length', -0.1, 'must be > 0'),
    ('tyre_contact_half_length', float('nan'), 'finite'),
    ('tyre_contact_half_length', 5.0, 'above the maximum'),
])
def test_validate_gives_a_reason(name, value, words):
    reason = table.validate(name, value)
    assert reason is not None and words in reason


def test_integer_accepted_for_float_parameters():
    assert table.validate('k', 30000) is None
    assert table.coerce(table.BY_NAME['k'], 30000) == 30000.0
    assert table.validate('max_catchup_steps', 2.5) is not None


def _context(args):
    ctx = rclpy.Context()
    rclpy.init(args=['x', '--ros-args'] + args, context=ctx)
    return ctx


def test_params_file_is_usable_with_ros_args(ros, tmp_path):
    ctx = _context(['--params-file', str(YAML)])
    try:
        plant = PlantNode(context=ctx)
        controller = ControllerNode(context=ctx)
        for p in table.for_node('plant'):
            assert plant.get_parameter(p.name).value == p.default
        assert controller.get_parameter('lambda').value == 0.0
        plant.destroy_node()
        controller.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    # a changed copy is really read
    data = yaml.safe_load(YAML.read_text())
    data['/plant']['ros__parameters']['k'] = 30000.0
    data['/controller']['ros__parameters']['lambda'] = 573.9
    changed = tmp_path / 'p.yaml'
    changed.write_text(yaml.safe_dump(data))
    ctx = _context(['--params-file', str(changed)])
    try:
        plant = PlantNode(context=ctx)
        controller = ControllerNode(context=ctx)
        assert plant.sim.p.k == 30000.0
        assert controller.values['lambda'] == 573.9
        plant.destroy_node()
        controller.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_start_up_overrides_integer_accepted(ros):
    ctx = _context(['-p', 'k:=30000', '-p', 'tyre_model:=nonholonomic'])
    try:
        plant = PlantNode(context=ctx)
        assert plant.get_parameter('k').value == 30000.0
        assert plant.get_parameter('k').type_ == Parameter.Type.DOUBLE
        assert plant.sim.p.tyre_model == 'nonholonomic'
        plant.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


@pytest.mark.parametrize('args, words', [
    (['-p', 'sigma:=-1.0'], ['sigma:=-1.0', 'sigma']),
    (['-p', 'tyre_model:=magic'], ["tyre_model:='magic'", 'relaxed']),
    (['-p', 'k:=stiff'], ["k:='stiff'", 'must be a number']),
    (['-p', 'lamda:=500.0'], ['lamda: no such parameter', 'k, v, sigma']),
])
def test_bad_start_up_parameters_are_refused_with_name_and_reason(ros, args, words):
    from shimmy_ros.nodes.descriptors import StartupRefused
    ctx = _context(args)
    try:
        with pytest.raises(StartupRefused) as err:
            PlantNode(context=ctx)
        text = str(err.value)
        assert text.startswith('/plant: refused start-up parameters: ')
        assert all(w in text for w in words), text
    finally:
        rclpy.try_shutdown(context=ctx)


def test_a_bad_parameters_file_is_refused_by_the_executable(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/controller:\n  ros__parameters:\n    lamda: 500.0\n    torque_limit: -3.0\n')
    r = subprocess.run([sys.executable, '-m', 'shimmy_ros.cli.main', 'controller', '--ros-args',
                        '--params-file', str(bad)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and 'Traceback' not in r.stderr, r.stderr
    assert 'lamda: no such parameter' in r.stderr and 'torque_limit:=-3.0' in r.stderr
    # the shipped file and a '/**' section that gives every node every name are fine
    ok = tmp_path / 'ok.yaml'
    ok.write_text('/**:\n  ros__parameters:\n    lambda: 200.0\n    k: 30000.0\n')
    r = subprocess.run([sys.executable, '-m', 'shimmy_ros.cli.main', 'rig', '--ros-args',
                        '--params-file', str(ok), '-p', 'duration:=0.3', '-p', 'record:=false'],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and 'k=30000' in r.stdout and 'lambda=200' in r.stdout, \
        r.stdout + r.stderr


@pytest.mark.parametrize('exe', ['rig', 'plant', 'controller', 'recorder', 'foxglove'])
def test_an_executable_asked_for_help_lists_its_parameters_and_runs_nothing(exe, tmp_path):
    """``shimmy rig --help`` once ran a 10 s rig and recorded it: ROS nodes take no options."""
    r = subprocess.run([sys.executable, '-m', 'shimmy_ros.cli.main', exe, '--help'],
                       capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert r.returncode == 0 and r.stderr == '', r.stderr
    assert r.stdout.startswith(f'usage: shimmy {exe} [--ros-args')
    assert list(tmp_path.iterdir()) == []   # no recording, nothing run
    nodes = {'rig': ('rig', 'plant', 'controller')}.get(exe, (exe,))
    for node in nodes:
        for row in table.for_node(node):
            assert f'    {row.name} ' in r.stdout and row.full_description() in r.stdout, row.name
    if exe == 'rig':
        assert 'k                          60000.0      Lateral king-pin spring' in r.stdout


def test_descriptors_carry_units_ranges_and_read_only(ros):
    ctx = _context([])
    try:
        plant = PlantNode(context=ctx)
        d = plant.describe_parameter('k')
        assert 'N/m' in d.description
        assert d.floating_point_range[0].from_value == 1.0
        assert plant.describe_parameter('rate_hz').read_only
        assert 'relaxed' in plant.describe_parameter('tyre_model').additional_constraints
        plant.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_ci_runs_the_readme_test_command():
    readme = (ROOT / 'README.md').read_text()
    ci = (ROOT / '.ci' / 'run').read_text()
    test_cmd = next(ln for ln in readme.splitlines()
                    if ln.startswith('python3 -m venv') and ' -m pytest ' in ln)
    assert test_cmd in ci.splitlines()
    # one run of the whole suite: the real-time tests one group on one worker (conftest), the
    # rest on two more at idle priority; reruns named (-rfER), the slowest tests named
    assert test_cmd.endswith('pytest -q -n 3 --dist loadgroup -rfER --durations=15')
