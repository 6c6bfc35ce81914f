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
Property tests over every option of ``shimmy analyze`` (issue 42): taken means acted on.

Each subcommand's options are read from its argparse parser (nothing listed by hand but the
short allow-list below, each entry with its reason); for each, a valid value other than the
default is drawn and the command run with it, in this process, beside the run without it.
The answer (the strict JSON, less the keys that only echo the option, less what changes run
to run) must differ, or the command must refuse the option: exit 2 with one line. Every JSON
parses strictly, and a non-finite number is refused wherever a number is taken.
"""
import argparse
import functools
import math

from hypothesis import example, given, settings
from hypothesis import strategies as st
from property_support import run, strict_loads, usage_refusal
import pytest
from shimmy_ros import table
from shimmy_ros.cli import analyze

#: each subcommand at a point where its answer depends on the loop (a gain, a limit that acts)
BASE = {
    'eig': ['--lambda', '300'],
    'sweep': ['k', '50000:70000:5000', '--lambda', '50'],
    'critical': ['k', '--lambda', '50'],
    'margin': ['--lambda', '300'],
    'chart': ['--k', '20000:100000:20000', '--v', '5:15:5', '--lambda', '50'],
    'response': ['--duration', '1.5', '--lambda', '50'],
    'tune': ['--factor', '5'],
    'compare-tyres': ['--speeds', '5:25:10'],
    'orbits': ['lambda', '200:300:50', '--tyre-model', 'magic_formula', '--v', '20',
               '--torque-limit', '260'],
    'basin': ['--tyre-model', 'magic_formula', '--v', '20', '--lambda', '300',
              '--torque-limit', '30', '--duration', '6'],
    'folds': ['lambda', '300:400:50', 'torque_limit', '--tyre-model', 'magic_formula',
              '--v', '20'],
    'regions': ['lambda', '300:400:100', 'torque_limit', '240:290:50', '--v', '20',
                '--tyre-model', 'magic_formula', '--no-search'],
}
#: the subcommands whose runs take a second or more: a few of their options drawn per run
DEAR = ('orbits', 'basin', 'folds', 'regions')

#: options that legitimately leave the answer as it was, and why
ALLOWED = {
    '--json': 'the format of the answer, not the answer (its strictness is tested here)',
    '--plot': 'writes a figure beside the answer (the figure tests check it)',
    '--workers': 'how many processes share the batches: the same answer by design',
    '--scheduler': 'where the batches run (a Dask scheduler): the same answer by design',
    '--animate': 'writes an animation file beside the answer (needs a file and ffmpeg)',
}
#: (subcommand, option) pairs that leave the answer as it was at the base point, and why
ALLOWED_AT = {
    # the linearisation about the straight run does not see the saturation (delta_dot = 0)
    (cmd, '--torque-limit'): 'the saturation does not act on the straight run linearised'
    for cmd in ('eig', 'sweep', 'critical', 'margin', 'chart', 'tune', 'compare-tyres')
}

#: the values drawn for an option, by its dest, where the table's range is not the one
SPECIAL = {
    'lam': st.floats(60.0, 3000.0),
    'torque_limit': st.floats(1.0, 100.0),
    'delay': st.floats(0.005, 0.2),
    'jitter': st.floats(0.001, 0.05),
    'loss': st.floats(0.1, 1.0),
    'tyre_curvature': st.floats(-2.0, 0.9),
    'f': st.floats(0.2, 1.2),
    'duration': st.floats(2.0, 8.0),
    'delta0': st.floats(0.02, 0.3),
    'y0': st.floats(0.01, 0.3),
    'y_dot0': st.floats(0.05, 1.0),
    'Y0': st.floats(50.0, 1500.0),
    'delta_dot0': st.floats(0.2, 5.0),
    'dt': st.floats(2e-4, 5e-3),
    'min': st.floats(2000.0, 30000.0),   # the search's own: 1000 N/m
    'max': st.floats(100000.0, 500000.0),
    'factor': st.floats(1.5, 10.0),
    'zeta': st.floats(0.05, 0.5),
    'for_delay': st.floats(0.005, 0.06),
    'max_kick': st.floats(0.05, 0.4),
    't_from': st.floats(0.1, 0.5),
    't_to': st.floats(0.6, 1.0),
    'speed': st.floats(0.2, 3.0),
    'fps': st.integers(5, 60),
    'scale': st.floats(1.5, 10.0),
    'speeds': st.sampled_from(['5:25:5', '10:30:10', '2:8:2']),
    'y_range': st.sampled_from(['10:200', '20:500']),
    'search_box': st.sampled_from(['delta=0.5', 'samples=8', 'y=0.1,delta=0.3']),
    'x': st.sampled_from(['delta0=0.01:0.3:0.1', 'lambda=200:400:100']),
    'y': st.sampled_from(['delta_dot0=0:4:2', 'v=10:20:5']),
}
for _name in analyze.AXES:
    SPECIAL[f'{_name}_range'] = st.sampled_from({
        'k': ['20000:90000:35000'], 'v': ['4:12:4'], 'sigma': ['0.1:0.5:0.2'],
        'lambda': ['50:650:300'], 'loop_delay': ['0:0.1:0.05']}[_name])


def _subparsers() -> dict:
    ap = analyze._parser()
    sub = next(a for a in ap._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


SUBPARSERS = _subparsers()


def options_of(cmd: str) -> list:
    """
    Return the listed optional actions of a subcommand.

    Not -h, not the hidden aliases, not a flag the base run gives already.
    """
    return [a for a in SUBPARSERS[cmd]._actions
            if a.option_strings and a.help != argparse.SUPPRESS and
            not isinstance(a, argparse._HelpAction) and
            not (a.nargs == 0 and a.option_strings[0] in BASE[cmd])]


def _row_values(action) -> st.SearchStrategy:
    """Draw a value in the table's range of the option's parameter, not its default."""
    name = next((n for n, r in table.BY_NAME.items() if n.replace('_', '-') ==
                 action.option_strings[0][2:]), None)
    row = table.BY_NAME[name]
    lo, hi = row.min, row.max
    d = float(row.default)
    if d > 0:
        lo, hi = max(lo, d / 2), min(hi, d * 2)
    return st.floats(lo, hi)


def value_for(cmd: str, action) -> st.SearchStrategy:
    """Return the argv items that give ``action`` a value other than the base run's."""
    flag = action.option_strings[0]
    if action.nargs == 0:
        return st.just([flag])
    base = BASE[cmd]
    given = base[base.index(flag) + 1] if flag in base else None
    if action.choices:
        return st.sampled_from([c for c in action.choices if c not in (action.default, given)]
                               ).map(lambda c: [flag, c])
    values = SPECIAL.get(action.dest)
    if values is None:
        values = _row_values(action)
    was = action.default
    if given is not None and action.type in (float, int):
        was = action.type(given)
    return values.filter(functools.partial(_apart, was)).map(
        lambda v: [flag, f'{v:.6g}' if isinstance(v, float) else str(v)])


