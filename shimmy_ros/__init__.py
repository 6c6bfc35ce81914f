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

"""shimmy_ros: a real-time wheel-shimmy test rig on ROS 2 (model, plant, controller, analysis)."""
import os as _os

# The model's matrices are 6x6: a BLAS thread pool only adds threads that spin-wait after
# every tiny call, which cost a whole core next to a 1 kHz loop (measured: the plant
# alone used 1.46 cores with OpenBLAS threads, 0.48 without). Users can still override.
for _var in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    _os.environ.setdefault(_var, '1')

__version__ = '0.1.0'
