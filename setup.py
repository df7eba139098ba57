"""ament_python package humanoid_gait (also pip-installable: `pip install -e .`)."""
import os
import subprocess
import sys
from glob import glob
from pathlib import Path

from setuptools import find_packages, setup
from setuptools.command.build_py import build_py

PACKAGE = "humanoid_gait"
NODE_EXECUTABLES = ("plant", "phase_selector", "reference_generator", "opc_controller", "controller",
                    "computed_torque", "recorder", "visualizer")

HERE = Path(__file__).resolve().parent


class BuildPyWithKernels(build_py):
    """Also compile the core's kernels ahead of time (humanoid_gait.build_kernels: numba.pycc and a C
    compiler, build time only) into the built package. If that is not possible the package still
    works on numba JIT; HUMANOID_GAIT_SKIP_AOT=1 skips the step."""

    def run(self):
        super().run()
        if os.environ.get("HUMANOID_GAIT_SKIP_AOT"):
            return
        out = Path(self.build_lib).resolve() / PACKAGE
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(HERE), os.environ.get("PYTHONPATH")])))
        done = subprocess.run([sys.executable, "-m", f"{PACKAGE}.build_kernels", "--out", str(out)],
                              cwd=HERE, env=env)
        if done.returncode != 0:
            print("warning: the ahead-of-time kernel build failed; humanoid_gait will use numba JIT",
                  file=sys.stderr)


setup(
    name=PACKAGE,
    cmdclass={"build_py": BuildPyWithKernels},
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", sorted(glob("config/*.yaml") + glob("config/*.json")
                                           + glob("config/*.xml"))),
        (f"share/{PACKAGE}/config/studies", sorted(glob("config/studies/*.yaml"))),
    ],
    package_data={PACKAGE: ["nodes/*.xml"]},
    install_requires=["setuptools"],
    zip_safe=False,                  # the AOT kernels are an extension module
    python_requires=">=3.10",
    description="3-D humanoid gait simulation and control: physics core and ROS 2 Jazzy nodes",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "humanoid-gait = humanoid_gait.cli:main",
            "bringup = humanoid_gait.bringup:main",
        ] + [f"{name} = humanoid_gait.nodes.{name}:main" for name in NODE_EXECUTABLES],
    },
)
