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
What the property tests share: the CLI run in-process, strict JSON, independent root checks.

Nothing here calls the product's root finders or counters: the characteristic function is
built in the test from the linearisation's A, B, c (``det(s I - A + lambda e^{-s tau} B c)``,
evaluated as a determinant, not as the product's quasi-polynomial P + lambda e Q), the count
of its zeros is an argument-principle sum sampled adaptively here, and the bound on where a
root can lie is a matrix-norm bound (``s v = M(s) v`` gives ``|s| <= ||M(s)||``).
"""
import contextlib
import io
import json
import math

import numpy as np
import scipy.linalg
from shimmy_ros.cli import analyze, design
from shimmy_ros.linear.linearise import linearise
from shimmy_ros.model.parameters import DEFAULTS

MAINS = {'analyze': analyze.main, 'design': design.main}


def run(command: str, *args) -> tuple:
    """(exit code, stdout, stderr) of ``shimmy COMMAND ARGS`` in this process."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = MAINS[command]([str(a) for a in args])
        except SystemExit as exc:   # argparse's --help; any other exit is the command's
            rc = exc.code if isinstance(exc.code, int) else 1
    return rc, out.getvalue(), err.getvalue()


def _refuse_constant(name: str):
    raise ValueError(f'not strict JSON: {name}')


def strict_loads(text: str):
    """Parse JSON as a strict reader does: NaN, Infinity and -Infinity are errors."""
    return json.loads(text, parse_constant=_refuse_constant)


def analyze_json(*args) -> dict:
    """``shimmy analyze ARGS --json``: exit 0 asserted, parsed strictly."""
    rc, out, err = run('analyze', *args, '--json')
    assert rc == 0, f'shimmy analyze {" ".join(map(str, args))} --json: exit {rc}: {err}'
    return strict_loads(out)


def usage_refusal(rc: int, err: str) -> bool:
    """Say if a run was refused as a usage error: exit 2, one line on stderr, no traceback."""
    lines = err.strip().splitlines()
    return rc == 2 and len(lines) == 1 and 'Traceback' not in err


def params_argv(params: dict) -> list:
    """
    Return ``--name value`` options of a dict of model parameters (table names).

    A row the dict's tyre does not use is left out: the commands refuse an option that
    changes nothing (the no-slip tyre's sigma).
    """
    from shimmy_ros.model.parameters import unused_by
    idle = unused_by(params.get('tyre_model', 'relaxed'))
    out = []
    for name, value in params.items():
        if name in idle:
            continue
        out += [f'--{name.replace("_", "-")}', repr(value) if isinstance(value, float)
                else str(value)]
    return out


# -------------------------------------------------------------- the loop, independently

class Loop:
    """``x' = A x - lambda B c x(t - tau)``, from the linearisation, balanced for its norms."""

    def __init__(self, params: dict, lam: float, tau: float):
        p = DEFAULTS.with_(**params)
        lin = linearise(p)
        A = np.asarray(lin.A, float)
        _, (d, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
        d = np.asarray(d, float)    # D^-1 A D: the same roots, a norm near the spectrum's
        self.A = A * d[None, :] / d[:, None]
        self.b = np.asarray(lin.B, float) / d
        self.c = np.asarray(lin.c, float) * d
        self.lam, self.tau, self.n = float(lam), float(tau), A.shape[0]

    def matrix(self, s) -> np.ndarray:
        """M(s) = s I - A + lambda e^{-s tau} b c for an array of s: shape (..., n, n)."""
        s = np.asarray(s, dtype=complex)[..., None, None]
        bc = np.outer(self.b, self.c)
        return s * np.eye(self.n) - self.A + self.lam * np.exp(-s * self.tau) * bc

    def det(self, s) -> np.ndarray:
        return np.linalg.det(self.matrix(s))

    def singularity(self, s: complex) -> float:
        """sigma_min / sigma_max of M(s): 0 where s is a root."""
        sv = np.linalg.svd(self.matrix(np.array([s]))[0], compute_uv=False)
        return float(sv[-1] / sv[0])

    def radius(self, left: float) -> float:
        """|s| bound of every root with Re s >= left: ||A|| + lambda e^{-left tau} ||b c||."""
        bc = np.linalg.norm(self.b) * np.linalg.norm(self.c)
        return float(np.linalg.norm(self.A, 2) + self.lam * math.exp(-left * self.tau) * bc)

    def count(self, left: float, right: float = None) -> int:
        """Count the zeros of det M in left < Re s < right (default: past every root)."""
        R = self.radius(left) * 1.05 + 1.0
        right = R if right is None else right
        corners = [complex(left, -R), complex(right, -R), complex(right, R), complex(left, R)]
        turns = sum(phase_change(self.det, corners[i], corners[(i + 1) % 4])
                    for i in range(4)) / (2 * math.pi)
        assert abs(turns - round(turns)) < 0.05, f'winding {turns} is not a whole number'
        return int(round(turns))


def phase_change(f, a: complex, b: complex, start: int = 4001, rounds: int = 40,
                 most: int = 3_000_000) -> float:
    """
    Return the change of arg f along a -> b, sampled until each step turns < 0.2 rad.

    Where two neighbouring samples differ by more, the interval between them is split in
    16; a zero on the segment (f = 0) is an assertion.
    """
    t = np.linspace(0.0, 1.0, start)
    w = f(a + (b - a) * t)
    for _ in range(rounds):
        assert np.all(np.abs(w) > 0), 'a zero on the contour'
        d = np.angle(w[1:] / w[:-1])
        bad = np.nonzero(np.abs(d) > 0.2)[0]
        if not len(bad):
            return float(np.sum(d))
        assert len(t) < most, 'the argument turns too fast to follow'
        new = (t[bad, None] + (t[bad + 1] - t[bad])[:, None] * np.arange(1, 16)[None, :] / 16)
        t_new = new.ravel()
        w_new = f(a + (b - a) * t_new)
        t = np.concatenate([t, t_new])
        w = np.concatenate([w, w_new])
        order = np.argsort(t, kind='stable')
        t, w = t[order], w[order]
    raise AssertionError('the argument could not be followed')


def simulate_growth(params: dict, lam: float, tau: float, seconds: float = 30.0,
                    dt: float = 2e-4) -> float:
    """
    Growth rate [1/s] of the linear delayed loop from a kick: Heun's method, a history buffer.

    The delay is rounded to whole steps of ``dt`` (tau / dt steps); the rate is the slope of
    log |x| between the last two thirds' maxima.
    """
    loop = Loop(params, lam, tau)
    A, bc = loop.A, lam * np.outer(loop.b, loop.c)
    d = int(round(tau / dt))
    steps = int(round(seconds / dt))
    hist = np.zeros((d + steps + 1, loop.n))
    rng = np.random.default_rng(1)
    hist[:d + 1] = rng.standard_normal(loop.n) * 1e-3   # a constant history
    for k in range(d, d + steps):
        x, xd, xd1 = hist[k], hist[k - d], hist[k + 1 - d]
        f0 = A @ x - bc @ xd
        pred = x + dt * f0
        f1 = A @ pred - bc @ (xd1 if d > 0 else pred)
        hist[k + 1] = x + 0.5 * dt * (f0 + f1)
        if not np.all(np.isfinite(hist[k + 1])) or np.max(np.abs(hist[k + 1])) > 1e200:
            return math.inf
    size = np.linalg.norm(hist[d:], axis=1)
    third = steps // 3
    a_, b_ = np.max(size[third:2 * third]), np.max(size[2 * third:])
    return math.log(b_ / a_) / (third * dt)
