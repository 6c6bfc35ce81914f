"""The parameter table, the generated YAML file and README table, and start-up overrides."""
import pathlib

import pytest
import rclpy
import yaml
from rclpy.parameter import Parameter

from shimmy_ros import params as table
from shimmy_ros.controller import ControllerNode
from shimmy_ros.model import ShimmyParams
from shimmy_ros.plant import PlantNode

ROOT = pathlib.Path(__file__).resolve().parents[1]
YAML = ROOT / 'config' / 'shimmy.yaml'


def test_yaml_file_is_generated_from_the_table():
    assert YAML.read_text() == table.yaml_text(), \
        'config/shimmy.yaml is stale: python -m shimmy_ros.params yaml > config/shimmy.yaml'
    data = yaml.safe_load(YAML.read_text())
    assert data['/plant']['ros__parameters']['k'] == 60000.0
    assert data['/controller']['ros__parameters']['lambda'] == 0.0


def test_readme_parameter_table_is_generated_from_the_table():
    assert table.markdown_table() in (ROOT / 'README.md').read_text(), \
        'README table is stale: python -m shimmy_ros.params markdown'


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


def test_start_up_overrides_integer_accepted_bad_value_logged_and_default_used(ros):
    ctx = _context(['-p', 'k:=30000', '-p', 'sigma:=-1.0', '-p', 'tyre_model:=nonholonomic'])
    try:
        plant = PlantNode(context=ctx)
        assert plant.get_parameter('k').value == 30000.0
        assert plant.get_parameter('k').type_ == Parameter.Type.DOUBLE
        assert plant.get_parameter('sigma').value == 0.2
        assert plant.sim.p.tyre_model == 'nonholonomic'
        plant.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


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
    test_cmd = next(ln for ln in readme.splitlines() if ln.endswith('-m pytest -q'))
    assert test_cmd in ci.splitlines()
