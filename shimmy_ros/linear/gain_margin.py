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
The critical gain, or why there is none: an infinite gain margin is an answer (numpy).

:func:`shimmy_ros.linear.stability.margin` finds the gain that puts the loop ``T = -lambda
delta_dot`` on the stability limit, where the Nyquist plot of ``G`` crosses the negative real
axis. Where it crosses nowhere, no gain puts a root on the axis: the loop's stability is the
same at every gain, the open loop's. :func:`gain_margin` says which, checked by a second
method (the closed loop's eigenvalues over a ladder of gains from 0 to :data:`LAM_HI`), and
gives no verdict where the two disagree.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
from shimmy_ros.linear import stability as st
from shimmy_ros.model import control
from shimmy_ros.model.parameters import ShimmyParams

#: the gains the eigenvalues are checked at when no gain is critical [N m s/rad]
LAM_LO, LAM_HI, LAM_SAMPLES = 1e-3, 1e7, 41


@dataclass
class GainMargin:
    """The critical gain, or (``margin`` None) the stability every gain has."""

    margin: Optional[st.Margin]     #: the critical gain's margin; None: there is none
    reason: str = ''                #: why there is no critical gain
    every_gain: Optional[str] = None   #: 'stable' / 'unstable' at every gain; None: unknown
    checked: tuple = ()             #: (lam_lo, lam_hi, samples) the eigenvalues were taken at

    @property
    def lambda_critical(self) -> float:
        """Return the critical gain [N m s/rad]; inf where none puts the loop on the limit."""
        return self.margin.lambda_critical if self.margin else float('inf')

    def text(self) -> list:
        """Say the gain margin, or that it is infinite and what every gain does, in lines."""
        if self.margin:
            return []
        lo, hi, n = self.checked
        head = f'gain margin infinite: {self.reason}'
        if self.every_gain is None:
            return [head, f'verdict unknown: the eigenvalues at {n} gains from 0 to {hi:g} '
                    'N m s/rad are not all of one stability, which no gain could change']
        return [head, f'{self.every_gain} at every gain (the eigenvalues at lambda 0 and at '
                f'{n} gains from {lo:g} to {hi:g} N m s/rad, checked)']

    def as_dict(self) -> dict:
        if self.margin:
            m = self.margin
            return {'lambda_critical': m.lambda_critical, 'omega_crossover': m.omega_crossover,
                    'real_axis_crossing': m.real_axis_crossing}
        return {'lambda_critical': None, 'lambda_critical_reason': 'gain margin infinite: '
                + self.reason, 'omega_crossover': None, 'real_axis_crossing': None,
                'every_gain': self.every_gain,
                **({} if self.every_gain else {'every_gain_reason': self.text()[1]})}


def gain_margin(p: ShimmyParams) -> GainMargin:
    """Return the critical gain, or say the gain margin is infinite and what every gain does."""
    try:
        return GainMargin(margin=st.margin(p))
    except ValueError as exc:
        reason = str(exc)
    lams = np.concatenate([[0.0], np.geomspace(LAM_LO, LAM_HI, LAM_SAMPLES)])
    ev = st.batch_eigenvalues(p, st.NO_DAMPER, control.LINEAR[0], lams)
    stable = [bool(g < 0) for g in np.nanmax(ev.real, axis=-1)]
    every = ('stable' if stable[0] else 'unstable') if len(set(stable)) == 1 else None
    return GainMargin(margin=None, reason=reason, every_gain=every,
                      checked=(LAM_LO, LAM_HI, LAM_SAMPLES))
