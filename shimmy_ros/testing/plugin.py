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
The pytest plugin (entry point ``pytest11``): the ``shimmy_rig`` fixture, no conftest needed.

Each test that asks for ``shimmy_rig`` gets rclpy initialised in a ROS domain of its own
(:mod:`shimmy_ros.testing.domains`), loopback-only discovery unless the environment says
otherwise, a :class:`shimmy_ros.testing.RigHarness` (the plant in lockstep, recording to
``tmp_path/shimmy.mcap``), and after the test: its processes stopped, its nodes destroyed,
rclpy shut down. Options:

* ``@pytest.mark.shimmy_rig(k=30000.0, tyre_model='magic_formula', timeout=120)``: the
  plant's parameters at start-up (keyword arguments only), and ``timeout``, the longest
  wall time of one ``run()`` [s] (> 0; :mod:`shimmy_ros.testing.limits`);
* the ini option ``shimmy_rig_timeout`` (default 60 s) for every test.

This module imports nothing of ROS until a test asks for the fixture: installed beside any
project, it costs that project's sessions nothing.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Iterator

import pytest
from shimmy_ros.testing import limits

DEFAULT_TIMEOUT_S = 60.0


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addini('shimmy_rig_timeout', 'longest wall time of one shimmy_rig.run() [s]',
                  default=str(DEFAULT_TIMEOUT_S))


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        'markers', 'shimmy_rig(**plant_parameters, timeout=None): the plant of the shimmy_rig '
        'fixture (e.g. k=30000.0, delta0=0.02) and its run timeout [s]')


@pytest.fixture
def shimmy_rig(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Any]:
    """Give the test the simulated shimmy rig in lockstep, in a ROS domain of its own."""
    import rclpy
    from shimmy_ros.nodes.discovery import announce_often
    from shimmy_ros.testing.domains import claim_domain
    from shimmy_ros.testing.harness import RigHarness

    marker = request.node.get_closest_marker('shimmy_rig')
    try:
        plant, timeout = limits.marker_options(
            marker.args if marker else (), marker.kwargs if marker else {},
            limits.ini_timeout(request.config.getini('shimmy_rig_timeout')))
    except ValueError as exc:
        pytest.fail(str(exc), pytrace=False)
    if rclpy.ok():
        pytest.fail('rclpy is initialised already in this process: the shimmy_rig fixture '
                    'initialises it for each test, in a ROS domain of its own; do not call '
                    'rclpy.init() in tests that use it')
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    announce_often()   # the rig's executables and these nodes find each other in ~0.5 s
    domain = claim_domain()
    rclpy.init(domain_id=domain.domain_id)
    harness = None
    try:
        try:
            harness = RigHarness(tmp_path / 'shimmy', plant, timeout=timeout)
        except SystemExit as exc:   # the plant refused its start-up parameters (StartupRefused)
            # a SystemExit out of a fixture's setup breaks pytest's fixture state, and every
            # later test of the session fails at its teardown: fail this test alone instead
            pytest.fail(f'@pytest.mark.shimmy_rig: {exc}', pytrace=False)
        yield harness
    finally:
        if harness is not None:
            harness.close()
        rclpy.try_shutdown()
        domain.release()
