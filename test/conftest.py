import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from humanoid_gait import compiled  # noqa: E402
from humanoid_gait.config import load_config  # noqa: E402
from humanoid_gait.sim import build_model  # noqa: E402
from ros_support import private_domain_id, run_bringup  # noqa: E402


def pytest_configure(config):
    config.addinivalue_line("markers", "ros: starts ROS 2 (an rclpy context, nodes, DDS) or a ROS process "
                                       "(bringup, replay, a colcon build); message classes alone are not ROS")
    config.addinivalue_line("markers", "slow: takes more than about 5 s (measured with --durations=0)")
    config.addinivalue_line("markers", "fault(group, attack): a fault-injection case; scripts/fault_table.py "
                                       "collects these into docs/fault_table.md")
    # compile the core's kernels once, before any test starts node processes that load them
    compiled.warm()


@pytest.fixture(scope="session")
def cfg():
    return load_config()


@pytest.fixture(scope="session")
def model(cfg):
    return build_model(cfg)


@pytest.fixture
def rng():
    return np.random.default_rng(20051)


# Bags of short composed runs, shared by the bag-analysis, replay and controller tests.
@pytest.fixture(scope="session")
def opc_bag(tmp_path_factory):
    """Two gait cycles, composed, OPC (the default law), visualizer on: (summary, bag path)."""
    out = tmp_path_factory.mktemp("opc-bag")
    summary, output = run_bringup(out, "opc", "--composed", "--cycles", "2")
    assert summary["ok"], output
    return summary, Path(summary["bag"])


@pytest.fixture(scope="session")
def ra_bag(tmp_path_factory):
    """Two gait cycles, composed, controller:=resolved_acceleration: (summary, bag path)."""
    out = tmp_path_factory.mktemp("ra-bag")
    summary, output = run_bringup(out, "ra", "--composed", "--cycles", "2", "controller:=resolved_acceleration")
    assert summary["ok"], output
    return summary, Path(summary["bag"])


@pytest.fixture(scope="module")
def ros():
    """rclpy initialised for the module, on loopback, in a private ROS domain (nodes fed directly)."""
    import rclpy                   # here, so a session without ROS tests never loads it
    saved = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE")
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    rclpy.init(domain_id=private_domain_id())
    yield
    rclpy.try_shutdown()
    if saved is None:
        os.environ.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
    else:
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = saved


INSTALLED_EXAMPLES = ("effort_pd", "task_pd", "external_node")


@pytest.fixture(scope="session")
def user_venv(tmp_path_factory) -> Path:
    """A venv on top of the project's environment (its site-packages added as a site directory, so
    its .pth hooks run) with every example of examples/ pip-installed, offline, as separate packages:
    as a user installs them (test_law_examples.py, test_ros_law_plugins.py)."""
    repo = Path(__file__).resolve().parents[1]
    venv = tmp_path_factory.mktemp("user") / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", "--without-pip", str(venv)],
                   check=True, timeout=300)
    site = Path(subprocess.run([str(venv / "bin" / "python"), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               check=True, capture_output=True, text=True, timeout=120).stdout.strip())
    (site / "_project_env.pth").write_text(f"import site; site.addsitedir({sysconfig.get_paths()['purelib']!r})\n")
    sources = tmp_path_factory.mktemp("sources")
    for name in INSTALLED_EXAMPLES:          # copied: pip builds in the source tree
        shutil.copytree(repo / "examples" / name, sources / name)
    result = subprocess.run([sys.executable, "-m", "pip", "--python", str(venv / "bin" / "python"), "install",
                             "--no-deps", "--no-build-isolation", "--no-index", "--quiet",
                             *(str(sources / name) for name in INSTALLED_EXAMPLES)],
                            capture_output=True, text=True, timeout=600, cwd=tmp_path_factory.getbasetemp())
    assert result.returncode == 0, result.stdout + result.stderr
    return venv
