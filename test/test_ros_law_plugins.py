"""The control law in the ROS graph: switched mid-run by requests on /humanoid_gait/switch_controller
(the same commands as in-process), replaced by an external node (controller:=external with
examples/external_node), and two namespaced walkers side by side in one domain."""
import os
import re
import subprocess
import sys
import tomllib

import numpy as np
import pytest
from ros_support import REPO, OutputReader, end_process, private_domain_id, ros_env, run_bringup, start_bringup

from humanoid_gait.bag.reader import summary_counts
from humanoid_gait.bag.report import run_metrics
from humanoid_gait.bag.rows import read_run
from humanoid_gait.config import load_config
from humanoid_gait.sim import Simulation

pytestmark = pytest.mark.ros

SCHEDULE = ["80:resolved_acceleration", "200:opc"]
EXAMPLE = REPO / "examples" / "external_node"
STARTUP = 180.0          # s of wall time for a start-up on a loaded machine
RUN = 600.0              # s for a whole run


@pytest.mark.slow
def test_switch_schedule_in_the_graph_agrees_with_in_process(tmp_path):
    """Processes, in a namespace: OPC -> resolved acceleration -> OPC walks two cycles; the bag holds the
    law of every tick; the joint angles equal the in-process run's with the same schedule."""
    args = ["--no-viz", "--cycles", "2"] + [a for s in SCHEDULE for a in ("--switch", s)]
    summary, output = run_bringup(tmp_path, "switch", *args, "--ros-args", "-r", "__ns:=/walker")
    bag = summary["bag"]
    assert all(t.startswith("/walker/") for t in summary_counts(bag)), summary_counts(bag)
    run = read_run(bag)
    assert run.laws == ("opc", "resolved_acceleration")
    assert run.run["opc_controller"]["switches"] == ["0:opc", *SCHEDULE]
    rec = Simulation(load_config(), switch=SCHEDULE).run(cycles=2)
    assert rec.status == "ok" and rec.cycles == 2
    assert np.array_equal(run.rows["tick"], np.arange(rec.n_ticks))
    assert np.array_equal(run.rows["law"], rec["law"])
    assert np.max(np.abs(run.rows["q"] - rec["q"])) <= 1e-9
    assert run_metrics(run)["by_law"].keys() == {"opc", "resolved_acceleration"}      # analyze's metrics
    by_law = summary["analysis"]["by_law"]
    assert by_law["resolved_acceleration"]["ticks"] == 120
    assert by_law["opc"]["ticks"] == rec.n_ticks - 120


@pytest.mark.slow
def test_external_controller_node_reproduces_the_builtin_run(tmp_path, ra_bag, user_venv):
    """controller:=external: bringup starts no controller and waits; the example package's node (a
    separate process) joins the lockstep and the run equals the built-in node's run of the same law.
    A topic remap applies to the composed nodes and, handed on by bringup's message, to the external one."""
    project = tomllib.loads((EXAMPLE / "pyproject.toml").read_text())
    assert project["project"]["scripts"]["humanoid-gait-external-node"] == "humanoid_gait_external_node.node:main"
    domain = private_domain_id()
    proc = start_bringup(tmp_path, "external", "--composed", "--no-viz", "--cycles", "2", "controller:=external",
                         "--startup-timeout", "300",
                         "--ros-args", "-r", "/joint_states:=/x/joint_states", domain_id=domain)
    out = OutputReader(proc)
    node = None
    try:
        line = out.wait_for(r"controller:=external: waiting .* its parameters: \S+", STARTUP)
        params = re.search(r"its parameters: ([^;\s]+)", line).group(1)
        ros_arguments = re.search(r"its ROS arguments: (.*)$", line).group(1).split()
        key_file = re.search(r"its run key: HUMANOID_GAIT_RUN_KEY_FILE=([^;\s]+)", line).group(1)
        assert ros_arguments == ["-r", "/joint_states:=/x/joint_states"]
        # the example as a user runs it: its installed console script (pip-installed into user_venv)
        env = dict(ros_env(domain), HUMANOID_GAIT_RUN_KEY_FILE=key_file,
                   PYTHONPATH=os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]))
        log = open(tmp_path / "external_node.log", "wb")
        node = subprocess.Popen([str(user_venv / "bin" / "humanoid-gait-external-node"), "--ros-args",
                                 "--params-file", params, *ros_arguments], env=env, stdin=subprocess.DEVNULL, stdout=log,
                                stderr=subprocess.STDOUT)
        log.close()
        text = out.finish(RUN)
    finally:
        end_process(proc)
        if node is not None:
            end_process(node)
    assert proc.returncode == 0, text + (tmp_path / "external_node.log").read_text()[-3000:]
    assert "/x/joint_states" in summary_counts(tmp_path / "external.mcap")
    external = read_run(tmp_path / "external.mcap")
    assert external.run["opc_controller"]["pid"] == node.pid        # the example's process ran the law
    assert external.controller == "resolved_acceleration"
    builtin = read_run(ra_bag[1])                      # the built-in node, same law, two cycles
    assert external.n_ticks == builtin.n_ticks > 200
    assert np.max(np.abs(external.rows["q"] - builtin.rows["q"])) <= 1e-9