def _apart(default, v) -> bool:
    """Say if a drawn number is clearly not the default (1e-122 is 0 to any answer)."""
    if not isinstance(v, (int, float)) or not isinstance(default, (int, float)):
        return v != default
    if not math.isfinite(default):   # --to's inf (the run's end): every finite value is apart
        return math.isfinite(v)
    return abs(v - default) > (1e-3 if default == 0 else 0.02 * abs(default))


def _strip(obj, drop: set):
    """Return the answer less the keys in ``drop`` (at any depth)."""
    if isinstance(obj, dict):
        return {k: _strip(v, drop) for k, v in obj.items() if k not in drop}
    if isinstance(obj, list):
        return [_strip(v, drop) for v in obj]
    return obj


def _varying(a, b, path=()) -> set:
    """Return the keys whose values differ between two runs of one command (timings)."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = set()
        for k in a:
            if k in b and a[k] != b[k]:
                deeper = _varying(a[k], b[k], path + (k,))
                out |= deeper if deeper else {k}
        return out
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return set().union(*(_varying(x, y, path) for x, y in zip(a, b))) if a else set()
    return set()


def answer(cmd: str, extra: list) -> tuple:
    """(exit code, the JSON parsed strictly or None, stderr) of the subcommand at its base."""
    rc, out, err = run('analyze', cmd, *BASE[cmd], *extra, '--json')
    assert 'Traceback' not in err, err
    data = strict_loads(out) if rc == 0 and out.strip() else None
    return rc, data, err.strip()


@functools.lru_cache(maxsize=None)
def base_answer(cmd: str) -> tuple:
    """Return the base run's answer and the keys that vary run to run (it is run twice)."""
    first, second = answer(cmd, []), answer(cmd, [])
    assert first[0] == 0, f'the base run of {cmd} fails: {first[2]}'
    return first, _varying(first[1], second[1])


def check_option(cmd: str, action, argv: list) -> None:
    """Check that the option changes the answer, or is refused in one line."""
    (rc0, data0, err0), varying = base_answer(cmd)
    rc, data, err = answer(cmd, argv)
    if rc == 2:
        assert usage_refusal(rc, err), f'{cmd} {argv}: exit 2 but not one line: {err!r}'
        return
    assert rc in (0, 1), f'{cmd} {argv}: exit {rc}: {err}'
    drop = varying | {action.dest, action.option_strings[0][2:].replace('-', '_')}
    drop |= {'lambda'} if action.dest == 'lam' else set()
    drop |= {'loop_delay'} if action.dest == 'delay' else set()
    same = (rc, _strip(data, drop), err) == (rc0, _strip(data0, drop), err0)
    assert not same, f'shimmy analyze {cmd} {" ".join(BASE[cmd])} {" ".join(argv)}: ' \
        'the option is taken and the answer is the same as without it'


