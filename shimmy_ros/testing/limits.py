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
What the fixture takes: its marker's arguments, its timeout, ``run()``'s seconds (no ROS).

Each is checked where it is given and refused with a ValueError that names where it came
from and why: the plugin fails the test with it, ``run()`` raises it.
"""
from __future__ import annotations

import math
import numbers
from typing import Any, Optional

#: the longest timeout of one run() [s]: 11.6 days of wall time
MAX_TIMEOUT_S = 1e6
#: the longest stretch of one run() [s of simulated time]: 31.7 years, 3.2e13 steps of 1 ms
#: (no run that long ends within any timeout: 1e308 s has no step count at all)
MAX_RUN_S = 1e9


def _real(value: Any) -> bool:
    """Say if ``value`` is a real number (numpy's too), not a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def timeout_seconds(value: Any, where: str) -> float:
    """
    Return the timeout ``value`` [s] as a float, or refuse it naming ``where`` it was given.

    A number of wall seconds, finite, > 0 and at most MAX_TIMEOUT_S (0 is not 'none').
    """
    if not _real(value):
        raise ValueError(f'{where}: the timeout is the longest wall time of one run() in '
                         f'seconds, a number, got {value!r}')
    seconds = float(value)
    if not 0 < seconds <= MAX_TIMEOUT_S:   # NaN too
        raise ValueError(f'{where}: the timeout must be > 0 and at most {MAX_TIMEOUT_S:g} s '
                         f'of wall time, got {value!r}')
    return seconds


def ini_timeout(text: str) -> float:
    """Return the ini option shimmy_rig_timeout [s], or refuse it naming the option."""
    where = 'the ini option shimmy_rig_timeout'
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise ValueError(f'{where}: the timeout is the longest wall time of one run() in '
                         f'seconds, a number, got {text!r}') from None
    return timeout_seconds(value, where)


def marker_options(args: tuple, kwargs: dict, default_timeout: float) -> tuple:
    """
    Return (plant parameters, timeout [s]) of ``@pytest.mark.shimmy_rig(...)``'s arguments.

    Keyword arguments only (a positional one names no parameter); ``timeout`` None or left
    out: ``default_timeout``. The plant's parameters are checked by the plant itself.
    """
    where = '@pytest.mark.shimmy_rig'
    if args:
        raise ValueError(f'{where} takes keyword arguments only (the parameters of the plant '
                         f'by name, e.g. k=30000.0, and timeout=...): got the positional '
                         f'{", ".join(map(repr, args))}')
    plant = dict(kwargs)
    timeout: Optional[Any] = plant.pop('timeout', None)
    return plant, default_timeout if timeout is None else timeout_seconds(
        timeout, f'{where}(timeout=...)')


def run_seconds(seconds: Any, dt: float) -> float:
    """
    Return run()'s ``seconds`` of simulated time, as whole steps [s], or refuse them.

    ``dt``: the plant's step [s]. A stretch runs whole steps, the nearest number of them
    (a half rounds up), counted from its own length: run(0.0005) ran no step, and
    run(0.0025) two or three by where the stretch began, when the end time was rounded.
    One shorter than half a step is refused (it would run none).
    """
    if not _real(seconds) or not 0 < float(seconds) < math.inf:
        raise ValueError(f'run(seconds): a number of simulated seconds > 0, got {seconds!r}')
    if float(seconds) < 0.5 * dt:
        raise ValueError(f'run(seconds): at least one step of the plant, {dt:g} s, got '
                         f'{seconds!r} (a stretch runs whole steps)')
    if float(seconds) > MAX_RUN_S:
        raise ValueError(f'run(seconds): at most {MAX_RUN_S:g} simulated seconds (31.7 years) '
                         f'in one stretch, got {seconds!r}; a stretch ends at the timeout '
                         'long before')
    return math.floor(float(seconds) / dt + 0.5) * dt
