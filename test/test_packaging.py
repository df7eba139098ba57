"""The package builds with colcon like any ament_python package and starts the way `ros2 run` does."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from ros_support import REPO, private_domain_id, ros_env

EXECUTABLES = ("bringup", "plant", "phase_selector", "reference_generator", "opc_controller",
               "controller", "computed_torque", "recorder", "visualizer", "humanoid-gait")


def test_package_xml():
    root = ET.parse(REPO / "package.xml").getroot()
    assert root.get("format") == "3"
    assert root.findtext("name") == "humanoid_gait"
    assert root.find("export/build_type").text == "ament_python"
    exec_depends = {e.text for e in root.findall("exec_depend")}
    assert {"rclpy", "sensor_msgs", "std_msgs", "geometry_msgs", "rosgraph_msgs", "visualization_msgs",
            "builtin_interfaces", "python3-numpy", "python3-scipy", "python3-yaml"} <= exec_depends
    assert (REPO / "resource" / "humanoid_gait").is_file()


def test_requirements_are_pinned():
    lines = [l.split("#")[0].strip() for l in (REPO / "requirements.txt").read_text().splitlines()]
    assert all("==" in l for l in lines if l), "every requirement pinned with =="


@pytest.fixture(scope="module")
def colcon_install(tmp_path_factory):
    """colcon build of a copy of the package (the repo itself stays untouched)."""
    colcon = Path(sys.executable).with_name("colcon")
    if not colcon.exists():
        pytest.skip("colcon is not installed in this environment")
    work = tmp_path_factory.mktemp("colcon")
    shutil.copytree(REPO, work / "src" / "humanoid_gait", ignore=shutil.ignore_patterns(
        ".venv", ".git", "bags", "build", "install", "log", "*.egg-info", "__pycache__", ".pytest_cache",
        "_aot_kernels*"))                        # the build compiles its own kernels
    result = subprocess.run(
        [str(colcon), "--log-base", str(work / "log"), "build", "--base-paths", str(work / "src"),
         "--build-base", str(work / "build"), "--install-base", str(work / "install"), "--merge-install"],
        cwd=work, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
    return work / "install"


def _installed_env(install: Path) -> dict[str, str]:
    """What `source install/setup.bash` sets for a merged ament_python install."""
    env = ros_env(private_domain_id())
    site = install / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages"
    env["AMENT_PREFIX_PATH"] = os.pathsep.join(filter(None, [str(install), env.get("AMENT_PREFIX_PATH")]))
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(site), env.get("PYTHONPATH")]))
    return env


@pytest.mark.ros
@pytest.mark.slow
def test_colcon_install_layout(colcon_install):
    for name in EXECUTABLES:
        assert os.access(colcon_install / "lib" / "humanoid_gait" / name, os.X_OK), name
    share = colcon_install / "share" / "humanoid_gait"
    assert (share / "package.xml").is_file()
    assert (share / "config" / "walker.yaml").is_file() and (share / "config" / "nodes.yaml").is_file()
    assert (colcon_install / "share" / "ament_index" / "resource_index" / "packages" / "humanoid_gait").is_file()


@pytest.mark.ros
@pytest.mark.slow
def test_ament_index_finds_the_package_and_bringup_starts(colcon_install, tmp_path):
    env = _installed_env(colcon_install)
    code = ("from ament_index_python.packages import get_package_prefix; import humanoid_gait; "
            "from humanoid_gait import kernel_backend; "
            "print(get_package_prefix('humanoid_gait')); print(humanoid_gait.__file__); "
            "print(kernel_backend.BACKEND, kernel_backend._AOT.__file__)")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120,
                         cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    prefix, module_file, backend, aot_file = out.stdout.split()
    assert Path(prefix) == colcon_install
    assert Path(module_file).is_relative_to(colcon_install), "the installed copy is the one imported"
    # the build compiled the kernels ahead of time into the installed package
    assert backend == "aot" and Path(aot_file).is_relative_to(colcon_install)
    # `ros2 run humanoid_gait bringup` runs <prefix>/lib/humanoid_gait/bringup
    bringup = Path(prefix) / "lib" / "humanoid_gait" / "bringup"
    help_run = subprocess.run([str(bringup), "--help"], env=env, capture_output=True, text=True, timeout=120,
                              cwd=tmp_path)
    assert help_run.returncode == 0 and "--composed" in help_run.stdout, help_run.stderr
    short = subprocess.run([str(bringup), "--composed", "--cycles", "0", "--max-ticks", "5", "--no-bag",
                            "--bag-dir", str(tmp_path), "--run-name", "installed"],
                           env=env, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert short.returncode == 0, short.stdout + short.stderr
    assert "5 ticks" in short.stdout
