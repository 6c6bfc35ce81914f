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

Names, units, defaults and ranges come from the parameter table (:mod:`shimmy_ros.table`):
every model parameter, ``lambda`` and ``torque_limit`` (the controller's), ``delta0`` and
``y0`` (the plant's initial state).
"""
from __future__ import annotations

import argparse
import re
from typing import Any

import numpy as np
from shimmy_ros import table
from shimmy_ros.model.parameters import idle_under
from shimmy_ros.wire import strict_json


class UsageError(Exception):
    """A bad option: one line on stderr, exit code 2."""


#: a number or a START:STOP:STEP range that starts with a minus sign: a value, not an option
NEGATIVE_VALUE = re.compile(r'^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?(:[-+]?[\d.]+([eE][-+]?\d+)?)*$')


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors, and ranges such as -10:0:0.5 read as values."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        # argparse takes '-10:0:0.5' for an unknown option: it knows only plain negative
        # numbers as values (its own matcher, widened here to ranges; no option of ours
        # looks like a number)
        self._negative_number_matcher = NEGATIVE_VALUE

    def error(self, message):  # one line, exit 2, no usage block
        raise UsageError(message)


def parse_range(text: str, name: str = 'range') -> np.ndarray:
    """START:STOP:STEP as :func:`shimmy_ros.table.range_values` reads it; UsageError if not."""
    try:
        return table.range_values(text)
    except ValueError as exc:
        raise UsageError(f'{name}: {exc}') from None


def parse_span(text: str, name: str = 'range') -> tuple:
    """(START, STOP, STEP) of START:STOP:STEP as floats, STOP as given; UsageError if not."""
    try:
        return table.span(text)
    except ValueError as exc:
        raise UsageError(f'{name}: {exc}') from None


def output_problem(path, what: str = '--plot') -> str:
    """
    Say why an output file cannot be written ('' if it can), before any work is done.

    Its folder must exist and be writable, and the path must not be a folder.
    """
    if not path:
        return ''
    import os
    from pathlib import Path
    target = Path(path)
    folder = target.parent if str(target.parent) else Path('.')
    if target.is_dir():
        return f'{what} {path}: is a folder'
    if not folder.is_dir():
        return f'{what} {path}: no folder {folder}'
    if not os.access(folder, os.W_OK) or (target.exists() and not os.access(target, os.W_OK)):
        return f'{what} {path}: cannot write there (permission denied)'
    return ''


def check_output(path, what: str = '--plot') -> None:
    """Refuse an output file that cannot be written (:func:`output_problem`): UsageError."""
    problem = output_problem(path, what)
    if problem:
        raise UsageError(problem)


class _Bar:
    """A progress bar on stderr (a terminal only): a count, and the value being worked at."""

    def __init__(self, bar):
        self.bar = bar

    def update_to(self, value: float) -> None:
        self.bar.update(1)
        self.bar.set_postfix_str(f'at {value:.6g}', refresh=False)


def progress_bar(desc: str, unit_name: str, total=None):
    """Return a context manager of a progress bar shown on a terminal after a second."""
    import contextlib
    import sys

    @contextlib.contextmanager
    def bar():
        from tqdm import tqdm
        with tqdm(total=total, desc=desc, unit=f' {unit_name}', delay=1.0, leave=False,
                  file=sys.stderr, disable=None) as t:
            yield _Bar(t)
    return bar()


def check_values(param: str, values) -> None:
    """Refuse values of ``param`` the table does not allow (UsageError with the reason)."""
    reason = table.refusal(param, values)
    if reason:
        raise UsageError(reason)


def acting(name: str, p) -> None:
    """Refuse a parameter the tyre model of ``p`` does not use (sweeping it changes nothing)."""
    reason = idle_under(name, p.tyre_model)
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


def add_animation_options(ap) -> None:
    """--animate FILE.gif|.mp4 and what it takes: --from, --to, --speed, --fps."""
    ap.add_argument('--animate', metavar='FILE.gif', help='an animation of the run: the rig '
                    'from above beside delta(t) (.gif; .mp4 where ffmpeg is installed)')
    ap.add_argument('--from', dest='t_from', type=float, default=0.0, metavar='S',
                    help='animate from this time [s of the run]')
    ap.add_argument('--to', dest='t_to', type=float, default=float('inf'), metavar='S',
                    help='animate up to this time [s]')
    ap.add_argument('--speed', type=float, default=1.0,
                    help='simulated seconds per second of animation (0.25: slow motion)')
    ap.add_argument('--fps', type=float, default=20.0, help='frames per second (default 20)')
    ap.add_argument('--scale', type=float, default=1.0, help='draw y and delta this many times '
                    'larger: a swing of 0.03 rad is hard to see (default 1)')


def animate(a, motion, title: str) -> str:
    """Write ``--animate`` of ``motion``; the line that says so ('' and a raise: ValueError)."""
    from shimmy_ros.views.animation import write_animation
    problem = animation_problem(a)
    if problem:
        raise ValueError(problem)
    motion.scale = a.scale
    frames = write_animation(a.animate, motion, a.t_from, a.t_to, a.speed, a.fps, title=title)
    return (f'animation written to {a.animate}: {frames} frames at {a.fps:g} fps '
            f'({frames / a.fps:.1f} s)')


def animation_problem(a, span: float = None) -> str:
    """
    Say what is wrong with the animation options ('' if nothing).

    ``span``: the simulated seconds the run covers, where known before the run (the frames
    are then counted against the cap before any work).
    """
    if not a.animate:   # what only an animation sees is refused without one
        for flag, given in (('--from', a.t_from != 0.0), ('--to', a.t_to != float('inf')),
                            ('--speed', a.speed != 1.0), ('--fps', a.fps != 20.0),
                            ('--scale', a.scale != 1.0)):
            if given:
                return f'{flag} is an option of --animate FILE.gif, not given'
    if not 0 < a.speed <= 1000:   # also NaN and inf
        return f'--speed must be in (0, 1000] simulated seconds a second, got {a.speed:g}'
    if not 0 < a.scale <= 100:
        return f'--scale must be in (0, 100], got {a.scale:g}'
    if not 1 <= a.fps <= 60:
        return f'--fps must be in [1, 60], got {a.fps:g}'
    if a.animate:
        from shimmy_ros.views.animation import too_many_frames, write_problem
        problem = write_problem(a.animate)
        if problem:
            return problem
        if span is not None:
            return too_many_frames(max(0.0, min(a.t_to, span) - max(a.t_from, 0.0)), a.speed,
                                   a.fps)
    return ''


#: json's C encoder (it runs only where no indent is asked for), strict: no NaN, no Infinity
_COMPACT = strict_json.encoder(separators=(', ', ': '))


def json_text(obj: Any, levels: int = 2, pad: str = '') -> str:
    """
    Return the JSON of ``obj``: its outer ``levels`` of objects and arrays an item a line.

    Below them, each item is one compact line. The same JSON as ``json.dumps(obj,
    indent=1)`` to any reader, several times faster for a sweep's 10,000 records (json
    encodes in C only without an indent) and no harder to read. Strict JSON: a number that
    is not finite is written ``null``.
    """
    if levels > 0 and not isinstance(obj, (dict, list, tuple)):
        obj = strict_json.finite(obj)   # a numpy array at an outer level: its items a line
    inner = pad + ' '
    if levels > 0 and isinstance(obj, dict) and obj:
        items = [f'{inner}{strict_json.dumps(str(k))}: {json_text(v, levels - 1, inner)}'
                 for k, v in obj.items()]
        return '{\n' + ',\n'.join(items) + '\n' + pad + '}'
    if levels > 0 and isinstance(obj, (list, tuple)) and obj:
        items = [inner + json_text(v, levels - 1, inner) for v in obj]
        return '[\n' + ',\n'.join(items) + '\n' + pad + ']'
    return compact_json(obj)


def compact_json(obj: Any) -> str:
    """
    Return ``obj`` as one line of strict JSON: json's C encoder first, the walk if it must.

    The encoder refuses NaN, Infinity and numpy's arrays; only then is ``obj`` walked by
    :func:`shimmy_ros.wire.strict_json.finite` (0.25 s for a sweep's 10,000 records, which
    the encoder takes as they are in 0.05 s).
    """
    try:
        return _COMPACT.encode(obj)
    except (ValueError, TypeError):
        return _COMPACT.encode(strict_json.finite(obj))
