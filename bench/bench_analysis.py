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
Benchmark: the analysis commands' own work (no plotting), best of 5.

    .venv/bin/python bench/bench_analysis.py

Target (issue): a 10,000-point eigenvalue sweep in well under a second; its ``--json``
(issue 36) encoded in well under 0.5 s, printed beside ``json.dumps(indent=1)`` (the encoder
it replaced) in the same run.
"""
import json
import time

import numpy as np
from shimmy_ros.cli.analyze import _ev_records
from shimmy_ros.cli.options import json_text
from shimmy_ros.linear import stability as st
from shimmy_ros.model.control import Damper
from shimmy_ros.model.parameters import ShimmyParams
from shimmy_ros.model.simulator import simulate

P = ShimmyParams()


def best(f, n=5):
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        f()
        out.append(time.perf_counter() - t0)
    return min(out)


def main():
    ks = np.linspace(10000, 109999, 10000)
    st.batch_eigenvalues(P, Damper(), 'k', ks[:10])
    rows = [
        ('sweep k, 10,000 values (batched eigenvalues)',
         best(lambda: st.batch_eigenvalues(P, Damper(), 'k', ks))),
        ('sweep lambda, 10,000 values', best(lambda: st.batch_eigenvalues(
            P, Damper(), 'lambda', np.linspace(0, 1000, 10000)))),
        ('critical k in [1e3, 1e6] (4001-point grid + Brent)',
         best(lambda: st.crossings(P, Damper(), 'k', 1e3, 1e6))),
        ('margin (20,001 frequencies + Brent + eigen check)', best(lambda: st.margin(P))),
        ('chart k x v, 100 x 100 = 10,000 points', best(lambda: st.chart(
            P, Damper(), 'k', np.linspace(1e4, 1.5e5, 100), 'v', np.linspace(1, 50, 100)))),
        ('response, 4 s nonlinear at 1 kHz', best(lambda: simulate(P, 4.0), n=3)),
    ]
    ev = st.batch_eigenvalues(P, Damper(), 'k', ks)
    out = {'parameter': 'k', 'records': _ev_records(ks, ev), 'crossings': []}
    rows += [
        ('sweep --json: its records built', best(lambda: _ev_records(ks, ev), n=3)),
        ('sweep --json: encoded (json_text)', best(lambda: json_text(out), n=3)),
        ('  baseline: json.dumps(indent=1)', best(lambda: json.dumps(out, indent=1), n=3)),
    ]
    for name, t in rows:
        print(f'{name:55s} {t * 1e3:8.1f} ms')


if __name__ == '__main__':
    main()
