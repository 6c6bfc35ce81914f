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

"""Plant and controller spun in-process, talking over real topics and parameter services."""
import math
import re

from conftest import JointProbe, spin_sim_for
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from shimmy_ros.linear.linearise import shimmy_eigenvalue
from shimmy_ros.linear.modes import measure_shimmy
from shimmy_ros.model.parameters import ShimmyParams
from shimmy_ros.nodes.capture import Capture
from shimmy_ros.nodes.controller import ControllerNode
from shimmy_ros.nodes.plant import PlantNode
from shimmy_ros.nodes.qos import RECORD_QOS_BEST_EFFORT, RECORD_QOS_RELIABLE
from shimmy_ros.wire.cdr import float64_value
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

LAM_CRIT = 114.78
P = ShimmyParams()


def _rig(spinner):
    plant = spinner.add(PlantNode())
    controller = spinner.add(ControllerNode())
    probe = spinner.add(JointProbe())
    client = spinner.add(JointProbe('test_client', topic='unused'))
    return plant, controller, probe, client


def _set(spinner, client_node, target, **values):
    client = AsyncParameterClient(client_node, target)
    assert spinner.spin_until(lambda: client.services_are_ready(), 10.0)
    params = [Parameter(k, value=v) for k, v in values.items()]
    return spinner.wait_future(client.set_parameters(params)).results


def _segment_mode(data, t0, t1):
    t = data[:, 0]
    sel = (t >= t0) & (t < t1)
    return measure_shimmy(t[sel], data[sel, 2])


def test_lambda_set_live_on_controller_turns_growth_into_decay(spinner):
    plant, controller, probe, client = _rig(spinner)
    spinner.spin_until(lambda: len(probe.rows) > 0, 10.0)
    spin_sim_for(spinner, probe, 3.0)
    t_asked = probe.rows[-1][0]
    res = _set(spinner, client, '/controller', **{'lambda': 5 * LAM_CRIT})
    assert res[0].successful, res[0].reason
    assert controller.values['lambda'] == pytest.approx(573.9)
    spin_sim_for(spinner, probe, 3.0)
    data = probe.array()
    # samples are stamped with simulated time: exactly one step apart
    assert np.allclose(np.diff(data[:, 0]), 1e-3, atol=2e-6)
    # lambda was 0 until the change arrived: the first non-zero applied torque marks it (the
    # parameter service call itself can take a second of simulated time under load)
    assert not np.any(data[data[:, 0] <= t_asked, 4])
    t_switch = data[np.flatnonzero(data[:, 4])[0], 0]
    before = _segment_mode(data, data[0, 0], t_asked)
    after = _segment_mode(data, t_switch + 0.05, math.inf)
    assert t_switch - t_asked < 5.0
    lam0 = shimmy_eigenvalue(P)
    assert before.growth == pytest.approx(0.35, abs=0.02)
    assert before.growth == pytest.approx(lam0.real, abs=0.01)
    assert before.omega == pytest.approx(17.1, abs=0.05)
    lam5 = shimmy_eigenvalue(P, 5 * LAM_CRIT)
    assert after.growth < 0
    # (in real time the answer lags a step, a few when the machine is busy: less damping,
    # -1.13 against -1.37 once under the whole suite's load)
    assert after.growth == pytest.approx(lam5.real, rel=0.25)
    # the applied torque is the damping law on a recent fork-rate sample (the loop closes
    # over DDS: usually the previous sample, a few steps late when the executor is busy)
    late = data[data[:, 0] > t_switch + 0.1]
    T, rate = late[10:, 4], late[:, 3]
    lags = np.array([np.abs(T + 573.9 * rate[10 - lag:len(rate) - lag]) for lag in range(1, 11)])
    matched = np.min(lags, axis=0) < 1e-9 + 1e-9 * np.abs(T)
    assert matched.mean() > 0.9


def test_k_set_live_on_plant_turns_growth_into_decay(spinner):
    plant, controller, probe, client = _rig(spinner)
    spinner.spin_until(lambda: len(probe.rows) > 0, 10.0)
    spin_sim_for(spinner, probe, 2.5)
    t_asked = probe.rows[-1][0]
    state_before = plant.sim.state.copy()
    res = _set(spinner, client, '/plant', k=100000)  # an integer, as `ros2 param set` sends
    assert res[0].successful, res[0].reason
    assert plant.sim.p.k == 100000.0
    # the stamp of the state at or just after the change (the same executor steps the plant)
    t_applied = 1e-9 * (plant.start_ns + plant.sim.steps * plant.dt_ns)
    # applied at the next step, no reset: the state went on from where it was
    assert abs(plant.sim.state[2] - state_before[2]) < 0.01
    spin_sim_for(spinner, probe, 2.5)
    data = probe.array()
    before = _segment_mode(data, data[0, 0], t_asked)
    after = _segment_mode(data, t_applied + 0.05, math.inf)
    assert before.growth > 0.3
    assert after.growth < 0
    assert after.growth == pytest.approx(shimmy_eigenvalue(P.with_(k=100000.0)).real, rel=0.05)
    assert after.omega == pytest.approx(21.83, abs=0.1)
    # no jump in the published state at the switch: each step moves delta by its rate * dt
    near = (data[:, 0] > t_asked - 0.01) & (data[:, 0] < t_applied + 0.01)
    # (over the time between the samples the probe got: a best-effort probe may miss one)
    d_delta = np.abs(np.diff(data[near, 2]))
    rate = np.maximum(np.abs(data[near, 3][1:]), np.abs(data[near, 3][:-1]))
    assert np.all(d_delta <= 1.1 * rate * np.diff(data[near, 0]) + 1e-9)


