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
The model (floor 1, beside the wire formats): what the plant integrates, and nothing else.

Its parameters and their one table (:mod:`.parameters`), the tyres (:mod:`.tyre`: relaxed and
Magic Formula; :mod:`.string_tyre`: the stretched string's patch), the fork's geometry, the
damper (:mod:`.control`), the equations of motion (:mod:`.equations`, the single source of
truth, and their numerical Jacobian), the fixed-step integrator (:mod:`.integrator`), the
plant's simulator (:mod:`.simulator`) and batches of runs (:mod:`.batch`).

numpy and scipy only: no ROS, and nothing of the analysis above it (the linear and nonlinear
analysis and the identification build on this room, never the other way).
"""
