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
What the commands of ``shimmy analyze`` share: one-line usage errors, ranges, checks, units.

Names, units, defaults and ranges come from the parameter table (:mod:`shimmy_ros.params`):
every model parameter, ``lambda`` and ``torque_limit`` (the controller's), ``delta0`` and
``y0`` (the plant's initial state).
"""
from __future__ import annotations

import argparse

import numpy as np
from shimmy_ros import params as table


class UsageError(Exception):
    """A bad option: one line on stderr, exit code 2."""


class Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, no usage block
        raise UsageError(message)


def parse_range(text: str, name: str = 'range') -> np.ndarray:
    """START:STOP:STEP as :func:`shimmy_ros.params.range_values` reads it; UsageError if not."""
    try:
        return table.range_values(text)
    except ValueError as exc:
        raise UsageError(f'{name}: {exc}') from None


def check_values(param: str, values) -> None:
    """Refuse values of ``param`` the table does not allow (UsageError with the reason)."""
    reason = table.refusal(param, values)
    if reason:
        raise UsageError(reason)


def unit(name: str) -> str:
    """Return the unit of a parameter (of the model, lambda, torque_limit) from the table."""
    return table.BY_NAME[name].unit


def help_text(name: str, default) -> str:
    """Say what an option is: the table's description, unit and the default."""
    row = table.BY_NAME[name]
    u = f' [{row.unit}]' if row.unit else ''
    return f'{row.description}{u} (default {default:g})'


def add_engine_options(p) -> None:
    """--workers and --scheduler: the engine options of every batched command."""
    p.add_argument('--workers', type=int, metavar='N',
                   help='run the batches on a local Dask cluster of N worker processes')
    p.add_argument('--scheduler', metavar='ADDRESS',
                   help='run the batches on an existing Dask cluster (tcp://HOST:8786)')


def by_rows(a, compute, y: np.ndarray) -> list:
    """
    ``compute(y_chunk)`` over the rows y, on the engine --workers/--scheduler ask for.

    Without them, one call (one batch here, as before). With them, the rows in chunks (four a
    worker), each a task of the engine; the results in row order. ``compute`` must pickle
    (a functools.partial of a module function).
    """
    from shimmy_ros.study.engines import make_engine
    from shimmy_ros.study.spec import StudyError
    if a.workers is None and not a.scheduler:
        return [compute(y)]
    try:
        engine = make_engine(a.workers, a.scheduler)
    except StudyError as exc:
        raise UsageError(str(exc)) from None
    try:
        chunks = np.array_split(y, min(len(y), 4 * engine.workers))
        out = [None] * len(chunks)
        for i, result in engine.results(compute, [(c,) for c in chunks]):
            out[i] = result
        return out
    finally:
        engine.close()
