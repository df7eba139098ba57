"""ament_python package humanoid_gait (also pip-installable: `pip install -e .`)."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "humanoid_gait"
NODE_EXECUTABLES = ("plant", "phase_selector", "reference_generator", "opc_controller", "controller",
                    "computed_torque", "recorder", "visualizer")

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", sorted(glob("config/*.yaml") + glob("config/*.json")
                                           + glob("config/*.xml"))),
    ],
    package_data={PACKAGE: ["nodes/*.xml"]},
    install_requires=["setuptools"],
    zip_safe=True,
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
