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
The fixture's harness at its limits, in this process (issue 45, part 2).

A plant in lockstep (:class:`shimmy_ros.testing.harness.RigHarness`, what the ``shimmy_rig``
fixture gives a test) with a controller node beside it: the resets a torque of 1e300 N m
forces, one cut per call, the stretch's stamps, the timeout and ``run()``'s arguments.
"""
import time

import numpy as np
import pytest
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from std_msgs.msg import Float64

LAM = 573.9


class Damper(Node):
    """T = -gain delta_dot; from ``huge_after`` [s] of simulated time on, 1e300 N m."""

    def __init__(self, gain: float = LAM, huge_after: float = None):
        super().__init__('my_damper')
        self.gain, self.huge_after = gain, huge_after
        self.pub = self.create_publisher(Float64, 'steer_torque', qos_profile_sensor_data)
        self.create_subscription(Float64, 'fork_rate', self.on_rate, qos_profile_sensor_data)

    def on_rate(self, msg):
        now = self.get_clock().now().nanoseconds * 1e-9
        huge = self.huge_after is not None and now >= self.huge_after
        self.pub.publish(Float64(data=1e300 if huge else -self.gain * msg.data))


@pytest.fixture
def make_rig(ros, tmp_path):
    """Make RigHarness(workdir, plant parameters, timeout) objects; close them after."""
    from shimmy_ros.testing.harness import RigHarness
    made = []

    def make(plant=None, timeout=20.0, **node):
        rig = RigHarness(tmp_path / f'rig{len(made)}', plant, timeout=timeout)
        made.append(rig)
        rig.add_node(Damper(**node))
        return rig
    yield make
    for rig in made:
        rig.close()


def stamps(rig) -> np.ndarray:
    """Return the stamps of the plant's published states [s]."""
    return np.array([row[0] for row in rig.plant.history]) * 1e-9


def test_resets_advance_time_for_the_no_slip_tyre_and_are_said_once_a_second(make_rig, capfd):
    rig = make_rig({'tyre_model': 'nonholonomic'}, timeout=15.0, huge_after=0.5)
    logger, errors = rig.plant.get_logger(), []

    class Counted:   # the plant's logger, its error calls counted
        def __getattr__(self, name):
            return getattr(logger, name)

        def error(self, *args, **kwargs):
            errors.append(args)
            return logger.error(*args, **kwargs)
    rig.plant.get_logger = Counted
    run = rig.run(1.0)
    t = stamps(rig)
    assert run.t_end == pytest.approx(1.0) and len(t) == 1000
    assert np.all(np.diff(t) > 0.5e-3), 'a state stamped twice'
    assert 480 <= run.loop.state_resets <= 501, run.loop.state_resets
    assert run.loop.published == 1000
    lines = [line for line in capfd.readouterr().err.splitlines() if 'non-finite at' in line]
    assert 1 <= len(lines) <= 3, lines
    # and not asked 500 times for rclpy to throttle: each such call costs 1 ms (it looks up
    # its caller's source line), twenty blown-up steps' worth
    assert 1 <= len(errors) <= 3, len(errors)


def plant_events(rig) -> list:
    """Return (stamp [s], {name: value}) of each of the plant's recorded changes."""
    return [(round(e.stamp_ns * 1e-9, 6), e.changed) for e in rig.plant.parameter_changes
            if e.node == 'plant']


def test_one_call_is_one_cut_naming_what_changed(make_rig):
    rig = make_rig()
    rig.run(0.3)
    rig.set_parameters(k=60000.0, v=9.0)     # k is 60000 already: no change
    rig.set_parameters(k=60000.0)            # nothing changes: nothing is cut
    second = rig.run(0.3)
    assert plant_events(rig) == [(0.3, {'v': 9.0})]
    assert len(second.segments) == 1 and second.segments[0].changed == {'plant/v': [10.0, 9.0]}
    rig.kick(delta0=0.02, y0=0.001)
    third = rig.run(0.3)
    kick = plant_events(rig)[1]
    assert kick[0] == 0.6 and set(kick[1]) == {'y0', 'y_dot0', 'delta0', 'delta_dot0', 'Y0'}
    assert len(third.segments) == 1
    assert third.segments[0].changed == {'plant/delta0': [0.01, 0.02], 'plant/y0': [0.0, 0.001]}


def test_a_stretch_pairs_each_state_with_its_recorded_stamp(make_rig):
    from shimmy_ros.model.parameters import ShimmyParams
    from shimmy_ros.model.simulator import Simulator
    rig = make_rig()
    first = rig.run(0.3)
    # the first step has no answer yet (T = 0): the state the recording stamps 0.001
    alone = Simulator(ShimmyParams(), 1e-3, delta0=0.01)
    assert first.t[0] == pytest.approx(0.001, abs=1e-9)
    assert first.delta[0] == alone.step(0.0)[2] and first.t[-1] == pytest.approx(0.3)
    rig.kick(delta0=0.02)
    second = rig.run(0.3)
    history = {round(row[0] * 1e-9, 6): row[2] for row in rig.plant.history}
    assert second.t[0] == pytest.approx(0.301, abs=1e-9) and len(second.t) == 300
    assert list(second.delta) == [history[round(t, 6)] for t in second.t]
    assert abs(second.delta[0] - 0.02) < 1e-3     # after the kick, not the state before it