@pytest.mark.slow
def test_external_controller_that_never_joins_ends_the_run_naming_it(tmp_path):
    proc = start_bringup(tmp_path, "nobody", "--composed", "--no-viz", "--no-bag", "--startup-timeout", "5",
                         "controller:=external")
    try:
        output = proc.communicate(timeout=RUN)[0]
    finally:
        end_process(proc)
    assert proc.returncode == 1, output
    assert "controller:=external: no node named opc_controller joined" in output


@pytest.mark.slow
def test_two_namespaced_walkers_run_side_by_side_in_one_domain(tmp_path):
    """Two graphs in one domain, /robot1 and /robot2 (the second with a topic remap): both walk, each
    bag holds its own graph's resolved names, and the two runs agree (nothing of one reached the other)."""
    domain = private_domain_id()
    common = ["--composed", "--no-viz", "--cycles", "2"]
    first = start_bringup(tmp_path, "robot1", *common, "--ros-args", "-r", "__ns:=/robot1", domain_id=domain)
    second = start_bringup(tmp_path, "robot2", *common, "--ros-args", "-r", "__ns:=/robot2",
                           "-r", "joint_states:=/robot2/remapped/joint_states", domain_id=domain)
    readers = [OutputReader(first), OutputReader(second)]      # both pipes drained while both run
    try:
        outputs = [reader.finish(RUN) for reader in readers]
    finally:
        end_process(first)
        end_process(second)
    assert first.returncode == 0 and second.returncode == 0, "\n".join(outputs)
    one, two = (read_run(tmp_path / f"{name}.mcap") for name in ("robot1", "robot2"))
    topics_one, topics_two = set(summary_counts(one.path)), set(summary_counts(two.path))
    assert "/robot1/joint_states" in topics_one and all(t.startswith("/robot1/") for t in topics_one)
    assert "/robot2/remapped/joint_states" in topics_two and all(t.startswith("/robot2/") for t in topics_two)
    assert one.n_ticks == two.n_ticks > 200
    assert np.array_equal(one.rows["q"], two.rows["q"])


def test_controller_node_takes_switch_requests_for_coming_ticks_only(ros):
    """A request names a law the node built and a tick not yet computed, else it is refused (kept for the
    report); without a tick it takes effect at the next tick boundary. (The bodies reach the handler
    verified: an unsigned or malformed request never does, test_auth_nodes.py.)"""
    from humanoid_gait.nodes.controller import ControllerNode
    node = ControllerNode(parameters={"switch_laws": "resolved_acceleration"})
    try:
        assert node.switcher.names == ["opc", "resolved_acceleration"]
        node._on_switch_request({"tick": 5, "controller": "resolved_acceleration"})
        node._on_switch_request({"tick": 9, "controller": "no_such_law"})
        node._on_switch_request({"tick": 7, "controller": ""})
        node.switcher.select(0, 0)
        node._on_switch_request({"tick": 0, "controller": "opc"})
        node._on_switch_request({"controller": "opc"})
        assert node.switcher.pending == {5: "resolved_acceleration", 1: "opc"}
        assert len(node.refused) == 3 and "no_such_law" in node.refused[0]
        report = node.report()
        assert report["laws"] == ["opc", "resolved_acceleration"] and len(report["switches_refused"]) == 3
    finally:
        node.destroy_node()
