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
The loop's nonlinear response to a kick, beside what the linear model says of it (numpy).

``shimmy analyze response``: one run of the plant's integrator with the damper as the rig
applies it (its loop delay in whole steps, its jitter and lost answers), the shimmy mode
measured in the run while the angles are small, the model's mode beside it (the loop's
eigenvalue, or with a delay the rightmost oscillatory root of its exact equation), and
whether the run left the model's domain (:mod:`shimmy_ros.model.domain`). Where the model
cannot describe the run (answers lost, a jittered delay) it says why instead of a number.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional

import numpy as np
from shimmy_ros.linear import delay_roots as dr
from shimmy_ros.linear.linearise import shimmy_eigenvalue
from shimmy_ros.linear.modes import measure_shimmy, Mode
from shimmy_ros.model.control import Damper
from shimmy_ros.model.domain import domain_exit, DomainExit
from shimmy_ros.model.equations import DELTA, DELTA_DOT, longitudinal_speed, Y_DOT
from shimmy_ros.model.parameters import ShimmyParams, STEP, STRING_TYRES
from shimmy_ros.model.simulator import simulate

#: the linearisation describes the response while |delta| stays below this [rad]
SMALL_ANGLE = 0.05


def linear_window(t: np.ndarray, delta: np.ndarray, min_time: float = 1.0) -> float:
    """End [s] of the part of a response where the eigenvalues apply (small angles)."""
    big = np.nonzero(np.abs(delta) > SMALL_ANGLE)[0]
    if len(big) == 0 or t[big[0]] < min_time:
        return float(t[-1])
    return float(t[big[0]])


@dataclass
class Response:
    """A run from a kick: the states, the mode measured in it, the model's, the domain."""

    t: np.ndarray                    #: [s]
    x: np.ndarray                    #: (N, 5) full states y, y_dot, delta, delta_dot, Y
    measured: Optional[Mode]         #: the shimmy mode fitted while |delta| < SMALL_ANGLE
    fit_until_s: float               #: where that fit ends [s]
    model: Optional[complex]         #: the model's shimmy mode [1/s] (None: see model_note)
    model_note: str                  #: what the model is, or why there is none
    domain: Optional[DomainExit]     #: how the run left the model's domain (None: never)
    #: the most torque the damper's law asks for over the run, lambda |delta_dot| [N m]
    peak_demand: float = 0.0
    torque_limit: float = math.inf   #: [N m]

    @property
    def saturated(self) -> bool:
        """Say if the damper reached its torque limit in the run (the linear model ends there)."""
        return self.peak_demand >= self.torque_limit

    @property
    def max_abs_delta(self) -> float:
        return float(np.max(np.abs(self.x[:, DELTA])))

    @property
    def max_abs_y(self) -> float:
        return float(np.max(np.abs(self.x[:, 0])))

    def as_dict(self) -> dict:
        m, z = self.measured, self.model
        return {'measured': None if m is None else {
                    'growth': m.growth, 'omega': m.omega, 'period_s': m.period,
                    'fit_until_s': self.fit_until_s},
                'predicted': None if z is None else {
                    're': z.real, 'im': z.imag, 'period_s': 2 * math.pi / z.imag},
                'predicted_note': self.model_note,
                'max_abs_delta': self.max_abs_delta, 'max_abs_y': self.max_abs_y,
                'peak_torque_demand': self.peak_demand, 'saturated': self.saturated,
                'domain': {'left': self.domain is not None,
                           **({'text': self.domain.text(), **self.domain.as_dict()}
                              if self.domain else {})}}


def model_mode(p: ShimmyParams, damper: Damper, dt: float = STEP) -> tuple:
    """
    Return (the linear model's shimmy mode [1/s] or None, what it is or why there is none).

    Lost answers and a jittered delay have no linear model; the loop's is the rightmost
    oscillatory root of the exact equation with the delay the run has: its whole steps of
    ``dt`` [s], and half a step more for the torque held over each step (with no loop delay
    too: at ``dt`` 0.01 the undelayed eigenvalue is 0.11 1/s off the run's growth).
    """
    gain = float(damper.linear_gain)
    if float(damper.loss) > 0:
        return None, (f'none: {100 * float(damper.loss):g}% of the answers are lost (the last '
                      'torque held), which no linear model describes')
    if float(damper.jitter) > 0:
        return None, (f'none: the delay jitters by up to {1e3 * float(damper.jitter):g} ms, '
                      'which no linear model describes')
    steps = int(damper.delay_steps(dt))
    tau = steps * dt + 0.5 * dt
    if steps > 0 and gain > 0 and p.tyre_model in STRING_TYRES:
        return None, (f"none: the {p.tyre_model} tyre's roots with a loop delay are not "
                      'found here')
    if gain > 0 and p.tyre_model not in STRING_TYRES:   # no delay still holds over a step
        z = dr.shimmy_growth(p, gain, tau)
        spent = f'{steps} steps of {1e3 * dt:g} ms and the hold over a step' if steps else \
            f'the torque held over each step of {1e3 * dt:g} ms'
        return (complex(z) if np.isfinite(z) else None), (
            f"the delayed loop's rightmost oscillatory root, delay {1e3 * tau:g} ms: {spent}")
    return complex(shimmy_eigenvalue(p, gain)), "the linearised loop's shimmy eigenvalue"


def response(p: ShimmyParams, damper: Damper, duration: float, dt: float = STEP,
             delta0: float = 0.01, y0: float = 0.0, seed: int = 0) -> Response:
    """Run the loop from the kick (delta0 [rad], y0 [m]) for ``duration`` [s] at ``dt`` [s]."""
    t, x = simulate(p, duration, dt=dt, delta0=delta0, y0=y0, damper=damper, seed=seed)
    domain = domain_exit(t, np.asarray(longitudinal_speed(x[:, Y_DOT], x[:, DELTA], p)))
    t_fit = linear_window(t, x[:, DELTA])
    if domain is not None:   # the mode is measured in the model's domain only
        t_fit = min(t_fit, domain.first_s)
    sel = t <= t_fit
    model, note = model_mode(p, damper, dt)
    return Response(t=t, x=x, measured=measure_shimmy(t[sel], x[sel, DELTA]), fit_until_s=t_fit,
                    model=model, model_note=note, domain=domain,
                    peak_demand=float(np.max(np.abs(float(damper.lam) * x[:, DELTA_DOT]))),
                    torque_limit=float(damper.torque_limit))