CHEAP_PAIRS = [(cmd, a.option_strings[0]) for cmd in BASE if cmd not in DEAR
               for a in options_of(cmd) if a.option_strings[0] not in ALLOWED and
               (cmd, a.option_strings[0]) not in ALLOWED_AT]


def _action(cmd: str, flag: str):
    return next(a for a in options_of(cmd) if a.option_strings[0] == flag)


@pytest.mark.parametrize('cmd, flag', CHEAP_PAIRS, ids=[f'{c} {f}' for c, f in CHEAP_PAIRS])
@settings(max_examples=1 if settings().max_examples <= 10 else 10)
@given(data=st.data())
def test_every_option_changes_the_answer_or_is_refused(cmd, flag, data):
    """Each option of the fast subcommands, at a drawn non-default value."""
    action = _action(cmd, flag)
    check_option(cmd, action, data.draw(value_for(cmd, action), label=flag))


@pytest.mark.parametrize('cmd', DEAR)
@settings(max_examples=max(2, settings().max_examples // 4))
@given(data=st.data())
def test_every_option_of_the_nonlinear_commands(cmd, data):
    """The nonlinear subcommands' options, a few drawn per run (each run costs seconds)."""
    flags = [a.option_strings[0] for a in options_of(cmd) if a.option_strings[0] not in
             ALLOWED and (cmd, a.option_strings[0]) not in ALLOWED_AT]
    flag = data.draw(st.sampled_from(flags), label='option')
    action = _action(cmd, flag)
    check_option(cmd, action, data.draw(value_for(cmd, action), label=flag))


NUMERIC_PAIRS = [(cmd, a.option_strings[0]) for cmd in BASE for a in options_of(cmd)
                 if a.type in (float, int, analyze.number) and cmd not in DEAR]


@pytest.mark.parametrize('cmd, flag', NUMERIC_PAIRS, ids=[f'{c} {f}' for c, f in NUMERIC_PAIRS])
@pytest.mark.parametrize('bad', ['nan', 'inf', '-inf'])
def test_non_finite_numbers_are_refused(cmd, flag, bad):
    """A number that is not finite is refused in one line, exit 2, wherever one is taken."""
    if _action(cmd, flag).default == float(bad):
        return   # the option's own default (--to inf: to the run's end) gives nothing new
    rc, out, err = run('analyze', cmd, *BASE[cmd], flag, bad)
    assert usage_refusal(rc, err), f'{cmd} {flag} {bad}: exit {rc}, {err!r}, {out[:200]!r}'


@settings(max_examples=max(3, settings().max_examples))
@given(cmd=st.sampled_from(sorted(set(BASE) - set(DEAR))), lam=st.floats(0.0, 3000.0),
       tau=st.one_of(st.just(0.0), st.floats(0.001, 0.3)),
       tyre=st.sampled_from(['relaxed', 'magic_formula', 'nonholonomic', 'stretched_string']))
@example(cmd='eig', lam=0.0, tau=0.05, tyre='relaxed')   # -Infinity in the sampled roots
def test_every_json_parses_strictly(cmd, lam, tau, tyre):
    """Every --json of the linear subcommands at drawn gains, delays and tyres: strict."""
    rc, out, err = run('analyze', cmd, *BASE[cmd], '--lambda', f'{lam:.6g}', '--loop-delay',
                       f'{tau:.6g}', '--tyre-model', tyre, '--json')
    assert 'Traceback' not in err, err
    if rc == 2:
        assert usage_refusal(rc, err), err
        return
    assert rc == 0 or not out.strip(), f'exit {rc} with output: {err}'
    if out.strip():
        strict_loads(out)


@pytest.mark.parametrize('cmd', DEAR)
@pytest.mark.parametrize('tyre', ['nonholonomic', 'stretched_string'])
def test_every_tyre_is_answered_or_refused_by_the_nonlinear_commands(cmd, tyre):
    """
    No traceback with a tyre other than the base's: an answer, or a refusal in one line.

    Found by the options property: ``orbits lambda 200:300:50 --tyre-model nonholonomic``
    (and basin, folds, regions) raised IndexError in model/batch.py initial_states (the
    no-slip tyre's state has no Y).
    """
    rc, out, err = run('analyze', cmd, *BASE[cmd], '--tyre-model', tyre, '--json')
    assert 'Traceback' not in err, err
    if rc == 2:
        assert usage_refusal(rc, err), err
        return
    assert rc == 0, err
    strict_loads(out)
