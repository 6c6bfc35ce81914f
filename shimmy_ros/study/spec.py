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
What a study is: which parameters are swept on a grid, varied at random or held fixed.

Every name is a parameter of the plant or the controller (the parameter table of
:mod:`shimmy_ros.table`, validated as the nodes validate it), the start state among them
(any full state: ``y0, y_dot0, delta0, delta_dot0, Y0``, :mod:`shimmy_ros.model.start`). A
study of G grid
points and S samples has G * S runs, run i being grid point i // S and sample i % S; grid
points count with the last axis fastest.

The samples follow from the seed alone, whatever the batches: each varied parameter has a
random stream of its own (``SeedSequence([seed, j])``), one uniform draw per run, turned into
the distribution by its inverse CDF. A batch of runs [start, stop) advances the stream to
``start`` and draws ``stop - start``: any engine, any batch order, the same values.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Optional, Sequence

import numpy as np
from shimmy_ros import table
from shimmy_ros.model import batch, control
from shimmy_ros.model.batch import MIN_DURATION
from shimmy_ros.model.parameters import idle_under, NUMERIC, STEP
from shimmy_ros.model.start import START
from shimmy_ros.wire import strict_json

#: the controller's parameters a run uses (besides every model parameter)
LOOP = control.NAMES
#: the start: any full state (model.start: y0, y_dot0, delta0, delta_dot0, Y0), the
#: plant's parameters of those names
KICKS = START
#: names that take a number in a study; tyre_model is the one word (fixed only)
NUMBERS = NUMERIC + LOOP + KICKS
DISTRIBUTIONS = ('normal', 'uniform')
MAX_RUNS = 10_000_000
#: memory of one run while its batch is simulated [bytes] (states, integrator matrices,
#: its figures), and the most runs in one batch (about 1 GB)
BYTES_PER_RUN, MAX_BATCH = 5_000, 200_000
#: the step [s] and length of a run [s], and its steps, allowed
DT_RANGE, MAX_DURATION, MAX_STEPS = (1e-5, 0.01), 3600.0, 10_000_000


def check_run_length(duration: float, dt: float) -> None:
    """
    Refuse runs too short to tell shimmy from decay, too long, or with too many steps.

    A run ends in shimmy or not by its last two windows (:data:`batch.WINDOW` each); a run
    shorter than both cannot be told (StudyError, one line).
    """
    if not (isinstance(dt, (int, float)) and DT_RANGE[0] <= dt <= DT_RANGE[1]):
        raise StudyError(f'--dt: must be in [{DT_RANGE[0]:g}, {DT_RANGE[1]:g}] s, got {dt:g}')
    if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
        raise StudyError(f'--duration: must be a number of seconds > 0, got {duration:g}')
    if duration < MIN_DURATION:
        raise StudyError(f'--duration {duration:g} s is too short to tell shimmy from decay: '
                         f'a run is judged by its last two {batch.WINDOW:g} s windows, so it '
                         f'needs at least {MIN_DURATION:g} s')
    if duration > MAX_DURATION or duration / dt > MAX_STEPS:
        raise StudyError(f'--duration {duration:g} s at --dt {dt:g} s is {duration / dt:.3g} '
                         f'steps a run; at most {MAX_DURATION:g} s and {MAX_STEPS:,} steps')


class StudyError(ValueError):
    """A study that cannot run as given: one line for the user."""


@dataclass(frozen=True)
class Distribution:
    """``normal`` (mean, standard deviation) or ``uniform`` (low, high) of one parameter."""

    kind: str
    a: float
    b: float

    def of_uniform(self, u: np.ndarray) -> np.ndarray:
        """Map uniform draws in [0, 1) to this distribution (inverse CDF: one draw a value)."""
        if self.kind == 'uniform':
            return self.a + (self.b - self.a) * u
        from scipy.special import ndtri  # here: half a second of start-up otherwise
        return self.a + self.b * ndtri(np.clip(u, 1e-300, None))

    def text(self) -> str:
        return f'{self.kind}:{self.a:g}:{self.b:g}'


