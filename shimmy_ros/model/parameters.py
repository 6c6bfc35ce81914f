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
The model's parameters (seed Table 1 and section 10): one field each, with its unit and range.

Pure Python; no ROS. Each field of :class:`ShimmyParams` is the one row of its parameter:
name, default, unit, description, allowed range, and the tyre models that use it. Everything
else reads them from here: the plant's parameter table (:mod:`shimmy_ros.table`, and from it
the ROS descriptors, ``config/shimmy.yaml``, the reference tables and the launch files), the
command-line options of ``shimmy analyze`` and ``shimmy identify``, the search ranges of the
stability study and the units of every printout. Adding a model parameter is one field here
and its use in the equations.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from typing import Any, Optional, Sequence

TYRE_MODELS = ('relaxed', 'nonholonomic', 'magic_formula', 'stretched_string', 'brush')
#: the plant's physics rate by default [Hz] (the table's ``rate_hz``), and so the step [s]
#: every simulation takes unless told otherwise
RATE_HZ = 1000.0
STEP = 1.0 / RATE_HZ
#: the tyre models whose side force is a state that lags the slip (eq. 26)
RELAXED_TYRES = ('relaxed', 'magic_formula')
#: the tyre models whose contact patch remembers the road (a delay in the equations)
STRING_TYRES = ('stretched_string', 'brush')
#: the tyre models with a lateral stiffness: a relaxation length sigma and cornering stiffness C
ELASTIC_TYRES = RELAXED_TYRES + ('stretched_string',)


@dataclass(frozen=True)
class ParameterInfo:
    """What is known of one model parameter besides its default."""

    unit: str
    description: str
    min: Optional[float] = None  # noqa: A003 - inclusive bounds, as a ROS descriptor has them
    max: Optional[float] = None  # noqa: A003
    positive: bool = False                 #: strictly > 0 (in addition to min/max)
    choices: Sequence[str] = ()            #: allowed strings
    #: the tyre models whose equations use it (None: every model)
    tyre_models: Optional[Sequence[str]] = None
    #: default range of a search for a stability crossing in it (None: [min, max])
    search: Optional[tuple] = None
    #: its name in the parameter table and on the command line, where the field's differs
    #: (the damper's gain ``lam`` is ``lambda``, a Python keyword)
    name: Optional[str] = None
    #: the straight run's linearisation depends on it (the friction limit's shape does not:
    #: its slope at zero slip is C whatever D, Cm and E are)
    linear: bool = True
    #: the node whose parameter it is, where not the one its group's rows go to (the loop's
    #: delay is the plant's, though the damper's law carries it)
    node: Optional[str] = None


def parameter(default: Any, unit: str, description: str, min: Optional[float] = None,  # noqa: A002
              max: Optional[float] = None, **info: Any) -> Any:  # noqa: A002
    """Declare one model parameter: a dataclass field whose metadata is its ParameterInfo."""
    return field(default=default, metadata={'info': ParameterInfo(unit, description, min, max,
                                                                  **info)})


