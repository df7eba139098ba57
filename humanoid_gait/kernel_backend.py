"""Which compiled kernels the core runs: ahead-of-time (AOT) or numba's JIT.

The kernels' source is `dynamics/jit_kernels.py` and `control/jit_kernels.py` (numba). The AOT build
(`python -m humanoid_gait.build_kernels`, run by `make` and by `setup.py build_py`) compiles them into
the extension `humanoid_gait/_aot_kernels*.so`, a plain CPython module: a node that runs the kernels
then needs neither numba nor LLVM (≈ 130 MB less per process) and never compiles anything.

Choice, made once per process when the core is imported:
  HUMANOID_GAIT_KERNELS=aot  the AOT module, or an ImportError saying why it cannot be used
  HUMANOID_GAIT_KERNELS=jit  numba JIT (cached on disk; see compiled.warm)
  unset                      AOT when it is built from the current kernel source, else JIT (with a
                             one-line note on stderr when an AOT module exists but is stale)
"""
from __future__ import annotations

import hashlib
import importlib
import os
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent
SOURCES = ("dynamics/jit_kernels.py", "control/jit_kernels.py", "gait/jit_kernels.py")
HASH_FILE = "_aot_kernels.sha256"
MODULES = {"dynamics": "humanoid_gait.dynamics.jit_kernels", "control": "humanoid_gait.control.jit_kernels",
           "gait": "humanoid_gait.gait.jit_kernels"}


def source_hash() -> str:
    digest = hashlib.sha256()
    for rel in SOURCES:
        digest.update((PACKAGE / rel).read_bytes())
    return digest.hexdigest()


def kernel_names(module) -> list[str]:
    """The kernels a source module offers to Python: its public numba functions (not warm)."""
    return [name for name, obj in vars(module).items()
            if not name.startswith("_") and hasattr(obj, "py_func") and obj.py_func.__module__ == module.__name__]


def _load_aot():
    stamp = PACKAGE / HASH_FILE
    try:
        module = importlib.import_module("humanoid_gait._aot_kernels")
    except ImportError as exc:
        return None, f"no AOT kernels built ({exc})"
    if not stamp.exists() or stamp.read_text().strip() != source_hash():
        return None, "the AOT kernels were built from another version of the kernel source"
    return module, ""


def _choose():
    wanted = os.environ.get("HUMANOID_GAIT_KERNELS", "").strip().lower()
    if wanted not in ("", "aot", "jit"):
        raise ValueError(f"HUMANOID_GAIT_KERNELS={wanted!r}: expected 'aot', 'jit' or unset")
    if wanted == "jit":
        return "jit", None
    module, why = _load_aot()
    if module is not None:
        return "aot", module
    if wanted == "aot":
        raise ImportError(f"HUMANOID_GAIT_KERNELS=aot but {why}; run `python -m humanoid_gait.build_kernels`")
    if "another version" in why:
        print(f"humanoid_gait: {why}; using numba JIT (rebuild: python -m humanoid_gait.build_kernels)",
              file=sys.stderr)
    return "jit", None


BACKEND, _AOT = _choose()


def prime() -> None:
    """Load what the kernels' first call would: on AOT, scipy's Cython LAPACK exports, through which
    they find LAPACK (≈ 0.2 s and 20 MB). sim.build_stage calls this for the stages that run kernels
    while their node process sets up, so the first tick of a run does not pay it (measured: a
    first tick of 0.24 s becomes ≈ 0.013 s)."""
    if BACKEND == "aot":
        importlib.import_module("scipy.linalg.cython_lapack")


def functions(part: str) -> dict:
    """name -> callable of the kernels of `part` ("dynamics", "control" or "gait") on the chosen backend."""
    if BACKEND == "aot":
        prefix = f"{part}__"
        return {name[len(prefix):]: getattr(_AOT, name) for name in dir(_AOT) if name.startswith(prefix)}
    module = importlib.import_module(MODULES[part])
    return {name: getattr(module, name) for name in kernel_names(module)}
