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
    # the stage kernels take the model's argument tuples: compile them on the real model, in
    # single and double support, Euler and RK4 with substeps
    from .config import load_config
    from .sim import Simulation
    for overrides in ({}, {"simulation.integrator": "rk4", "simulation.substeps": 2}):
        Simulation(load_config(None, overrides)).run(duration=0.7)


def signatures() -> dict:
    """(module, kernel) -> the argument types it is compiled for."""
    out = {}
    for module in _modules():
        for name, obj in vars(module).items():
            if hasattr(obj, "signatures") and hasattr(obj, "py_func"):
                out[(module.__name__, name)] = list(obj.signatures)
    return out