@pytest.mark.parametrize('name, value', [('k', -1.0), ('sigma', 0.0), ('v', 0.0),
                                         ('k', 'stiff'), ('tyre_model', 'pneumatic'),
                                         ('rate_hz', 500.0), ('lambda', -1.0),
                                         ('tyre_contact_half_length', -0.1),
                                         ('tyre_contact_half_length', float('nan')),
                                         ('tyre_contact_half_length', 5.0)])
def test_bad_values_are_refused_with_a_reason_and_the_node_goes_on(spinner, name, value):
    plant, controller, probe, client = _rig(spinner)
    target = controller if name == 'lambda' else plant
    before = target.get_parameter(name).value
    spinner.spin_until(lambda: len(probe.rows) > 10, 10.0)
    res = _set(spinner, client, '/' + target.get_name(), **{name: value})
    assert not res[0].successful
    reason = res[0].reason
    assert ('type' in reason.lower()) if value == 'stiff' else (name in reason), reason
    assert target.get_parameter(name).value == before
    n = len(probe.rows)
    spinner.spin_for(0.3)
    assert len(probe.rows) > n + 100  # still stepping and publishing


def test_tyre_model_switch_live_keeps_the_state(spinner):
    plant, controller, probe, client = _rig(spinner)
    spinner.spin_until(lambda: len(probe.rows) > 100, 10.0)
    before = plant.sim.state.copy()
    res = _set(spinner, client, '/plant', tyre_model='nonholonomic')
    assert res[0].successful
    after = plant.sim.state
    assert abs(after[0] - before[0]) < 1e-3 and abs(after[2] - before[2]) < 1e-3
    spinner.spin_for(0.5)
    y, y_dot, delta, delta_dot, Y = plant.sim.state
    assert abs(-P.v * math.sin(delta) - P.e * delta_dot + y_dot * math.cos(delta)) < 1e-9


def test_reset_service_returns_to_the_initial_state_and_time_goes_on(spinner):
    plant, controller, probe, client = _rig(spinner)
    spinner.spin_for(0.5)
    cli = client.create_client(Trigger, '/plant/reset')
    assert cli.wait_for_service(timeout_sec=5.0)
    t_before = plant.sim.time
    resp = spinner.wait_future(cli.call_async(Trigger.Request()))
    assert resp.success and 'reset' in resp.message
    assert plant.sim.time >= t_before
    t_reset = float(re.search(r'at t=([\d.]+) s', resp.message).group(1))
    assert t_reset >= t_before
    spinner.spin_until(lambda: probe.rows and probe.rows[-1][0] > t_reset + 0.05, 5.0)
    # the first state stamped after the reset is (close to) delta0 = 0.01, at rest
    after = [r for r in probe.rows if r[0] > t_reset + 1e-9]
    assert after and abs(after[0][2] - 0.01) < 1e-4, after[:3]


def test_bad_torque_message_is_ignored_with_a_warning(spinner):
    plant = spinner.add(PlantNode())
    probe = spinner.add(JointProbe())
    client = spinner.add(JointProbe('test_client', topic='unused'))
    pub = client.create_publisher(Float64, 'steer_torque', 10)
    spinner.spin_until(lambda: pub.get_subscription_count() > 0, 5.0)
    pub.publish(Float64(data=20.0))
    assert spinner.spin_until(lambda: plant.sim.torque == 20.0, 2.0)
    for bad in (float('nan'), float('inf')):
        pub.publish(Float64(data=bad))
        spinner.spin_for(0.1)
    assert plant.bad_torque_msgs == 2
    assert plant.sim.torque == 20.0  # the last good command is kept
    assert math.isfinite(plant.sim.torque)
    n = len(probe.rows)
    spinner.spin_for(0.2)
    assert len(probe.rows) > n


def test_torque_times_out_to_zero(spinner):
    plant = spinner.add(PlantNode(parameter_overrides=[Parameter('torque_timeout', value=0.2)]))
    client = spinner.add(JointProbe('test_client', topic='unused'))
    pub = client.create_publisher(Float64, 'steer_torque', 10)
    spinner.spin_for(0.3)
    pub.publish(Float64(data=50.0))
    assert spinner.spin_until(lambda: plant.sim.torque == 50.0, 2.0)
    spinner.spin_for(0.4)
    assert plant.sim.torque == 0.0 and plant.torque_timed_out


