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
The tyre's steady characteristic: side force, aligning moment and sliding share over slip.

Each tyre model's own code run at a constant slip ``s = tan(alpha) = -v_lat / v_long``
(numpy over the slips; no ROS): the relaxed tyres settle to their force law
(:func:`shimmy_ros.model.tyre.steady_side_force`; a point contact, no aligning moment); the
string and brush tyres' patches are laid by the plant's own :class:`Patch` (with its
sliding) while the wheel runs straight at the slip, until every point in the patch was laid
at it, and their forces are the patch's. The no-slip tyre has no steady slip.
:func:`brush_closed_form` is the textbook brush curve (Pacejka, *Tyre and Vehicle
Dynamics*, ch. 3) the brush tyre is checked against.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from shimmy_ros.model.brush_tyre import BRUSH, brush_integrals
from shimmy_ros.model.parameters import ShimmyParams, STRING_TYRES
from shimmy_ros.model.string_tyre import Patch, segments, SPARE, string_sigma
from shimmy_ros.model.tyre import steady_side_force

#: the steps a laid point's spacing is crossed in (the touchdown's path is straight: any works)
STEPS_PER_SPACING = 2


@dataclass
class SteadyCurve:
    """Steady side force Y [N], aligning moment M_z [N m], sliding share [-] at each slip."""

    tyre_model: str
    slip: np.ndarray          #: tan(alpha) [-]
    Y: np.ndarray             #: [N]
    Mz: np.ndarray            #: [N m] about the contact centre, as it turns the fork
    sliding: np.ndarray       #: share of the patch's length that slides (NaN: no patch)
    trail: np.ndarray         #: pneumatic trail -M_z / Y [m] (NaN where Y = 0)


def steady_curve(p: ShimmyParams, slip: np.ndarray) -> SteadyCurve:
    """Return the steady characteristic of ``p.tyre_model`` at the slips ``slip`` [-]."""
    slip = np.asarray(slip, dtype=float)
    if p.tyre_model == 'nonholonomic':
        raise ValueError('the nonholonomic tyre has no side slip: its side force is a '
                         'constraint force, with no steady characteristic')
    if p.tyre_model in STRING_TYRES:
        Y, Mz, share = _patch_steady(p, slip)
    else:
        Y, Mz = steady_side_force(slip, p, np), np.zeros_like(slip)
        share = np.full_like(slip, np.nan)
    with np.errstate(divide='ignore', invalid='ignore'):
        trail = np.where(Y != 0, -Mz / np.where(Y != 0, Y, 1.0), np.nan)
    return SteadyCurve(p.tyre_model, slip, np.asarray(Y, float), np.asarray(Mz, float),
                       np.asarray(share, float), trail)


def _patch_steady(p: ShimmyParams, slip: np.ndarray) -> tuple:
    """Lay the patch at constant slip: (Y, M_z, sliding share), numpy over the slips."""
    v = 1.0                                      # the steady patch does not depend on v
    n = len(slip)
    eta1 = slip * string_sigma(p)                # the string's steady leading edge
    patch = Patch(p, 0.0, 0.0, 0.0, (n,), eta1)
    dt = Patch.spacing(p) / v / STEPS_PER_SPACING
    steps = (segments(p) + SPARE + 2) * STEPS_PER_SPACING
    travel = y = np.zeros(n)
    for _ in range(steps):
        travel = travel + v * dt
        y = y - slip * v * dt                    # v_lat = y_dot = -s v at delta = 0
        patch.lay(travel, y, 0.0, eta1, p)
    Y, Mz = patch.forces(travel, y, 0.0, eta1, p)
    share = _sliding_share(patch, travel, y, p) if p.tyre_model == BRUSH else np.zeros(n)
    return Y, Mz, share


def _sliding_share(patch: Patch, travel: np.ndarray, y: np.ndarray, p: ShimmyParams) -> tuple:
    """Return the share of the patch's length on the friction limit (the integrals' profile)."""
    a = p.tyre_contact_half_length
    xi = np.concatenate([np.full((1,) + travel.shape, a), patch.X - (travel - p.e)])
    eta = np.concatenate([np.zeros((1,) + travel.shape), patch.L - y])   # delta = 0
    return brush_integrals(xi, eta, p, Patch.spacing(p), share=True)[3]


