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
Benchmark: a tolerance study of 100,000 nonlinear runs, on each engine.

    .venv/bin/python bench/bench_study.py [--runs 100000] [--duration 5] [--baseline 20]

The study (issue 18's target: 100,000 runs of 5 s at 1 ms in under 2 minutes on this 2-core
machine): k, C and sigma each normal with 5% spread, the Magic Formula tyre, lambda 300,
torque_limit 50, a 2-degree kick. Run on the local engine (worker processes over every core)
and on a Dask LocalCluster of 2 workers (``--workers 2``). Baseline in the same run: a plain
Python loop of the plant's ``Simulator`` (model.simulate) over ``--baseline`` of the same
runs, scaled to the study's size.
"""
import argparse
import math
from pathlib import Path
import tempfile
import time

from shimmy_ros.model.control import Damper
from shimmy_ros.model.parameters import ShimmyParams
from shimmy_ros.model.simulator import simulate
from shimmy_ros.study import spec as studyspec
from shimmy_ros.study.driver import run_study
from shimmy_ros.study.engines import DaskEngine, LocalEngine

SET = [('tyre_model', 'magic_formula'), ('lambda', '300'), ('torque_limit', '50'),
       ('delta0', str(math.radians(2.0)))]
VARY = [('k', 'normal:60000:5%'), ('C', 'normal:40000:5%'), ('sigma', 'normal:0.2:5%')]


def baseline(spec, n: int) -> float:
    """Seconds per run of a plain loop of single simulations (the plant's Simulator)."""
    cols = spec.inputs(0, n)
    t0 = time.perf_counter()
    for i in range(n):
        p = ShimmyParams(tyre_model='magic_formula', k=cols['k'][i], C=cols['C'][i],
                         sigma=cols['sigma'][i])
        simulate(p, spec.duration, delta0=math.radians(2.0), damper=Damper(300.0, 50.0))
    return (time.perf_counter() - t0) / n


def timed(spec, engine, out: Path) -> float:
    t0 = time.perf_counter()
    try:
        cols = run_study(spec, out, engine, progress=False).columns
    finally:
        engine.close()
    seconds = time.perf_counter() - t0
    print(f'    {engine.name} engine, {engine.workers} workers: {seconds:.1f} s '
          f'({len(cols["run"]) / seconds:,.0f} runs/s), {100 * cols["shimmy"].mean():.1f}% shimmy')
    return seconds


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument('--runs', type=int, default=100_000)
    ap.add_argument('--duration', type=float, default=5.0)
    ap.add_argument('--baseline', type=int, default=20)
    a = ap.parse_args()
    spec = studyspec.build(vary=VARY, samples=a.runs, seed=1, fixed=SET, duration=a.duration)
    print(f'study: {a.runs:,} runs of {a.duration:g} s at 1 ms (target, issue 18: 100,000 '
          'in < 120 s on 2 cores)')
    per_run = baseline(spec, a.baseline)
    print(f'  baseline: a plain loop of model.simulate (the plant Simulator), {per_run:.3f} s '
          f'a run: {per_run * a.runs:.0f} s for the study one by one')
    with tempfile.TemporaryDirectory() as tmp:
        for name, engine in (('local', LocalEngine()), ('dask', DaskEngine(workers=2))):
            seconds = timed(spec, engine, Path(tmp) / f'{name}.parquet')
            print(f'      {per_run * a.runs / seconds:.0f}x the plain loop')


if __name__ == '__main__':
    main()
