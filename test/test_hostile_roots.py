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

"""The delayed loop's verdicts against references of our own (scipy's expm of the plant)."""
import math

import numpy as np
import pytest
from scipy.linalg import expm
from shimmy_ros.linear.linearise import linearise
from shimmy_ros.linear.sampled_loop import sampled_stability
from shimmy_ros.model.parameters import ShimmyParams


def _step(p, dt=1e-3):
    """Return (Phi, Gamma, c): the linearised plant over a step, the torque held (expm)."""
    lin = linearise(p)
    A, B = np.asarray(lin.A, float), np.asarray(lin.B, float)
    n = len(A)
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n] = A, B
    E = expm(M * dt)
    return E[:n, :n], E[:n, n], np.asarray(lin.c, float)


def _largest(Phi, Gamma, c, lam, d):
    """Return the largest |z| of x[k+1] = Phi x[k] + Gamma u[k - d], u = -lam c x."""
    n = len(c)
    if d == 0:
        return float(np.max(np.abs(np.linalg.eigvals(Phi - lam * np.outer(Gamma, c)))))
    M = np.zeros((n + d, n + d))      # (x[k], u[k-1], ..., u[k-d])
    M[:n, :n], M[:n, -1], M[n, :n] = Phi, Gamma, -lam * c
    M[n + 1:, n:-1] = np.eye(d - 1)
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def _steps_survived(p, lam, most=150):
    Phi, Gamma, c = _step(p)
    for d in range(most + 1):
        if _largest(Phi, Gamma, c, lam, d) >= 1:
            return d - 1
    return None


@pytest.mark.parametrize('k, lam', [(65873.1, 0.01), (65873.03, 0.001)])
def test_a_lightly_damped_rig_is_not_stable_at_every_delay(k, lam):
    # just past the open loop's stability limit (k 65873.016) the shimmy pole's peak of |G|
    # is far narrower than a grid on the unit circle: the small-gain claim missed it
    p = ShimmyParams(k=k)
    mine = _steps_survived(p, lam)
    assert mine is not None and 50 < mine < 150      # unstable past about 90 steps
    got = sampled_stability(p, lam)
    assert not got.every_delay
    assert got.most_steps == mine


@pytest.mark.parametrize('seed', range(3))
def test_the_rigs_margin_in_steps_is_expms(seed):
    rng = np.random.default_rng(seed)
    p = ShimmyParams(k=float(rng.uniform(2e4, 2e5)), v=float(rng.uniform(3, 30)),
                     sigma=float(rng.uniform(0.05, 0.5)))
    lam = float(math.exp(rng.uniform(math.log(50), math.log(5000))))
    mine = _steps_survived(p, lam)
    got = sampled_stability(p, lam)
    if mine is None:
        assert got.every_delay or (got.most_steps is not None and got.most_steps >= 150)
    else:
        assert not got.every_delay and got.most_steps == mine
