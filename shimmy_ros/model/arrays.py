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
The array types the physics' public API speaks, for its type hints (checked by mypy in the suite).

Every equation takes plain floats (the real-time loop: ``math``, 10x faster) or numpy arrays
(a batch, broadcast): :data:`Real` is either. A state is a sequence of its components or an
array with the components first (:data:`Vector`).
"""
from __future__ import annotations

from types import ModuleType
from typing import Sequence, Union

import numpy as np

#: a float, or an array of them (a batch)
Real = Union[float, np.ndarray]
#: a state or a batch of states: a sequence of components, or an array (components first)
Vector = Union[Sequence[float], np.ndarray]
#: values of one parameter (a sweep, a grid axis): a sequence, or an array
Values = Union[Sequence[float], np.ndarray]
#: ``math`` or ``numpy``: the module an equation computes with
ArrayModule = ModuleType
