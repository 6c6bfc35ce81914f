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
Message definitions as rosbag2 embeds them in MCAP schemas (no rclpy import).

rosbag2's MCAP plugin (Jazzy, ``message_definition_cache.cpp``) stores for each type the
text of its ``.msg`` file, then each dependency once, depth first in sorted order, after a
line of 80 ``=`` and ``MSG: pkg/Type``. The ``.msg`` files are found under
``<prefix>/share/<pkg>/msg/`` for each prefix of ``AMENT_PREFIX_PATH`` (a ROS install) and
``sys.prefix`` (the ROS wheels from PyPI install them there).
"""
from __future__ import annotations

from functools import lru_cache
import json
import os
from pathlib import Path
import re
import sys

_TYPE_RE = re.compile(r'^([a-zA-Z][a-zA-Z0-9_]*)/((?:msg|srv)/)?([a-zA-Z][a-zA-Z0-9_]*)$')
_FIELD_RE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_PRIMITIVES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16',
               'uint16', 'int32', 'uint32', 'int64', 'uint64', 'string'}
DELIMITER = '=' * 80 + '\n'


class DefinitionNotFound(LookupError):
    pass


def _prefixes() -> list[Path]:
    out = [Path(p) for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    out.append(Path(sys.prefix))
    return out


def interface_file(type_name: str, ext: str) -> Path:
    """Path of the .msg/.json file of ``pkg/msg/Type`` (or ``pkg/Type``)."""
    m = _TYPE_RE.match(type_name)
    if not m:
        raise DefinitionNotFound(f'type name not understood: {type_name!r}')
    pkg, ns, name = m.group(1), (m.group(2) or 'msg/').rstrip('/'), m.group(3)
    for prefix in _prefixes():
        path = prefix / 'share' / pkg / ns / f'{name}{ext}'
        if path.is_file():
            return path
    raise DefinitionNotFound(f'no {ext} file for {type_name} under share/{pkg}/{ns}')


@lru_cache(maxsize=None)
def _msg_text(type_name: str) -> str:
    return interface_file(type_name, '.msg').read_text()


def _dependencies(text: str, package: str) -> list[str]:
    deps = set()
    for m in _FIELD_RE.finditer(text):
        t = m.group(1)
        if t in _PRIMITIVES:
            continue
        deps.add(t if '/' in t else f'{package}/{t}')
    return sorted(deps)


def _with_dependencies(text: str, package: str, what: str) -> str:
    """``text`` followed by the definition of each type it uses, once, as rosbag2 does."""
    seen = set()

    def append(text: str, package: str, depth: int) -> str:
        if depth <= 0:
            raise RecursionError(f'definition of {what} nests too deep')
        result = text
        for dep in _dependencies(text, package):
            if dep not in seen:
                seen.add(dep)
                result += '\n' + DELIMITER + f'MSG: {dep}\n' + \
                    append(_msg_text(dep), dep.split('/')[0], depth - 1)
        return result

    return append(text, package, 50)


@lru_cache(maxsize=None)
def full_text(type_name: str) -> str:
    """Return the ``ros2msg`` schema text of ``type_name`` (``pkg/msg/Type``), as rosbag2 does."""
    return _with_dependencies(_msg_text(type_name), type_name.split('/')[0], type_name)


@lru_cache(maxsize=None)
def service_texts(type_name: str) -> tuple:
    """Return the ``ros2msg`` texts (request, response) of service ``pkg/srv/Type``."""
    text = interface_file(type_name, '.srv').read_text()
    parts = re.split(r'^---[ \t]*$', text, maxsplit=1, flags=re.M)
    request, response = parts if len(parts) == 2 else (text, '')
    package = type_name.split('/')[0]
    return (_with_dependencies(request.strip('\n') + '\n', package, type_name),
            _with_dependencies(response.strip('\n') + '\n', package, type_name))


@lru_cache(maxsize=None)
def type_hash(type_name: str) -> str:
    """RIHS01 type hash of ``type_name`` from its installed ``.json`` file ('' if none)."""
    try:
        data = json.loads(interface_file(type_name, '.json').read_text())
    except (DefinitionNotFound, ValueError, OSError):
        return ''
    for entry in data.get('type_hashes', []):
        if entry.get('type_name') == type_name:
            return entry.get('hash_string', '')
    return ''


@lru_cache(maxsize=None)
def starts_with_header(type_name: str) -> bool:
    """Say if messages of ``type_name`` begin with a std_msgs/Header (their bytes hold a stamp)."""
    try:
        text = _msg_text(type_name)
    except (DefinitionNotFound, OSError):
        return False
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if not line or '=' in line:   # blank, comment, or a constant
            continue
        return line.split()[0] in ('std_msgs/Header', 'Header')
    return False
