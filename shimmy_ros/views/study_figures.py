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

"""A study's figure: a map for a 2-D grid, a curve for 1-D, histograms for random ones."""
from __future__ import annotations

import numpy as np
from shimmy_ros.nonlinear.basin import BasinMap
from shimmy_ros.views import figures as plots


def study_map(grid: list, cols: dict) -> BasinMap:
    """Return a 2-D grid study (one sample a point) as a map: x the first axis, y the second."""
    (xn, xv), (yn, yv) = grid
    shape = (len(xv), len(yv))

    def grid(c):
        return np.asarray(cols[c]).reshape(shape).T
    return BasinMap(x_name=xn, x=np.asarray(xv), y_name=yn, y=np.asarray(yv),
                    amplitude=grid('amplitude_delta'), shimmy=grid('shimmy'),
                    growth=grid('linear_growth'), seconds=0.0)


def plot_study(grid: list, swept: list, sampled: bool, cols: dict, summary: dict, path,
               subtitle: str) -> None:
    """
    Draw a study: ``grid`` [(name, values)], ``swept`` every name that varies.

    ``sampled``: random samples (``--vary``) beside or instead of a grid.
    """
    if len(grid) == 2 and not sampled:
        plots.plot_basin(study_map(grid, cols), path, subtitle)
    elif len(grid) == 1 and not sampled:
        (name, _), = grid
        plots.plot_study_line(name, cols[name], cols['amplitude_delta'], cols['shimmy'],
                              cols['linear_growth'], path, subtitle)
    else:
        ranked = [r['name'] for r in summary['sensitivity']]
        pair = tuple(ranked[:2]) if len(ranked) >= 2 else None
        plots.plot_study_samples(cols, list(swept), pair, path, subtitle)
