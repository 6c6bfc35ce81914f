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
The nonlinear analysis (floor 3): orbits, folds and the regions and dampers made of them.

Periodic orbits by multiple shooting (:mod:`.shooting`), their branches and continuation
(:mod:`.orbits`, :mod:`.continuation`, :mod:`.diagram`), folds of cycles in two
parameters (:mod:`.fold_system`, :mod:`.folds`), the safe regions (:mod:`.regions`), the
smallest kick that ends in shimmy (:mod:`.basin`), a recorded motion's behaviour
(:mod:`.cycles`, :mod:`.behaviour`) and the damper's design (:mod:`.design`).

It imports the model and the linear analysis, nothing above them.
"""
