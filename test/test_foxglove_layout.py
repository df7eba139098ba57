"""config/foxglove_layout.json: generated from the contract, and every message path resolves on a
real message of its topic."""
import json
import re

import numpy as np

from humanoid_gait import topics as T
from humanoid_gait.nodes import codec
from humanoid_gait.nodes import contract as c
from humanoid_gait.viz import layout as fl

_FIELD = re.compile(r"^([A-Za-z_]\w*)(?:\[(\d+)\])?$")


def sample_messages():
    """One realistic message per topic the layout uses (sizes as the nodes publish them)."""
    from geometry_msgs.msg import WrenchStamped
    clock = c.TickClock(0.01)
    joints = codec.JointStateCodec(clock).encode(3, np.zeros(12), np.zeros(12))
    effort = codec.JointStateCodec(clock).encode(3, effort=np.arange(12.0))
    msgs = {"/joint_states": joints, "/plant/applied_effort": effort,
            "/gait/phase": codec.ArrayCodec(T.PHASE_LAYOUT).encode(3, 0.03, [1]),
            T.VIZ_TRACKING.name: codec.ArrayCodec(T.VIZ_TRACKING.layout).encode(3, 0.03, np.arange(18.0)),
            "/plant/ground_wrench/left": WrenchStamped(), "/plant/ground_wrench/right": WrenchStamped()}
    return {k: _copy(v) for k, v in msgs.items()}   # copies: the codecs reuse their message objects


def _copy(msg):
    from rclpy.serialization import deserialize_message, serialize_message
    return deserialize_message(serialize_message(msg), type(msg))


def resolve(path: str, messages: dict):
    topics = sorted(messages, key=len, reverse=True)
    topic = next((t for t in topics if path.startswith(t + ".")), None)
    assert topic is not None, f"{path}: no such topic"
    obj = messages[topic]
    for part in path[len(topic) + 1:].split("."):
        m = _FIELD.match(part)
        assert m, f"{path}: bad field {part!r}"
        obj = getattr(obj, m.group(1))
        if m.group(2) is not None:
            index = int(m.group(2))
            assert index < len(obj), f"{path}: index {index} out of {len(obj)}"
            obj = obj[index]
    return obj


def test_committed_layout_is_the_generated_one():
    assert fl.LAYOUT_PATH.read_text() == fl.layout_json(), \
        "config/foxglove_layout.json is stale: python -m humanoid_gait.viz.layout"


def test_every_message_path_resolves_on_a_real_message():
    layout = json.loads(fl.LAYOUT_PATH.read_text())
    known = {t.name for t in c.TOPICS} | {t.name for t in T.VIZ_TOPICS}
    messages = sample_messages()
    paths = fl.message_paths(layout)
    assert len(paths) >= 12 + 12 + 4 + 6 + 6 + 1
    for path in paths:
        value = resolve(path, messages)
        assert isinstance(value, float), path
        assert any(path.startswith(t + ".") for t in known)


def test_tracking_paths_point_at_reference_and_actual():
    msg = codec.ArrayCodec(T.VIZ_TRACKING.layout).encode(3, 0.03, np.arange(18.0).reshape(2, 3, 3))
    values = np.asarray(msg.data)
    for kind in ("reference", "actual"):
        for j, point in enumerate(("O1", "G1", "heel")):
            for a, axis in enumerate("xyz"):
                expected = ("reference", "actual").index(kind) * 9 + j * 3 + a
                assert values[fl.tracking_index(kind, point, axis)] == expected


def test_panels_and_tree():
    layout = json.loads(fl.LAYOUT_PATH.read_text())
    config = layout["configById"]
    three_d = config["3D!walker"]
    assert three_d["topics"] == {"/viz/walker": {"visible": True}}
    assert three_d["followTf"] == "world"
    marker_topic = next(t for t in T.VIZ_TOPICS if t.name == "/viz/walker")
    assert marker_topic.msg_type.__name__ == "MarkerArray"

    def leaves(node):
        if isinstance(node, str):
            return [node]
        return leaves(node["first"]) + leaves(node["second"])
    assert sorted(leaves(layout["layout"])) == sorted(config)
    phase = config["StateTransitions!phase"]["paths"][0]
    assert phase["value"] == "/gait/phase.data[2]"
    assert [s["label"] for s in phase["customStates"]["states"]] == ["LDS", "LSS", "RDS", "RSS"]
