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
One batch of a study, simulated and reduced to figures: the unit of work of every engine.

The runs are the rig's closed loop as :mod:`shimmy_ros.model.batch` simulates it (the
plant's equations and integrator, the controller's law), every run of the batch at once.
A batch depends on the study and its index alone, so any engine gives the same table.
"""
from __future__ import annotations

import numpy as np
from shimmy_ros.linear.linearise import shimmy_eigenvalue
from shimmy_ros.linear.sampled_loop import batch_shimmy_growth
from shimmy_ros.model import batch, control
from shimmy_ros.model.control import Damper
from shimmy_ros.model.parameters import NUMERIC, ShimmyParams
from shimmy_ros.model.simulator import simulate
from shimmy_ros.model.start import START
from shimmy_ros.study.spec import StudyError, StudySpec

#: the figures of each run, after its inputs, with their units
FIGURES = {
    'amplitude_delta': ('rad', 'max |delta| over the last second (inf: left the model)'),
    'amplitude_y': ('m', 'max |y| over the last second'),
    'shimmy': ('', 'ends on a sustained oscillation (or ran away), not at the straight run; '
                   'always where the straight run is linearly unstable'),
    'peak_torque': ('N m', 'max |T| over the run'),
    'peak_tyre_force': ('N', 'max |Y| over the run (0 for the no-slip tyre)'),
    'linear_growth': ('1/s', 'real part of the shimmy eigenvalue for the same parameters (with '
                      "a loop_delay: the delayed loop's as the batch steps it, "
                      'linear.loop_delay.sampled_roots)'),
    'left_domain': ('', "left the tyre model's domain (the contact point stood or moved "
                        "backwards, model.domain): its other figures are the model's there, "
                        "not a rig's"),
    'least_v_long': ('m/s', "the contact point's least longitudinal speed over the run"),
    'domain_exit_s': ('s', 'when the run first left the domain (NaN: it never did)'),
}
#: the figures that are true or false (a table's boolean columns); the others are numbers
FLAGS = ('shimmy', 'left_domain')


def model_of(spec: StudySpec, given: dict) -> ShimmyParams:
    """Return the runs' model parameters: per-run arrays where given, fixed values elsewhere."""
    fixed = {n: spec.value(n) for n in NUMERIC + ('tyre_model',) if n not in given}
    p = ShimmyParams(**fixed)
    size = len(next(iter(given.values()))) if given else 1
    per_run = {n: v for n, v in given.items() if n in NUMERIC}
    return batch.params_batch(p, per_run, size) if per_run else p


def damper_of(spec: StudySpec, given: dict) -> Damper:
    """Return the runs' damper: per-run arrays where given, fixed values elsewhere."""
    return Damper.of({n: given.get(n, spec.value(n)) for n in control.NAMES})


def one_run(spec: StudySpec, index: int) -> tuple:
    """
    Simulate run ``index`` of ``spec`` alone, with its whole trajectory (to look at it).

    Returns (t [s], states (N, 5), ShimmyParams, Damper): the plant's :func:`simulate`,
    which a batch equals (tested).
    """
    if not 0 <= index < spec.size:
        raise StudyError(f'--run {index}: the study has runs 0-{spec.size - 1}')
    given = {n: float(v[0]) for n, v in spec.inputs(index, index + 1).items()}
    value = lambda n: given.get(n, spec.value(n))  # noqa: E731
    p = ShimmyParams(**{n: value(n) for n in NUMERIC}, tyre_model=spec.value('tyre_model'))
    damper = damper_of(spec, given)
    t, x = simulate(p, spec.duration, spec.dt, damper=damper,
                    **{name: value(name) for name in START})
    return t, x, p, damper


def run_batch(spec: StudySpec, index: int) -> dict:
    """Simulate batch ``index`` of ``spec``: {'run': indices, inputs..., figures...}."""
    start, stop = spec.batch_range(index)
    given = spec.inputs(start, stop)
    size = stop - start
    q, damper = model_of(spec, given), damper_of(spec, given)
    state0 = {name: given.get(name, spec.value(name)) for name in START}
    x0 = batch.initial_states(q, size, **state0)
    res = batch.run(q, damper, x0, spec.duration, spec.dt, seed=spec.seed * 100_003 + index)
    gain = np.asarray(damper.linear_gain, dtype=float)
    growth = np.broadcast_to(shimmy_eigenvalue(q, gain).real, (size,))
    if np.any(np.asarray(damper.delay) > 0):   # the delayed loop's own roots
        growth = batch_shimmy_growth(q, gain, damper.delay, size, spec.dt)
    shimmy = batch.ends_in_shimmy(res.shimmy, growth)
    out = {'run': np.arange(start, stop, dtype=np.int64)}
    out.update({n: np.asarray(v, dtype=float) for n, v in given.items()})
    out.update(amplitude_delta=res.amplitude_delta, amplitude_y=res.amplitude_y,
               shimmy=shimmy, peak_torque=res.peak_torque,
               peak_tyre_force=res.peak_tyre_force, linear_growth=np.array(growth, dtype=float),
               left_domain=res.left_domain, least_v_long=np.asarray(res.least_v_long),
               domain_exit_s=np.asarray(res.domain_exit_s))
    return out
