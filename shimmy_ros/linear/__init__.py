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
The linear analysis (floor 2): the straight run's eigenvalues and everything made of them.

The linearisation of the model's own equations (:mod:`.state_space`, :mod:`.linearise`),
sweeps, crossings, margins, tuning and charts (:mod:`.stability`), a mode measured from a
signal (:mod:`.modes`), the stretched-string tyre's exact delay equation (:mod:`.string_delay`)
and its roots (:mod:`.string_roots`), and the argument principle that counts roots in a box
(:mod:`.root_count`).

It imports the model (:mod:`shimmy_ros.model`) and nothing above it.
"""
