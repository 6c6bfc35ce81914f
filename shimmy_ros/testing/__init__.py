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
Test your controller against the simulated rig in plain pytest.

Installed with the package: pytest finds the ``shimmy_rig`` fixture by itself
(:mod:`shimmy_ros.testing.plugin`). A test adds its controller, runs stretches of
simulated time in lockstep and checks what came back::

    def test_my_damper(shimmy_rig):
        shimmy_rig.add_node(MyDamper(gain=573.9))      # or shimmy_rig.start_process([...])
        run = shimmy_rig.run(5.0)                       # 5 s of simulated time
        run.assert_answered()
        run.assert_growth(lam=573.9)                    # decays at the model's rate

:class:`RigHarness` is the fixture's object, :class:`Stretch` what ``run()`` returns.
"""
from __future__ import annotations

__all__ = ['RigHarness', 'RigTimeout', 'Stretch']


def __getattr__(name: str):
    """Import the harness (and rclpy) only when asked: the plugin loads in every pytest run."""
    if name in ('RigHarness', 'RigTimeout'):
        from shimmy_ros.testing import harness
        return getattr(harness, name)
    if name == 'Stretch':
        from shimmy_ros.testing.stretch import Stretch
        return Stretch
    raise AttributeError(name)
