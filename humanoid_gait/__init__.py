"""humanoid_gait: 3-D humanoid gait simulation with optimal predictive control (Özyurt, 2005)."""
import os as _os

# The core does many small dense solves; a multi-threaded BLAS only adds overhead there (and
# OpenBLAS's threaded SVD is ~100x slower on this class of 2-core machine). Respect a user's
# explicit setting; this only takes effect if numpy was not imported before us.
_explicit = any(v in _os.environ for v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"))
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")
if not _explicit:
    try:  # numpy may already be loaded with threads: limit its BLAS at run time too
        from threadpoolctl import threadpool_limits as _limits

        _limits(1, user_api="blas")
    except ImportError:  # pragma: no cover - threadpoolctl is a declared dependency
        pass

__version__ = "0.1.0"
