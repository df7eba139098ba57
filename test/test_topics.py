"""The topic table (humanoid_gait.topics) is the one place a topic is defined: docs/topics.md is
generated from it, the nodes, codecs and bag rows take their names and layouts from it, and the bag
layer reads it without ROS."""
import re
import subprocess
import sys
from pathlib import Path

import pytest

from humanoid_gait import topics as T
from humanoid_gait.dynamics.plant import REACTION_JOINTS

REPO = Path(__file__).resolve().parents[1]
PACKAGE = REPO / "humanoid_gait"
NODES = {T.PLANT, T.SELECTOR, T.REFERENCE, T.CONTROLLER, T.TORQUE, T.RECORDER, T.VISUALIZER, T.BRINGUP,
         T.EVERY_NODE}


def test_the_committed_docs_table_is_the_generated_one():
    committed = (REPO / "docs" / "topics.md").read_text()
    assert committed == T.markdown(), "docs/topics.md is stale: python -m humanoid_gait.topics > docs/topics.md"


def test_names_are_unique_and_every_end_is_a_node():
    rows = T.TOPICS + T.VIZ_TOPICS + T.HANDSHAKE_TOPICS
    assert len({t.name for t in rows}) == len(rows) == len(T.TOPIC)
    for t in rows:
        assert t.publisher in NODES and set(t.subscribers + t.observers) <= NODES, t
        assert set(t.subscribers) <= set(T.STAGE_NODES), t           # a lockstep link joins two stages
        assert t.type_name in T.CODECS, t
        if t.type_name == T.ARRAY and t is not T.REACTIONS:            # the reactions' labels come from the model
            assert t.layouts, t


def test_the_wrench_joints_are_the_cores():
    assert tuple(T.JOINT_WRENCH) == REACTION_JOINTS
    assert T.JOINT_POINTS.layout.dims[0] == REACTION_JOINTS
    assert T.NAN_ALLOWED == {T.GROUND_COP.name, T.JOINT_POINTS.name, T.CONTACT.name, T.VIZ_TRACKING.name,
                             T.PLANT_CONTRACT.name}


def test_the_bag_layer_reads_the_table_without_ros():
    code = ("import sys, humanoid_gait.bag.rows, humanoid_gait.bag.cdr, humanoid_gait.topics; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in "
            "('rclpy', 'std_msgs', 'sensor_msgs', 'geometry_msgs', 'rosgraph_msgs', 'visualization_msgs')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=REPO)
    assert out.stdout.strip() == "[]"


def test_the_nodes_and_bag_rows_write_no_topic_name():
    files = [p for p in (PACKAGE / "nodes").glob("*.py") if p.name != "base.py"]
    files += [PACKAGE / "bag" / "rows.py", PACKAGE / "bag" / "cdr.py", *(PACKAGE / "live").glob("*.py")]
    quoted = re.compile("[\"']({})[\"']".format("|".join(re.escape(name) for name in T.TOPIC)))
    found = {p.name: quoted.findall(p.read_text()) for p in files}
    assert not {name: hits for name, hits in found.items() if hits}


def test_a_stage_handles_exactly_the_inputs_the_table_gives_it():
    from humanoid_gait.nodes import contract as c
    with pytest.raises(ValueError, match="topic table"):
        c.wired_inputs(c.SELECTOR, {T.PRE_SWITCH_PHASE: print})
    assert [t for t, _ in c.wired_inputs(c.PLANT, {T.TORQUES: 1, T.GAIT_PHASE: 2, T.COMMAND_CHECK: 3})] == [
        T.GAIT_PHASE, T.TORQUES, T.COMMAND_CHECK]
