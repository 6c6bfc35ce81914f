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
The one table of node parameters, and everything derived from it (no ROS import).

Each :class:`Param` row gives the name, the node that owns it, type, default, unit, allowed
range and description; the plant's model rows are the fields of
:class:`shimmy_ros.model.parameters.ShimmyParams`, as declared there. From this table come:
the ROS parameter descriptors (:mod:`shimmy_ros.nodes.descriptors`), validation with a reason
(:func:`validate`), the launch files' arguments (:func:`launch_arguments`), and the generated
files: ``config/shimmy.yaml``, ``launch/rig.launch.xml``, ``urdf/shimmy_rig.urdf`` and the
parameter and topic tables of the user guide's reference (``docs/reference.md``), which
:mod:`shimmy_ros.cli.generate` writes (``python -m shimmy_ros.cli.generate write`` rewrites all
five in a checkout, and a test checks they are current).
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Optional, Sequence

import numpy as np
from shimmy_ros import names
from shimmy_ros.model import control, parameters
from shimmy_ros.model.parameters import ShimmyParams


@dataclass(frozen=True)
class Param:
    name: str
    node: str                       #: one of names.NODES
    default: Any
    unit: str
    description: str
    min: Optional[float] = None  # noqa: A003 - inclusive bounds (numbers), as a descriptor has
    max: Optional[float] = None  # noqa: A003
    choices: Sequence[str] = ()     #: allowed strings
    read_only: bool = False         #: set at start-up only
    positive: bool = False          #: strictly > 0 (in addition to min/max)

    @property
    def type(self) -> type:  # noqa: A003 - the value type, as in a descriptor
        return type(self.default)

    def full_description(self) -> str:
        unit = f' [{self.unit}]' if self.unit else ''
        return f'{self.description}{unit}'

    def constraint_text(self) -> str:
        if self.choices:
            return 'one of: ' + ', '.join(self.choices)
        parts = []
        if self.positive:
            parts.append('> 0')
        if self.min is not None and self.max is not None:
            parts.append(f'in [{_fmt(self.min)}, {_fmt(self.max)}]')
        if self.read_only:
            parts.append('read-only (set at start-up)')
        return ', '.join(parts)


def _loop_priority(node: str) -> 'Param':
    """Make the realtime_priority row of a node of the control loop (plant, controller)."""
    return Param('realtime_priority', node, 50, '',
                 'SCHED_FIFO priority of the process running this node (1-98; 0 = the normal '
                 f'scheduler). Set at start by `shimmy {node}`, `ros2 run` and the rig; needs '
                 'root, CAP_SYS_NICE or an rtprio limit, else a warning and normal scheduling; '
                 'a process started at idle or batch priority (chrt) keeps it',
                 0, 98, read_only=True)


def _fmt(x) -> str:
    return f'{x:g}' if isinstance(x, float) else str(x)


def _declared_rows(node: str, info: dict, defaults: dict) -> tuple:
    """Make a node's rows of parameters declared with their ParameterInfo (model/)."""
    return tuple(Param(name, i.node or node, defaults[name], i.unit, i.description, i.min,
                       i.max, choices=tuple(i.choices), positive=i.positive)
                 for name, i in info.items())