def test_the_timeout_holds_in_lockstep_and_says_what_it_was(make_rig, capfd):
    from shimmy_ros.testing.harness import RigTimeout
    rig = make_rig(timeout=2.0)
    rig.run(0.01)
    t0 = time.monotonic()
    with pytest.raises(RigTimeout, match='within the timeout of 2 s') as failed:
        rig.run(1e7)
    wall = time.monotonic() - t0
    assert 1.9 < wall < 2.6, wall
    assert 'the stretch is longer than the timeout allows' in str(failed.value)
    assert 'FATAL' not in capfd.readouterr().err
    rig._spin_until(lambda: False, 0.3)          # a late answer takes no step
    stopped = rig.plant.sim.time
    assert rig.run(0.01).t_end == pytest.approx(stopped + 0.01)   # and the next goes on


def test_run_takes_numpy_numbers_and_refuses_what_has_no_step_count(make_rig):
    rig = make_rig()
    assert rig.run(np.int64(1)).t_end == pytest.approx(1.0)
    assert rig.run(np.float32(0.5)).t_end == pytest.approx(1.5)
    with pytest.raises(ValueError, match=r'run\(seconds\): at most 1e\+09 simulated seconds '
                       r'\(31.7 years\) in one stretch, got 1e\+308'):
        rig.run(1e308)
    for bad in (np.bool_(True), True, np.nan, -np.float64(1.0), 'one'):
        with pytest.raises(ValueError, match='a number of simulated seconds > 0'):
            rig.run(bad)
    with pytest.raises(ValueError, match=r'at least one step of the plant, 0.001 s, got 0.0001'):
        rig.run(1e-4)                          # it ran no step, and returned no state
    assert rig.plant.sim.time == pytest.approx(1.5)


@pytest.mark.parametrize('timeout, said', [
    (0, 'must be > 0 and at most 1e+06 s of wall time, got 0'), (-5, 'got -5'),
    (float('nan'), 'got nan'), (float('inf'), 'got inf'), ('abc', "a number, got 'abc'"),
    (True, 'a number, got True')])
def test_each_timeout_is_refused_with_its_reason(timeout, said):
    from shimmy_ros.testing import limits
    with pytest.raises(ValueError, match=r'^@pytest\.mark\.shimmy_rig\(timeout=\.\.\.\): ') as e:
        limits.marker_options((), {'timeout': timeout}, 60.0)
    assert said in str(e.value)
    assert limits.marker_options((), {'k': 1.0, 'timeout': np.int64(3)}, 60.0) == \
        ({'k': 1.0}, 3.0)
    assert limits.marker_options((), {'timeout': None}, 60.0) == ({}, 60.0)
    with pytest.raises(ValueError, match="the ini option shimmy_rig_timeout: .* got 'abc'"):
        limits.ini_timeout('abc')


def test_a_publish_rate_that_does_not_divide_the_step_rate_is_refused(ros):
    """Issue 45: publish_rate_hz 300 published 333 states a second, with no word."""
    from rclpy.parameter import Parameter
    from shimmy_ros.nodes.descriptors import StartupRefused
    from shimmy_ros.nodes.plant import PlantNode

    def plant(**values):
        return PlantNode(autostart=False, parameter_overrides=[
            Parameter(k, value=v) for k, v in values.items()])
    with pytest.raises(StartupRefused, match=r'publish_rate_hz 300 does not divide rate_hz '
                       r'1000 .*; the nearest that do are 250 Hz \(every 4 steps\) and '
                       r'333\.333 Hz \(every 3\)'):
        plant(publish_rate_hz=300.0)
    with pytest.raises(StartupRefused, match=r'at most rate_hz itself, 500 Hz'):
        plant(rate_hz=500.0, publish_rate_hz=1000.0)
    for rate, publish, every in ((1000.0, 250.0, 4), (1000.0, 333.333, 3), (2000.0, 1.0, 2000)):
        node = plant(rate_hz=rate, publish_rate_hz=publish)
        try:
            assert node.publish_every == every
        finally:
            node.destroy_node()


def test_set_parameters_and_kick_take_numpy_numbers(make_rig):
    """As run() does: np.int64(9) for v was a raw TypeError of rclpy's ('not one of the ...')."""
    rig = make_rig()
    rig.run(0.1)
    rig.set_parameters(v=np.int64(9), k=np.float32(50000.0))
    rig.kick(delta0=np.float32(0.02), y0=np.int64(0))
    rig.run(0.1)
    assert plant_events(rig)[0] == (0.1, {'v': 9.0, 'k': 50000.0})
    assert rig.plant.values['v'] == 9.0 and type(rig.plant.values['v']) is float
    rig.set_parameters(v=np.float64(9.0), k=np.int64(50000))   # what it is: no change
    assert len(plant_events(rig)) == 2


def test_a_stretch_runs_the_nearest_whole_steps_wherever_it_starts(make_rig):
    """run(0.0005) ran no step (and returned no state); run(0.0025) ran 2 or 3 by its start."""
    rig = make_rig()
    steps = []
    for seconds in (0.0005, 0.0025, 0.0025, 0.0015, 0.0035, 0.0025):
        before = rig.plant.sim.steps
        run = rig.run(seconds)
        steps.append(rig.plant.sim.steps - before)
        assert len(run.t) == steps[-1] and run.t_end == pytest.approx(rig.plant.sim.time)
    assert steps == [1, 3, 3, 2, 4, 3]
