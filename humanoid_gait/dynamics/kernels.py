"""The dynamics kernels (source: jit_kernels.py), ahead-of-time compiled or numba JIT; see
humanoid_gait.kernel_backend. Call them as `kernels.frames(...)` etc.; arguments must have the
types the core passes (C-contiguous float64 / int64 arrays as built in kinematics.py,
newton_euler.py and plant.py): the AOT module converts nothing."""
from ..kernel_backend import BACKEND, functions

_FUNCTIONS = functions("dynamics")
globals().update(_FUNCTIONS)
__all__ = sorted(_FUNCTIONS) + ["BACKEND"]