TABLE: tuple[Param, ...] = (
    # plant: the model (seed Table 1 and section 10), from model.parameters
    *_declared_rows('plant', parameters.INFO, parameters.DEFAULTS.as_dict()),
    # plant: initial state and timing
    # plant: the start state, any full state (model.start)
    Param('y0', 'plant', 0.0, 'm', 'Initial king-pin displacement (start and ~/reset)', -2.0, 2.0),
    Param('y_dot0', 'plant', 0.0, 'm/s', 'Initial king-pin velocity (start and ~/reset; the '
          'no-slip tyre: from its constraint)', -50.0, 50.0),
    Param('delta0', 'plant', 0.01, 'rad', 'Initial fork angle (start and ~/reset)', -1.5, 1.5),
    Param('delta_dot0', 'plant', 0.0, 'rad/s', 'Initial fork rate (start and ~/reset)', -50.0,
          50.0),
    Param('Y0', 'plant', 0.0, 'N', 'Initial tyre side force (start and ~/reset; the no-slip '
          'tyre: from its constraint; the string tyre: its patch starts undeformed)', -1e6, 1e6),
    Param('rate_hz', 'plant', parameters.RATE_HZ, 'Hz', 'Physics step rate (fixed step 1/rate_hz)',
          10.0, 10000.0, read_only=True, positive=True),
    Param('publish_rate_hz', 'plant', 1000.0, 'Hz',
          'State publish rate; the controller closes the loop at this rate. It must divide '
          'rate_hz (a state every n steps: rate_hz / n)', 1.0, 10000.0,
          read_only=True, positive=True),
    Param('torque_timeout', 'plant', 0.5, 's',
          'steer_torque older than this (simulated time) is dropped to 0 (0 = hold forever)',
          0.0, 60.0),
    Param('loop_seed', 'plant', 0, '', "Seed of the loop delay's jitter and of the lost answers "
          '(loop_delay_jitter, answer_loss): the same seed, the same faults', 0, 2**31 - 1),
    Param('max_catchup_steps', 'plant', 50, '',
          'Most physics steps one late callback may run to catch up', 1, 10000),
    Param('real_time_factor', 'plant', 1.0, '',
          'Simulated seconds per wall second: 1 = real time; off 1 the plant publishes /clock '
          'and each step waits for the answer to the last state (lockstep); 0 = as fast as '
          'the loop goes', 0.0, 1000.0, read_only=True),
    Param('answer_timeout', 'plant', 0.1, 's',
          'Lockstep: longest wall-clock wait for the answer to a state before the step runs '
          'with the torque held (a miss; a stop of the whole process does not count); in '
          "real time the wait ends half a step past the step's slot", 1e-4, 10.0),
    Param('wait_for_matches', 'plant', 0, '',
          'Hold the first step until fork_rate has this many subscribers (the controller, '
          'and a recorder: 2), up to 20 s; 0 = start at once. The rig waits by itself; '
          'rig.launch.py sets it so a recording has every state', 0, 100, read_only=True),
    _loop_priority('plant'),
    # controller: the damper (model.control)
    *_declared_rows('controller', control.INFO, control.DEFAULT.as_dict()),
    Param('enabled', 'controller', True, '', 'Publish the damping torque (false: publish 0)'),
    _loop_priority('controller'),
    # rig (the composed process)
    Param('duration', 'rig', 10.0, 's', 'Length of the run in simulated time; 0 = until Ctrl-C',
          0.0, 86400.0),
    Param('record', 'rig', True, '', 'Record the run to MCAP (a recorder process beside the rig)',
          read_only=True),
    Param('output', 'rig', '', '',
          "MCAP file of the run; '' = runs/shimmy_<date>_<time>.mcap; never overwritten",
          read_only=True),
    Param('foxglove', 'rig', False, '',
          'Serve the rig on a Foxglove WebSocket (a `shimmy foxglove` process beside the rig, '
          'with its default host and port)', read_only=True),
    # recorder
    Param('output', 'recorder', '', '',
          "MCAP file to write; '' = runs/shimmy_<date>_<time>.mcap; never overwritten",
          read_only=True),
    Param('topics', 'recorder', [t.name for t in names.RECORDED_TOPICS], '',
          'Topics to record (relative names resolve in the recorder namespace)',
          read_only=True),
    Param('realtime_priority', 'recorder', 10, '',
          'SCHED_FIFO priority of the recorder process (0 = the normal scheduler): below '
          "the loop's (plant and controller, 50), above every normal process, so a busy "
          'machine does not starve its DDS receive thread; needs root, CAP_SYS_NICE or an '
          'rtprio limit, else a warning; a process started at idle or batch priority (chrt) '
          'keeps it', 0, 98, read_only=True),
    Param('flush_period', 'recorder', 0.5, 's',
          'Close the chunk and flush to disk at least this often (data at risk on a crash)',
          0.05, 60.0),
    # foxglove (the WebSocket bridge)
    Param('host', 'foxglove', '127.0.0.1', '',
          'Address the Foxglove WebSocket server listens on; anything but loopback serves '
          'other machines (a warning says so)', read_only=True),
    Param('port', 'foxglove', 8765, '', 'TCP port of the Foxglove WebSocket server (0 = any '
          'free port, said in the log)', 0, 65535, read_only=True),
    Param('topics', 'foxglove', [t.name for t in names.FORWARDED_TOPICS], '',
          'Topics to forward, one channel each (relative names resolve in the bridge '
          'namespace)', read_only=True),
    Param('max_rate_hz', 'foxglove', 0.0, 'Hz',
          'Forward at most this many messages a second per channel (for slow links); '
          '0 = every message', 0.0, 1e6),
    Param('nodes', 'foxglove', list(names.LOOP_NODES), '',
          'Nodes whose parameters the Parameters panel lists and sets', read_only=True),
    Param('services', 'foxglove', [f'{names.PLANT}/{names.RESET}'], '',
          'ROS services offered to the Service Call panel', read_only=True),
    # replay
    Param('file', 'replay', '', '', 'MCAP file to republish', read_only=True),
    Param('rate', 'replay', 1.0, '', 'Speed factor on the recorded log time', 0.01, 100.0,
          positive=True),
    Param('loop', 'replay', False, '', 'Start again at the end'),
    Param('start_offset', 'replay', 0.0, 's', 'Skip this much of the start of the file',
          0.0, 1e6),
    Param('max_gap', 'replay', 10.0, 's',
          'A silence in the recording longer than this is cut to it (said in the log); '
          '0 = every silence as recorded', 0.0, 1e9),
    Param('delay', 'replay', 1.0, 's',
          'Wait this long after creating the publishers (discovery) before the first message',
          0.0, 60.0, read_only=True),
    Param('wait_for_subscribers', 'replay', False, '',
          'Before the first message, wait (as long as it takes) until each replayed topic '
          'has a subscriber, then `delay` more: nothing is published before anyone listens',
          read_only=True),
    Param('topics', 'replay', ['*'], '',
          "Topics to republish, as fnmatch patterns (['*'] = all recorded topics)",
          read_only=True),
)

