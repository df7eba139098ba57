"""Malformed and forged control messages fed to the real subscription callbacks of the nodes and of
bringup (in-process, nothing spun): none raises, none changes what the receiver does, each is
counted under its topic and claimed sender."""
import json

import pytest
from std_msgs.msg import String

from humanoid_gait import topics as T
from humanoid_gait.nodes import auth
from humanoid_gait.nodes import contract as c

pytestmark = pytest.mark.ros

UNSIGNED = ["not json", "[1, 2, 3]", "", "null", '{"nonode": 1}', '{"abort": true}', '{"abort": true, "reason": "x"}',
            '{"node": "plant", "published": {}, "ticks": 0}', '{"node": "plant", "seq": 99, "mac": "00"}',
            '{"node": "bringup", "seq": "1", "mac": 5}', "[" * 50000 + "]" * 50000,
            '{"node": "plant", "pad": "' + "x" * (auth.MAX_CONTROL_CHARS + 1) + '"}']
# signed with the run key (a run node's bug, not an outsider) but unusable
SIGNED_ODD = {T.STOP.name: [{"abort": "yes", "lost": 5}, {"reason": ["x"]}],
              T.REPORT.name: [{"node": c.PLANT, "published": [1, 2]}, {"node": c.PLANT, "published": {"/clock": "x"}},
                         {"node": 5}, {"node": c.PLANT, "ticks": "many"}, {"node": c.PLANT, "t_end": "late"}],
              T.READY.name: [{"node": 7}, {"node": ["plant"]}],
              T.STATUS.name: [{"tick": "x", "wall_s": 0}, {"tick": 1, "t": 0.0, "phase": 99, "cycles": 0, "wall_s": 1.0}, {}],
              T.FAULT.name: [{"kind": "stalled", "waiting_for": 5, "publishers": None},
                        {"kind": "stalled", "waiting_for": ["/x"], "publishers": ["plant"], "tick": "now"}
                        ]}


def feed(callbacks: dict, key: bytes) -> dict:
    """Every malformed message to every (topic -> [callback]); what each topic was sent."""
    sent = {}
    for topic, fns in callbacks.items():
        texts = list(UNSIGNED) + [auth.ControlSigner(auth.new_key(), "bringup").sign(topic, {"abort": True})]
        texts += [auth.ControlSigner(key, "outsider-with-the-key").sign(topic, body) for body in SIGNED_ODD.get(topic, [])]
        for fn in fns:
            for text in texts:
                fn(String(data=text))
        sent[topic] = len(texts)
    return sent


def control_subscriptions(node) -> dict:
    subs = {}
    for sub in node.subscriptions:
        if sub.topic_name in c.TOPIC and sub.msg_type is String:
            subs.setdefault(sub.topic_name, []).append(sub.callback)
    return subs


@pytest.mark.fault(group="intrusion", attack="malformed control messages to every node's subscriptions")
def test_no_malformed_control_message_crashes_or_steers_a_node(ros, tmp_path):
    from humanoid_gait.nodes.phase_selector import PhaseSelectorNode
    from humanoid_gait.nodes.plant import PlantNode
    from humanoid_gait.nodes.recorder import RecorderNode
    from humanoid_gait.nodes.visualizer import VisualizerNode
    nodes = [PlantNode(parameters={}), PhaseSelectorNode(parameters={}),
             RecorderNode(parameters={"bag_path": str(tmp_path / "b.mcap")}), VisualizerNode(parameters={})]
    try:
        for node in nodes:
            subs = control_subscriptions(node)
            assert T.STOP.name in subs, node.get_name()
            sent = feed(subs, node.run_key)
            assert not node.reported and not node.failure, node.get_name()
            for topic, fns in subs.items():
                counted = sum(n for k, n in node.ignored.counts.items() if k.startswith(f"{topic} from "))
                assert counted == sent[topic] * len(fns), (node.get_name(), topic, node.ignored.as_dict())
            assert node.ignored.counts[f"{T.STOP.name} from ?"] >= 2 and node.ignored.counts[f"{T.STOP.name} from bringup"] >= 1
        plant = nodes[0]
        assert plant.state == "idle" and not plant.stop_reason and plant.waiting_for       # not started, not stopped
        # and a message of the run still goes through afterwards
        stop = auth.ControlSigner(plant.run_key, "bringup").sign(T.STOP.name, {"reason": "SIGINT"})
        for fn in control_subscriptions(plant)[T.STOP.name]:
            fn(String(data=stop))
        assert plant.stop_reason == "SIGINT"
    finally:
        for node in nodes:
            node.close()
            node.destroy_node()


@pytest.mark.fault(group="intrusion", attack="malformed control messages to bringup")
def test_no_malformed_control_message_crashes_or_steers_bringup(tmp_path):
    from humanoid_gait.bringup import Supervisor
    from humanoid_gait.run_plan import RunPlan, parse_args
    args, overrides, files = parse_args(["--no-bag", "--quiet", "--domain-id", "0", "--bag-dir", str(tmp_path)])
    sup = Supervisor(RunPlan(args, overrides, files))
    callbacks = {}
    for topic, fn in sup.control_callbacks():
        callbacks.setdefault(topic, []).append(fn)
    assert set(callbacks) == {c.READY, c.REPORT, c.STATUS, c.FAULT}
    sent = feed(callbacks, sup.run_key)
    assert not sup.ready and not sup.reports and not sup.failure and not sup.faults.stalls
    assert not sup.faults.aborted and not sup.faults.failures
    assert sum(sup.ignored.counts.values()) == sum(sent.values())
    # the run's own messages still go through
    ready = dict(callbacks)[c.READY][0]
    ready(String(data=auth.ControlSigner(sup.run_key, c.PLANT).sign(c.READY, {"node": c.PLANT, "pid": 1})))
    assert sup.ready == {c.PLANT}
    report = auth.ControlSigner(sup.run_key, c.SELECTOR).sign(c.REPORT, {"published": {"/gait/phase": 3}})
    dict(callbacks)[c.REPORT][0](String(data=report))
    assert json.loads(json.dumps(sup.reports[c.SELECTOR]))["published"] == {"/gait/phase": 3}
