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
Every option an analysis takes changes its answer, or is refused here in one line.

The options every ``shimmy analyze`` command shares (the model's parameters, the damper's,
the tyre model) are not all seen by every command: a linear analysis sees the damper's gain
and not its torque limit, nor the Magic Formula's large slips; no linearisation has lost
answers or a delay's jitter; ``tune`` finds the gain it is given. :func:`refuse_ignored`
refuses a value given (other than the default) to a command that would not see it, and says
which command does.
"""
from __future__ import annotations

from shimmy_ros.cli.options import UsageError
from shimmy_ros.model import control, parameters
from shimmy_ros.model.parameters import ShimmyParams

#: the commands whose answer is the straight run's linearisation (and its delay)
LINEAR = ('eig', 'sweep', 'critical', 'margin', 'chart', 'tune', 'compare-tyres')
#: the commands that run the loop as the plant does, with its faults (jitter, lost answers)
FAULTS = ('response', 'basin')
#: the tyres compare-tyres runs (with --tyre-model brush: the brush, the string, the relaxed
#: with sigma = a, whose sigma is the patch's a)
COMPARED = ('stretched_string', 'relaxed')
COMPARED_BRUSH = ('brush', 'stretched_string')
#: what each command does not see of the damper's options, and what to use instead
NOT_TAKEN = {
    'margin': {'loop_delay': 'margin gives the delay margin itself (the gains stable at a '
                             'delay: critical lambda --loop-delay TAU)'},
    'tune': {'lambda': 'tune finds the gain', 'loop_delay': 'tune --for-delay TAU takes the '
             'delay; --factor and --zeta are of the loop without delay',
             'torque_limit': 'tune finds the gain of a damper that gives torque'},
    'compare-tyres': {'loop_delay': "the string tyre's roots with a loop delay are not found "
                                    'here (margin takes it)',
                      'v': 'the speeds are --speeds'},
}


def flag(name: str) -> str:
    return '--' + name.replace('_', '-')


def varied(cmd: str, a) -> list:
    """Return the parameters ``cmd`` varies over a range (their single option is not seen)."""
    if cmd in ('sweep', 'critical', 'orbits'):
        return [a.param]
    if cmd in ('folds', 'regions'):
        return [a.x, a.y]
    if cmd == 'basin':
        return [str(axis).partition('=')[0] for axis in (a.x, a.y) if axis]
    if cmd == 'chart':
        return [n for n in ('k', 'v', 'sigma', 'lambda', 'loop_delay')
                if getattr(a, f'{n}_range', None)]
    return []


def refuse_ignored(cmd: str, a, p: ShimmyParams, d: control.Damper) -> None:
    """Raise UsageError for an option given that ``cmd`` would not see (see the module)."""
    given = [n for n in parameters.NUMERIC if getattr(p, n) != getattr(parameters.DEFAULTS, n)]
    given += [n for n in control.NAMES if d.value(n) != control.DEFAULT.value(n)]
    for name in varied(cmd, a):
        if name in given:
            raise UsageError(f'{cmd}: {flag(name)} is what it varies here (its values are the '
                             'range)')
    for name in given:
        reason = NOT_TAKEN.get(cmd, {}).get(name)
        if reason:
            raise UsageError(f'{cmd} does not take {flag(name)}: {reason}')
    loop = [n for n in ('loop_delay', 'loop_delay_jitter', 'answer_loss') if n in given]
    if loop and not d.linear_gain > 0 and not {'lambda', 'torque_limit'} & set(varied(cmd, a)):
        raise UsageError(f'{cmd}: {flag(loop[0])} with no gain (lambda {d.lam:g}, torque_limit '
                         f'{d.torque_limit:g}): the loop has no torque to delay or lose '
                         '(--lambda)')
    tyres = (COMPARED_BRUSH if p.tyre_model == 'brush' else COMPARED) \
        if cmd == 'compare-tyres' else (p.tyre_model,)
    for name in given:
        if name in parameters.NUMERIC and all(name in parameters.unused_by(t) for t in tyres):
            raise UsageError(f'{flag(name)}: ' + str(parameters.idle_under(name, tyres[-1])))
    if cmd in LINEAR:
        _linear(cmd, given, p, d)
    if cmd not in FAULTS and (d.jitter or d.loss):
        name = 'loop_delay_jitter' if d.jitter else 'answer_loss'
        raise UsageError(f'{cmd} does not take {flag(name)}: its answer has no lost answers '
                         'or jitter (response and basin run them)')


def _linear(cmd: str, given: list, p: ShimmyParams, d: control.Damper) -> None:
    """Refuse what the straight run's linearisation does not see."""
    for name in given:
        if name in parameters.NUMERIC and not parameters.INFO[name].linear:
            raise UsageError(f"{cmd} does not take {flag(name)}: the straight run's "
                             "linearisation does not see it (the Magic Formula's large slips: "
                             'response, orbits, basin do)')
    if 'torque_limit' in given and d.torque_limit > 0:
        raise UsageError(f'{cmd} does not take {flag("torque_limit")} {d.torque_limit:g}: about '
                         'the straight run the damper never saturates (response, orbits, '
                         'basin see the limit)')
    if cmd == 'compare-tyres' and p.tyre_model not in (parameters.DEFAULTS.tyre_model, 'brush'):
        raise UsageError('compare-tyres takes --tyre-model brush alone (the brush tyre beside the '
                         'string and the relaxed with sigma = a); without it, it compares its '
                         'own three tyres (the string, the relaxed with sigma and with sigma + a)')
    if p.tyre_model == 'magic_formula':
        raise UsageError(f"{cmd} does not take --tyre-model magic_formula: its straight run's "
                         "linearisation is the relaxed tyre's (the same slope C at zero slip; "
                         '--tyre-model relaxed); the Magic Formula acts in response, orbits, '
                         'basin')