BY_NODE = {(p.node, p.name): p for p in TABLE}
#: first row of each name (names shared by two nodes, like `topics`, mean the same kind)
BY_NAME: dict = {}
for _p in TABLE:
    BY_NAME.setdefault(_p.name, _p)
NODES = names.NODES


def for_node(node: str) -> list[Param]:
    return [p for p in TABLE if p.node == node]


def defaults(node: str) -> dict:
    return {p.name: p.default for p in for_node(node)}


def coerce(param: Param, value):
    """Accept an integer for a float parameter (``k:=30000``); anything else is left as is."""
    if param.type is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


def validate(name, value, node: Optional[str] = None) -> Optional[str]:
    """None if ``value`` is acceptable for parameter ``name`` (of ``node``), else the reason."""
    param = BY_NODE.get((node, name)) if node else BY_NAME.get(name)
    if param is None:
        return f"unknown parameter '{name}'"
    value = coerce(param, value)
    expected = param.type
    if expected is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return f'{name} must be a number [{param.unit}], got {type(value).__name__} {value!r}'
        if not math.isfinite(value):
            return f'{name} must be finite, got {value}'
    elif expected is list:
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
            return f'{name} must be a list of strings, got {value!r}'
    elif not isinstance(value, expected) or (expected is int and isinstance(value, bool)):
        return f'{name} must be of type {expected.__name__}, got {type(value).__name__} {value!r}'
    if param.choices and value not in param.choices:
        return f"{name} must be one of {', '.join(param.choices)}; got {value!r}"
    if param.positive and value <= 0:
        return f'{name} must be > 0 [{param.unit}], got {value}'
    if param.min is not None and value < param.min:
        return f'{name} = {value} is below the minimum {_fmt(param.min)} {param.unit}'.rstrip()
    if param.max is not None and value > param.max:
        return f'{name} = {value} is above the maximum {_fmt(param.max)} {param.unit}'.rstrip()
    return None


def refusal(name: str, values) -> Optional[str]:
    """None if every one of ``values`` of parameter ``name`` is acceptable, else the reason."""
    node = BY_NAME[name].node
    for v in (np.min(values), np.max(values)):
        reason = validate(name, float(v), node)
        if reason:
            return reason
    return None


