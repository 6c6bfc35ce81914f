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
JSON as strict parsers read it (RFC 8259): no NaN, no Infinity, numpy numbers as numbers.

Every JSON the package writes goes through :func:`dumps` or :func:`finite`: a number that
is not finite becomes ``null`` (the caller puts the reason beside it where a reader needs
one), and ``allow_nan=False`` makes any that slipped through an error here, not in the
reader's parser.
"""
from __future__ import annotations

import json
import math
from typing import Any


def finite(obj: Any) -> Any:
    """Return ``obj`` with every non-finite float as None, numpy scalars and arrays as Python."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, (str, bool, int)) or obj is None:
        return obj
    if isinstance(obj, dict):
        return {k: finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite(v) for v in obj]
    tolist = getattr(obj, 'tolist', None)       # numpy scalars and arrays
    if callable(tolist):
        return finite(tolist())
    if isinstance(obj, complex):
        return {'re': finite(obj.real), 'im': finite(obj.imag)}
    return obj


def dumps(obj: Any, **kwargs: Any) -> str:
    """Return ``json.dumps`` of :func:`finite` (``obj``), with ``allow_nan=False``."""
    return json.dumps(finite(obj), allow_nan=False, **kwargs)


def encoder(**kwargs: Any) -> json.JSONEncoder:
    """Return a ``json.JSONEncoder`` that refuses NaN and Infinity (feed it :func:`finite`)."""
    return json.JSONEncoder(allow_nan=False, **kwargs)