@dataclass(frozen=True)
class ShimmyParams:
    """
    Physical parameters of the model, SI units.

    Numeric fields may be floats or numpy arrays of one shape (a batch of parameter sets).
    """

    k: float = parameter(60000.0, 'N/m', 'Lateral king-pin spring stiffness', 1.0, 1e7,
                         positive=True, search=(1e3, 1e6))
    v: float = parameter(10.0, 'm/s', 'Forward speed, held constant by F_x (eq. 28)', 0.1, 100.0,
                         positive=True)
    sigma: float = parameter(0.2, 'm', 'Tyre relaxation length (eq. 26; the string tyre: of '
                             'the string outside the contact patch)', 1e-3, 10.0,
                             positive=True, tyre_models=ELASTIC_TYRES)
    m: float = parameter(200.0, 'kg', 'Fork mass', 1.0, 1e4, positive=True)
    Izz: float = parameter(150.0, 'kg m^2', 'Fork yaw inertia about its centre of mass', 0.1, 1e4,
                           positive=True)
    e: float = parameter(1.0, 'm', 'King pin to tyre contact point', 0.01, 10.0, positive=True)
    f: float = parameter(0.6, 'm', 'King pin to fork centre of mass', 0.0, 10.0)
    C: float = parameter(40000.0, 'N/rad', 'Tyre cornering stiffness', 1.0, 1e8, positive=True,
                         tyre_models=ELASTIC_TYRES + ('brush',), search=(10.0, 1e8))
    tyre_model: str = parameter('relaxed', '', 'Tyre model: relaxed (eq. 26), nonholonomic '
                                '(no side slip, section 3), magic_formula (eq. 26 towards '
                                "Pacejka's Magic Formula: the side force saturates) or "
                                'stretched_string (a contact patch that remembers the road) or '
                                'brush (a patch of bristles that stick and slide at the '
                                'friction limit of a parabolic pressure)',
                                choices=TYRE_MODELS)
    tyre_peak_force: float = parameter(
        2000.0, 'N', 'Magic Formula: peak side force D, the friction limit (friction '
        'coefficient 1 at the 2 kN load); brush: the friction limit mu F_z', 1.0, 1e7,
        positive=True, tyre_models=('magic_formula', 'brush'), search=(10.0, 1e6),
        linear=False)
    tyre_shape_factor: float = parameter(
        1.3, '', 'Magic Formula: shape factor Cm (1 < Cm < 2: the force falls past its peak)',
        0.05, 2.0, positive=True, tyre_models=('magic_formula',), linear=False)
    tyre_curvature: float = parameter(
        0.0, '', 'Magic Formula: curvature factor E (E < 1; below 0 the force peaks sooner)',
        -10.0, 0.999, tyre_models=('magic_formula',), linear=False)
    tyre_contact_half_length: float = parameter(
        0.1, 'm', 'Stretched string: half length a of the contact patch (its memory of the '
        'road lasts 2 a / v); brush: of its patch', 0.0, 1.0, positive=True,
        tyre_models=STRING_TYRES,
        search=(1e-3, 1.0))

    def with_(self, **changes: Any) -> 'ShimmyParams':
        """Return a copy with some fields changed."""
        return replace(self, **changes)

    def as_dict(self) -> dict:
        return {name: getattr(self, name) for name in NAMES}


#: every model parameter, in the table's order
NAMES = tuple(f_.name for f_ in fields(ShimmyParams))
#: the numeric ones (all but the tyre model's name): what can be swept, varied or identified
NUMERIC = tuple(f_.name for f_ in fields(ShimmyParams) if isinstance(f_.default, float))
DEFAULTS = ShimmyParams()
INFO = {f_.name: f_.metadata['info'] for f_ in fields(ShimmyParams)}


def unit(name: str) -> str:
    """Return the unit of model parameter ``name`` ('' when it has none)."""
    return INFO[name].unit


def search_range(name: str) -> tuple:
    """Return the default range [lo, hi] a search for a stability crossing in ``name`` covers."""
    info = INFO[name]
    return info.search if info.search is not None else (info.min, info.max)


def unused_by(tyre_model: str) -> tuple:
    """Return the numeric parameters that the equations of ``tyre_model`` do not contain."""
    return tuple(n for n in NUMERIC if INFO[n].tyre_models is not None and
                 tyre_model not in INFO[n].tyre_models)


def idle_under(name: str, tyre_model: str) -> Optional[str]:
    """
    Say why ``name`` does nothing with ``tyre_model`` (None when its equations use it).

    The sentence names the tyre models that have it: what a sweep, a study or a fit of it
    should be given instead.
    """
    if name not in unused_by(tyre_model):
        return None
    having = ', '.join(INFO[name].tyre_models or ())
    return (f'the {tyre_model} tyre has no {name}: it does nothing with tyre_model '
            f'{tyre_model} (tyre_model {having} has it)')
