"""The gait's kernels (source: jit_kernels.py), ahead-of-time compiled or numba JIT; see
humanoid_gait.kernel_backend and dynamics/kernels.py."""
from ..kernel_backend import BACKEND, functions

_FUNCTIONS = functions("gait")
globals().update(_FUNCTIONS)
__all__ = sorted(_FUNCTIONS) + ["BACKEND"]
