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

"""The tyres' steady characteristics on one slip axis (matplotlib, only when a plot is asked)."""
from __future__ import annotations

import math

import numpy as np
from shimmy_ros.views.figures import pyplot, save

STYLES = {'relaxed': ('tab:gray', ':'), 'magic_formula': ('tab:red', '--'),
          'stretched_string': ('tab:blue', '-.'), 'brush': ('k', '-')}


def plot_steady_curves(curves: list, path, title: str) -> None:
    """Three panels over tan(alpha): side force, aligning moment, sliding share."""
    plt = pyplot()
    fig, (ax_y, ax_m, ax_s) = plt.subplots(3, 1, sharex=True, figsize=(8, 8),
                                           constrained_layout=True)
    for c in curves:
        color, ls = STYLES.get(c.tyre_model, ('tab:green', '-'))
        ax_y.plot(c.slip, c.Y, color=color, ls=ls, label=c.tyre_model)
        ax_m.plot(c.slip, c.Mz, color=color, ls=ls, label=c.tyre_model)
        if np.any(np.isfinite(c.sliding)):
            ax_s.plot(c.slip, 100 * c.sliding, color=color, ls=ls, label=c.tyre_model)
    peak = max((float(np.nanmax(np.abs(c.Y))) for c in curves if c.tyre_model in
                ('brush', 'magic_formula')), default=math.nan)
    if math.isfinite(peak):
        ax_y.set_ylim(-1.6 * peak, 1.6 * peak)   # the linear tyres run off the axis
    moment = max((float(np.nanmax(np.abs(c.Mz))) for c in curves if c.tyre_model == 'brush'),
                 default=0.0)
    if moment > 0:
        ax_m.set_ylim(-2.5 * moment, 2.5 * moment)
    ax_y.set_ylabel('side force Y [N]')
    ax_m.set_ylabel('aligning moment M_z [N m]')
    ax_s.set_ylabel('patch sliding [%]')
    ax_s.set_xlabel('slip tan(alpha)')
    for ax in (ax_y, ax_m, ax_s):
        ax.grid(alpha=0.3)
    ax_y.legend(loc='lower right')
    ax_y.set_title(title)
    save(fig, path)
