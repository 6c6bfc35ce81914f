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

"""Issue 42, hostile pass: verdicts that claimed more than their checks covered."""
import numpy as np
from shimmy_ros.cli.analyze import main


def run(capsys, *argv):
    """Return (exit code, stdout) of ``shimmy analyze argv``."""
    code = main(list(argv))
    return code, capsys.readouterr().out


# y0 0.3 m, Y0 1880 N at v 20, lambda 300, 250 N m: the kicks from 0.401 to 0.413 rad end in
# shimmy, between the threshold's 24 geometric kicks (0.34 and 0.5). Checked by Radau
# (rtol 1e-9) on relaxed_derivatives: delta0 0.407 keeps |delta| 0.2524 at 55-60 s with
# v_long >= 17.26 m/s; 0.395 and 0.42 die away (2e-6 rad at 55-60 s).
WINDOW = ('--v', '20', '--lambda', '300', '--torque-limit', '250', '--tyre-model',
          'magic_formula', '--y0', '0.3', '--Y0', '1880')


def test_basin_never_is_said_over_the_kicks_tried(capsys):
    """'no kick up to 0.5 rad ends in shimmy: the damper holds' rested on 24 kicks."""
    from shimmy_ros.model import batch
    from shimmy_ros.model.control import Damper
    from shimmy_ros.model.parameters import ShimmyParams
    p = ShimmyParams(v=20.0, tyre_model='magic_formula')
    kicks = np.array([0.395, 0.407, 0.42])
    res = batch.run(p, Damper(300.0, 250.0),
                    batch.initial_states(p, 3, kicks, 0.0, y0=0.3, Y0=1880.0), 20.0)
    assert list(np.asarray(res.shimmy)) == [False, True, False]   # the planted window
    assert not np.asarray(res.left_domain | res.ran_away).any()
    code, text = run(capsys, 'basin', *WINDOW)
    assert code == 0
    assert 'no kick up to' not in text   # the claim the window falsifies
    assert 'none of the 24 kicks tried from 0.0001 to 0.5 rad' in text
    assert 'not ruled out' in text
