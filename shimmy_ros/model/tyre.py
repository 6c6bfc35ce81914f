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
The tyre's side force Y: how it follows the slip (pure Python/numpy; no ROS).

Three models (``ShimmyParams.tyre_model``):

* ``relaxed`` (seed, eq. 26): Y relaxes towards the linear force ``C s`` of the lateral slip
  ``s = -v_lat / |v_long|`` over the relaxation length sigma:
  ``sigma dY/dt = |v_long| (C s - Y)``. Unbounded: an unstable run grows without limit.
* ``magic_formula``: the same lag towards Pacejka's Magic Formula of the slip,
  ``F(s) = D sin(Cm atan(B s - E (B s - atan(B s))))`` with ``B = C / (Cm D)``: its slope at
  ``s = 0`` is the cornering stiffness C (so the linear eigenvalues are the relaxed tyre's),
  its peak is D, the friction limit. For ``D -> infinity`` it is the relaxed tyre.
* ``nonholonomic`` (section 3): no side slip; Y is the constraint force, solved with the
  mechanics (:func:`shimmy_ros.model.equations.nonholonomic_solution`), not here.

Every function takes floats (``xp=math``, the real-time loop) or numpy arrays (``xp=np``, a
batch of runs or parameter sets).
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
from shimmy_ros.model.arrays import ArrayModule, Real
from shimmy_ros.model.parameters import ShimmyParams

#: below this longitudinal speed [m/s] the slip is taken at it (the slip itself is undefined
#: at standstill, and the force rate there is zero either way)
V_LONG_MIN = 1e-6


def magic_formula(s: Real, p: ShimmyParams, xp: ArrayModule = math) -> Real:
    """Pacejka's steady side force F(s) [N] at lateral slip s [rad] for the tyre of ``p``."""
    atan = np.arctan if xp is np else math.atan
    Bs = p.C / (p.tyre_shape_factor * p.tyre_peak_force) * s
    E = p.tyre_curvature
    # E = 0 (the default) leaves Bs as it is: its arctan not taken (a tenth of a batch's step)
    phi = Bs if type(E) is float and E == 0.0 else Bs - E * (Bs - atan(Bs))
    return p.tyre_peak_force * xp.sin(p.tyre_shape_factor * atan(phi))


def side_force_rate(v_lat: Real, v_long: Real, Y: Real, p: ShimmyParams,
                    xp: ArrayModule = math) -> Real:
    """
    dY/dt [N/s] of a relaxed tyre (``relaxed`` or ``magic_formula``).

    ``sigma dY/dt = |v_long| (F(s) - Y)``, s = -v_lat / |v_long|, F(s) = C s (relaxed) or the
    Magic Formula; the relaxed form is written ``-C v_lat - |v_long| Y`` (eq. 26 as given).
    """
    size: Any = abs(v_long)   # a float or an array
    if p.tyre_model == 'relaxed':
        return (-p.C * v_lat - size * Y) / p.sigma
    speed = xp.maximum(size, V_LONG_MIN) if xp is np else max(size, V_LONG_MIN)
    return speed * (magic_formula(-v_lat / speed, p, xp) - Y) / p.sigma


def steady_side_force(slip: Real, p: ShimmyParams, xp: ArrayModule = math) -> Real:
    """
    Give the side force [N] a relaxed tyre settles to at a constant slip [rad]: ``C s``, or F(s).

    What :func:`side_force_rate` relaxes towards: the linear tyre's ``C s`` (unbounded), the
    Magic Formula's saturating F(s).
    """
    if p.tyre_model == 'magic_formula':
        return magic_formula(slip, p, xp)
    return p.C * slip
