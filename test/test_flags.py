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

"""Issue 42, part 2: every flag an analysis takes changes its answer or is refused; the domain."""
import json
import math
import subprocess
import sys

import numpy as np
import pytest
from shimmy_ros.cli.analyze import main
from shimmy_ros.linear.brackets import bracketed_root


def run(capsys, *argv):
    """Return (exit code, stdout, stderr) of ``shimmy analyze argv``."""
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def run_json(capsys, *argv):
    code, out, err = run(capsys, *argv, '--json')
    assert code == 0, err
    return json.loads(out)


# ------------------------------------------------------------------ sweep --json speed

def test_sweep_with_a_crossing_imports_no_scipy_optimize():
    """The sweep's crossings are refined without scipy.optimize (half a second to import)."""
    code = ('import io, contextlib, sys; from shimmy_ros.cli.analyze import main\n'
            'with contextlib.redirect_stdout(io.StringIO()) as out:\n'
            '    assert main(["sweep", "lambda", "0:1000:0.1", "--json"]) == 0\n'
            'import json; c = json.loads(out.getvalue())["crossings"]\n'
            'print(len(c), c[0]["value"], sorted(m for m in sys.modules '
            'if m.startswith("scipy.optimize")))')
    r = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    n, value, modules = r.stdout.split(' ', 2)
    assert n == '1' and modules.strip() == '[]', r.stdout
    assert float(value) == pytest.approx(114.7757, abs=1e-4)   # the seed's critical gain


def test_bracketed_root_agrees_with_brent():
    """The shared regula falsi against scipy's brentq, an independent bracketed method."""
    from scipy.optimize import brentq
    for f, a, b in [(lambda x: math.cos(x) - x, 0.0, 1.0), (lambda x: x ** 3 - 2, 0.0, 4.0),
                    (lambda x: math.exp(x) - 1e6, 0.0, 20.0), (lambda x: x - 1e-9, -1.0, 1.0)]:
        got = bracketed_root(f, a, b, xtol=1e-14)
        assert got == pytest.approx(brentq(f, a, b, xtol=1e-15), abs=1e-13)