def test_controller_saturates_and_can_be_disabled(spinner):
    spinner.add(ControllerNode(parameter_overrides=[
        Parameter('lambda', value=1000.0), Parameter('torque_limit', value=5.0)]))
    client = spinner.add(JointProbe('test_client', topic='unused'))
    got = []
    client.create_subscription(Float64, 'steer_torque', lambda m: got.append(m.data),
                               RECORD_QOS_BEST_EFFORT)  # a reliable one would not match
    pub = client.create_publisher(Float64, 'fork_rate', 10)
    spinner.spin_until(lambda: pub.get_subscription_count() > 0, 5.0)
    spinner.spin_for(0.2)
    pub.publish(Float64(data=0.002))
    assert spinner.spin_until(lambda: len(got) >= 1, 3.0)
    pub.publish(Float64(data=-1.0))
    assert spinner.spin_until(lambda: len(got) >= 2, 3.0)
    assert got[:2] == pytest.approx([-2.0, 5.0])
    _set(spinner, client, '/controller', enabled=False)
    pub.publish(Float64(data=1.0))
    assert spinner.spin_until(lambda: len(got) >= 3, 3.0)
    assert got[2] == 0.0


def test_controller_subscription_is_its_own_and_follows_remapping(spinner):
    """The raw subscription is the node's: graph tools see it, remaps apply."""
    controller = spinner.add(ControllerNode(
        namespace='rigA', cli_args=['--ros-args', '-r', 'fork_rate:=rate_in']))
    client = spinner.add(JointProbe('remap_client', topic='unused'))

    def subscribed():
        return dict(client.get_subscriber_names_and_types_by_node('controller', '/rigA'))
    assert spinner.spin_until(lambda: '/rigA/rate_in' in subscribed(), 5.0), subscribed()
    assert '/rigA/fork_rate' not in subscribed()
    got = []
    client.create_subscription(Float64, '/rigA/steer_torque', lambda m: got.append(m.data),
                               RECORD_QOS_BEST_EFFORT)
    pub = client.create_publisher(Float64, '/rigA/rate_in', 10)
    spinner.spin_until(lambda: pub.get_subscription_count() > 0, 5.0)
    spinner.spin_for(0.2)
    pub.publish(Float64(data=0.01))
    assert spinner.spin_until(lambda: got, 3.0)
    assert got[0] == pytest.approx(-0.01 * controller.values['lambda'])


def test_a_failing_capture_callback_is_logged_and_the_thread_goes_on(spinner):
    node = spinner.add(JointProbe('capture_host', topic='unused'))
    got = []

    def on_message(_topic, data, _info):
        got.append(float64_value(data))
        if len(got) == 1:
            raise RuntimeError('a bug in a callback')
    capture = Capture(node, on_message)
    try:
        capture.subscribe('capture_in', Float64, RECORD_QOS_RELIABLE)
        pub = node.create_publisher(Float64, 'capture_in', RECORD_QOS_RELIABLE)
        assert spinner.spin_until(lambda: pub.get_subscription_count() > 0, 5.0)
        pub.publish(Float64(data=1.0))
        assert spinner.spin_until(lambda: len(got) >= 1, 3.0)
        pub.publish(Float64(data=2.0))
        assert spinner.spin_until(lambda: len(got) >= 2, 3.0), 'the thread ended'
        assert got == [1.0, 2.0] and capture.thread.is_alive()
    finally:
        capture.stop()


def test_readouts_are_sent_while_subscribed_and_repeat_joint_states(spinner):
    """fork_angle and king_pin_displacement cost a publish only while someone listens."""
    plant = spinner.add(PlantNode())
    probe = spinner.add(JointProbe())
    spinner.spin_for(0.3)
    assert plant.pub_fork_angle.get_subscription_count() == 0   # nothing sent so far
    got = {'fork_angle': [], 'king_pin_displacement': []}
    for topic, values in got.items():
        probe.create_subscription(Float64, topic, lambda m, v=values: v.append(m.data),
                                  RECORD_QOS_BEST_EFFORT)
    assert spinner.spin_until(lambda: all(len(v) > 200 for v in got.values()), 10.0)
    spinner.spin_for(0.05)
    rows = probe.array()
    # each readout is a position of a published joint state, in order
    for topic, col in (('king_pin_displacement', 1), ('fork_angle', 2)):
        positions = list(rows[:, col])
        values = got[topic][5:]
        i = positions.index(values[0])
        # the two subscriptions run side by side: compare what both have received
        values = values[:len(positions) - i]
        assert len(values) > 150 and positions[i:i + len(values)] == values, topic
