"""Getting the core's compiled kernels ready (see kernel_backend for AOT vs JIT).

`warm()`: with the AOT module only the double-support contact QP's kernels, which are numba JIT on
either backend, are compiled or loaded from numba's cache. With numba JIT it compiles the kernels (the
first run on a machine, ≈ 45 s on 2 cores) or loads them from numba's on-disk cache (≈ 1 s), for
every argument type a run uses; bringup calls it before it starts the node processes and the test
session before its first test, so no node compiles in the middle of a lockstep run.
`jit_signatures()`: what the JIT modules hold compiled — the AOT build exports exactly these, and a
test checks that a run (in-process and through the node codecs) needs no other.
"""
from __future__ import annotations

import importlib

from . import kernel_backend


def _jit_modules():
    return [importlib.import_module(name) for name in kernel_backend.MODULES.values()]


def warm(force_jit: bool = False) -> str:
    """Returns the backend in use ("aot" or "jit")."""
    backend = kernel_backend.BACKEND
    if backend == "aot" and not force_jit:
        warm_contact_kernels()
        return backend
    for module in _jit_modules():
        module.warm()
    if backend == "jit":
        # the stage kernels take the model's argument tuples: compile them on the real model, in
        # single and double support, Euler and RK4 with substeps (imported here: only the JIT
        # warm-up needs the whole runner, so the AOT path costs no import)
        from .config import default_config_path, load_config
        from .sim import Simulation
        thesis = default_config_path().with_name("thesis.yaml")     # the thesis gait's kernels too
        for path in (None, thesis):
            for overrides in ({}, {"simulation.integrator": "rk4", "simulation.substeps": 2}):
                Simulation(load_config(path, overrides)).run(duration=0.7)
    return backend


def warm_contact_kernels() -> None:
    """The double-support contact QP's kernels (control/contact_kernels.py) are numba JIT on either
    backend: compile them (or load numba's cache) on the default run's first double support, before any
    node needs them in a tick (a node compiling them mid-run would stall the lockstep loop)."""
    from .config import load_config
    from .sim import Simulation
    cfg = load_config()
    if cfg["computed_torque"]["distribution"] == "contact_qp":
        Simulation(cfg).run(duration=0.4)


def jit_signatures() -> dict:
    """(module, kernel) -> the argument types the JIT kernel is compiled for."""
    out = {}
    for module in _jit_modules():
        for name in kernel_backend.kernel_names(module):
            out[(module.__name__, name)] = list(getattr(module, name).signatures)
    return out
