"""The core's compiled kernels (numba, cached on disk) in one place.

`warm()` compiles them (the first run on a machine, ~20 s on 2 cores) or loads them from the
cache (~0.5 s) for every argument type the core passes. Bringup calls it before it starts the
node processes, and the test session before its first test, so node processes only ever load.
`signatures()` lists what is compiled, for tests that check a run compiles nothing new.
"""
from __future__ import annotations


def _modules():
    from .control import kernels as control_kernels
    from .dynamics import kernels as dynamics_kernels
    return dynamics_kernels, control_kernels


def warm() -> None:
    for module in _modules():
        module.warm()


def signatures() -> dict:
    """(module, kernel) -> the argument types it is compiled for."""
    out = {}
    for module in _modules():
        for name, obj in vars(module).items():
            if hasattr(obj, "signatures") and hasattr(obj, "py_func"):
                out[(module.__name__, name)] = list(obj.signatures)
    return out