def brush_closed_form(p: ShimmyParams, slip: np.ndarray) -> tuple:
    """
    Return the brush curve with parabolic pressure in closed form: (Y [N], M_z [N m], share).

    Pacejka ch. 3 with theta = 2 c_p a^2 / (3 mu F_z) = C / (3 mu F_z): for |theta s| < 1,
    Y = 3 mu F_z theta s (1 - |theta s| + (theta s)^2 / 3) and
    M_z = -mu F_z a theta s (1 - 3 |theta s| + 3 (theta s)^2 - |theta s|^3), the share
    |theta s|; beyond, mu F_z sgn(s), 0 and 1. Signs as the rig's: Y = C s at small slip,
    M_z turns the wheel towards the slip (a positive trail a / 3).
    """
    slip = np.asarray(slip, dtype=float)
    D, a = p.tyre_peak_force, p.tyre_contact_half_length
    ts = p.C / (3.0 * D) * slip
    u = np.minimum(np.abs(ts), 1.0)
    Y = np.where(np.abs(ts) < 1.0, 3.0 * D * ts * (1.0 - u + u * u / 3.0), D * np.sign(ts))
    Mz = np.where(np.abs(ts) < 1.0, -D * a * ts * (1.0 - 3 * u + 3 * u * u - u ** 3), 0.0)
    return Y, Mz, u


def string_closed_form(p: ShimmyParams, slip: np.ndarray) -> tuple:
    """
    Return the stretched string's steady (Y [N], M_z [N m]) in closed form, the model's terms.

    The steady deflection is ``s (sigma + a - xi)`` in the patch (eta1 = s sigma, eta2 =
    s (sigma + 2 a)): ``Y = C s``, ``M_z = -C s a (a^2 / 3 + sigma (sigma + a)) / (sigma + a)^2``.
    """
    slip = np.asarray(slip, dtype=float)
    a, sigma = p.tyre_contact_half_length, p.sigma
    return p.C * slip, -p.C * slip * a * (a * a / 3.0 + sigma * (sigma + a)) / (sigma + a) ** 2


@dataclass
class CurveCheck:
    """The steady curve against a second method: what, its largest differences, over what."""

    method: str               #: the second method, in words ('' where there is none)
    dY: float                 #: largest |Y - Y_other| [N] (NaN: no check)
    dMz: float                #: largest |M_z - M_z_other| [N m]
    dshare: float             #: largest difference of the sliding share (NaN: none checked)
    scale: float              #: the force the differences are measured against [N]
    passed: bool              #: dY and dMz / a within TOLERANCE of scale


#: the steady curve must equal the closed form to this share of the friction limit (issue 43)
TOLERANCE = 1e-3


def check_curve(curve: SteadyCurve, p: ShimmyParams) -> CurveCheck:
    """Check a steady curve against the closed form of its tyre (where there is one)."""
    if p.tyre_model == BRUSH:
        Y, Mz, share = brush_closed_form(p, curve.slip)
        method, scale = 'the closed-form brush curve, parabolic pressure (Pacejka ch. 3)', \
            float(p.tyre_peak_force)
        dshare = float(np.max(np.abs(curve.sliding - share)))
    elif p.tyre_model == 'stretched_string':
        Y, Mz = string_closed_form(p, curve.slip)
        method, scale, dshare = "the string's steady deflection in closed form", \
            float(np.max(np.abs(Y))) or 1.0, math.nan
    else:
        return CurveCheck('', math.nan, math.nan, math.nan, math.nan, False)
    dY = float(np.max(np.abs(curve.Y - Y)))
    dMz = float(np.max(np.abs(curve.Mz - Mz)))
    a = p.tyre_contact_half_length
    ok = bool(dY <= TOLERANCE * scale and dMz <= TOLERANCE * scale * a)
    return CurveCheck(method, dY, dMz, dshare, scale, ok)
