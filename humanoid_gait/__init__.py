"""humanoid_gait: 3-D humanoid gait simulation with optimal predictive control (Özyurt, 2005)."""
import os as _os

# The core does many small dense solves; a multi-threaded BLAS only adds overhead there (and
# OpenBLAS's threaded SVD is ~100x slower on this class of 2-core machine). Respect a user's
# explicit setting; this only takes effect if numpy was not imported before us.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")

__version__ = "0.1.0"
