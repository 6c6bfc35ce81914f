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
from shimmy_ros.physics.basin import BasinMap
from shimmy_ros.study.spec import StudySpec
from shimmy_ros.views import figures as plots


def subtitle(spec: StudySpec) -> str:
    fixed = spec.fixed_text()
    return f'{spec.size} runs of {spec.duration:g} s' + (f'; {fixed}' if fixed else '')


def study_map(spec: StudySpec, cols: dict) -> BasinMap:
    """Return a 2-D grid study (one sample a point) as a map: x the first axis, y the second."""
    (xn, xv), (yn, yv) = spec.grid
    shape = (len(xv), len(yv))

    def grid(c):
        return np.asarray(cols[c]).reshape(shape).T
    return BasinMap(x_name=xn, x=np.asarray(xv), y_name=yn, y=np.asarray(yv),
                    amplitude=grid('amplitude_delta'), shimmy=grid('shimmy'),
                    growth=grid('linear_growth'), seconds=0.0)


def plot_study(spec: StudySpec, cols: dict, summary: dict, path) -> None:
    if len(spec.grid) == 2 and not spec.vary:
        plots.plot_basin(study_map(spec, cols), path, subtitle(spec))
    elif len(spec.grid) == 1 and not spec.vary:
        (name, _), = spec.grid
        plots.plot_study_line(name, cols[name], cols['amplitude_delta'], cols['shimmy'],
                              cols['linear_growth'], path, subtitle(spec))
    else:
        names = list(spec.swept)
        ranked = [r['name'] for r in summary['sensitivity']]
        pair = tuple(ranked[:2]) if len(ranked) >= 2 else None
        plots.plot_study_samples(cols, names, pair, path, subtitle(spec))