def span(text: str) -> tuple:
    """
    (START, STOP, STEP) of a range START:STOP:STEP, as floats; ValueError with the reason.

    Note the order: MATLAB writes START:STEP:STOP; a range that is empty as given but valid
    in MATLAB's order gets a hint.
    """
    try:
        start, stop, step = (float(x) for x in text.split(':'))
    except ValueError:
        raise ValueError(f'expected START:STOP:STEP, got {text!r}') from None
    if not all(map(math.isfinite, (start, stop, step))):
        raise ValueError(f'{text!r}: START, STOP and STEP must be finite numbers')
    if step <= 0 or stop < start:
        hint = ''
        if 0 < stop and start <= step:  # MATLAB order?
            hint = f'; MATLAB order START:STEP:STOP? here it is {start:g}:{step:g}:{stop:g}'
        raise ValueError(f'empty range {text!r} (need START <= STOP and STEP > 0{hint})')
    return start, stop, step


def range_values(text: str, limit: int = 2_000_000) -> np.ndarray:
    """
    START:STOP:STEP, STOP included when it falls on a step (5000:100000:5000 is 20 values).

    Raises ValueError with the reason (:func:`span`).
    """
    start, stop, step = span(text)
    n = int(math.floor((stop - start) / step + 1e-9)) + 1
    if n > limit:
        raise ValueError(f'{n} points is too many (at most {limit:,})')
    return start + step * np.arange(n)


#: how close rate_hz / publish_rate_hz must be to a whole number (relative): 333.333 Hz
#: at 1000 Hz is every 3 steps
PUBLISH_RATIO_TOLERANCE = 1e-5


def publish_every(rate_hz: float, publish_rate_hz: float) -> int:
    """
    Return the steps between two published states: rate_hz / publish_rate_hz, a whole number.

    ValueError where publish_rate_hz does not divide rate_hz [Hz], naming the nearest rates
    that do (a state every n steps publishes at rate_hz / n).
    """
    ratio = rate_hz / publish_rate_hz
    n = max(1, round(ratio))
    if abs(ratio - n) <= PUBLISH_RATIO_TOLERANCE * ratio:
        return n
    if ratio < 1:
        nearest = f'at most rate_hz itself, {rate_hz:g} Hz (a state every step)'
    else:
        lo, hi = math.floor(ratio), math.ceil(ratio)
        nearest = (f'the nearest that do are {rate_hz / hi:g} Hz (every {hi} steps) and '
                   f'{rate_hz / lo:g} Hz (every {lo})')
    raise ValueError(f'publish_rate_hz {publish_rate_hz:g} does not divide rate_hz '
                     f'{rate_hz:g} (a state every n steps: rate_hz / n Hz); {nearest}')


def model_params(values: dict) -> ShimmyParams:
    """Make ShimmyParams from a plant parameter dict (unknown keys ignored)."""
    return ShimmyParams(**{k: values[k] for k in parameters.NAMES if k in values})


# --------------------------------------------------------------------------------------------
# The launch files' arguments
# --------------------------------------------------------------------------------------------
def launch_arguments() -> list:
    """
    Return the rows that are launch arguments of rig.launch.*.

    Every plant and controller parameter (a name both have, like realtime_priority, once: it sets
    both) and the recorder's output.
    """
    out, seen = [], set()
    for p in TABLE:
        if (p.node in ('plant', 'controller') or (p.node, p.name) == ('recorder', 'output')) \
                and p.name not in seen and p.name != 'wait_for_matches':   # the file sets it
            seen.add(p.name)
            out.append(p)
    return out


def launch_nodes(p: Param) -> list:
    """
    Return the nodes a launch argument sets.

    The recorder's only through `output`: it keeps its own realtime_priority, below the loop's.
    """
    if p.name == 'output':
        return ['recorder']
    return [n for n in ('plant', 'controller') if (n, p.name) in BY_NODE]


def launch_description_text(p: Param) -> str:
    nodes = launch_nodes(p)
    constraint = p.constraint_text()
    return (f'{"/".join(nodes)}: {p.full_description()}'
            f'{"; " + constraint if constraint else ""}')
