"""shimmy_ros: a real-time wheel-shimmy test rig on ROS 2 (model, plant, controller, analysis)."""
import os as _os

# The model's matrices are 6x6: a BLAS thread pool only adds threads that spin-wait after
# every tiny call, which cost a whole core next to a 1 kHz loop (measured: the plant
# alone used 1.46 cores with OpenBLAS threads, 0.48 without). Users can still override.
for _var in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    _os.environ.setdefault(_var, '1')

__version__ = '0.1.0'
