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
The delay margin checked on the delayed loop's counted roots (numpy).

:func:`shimmy_ros.linear.loop_delay.delay_margin` finds the margin from the loop gain's
crossover frequencies; :func:`checked_margin` checks it by a second method that shares
nothing with it: the rightmost root, found and counted
(:func:`shimmy_ros.linear.delay_roots.rightmost_roots`), just either side of it. So
``margin``'s delay margin, ``critical loop_delay``'s first crossing and where ``eig``'s
rightmost root crosses the axis are one delay, or the check says they are not.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional

from shimmy_ros.linear.delay_roots import DelayRoots, rightmost_roots
from shimmy_ros.linear.loop_delay import delay_margin, DelayMargin, TAU_MAX
from shimmy_ros.model.parameters import ShimmyParams, STRING_TYRES

#: the margin is checked on the roots this far (relative) either side of it
EITHER_SIDE = 1e-3


@dataclass
class MarginCheck:
    """A delay margin checked on the roots: stable just before it, unstable just after."""

    margin: DelayMargin                  #: from the crossover frequencies
    before: Optional[DelayRoots] = None  #: the roots at (1 - EITHER_SIDE) x the margin
    after: Optional[DelayRoots] = None   #: at (1 + EITHER_SIDE) x it, or at tau_max
    note: str = ''                       #: why no check was made, where none was

    @property
    def agrees(self) -> bool:
        """Say whether the roots say what the margin says, each by a count that agreed."""
        m = self.margin
        if self.before is None and self.after is None:
            return False
        if m.unstable_at_zero:
            return self.after is not None and self.after.verdict == 'unstable'
        if math.isinf(m.margin):
            return self.after is not None and self.after.verdict == 'stable'
        return self.before is not None and self.after is not None and \
            self.before.verdict == 'stable' and self.after.verdict == 'unstable'

    def lines(self) -> list:
        """Say the margin and its check; where the roots disagree, the margin is unknown."""
        if self.note or self.agrees:
            return [self.margin.text(), self.text()]
        return [f'delay margin unknown: the crossover frequencies say '
                f'{self.margin.text()}, and the counted roots do not', self.text()]

    def text(self) -> str:
        """Say what the roots say of the margin, in words."""
        if self.note:
            return f'not checked on the roots: {self.note}'
        parts, m = [], self.margin
        late = 'with no delay' if m.unstable_at_zero else \
            f'at {m.tau_max:g} s' if math.isinf(m.margin) else 'just after it'
        for name, r in (('just before it', self.before), (late, self.after)):
            if r is not None:
                z = r.rightmost
                parts.append(f'{name} ({1e3 * r.tau:.6g} ms) the rightmost root is '
                             f'{z.real:+.3g} {z.imag:+.5g}i 1/s: '
                             f'{r.verdict or "verdict unknown: " + r.unknown_reason}')
        how = 'checked on the roots' if self.agrees else 'the roots DISAGREE with it'
        return f'{how}: ' + '; '.join(parts)

    def as_dict(self) -> dict:
        return {'agrees': None if self.note else self.agrees, 'text': self.text(),
                'before': None if self.before is None else self.before.as_dict(),
                'after': None if self.after is None else self.after.as_dict()}


def checked_margin(p: ShimmyParams, lam: float, tau_max: float = TAU_MAX) -> MarginCheck:
    """
    Return the delay margin of the loop closed by ``lam``, checked on the delayed loop's roots.

    The margin comes from the crossover frequencies (:func:`delay_margin`); the check is the
    rightmost root, counted, just either side of it: the sign of its real part must change
    there. Where no delay up to ``tau_max`` destabilises, the roots at ``tau_max``; where the
    loop is unstable without delay, the roots at no delay.
    """
    m = delay_margin(p, lam, tau_max=tau_max)
    if p.tyre_model in STRING_TYRES:
        return MarginCheck(margin=m, note="the string tyre's roots with a loop delay are not "
                           'found here')
    if m.unstable_at_zero:
        return MarginCheck(margin=m, after=rightmost_roots(p, lam, 0.0))
    if math.isinf(m.margin):
        return MarginCheck(margin=m, after=rightmost_roots(p, lam, tau_max))
    return MarginCheck(margin=m, before=rightmost_roots(p, lam, m.margin * (1 - EITHER_SIDE)),
                       after=rightmost_roots(p, lam, m.margin * (1 + EITHER_SIDE)))