@dataclass(frozen=True)
class StudySpec:
    """A study: grid axes, random variations, fixed values, the kick, the run length."""

    grid: tuple = ()          #: ((name, values), ...), values a tuple of floats
    vary: tuple = ()          #: ((name, Distribution), ...)
    samples: int = 1          #: random samples per grid point (1 without ``vary``)
    seed: int = 0
    fixed: tuple = ()         #: ((name, value), ...): plant or controller parameters
    duration: float = 5.0     #: simulated time of each run [s]
    dt: float = STEP          #: step [s] (the plant's at its default rate)
    batch_size: int = 2000    #: runs simulated together (the unit of work and of resume)

    @property
    def grid_shape(self) -> tuple:
        return tuple(len(v) for _, v in self.grid)

    @property
    def size(self) -> int:
        return int(np.prod(self.grid_shape, dtype=np.int64)) * self.samples

    @property
    def batches(self) -> int:
        return -(-self.size // self.batch_size)

    @property
    def swept(self) -> tuple:
        """Names that change from run to run (grid axes, then varied ones)."""
        return tuple(n for n, _ in self.grid) + tuple(n for n, _ in self.vary)

    def value(self, name: str) -> Any:
        """Return a fixed value: given with --set, else the table's default."""
        given = dict(self.fixed)
        if name in given:
            return given[name]
        return table.BY_NAME[name].default

    def batch_range(self, index: int) -> tuple:
        start = index * self.batch_size
        return start, min(self.size, start + self.batch_size)

    def inputs(self, start: int, stop: int) -> dict:
        """Return {name: values} of every swept and varied name for the runs [start, stop)."""
        i = np.arange(start, stop, dtype=np.int64)
        out: dict = {}
        if self.grid:
            point = np.unravel_index(i // self.samples, self.grid_shape)
            for (name, values), j in zip(self.grid, point):
                out[name] = np.asarray(values, dtype=float)[j]
        for column, (name, dist) in enumerate(self.vary):
            bits = np.random.PCG64(np.random.SeedSequence([self.seed, column]))  # default_rng's
            bits.advance(start)
            out[name] = dist.of_uniform(np.random.Generator(bits).random(stop - start))
        return out

    def fixed_text(self) -> str:
        """Return the fixed values as a user writes them: tyre_model=magic_formula, lambda=300."""
        return ', '.join(f'{n}={v:g}' if isinstance(v, float) else f'{n}={v}'
                         for n, v in self.fixed)

    def to_dict(self) -> dict:
        return {'grid': {n: list(v) for n, v in self.grid},
                'vary': {n: d.text() for n, d in self.vary},
                'samples': self.samples, 'seed': self.seed, 'set': dict(self.fixed),
                'duration': self.duration, 'dt': self.dt, 'batch_size': self.batch_size,
                'runs': self.size}

    def to_json(self) -> str:
        return strict_json.dumps(self.to_dict(), sort_keys=True)


# ------------------------------------------------------------------------------ parsing

def parse_range(text: str, name: str) -> tuple:
    """START:STOP:STEP (as :func:`shimmy_ros.table.range_values` reads it) or a list a,b,c."""
    if ',' in text or ':' not in text:
        try:
            return tuple(float(x) for x in text.split(','))
        except ValueError:
            raise StudyError(f'--grid {name}: expected START:STOP:STEP or a list '
                             f'a,b,c; got {text!r}') from None
    try:
        return tuple(table.range_values(text, MAX_RUNS).tolist())
    except ValueError as exc:
        raise StudyError(f'--grid {name}: {exc}') from None


def parse_distribution(text: str, name: str) -> Distribution:
    """normal:MEAN:SD (SD may be a percentage of MEAN: 5%) or uniform:LOW:HIGH."""
    parts = text.split(':')
    if len(parts) != 3 or parts[0] not in DISTRIBUTIONS:
        raise StudyError(f'--vary {name}: expected normal:MEAN:SD or uniform:LOW:HIGH, '
                         f'got {text!r}')
    kind = parts[0]
    try:
        a = float(parts[1])
        b = a * float(parts[2][:-1]) / 100.0 if parts[2].endswith('%') and kind == 'normal' \
            else float(parts[2])
    except ValueError:
        raise StudyError(f'--vary {name}: not numbers in {text!r}') from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise StudyError(f'--vary {name}: not finite: {text!r}')
    if kind == 'normal' and b < 0:
        raise StudyError(f'--vary {name}: a standard deviation is >= 0, got {b:g}')
    if kind == 'uniform' and not b > a:
        raise StudyError(f'--vary {name}: uniform needs LOW < HIGH, got {text!r}')
    return Distribution(kind, a, abs(b))


def parse_assignment(text: str, option: str) -> tuple:
    name, sep, value = text.partition('=')
    if not sep or not name or not value:
        raise StudyError(f'{option}: expected NAME=VALUE, got {text!r}')
    return name.strip(), value.strip()


# ------------------------------------------------------------------------------ checking

def _check_name(name: str, option: str, word_ok: bool = False) -> None:
    if name == 'tyre_model' and not word_ok:
        raise StudyError(f'{option} tyre_model: one tyre model per study '
                         '(--set tyre_model=magic_formula)')
    if name not in NUMBERS and name != 'tyre_model':
        known = ', '.join(NUMBERS + ('tyre_model',))
        raise StudyError(f"{option}: unknown parameter '{name}' (a study takes {known})")


def _check_value(name: str, value, option: str) -> None:
    reason = table.validate(name, value, table.BY_NAME[name].node)
    if reason:
        raise StudyError(f'{option}: {reason}')


def _check_values(name: str, values, option: str) -> None:
    """Refuse a range or samples of ``name`` the table does not allow."""
    reason = table.refusal(name, values)
    if reason:
        raise StudyError(f'{option}: {reason}')


def _number(name: str, text, option: str):
    if name == 'tyre_model':
        return str(text)
    try:
        return float(text)
    except (TypeError, ValueError):
        raise StudyError(f'{option} {name}: not a number: {text!r}') from None


def _check_samples(spec: StudySpec) -> None:
    """Every sample of every varied parameter within the table's range (checked in chunks)."""
    chunk = 1_000_000
    for start in range(0, spec.size, chunk):
        drawn = spec.inputs(start, min(spec.size, start + chunk))
        for name, dist in spec.vary:
            try:
                _check_values(name, drawn[name], f'--vary {name}={dist.text()}')
            except StudyError as exc:
                raise StudyError(f'{exc} (a sample of {spec.size}: narrow the '
                                 'distribution)') from None


#: the parameters that draw from the seed in each run (the loop's faults, model.control)
SEEDED = ('answer_loss', 'loop_delay_jitter')


def check_seed_used(spec: StudySpec) -> None:
    """Refuse a seed given to a study that draws nothing from it (no --vary, no loop fault)."""
    if spec.vary or any(n in spec.swept or spec.value(n) for n in SEEDED):
        return
    raise StudyError(f'--seed {spec.seed}: this study draws nothing at random (no --vary, '
                     f'and no {" or ".join(SEEDED)}): the seed would change nothing')


def _check_tyre(spec: StudySpec) -> None:
    tyre = spec.value('tyre_model')
    for name in spec.swept:
        reason = idle_under(name, tyre)
        if reason:
            raise StudyError(reason)


def build(grid: Sequence[tuple] = (), vary: Sequence[tuple] = (), fixed: Sequence[tuple] = (),
          samples: Optional[int] = None, seed: int = 0,
          duration: float = 5.0, dt: Optional[float] = None, batch_size: int = 2000
          ) -> StudySpec:
    """
    Make a checked StudySpec from (name, text) pairs as the command line gives them.

    Raises StudyError with one line naming the option and the reason.
    """
    seen: dict = {}
    for option, pairs in (('--grid', grid), ('--vary', vary), ('--set', fixed)):
        for name, _ in pairs:
            _check_name(name, option, word_ok=option == '--set')
            if name in seen:
                raise StudyError(f'{name} is given twice ({seen[name]} and {option})')
            seen[name] = option
    g = tuple((n, parse_range(str(t), n)) for n, t in grid)
    for n, values in g:
        _check_values(n, values, f'--grid {n}')
    fx = tuple((n, _number(n, t, '--set')) for n, t in fixed)
    for n, v in fx:
        _check_value(n, v, f'--set {n}')
    vr = tuple((n, parse_distribution(str(t), n)) for n, t in vary)
    if samples is None:
        samples = 1000 if vr else 1
    if samples < 1 or (samples > 1 and not vr):
        raise StudyError('--samples: a positive number, and more than 1 only with --vary')
    dt = STEP if dt is None else dt
    check_run_length(duration, dt)
    if not 1 <= batch_size <= MAX_BATCH:
        raise StudyError(f'--batch-size: must be in [1, {MAX_BATCH:,}] (runs simulated '
                         f'together, about {BYTES_PER_RUN / 1e3:g} kB each), got {batch_size}')
    spec = StudySpec(grid=g, vary=vr, samples=int(samples), seed=int(seed), fixed=fx,
                     duration=float(duration), dt=float(dt), batch_size=int(batch_size))
    if spec.size > MAX_RUNS:
        raise StudyError(f'{spec.size} runs is too many (at most {MAX_RUNS:,})')
    _check_tyre(spec)
    _check_samples(spec)
    return spec


def from_dict(d: dict) -> StudySpec:
    """Make a checked StudySpec from a study file's mapping (YAML) or from to_dict()."""
    known = {'grid', 'vary', 'samples', 'seed', 'set', 'duration', 'dt', 'batch_size', 'runs'}
    unknown = set(d) - known
    if unknown:
        raise StudyError(f'unknown key(s) in the study: {", ".join(sorted(unknown))} '
                         f'(known: {", ".join(sorted(known - {"runs"}))})')
    for key in ('grid', 'vary', 'set'):
        if not isinstance(d.get(key) or {}, dict):
            raise StudyError(f'{key}: expected a mapping NAME: VALUE')

    def pairs(key):
        return [(str(n), ','.join(map(str, v)) if isinstance(v, list) else v)
                for n, v in (d.get(key) or {}).items()]
    # a study file's scalars are text (YAML read without its 1.1 guesses): each key's number
    samples = _file_number(d, 'samples', int)
    return build(pairs('grid'), pairs('vary'), pairs('set'), samples,
                 _file_number(d, 'seed', int, 0), _file_number(d, 'duration', float, 5.0),
                 _file_number(d, 'dt', float), _file_number(d, 'batch_size', int, 2000))


def _file_number(d: dict, key: str, kind: type, default: Any = None) -> Any:
    """Return the study's ``key`` as an int or float (``default`` when absent); or say why not."""
    value = d.get(key)
    if value is None:
        return default
    try:
        number = float(value)
        if kind is int and not number.is_integer():
            raise ValueError
        return kind(number)
    except (TypeError, ValueError, OverflowError):
        what = 'a whole number' if kind is int else 'a number'
        raise StudyError(f'{key}: expected {what}, got {value!r}') from None
