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

"""The loop's delay in a figure: the gain-delay stability chart and its lobes."""
from __future__ import annotations

import numpy as np
from shimmy_ros.views.figures import pyplot, save


def plot_delay_chart(lams: np.ndarray, taus: np.ndarray, stable: np.ndarray, lobes: list, path,
                     p) -> None:
    """Draw where the loop is stable over (lambda, loop_delay), the exact crossings on it."""
    plt = pyplot()
    from matplotlib.colors import ListedColormap
    fig, ax = plt.subplots(figsize=(8, 5.5), constrained_layout=True)
    ax.pcolormesh(lams, 1e3 * taus, stable.astype(int), shading='nearest', vmin=0, vmax=1,
                  cmap=ListedColormap(['#fcae91', '#c7e9c0']))
    if lobes:
        x, y = zip(*lobes)
        ax.plot(x, 1e3 * np.asarray(y), 'k.', ms=2, label='a pair of roots on the axis (exact)')
    ax.plot([], [], 's', color='#c7e9c0', ms=10, label='stable')
    ax.plot([], [], 's', color='#fcae91', ms=10, label='unstable')
    ax.set_xlabel(r'damping gain $\lambda$ [N m s/rad]')
    ax.set_ylabel('loop delay [ms]')
    ax.set_ylim(1e3 * taus[0], 1e3 * taus[-1])
    ax.legend(fontsize=8, loc='upper right')
    ax.set_title(f'How much delay the damper survives\n{p.tyre_model} tyre, k={p.k:g} N/m, '
                 f'v={p.v:g} m/s, sigma={p.sigma:g} m', fontsize=10)
    save(fig, path)
