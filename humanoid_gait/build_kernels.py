"""Ahead-of-time build of the core's kernels: `python -m humanoid_gait.build_kernels [--out DIR]`.

Compiles the numba source (dynamics/, control/ and gait/jit_kernels.py) with numba.pycc into
the CPython extension `_aot_kernels` (one exported function per kernel, for the argument types a
run uses: those compiled.warm() leaves in the JIT dispatchers) and writes `_aot_kernels.sha256`,
the hash of the source it was built from (kernel_backend refuses a stale module). Needs numba and a
C compiler at build time only. ≈ 1–2 min on 2 cores; a line per step says how far it is.
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys
import time
from pathlib import Path

STEPS = 3


def say(text: str) -> None:
    print(f"[build_kernels] {text}", flush=True)


def build(out_dir: Path, verbose: bool = False) -> Path:
    # imported here, not at the top: the argument types come from the JIT dispatchers, so the kernel
    # backend must be told "jit" before the core's kernel modules are first imported
    os.environ["HUMANOID_GAIT_KERNELS"] = "jit"
    from numba.pycc import CC

    from humanoid_gait import compiled
    from humanoid_gait.kernel_backend import HASH_FILE, MODULES, kernel_names, source_hash

    t0 = time.perf_counter()
    say("building compiled kernels (about 1-2 min on 2 cores)...")
    say(f"step 1/{STEPS}: compiling the kernels with numba JIT to learn their argument types")
    compiled.warm()
    cc = CC("_aot_kernels")
    cc.output_dir = str(out_dir)
    cc.target_cpu = os.environ.get("HUMANOID_GAIT_AOT_CPU", "host")   # the machine it runs on
    cc.verbose = verbose
    count = 0
    for part, module_name in MODULES.items():
        module = importlib.import_module(module_name)
        for name in kernel_names(module):
            dispatcher = getattr(module, name)
            sigs = list(dispatcher.overloads.values())
            if len(sigs) != 1:
                raise RuntimeError(f"{module_name}.{name}: {len(sigs)} compiled signatures after warm(); "
                                   f"the AOT build exports exactly one per kernel")
            cc.export(f"{part}__{name}", sigs[0].signature)(dispatcher.py_func)
            count += 1
    say(f"step 2/{STEPS}: compiling {count} kernels ahead of time into {out_dir} "
        f"(the longest step; {time.perf_counter() - t0:.0f} s so far)")
    out_dir.mkdir(parents=True, exist_ok=True)
    cc.compile()
    say(f"step 3/{STEPS}: writing the source hash ({HASH_FILE})")
    (out_dir / HASH_FILE).write_text(source_hash() + "\n")
    built = next(out_dir.glob("_aot_kernels*.so"))
    say(f"done: {built.name} in {time.perf_counter() - t0:.1f} s")
    return built


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m humanoid_gait.build_kernels", description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent,
                    help="directory for _aot_kernels*.so and its source hash (default: the package)")
    ap.add_argument("--verbose", action="store_true", help="numba.pycc's own output (the C compiler's commands)")
    a = ap.parse_args(argv)
    try:
        build(a.out, a.verbose)
    except Exception as exc:                                # noqa: BLE001 - reported, exit 1
        print(f"build_kernels: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
