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
Bad input never crashes a node.

Property-based parameter and message values, and a storm of parameter calls from several clients
while the loop runs.
"""
import math

from conftest import JointProbe
from hypothesis import given, HealthCheck, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from shimmy_ros import table
from shimmy_ros.nodes.controller import ControllerNode
from shimmy_ros.nodes.foxglove_bridge import FoxgloveBridge
from shimmy_ros.nodes.plant import PlantNode
from shimmy_ros.nodes.recorder import RecorderNode
from shimmy_ros.nodes.replay import ReplayNode
from shimmy_ros.nodes.rig import RunMonitor
from shimmy_ros.recording.bag import BagWriter
from shimmy_ros.recording.report import loop_lines
from shimmy_ros.wire.cdr import float64, float64_value

ROWS = list(table.TABLE)   # every parameter of every node
VALUES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.floats(-1e7, 1e7),
    st.integers(-10**12, 10**12), st.booleans(), st.text(max_size=12),
    st.sampled_from(['relaxed', 'nonholonomic', '', 'pneumatic']),
    st.lists(st.text(max_size=5), max_size=3))
SETTINGS = settings(max_examples=300, deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])


@pytest.fixture(scope='module')
def nodes(ros, tmp_path_factory):
    plant, controller = PlantNode(autostart=False), ControllerNode()
    plant.start_ns = 0   # stepped by hand here: _step publishes as in a run
    folder = tmp_path_factory.mktemp('props')
    recorder = RecorderNode(parameter_overrides=[Parameter('output',
                                                           value=str(folder / 'r.mcap'))])
    small = folder / 'small.mcap'
    w = BagWriter(small)
    w.close()
    replay = ReplayNode(parameter_overrides=[Parameter('file', value=str(small))])
    bridge = FoxgloveBridge(parameter_overrides=[Parameter('port', value=0)])
    others = {'rig': RunMonitor(), 'recorder': recorder, 'replay': replay, 'foxglove': bridge}
    yield plant, controller, others
    for node in [plant, controller] + list(others.values()):
        node.destroy_node()


def _as_parameter(name, value):
    try:
        return Parameter(name, value=value)
    except TypeError:   # a type ROS parameters cannot hold at all
        return None


@SETTINGS
@given(row=st.sampled_from(ROWS), value=VALUES)
def test_any_value_of_any_parameter_is_taken_or_refused_with_a_reason(nodes, row, value):
    plant, controller, others = nodes
    node = {'plant': plant, 'controller': controller}.get(row.node) or others[row.node]
    prm = _as_parameter(row.name, value)
    if prm is None:
        return
    before = node.get_parameter(row.name).value
    result = node.set_parameters([prm])[0]   # the same callbacks the parameter service runs
    if result.successful:
        now = node.get_parameter(row.name).value
        assert table.validate(row.name, list(now) if isinstance(now, (list, tuple)) else now,
                              row.node) is None
        assert not row.read_only
    else:
        assert result.reason, (row.name, value)
        assert node.get_parameter(row.name).value == before   # state unchanged on refusal
    # the plant steps on with whatever was accepted, and never holds a non-finite state
    for _ in range(5):
        plant._step()
        assert all(map(math.isfinite, plant.sim.state))


@SETTINGS
@given(x=st.floats(allow_nan=True, allow_infinity=True))
def test_any_message_value_is_used_or_ignored_never_published_non_finite(nodes, x):
    plant, controller, _ = nodes
    sent = []
    publish = controller.publish_steer_torque
    controller.publish_steer_torque = lambda m: sent.append(float64_value(m))
    try:
        controller.answer(x)     # the controller's input
    finally:
        controller.publish_steer_torque = publish
    assert all(math.isfinite(T) and abs(T) <= controller.values['torque_limit'] for T in sent)
    assert len(sent) == (1 if math.isfinite(x) else 0)
    torque = plant.torque
    plant._on_torque(float64(x))                 # the plant's input (raw bytes)
    assert plant.torque == (x if math.isfinite(x) else torque)
    for _ in range(3):   # a huge finite torque blows the state up: reset, counted, go on
        plant._step()
        assert all(map(math.isfinite, plant.sim.state))
    plant.sim.reset()


def test_a_malformed_torque_is_counted_and_ignored(nodes):
    plant = nodes[0]
    torque, bad = plant.torque, plant.bad_torque_msgs
    for data in (b'', b'\x00\x01\x00\x00', bytes(13)):
        plant._on_torque(data)
    assert plant.torque == torque and plant.bad_torque_msgs == bad + 3


def test_a_storm_of_parameter_calls_while_the_loop_runs(single_threaded):
    spinner = single_threaded
    plant = spinner.add(PlantNode())
    controller = spinner.add(ControllerNode())
    probe = spinner.add(JointProbe())
    clients = [spinner.add(JointProbe(f'storm_{i}', topic='unused')) for i in range(3)]
    assert spinner.spin_until(lambda: len(probe.rows) > 100, 10.0)
    # each client owns a parameter (so 'the last valid value' has one order), mixes valid
    # and invalid values, and does not wait for answers
    plan = [(clients[0], '/plant', 'k', [50000.0, -1.0, 'x', 70000.0, 0.0, 65000.0]),
            (clients[1], '/controller', 'lambda', [100.0, -5.0, float('nan'), 200.0, 300.0]),
            (clients[2], '/plant', 'sigma', [0.3, 0.0, 99.0, 0.25, float('inf')])]
    calls = []
    for node, target, name, values in plan:
        client = AsyncParameterClient(node, target)
        assert spinner.spin_until(client.services_are_ready, 10.0)
        calls.append((client, name, values))
    futures = []
    published0, steps0 = plant.published, plant.sim.steps
    for rnd in range(60):   # ~3 s: 3 clients x 5-6 values every 50 ms, ~330 calls a second
        for client, name, values in calls:
            for v in values:
                futures.append((name, v, client.set_parameters([Parameter(name, value=v)])))
        spinner.spin_for(0.05)
    assert spinner.spin_until(lambda: all(f.done() for _, _, f in futures), 30.0)
    refused = [(n, v, f.result().results[0]) for n, v, f in futures
               if not f.result().results[0].successful]
    assert len(futures) > 900 and len(refused) > 300
    assert all(r.reason for _, _, r in refused)
    # the last valid value of each, in each client's order
    assert plant.get_parameter('k').value == 65000.0 and plant.sim.p.k == 65000.0
    assert controller.get_parameter('lambda').value == 300.0
    assert plant.get_parameter('sigma').value == 0.25 and plant.sim.p.sigma == 0.25
    # the loop kept going: the states went out, the plant never blew up
    spinner.spin_for(0.2)
    steps = plant.sim.steps - steps0
    assert plant.published - published0 == steps and steps > 2500
    assert plant.state_resets == 0
    assert np.all(np.isfinite(probe.array()))


def _another_valid_value(row):
    """Return a value of ``row`` other than its default that the table accepts."""
    d = row.default
    if row.choices:
        return next(c for c in row.choices if c != d)
    if isinstance(d, bool):
        return not d
    if isinstance(d, (int, float)):
        lo = row.min if row.min is not None else d - 1
        hi = row.max if row.max is not None else d + 1
        v = type(d)(lo + (hi - lo) * 0.37) if isinstance(d, float) else min(hi, d + 1)
        return v if v != d else type(d)(lo)
    return ['x'] if isinstance(d, list) else 'x'


@pytest.mark.parametrize('row', ROWS, ids=lambda r: f'{r.node}.{r.name}')
def test_every_parameter_is_refused_read_only_or_really_taken(nodes, row):
    """A set that succeeds takes effect in the node; one that cannot, is refused, saying why."""
    plant, controller, others = nodes
    node = {'plant': plant, 'controller': controller}.get(row.node) or others[row.node]
    value = _another_valid_value(row)
    assert table.validate(row.name, value, row.node) is None, (row.name, value)
    before = node.get_parameter(row.name).value
    result = node.set_parameters([Parameter(row.name, value=value)])[0]
    if row.read_only:
        assert not result.successful and 'read-only' in result.reason, result
        assert node.get_parameter(row.name).value == before
        return
    try:
        assert result.successful, result.reason
        assert node.values[row.name] == value   # what the node uses now
    finally:
        node.set_parameters([Parameter(row.name, value=before)])
    # where the effect is on an object of the node, it is there
    effects = {('plant', 'k'): lambda: plant.sim.p.k,
               ('plant', 'delta0'): lambda: plant.sim.delta0,
               ('plant', 'answer_timeout'): lambda: plant.scheduler.answer_timeout,
               ('recorder', 'flush_period'): lambda: others['recorder'].writer.flush_period}
    if (row.node, row.name) in effects:
        node.set_parameters([Parameter(row.name, value=value)])
        assert effects[(row.node, row.name)]() == value
        node.set_parameters([Parameter(row.name, value=before)])
        assert effects[(row.node, row.name)]() == before


def test_a_string_tyre_blown_up_by_live_changes_is_reset_to_a_finite_state(ros):
    """Issue 36: a NaN travel made every reset non-finite again, a reset every step."""
    start = {'tyre_model': 'stretched_string', 'v': 2.0, 'tyre_contact_half_length': 0.2}
    plant = PlantNode(autostart=False,
                      parameter_overrides=[Parameter(n, value=v) for n, v in start.items()])
    plant.start_ns = 0
    try:
        def steps(n):
            for _ in range(n):
                plant._step()

        steps(500)
        for name, value in (('tyre_contact_half_length', 1.0), ('v', 100.0), ('sigma', 0.001)):
            assert plant.set_parameters([Parameter(name, value=value)])[0].successful
        steps(4000)
        assert plant.set_parameters([Parameter('v', value=0.1)])[0].successful
        steps(4000)
        assert all(map(math.isfinite, plant.sim.state)), plant.sim.state
        assert math.isfinite(plant.sim.travel)
        # a handful of resets, then a finite run again (it was one reset every step)
        assert 1 <= plant.state_resets < 20, plant.state_resets
        lines = loop_lines(plant.diagnostics())
        assert any(f'reset to the initial state {plant.state_resets} times' in line
                   for line in lines), lines
    finally:
        plant.destroy_node()


def test_the_no_slip_tyre_blown_up_every_step_advances_and_stamps_each_state_once(ros):
    """Issue 45: its reset did not advance time: '4000 steps; 4218 joint states' in real time."""
    plant = PlantNode(autostart=False, history=1000,
                      parameter_overrides=[Parameter('tyre_model', value='nonholonomic')])
    plant.start_ns = 0
    try:
        plant.torque = 1e300          # a torque far beyond any rig: every step blows up
        for _ in range(200):
            plant._step()
        stamps = [row[0] for row in plant.history]
        assert plant.sim.steps == 200 and plant.state_resets == 200
        assert len(stamps) == len(set(stamps)) == 200 and stamps[-1] == 200 * plant.dt_ns
        assert all(map(math.isfinite, plant.sim.state))
    finally:
        plant.destroy_node()


def test_bad_answers_every_step_are_said_once_a_second_without_rclpys_throttle(ros):
    """Issue 45: rclpy's throttle_duration_sec costs 2 ms a call, throttled or not."""
    plant = PlantNode(autostart=False)
    logger, calls = plant.get_logger(), []

    class Counted:   # the plant's logger, its calls counted
        def __getattr__(self, name):
            def log(*args, **kwargs):
                calls.append((name, kwargs))
                return getattr(logger, name)(*args, **kwargs)
            return log
    plant.get_logger = Counted
    try:
        for data in [float64(math.nan), float64(math.inf), b'', bytes(13)] * 200:
            plant._on_torque(data)
        assert plant.bad_torque_msgs == 800
        assert len(calls) == 2 and not any(kwargs for _, kwargs in calls), calls
    finally:
        plant.destroy_node()
