"""Live view over the Foxglove WebSocket protocol: the server advertises the run's channels and sends
the skeleton as the same CDR bytes the recorder writes; the live node forwards raw ROS messages; a bag
streams through the same server. Every wait polls against a deadline."""
import json
import os
import random
import time

import numpy as np

from humanoid_gait.dynamics.contact import contact_rows
import pytest

pytest.importorskip("foxglove")

from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from visualization_msgs.msg import MarkerArray  # noqa: E402

from foxglove_ws_client import BINARY, CLOSE, TEXT, WsClient, parse_message_data  # noqa: E402
from humanoid_gait.bag.schema import schema_text  # noqa: E402
from humanoid_gait.live.foxglove_server import FoxgloveLive, advertise_bag, forward_bag  # noqa: E402
from humanoid_gait.bag.cdr import marker_array_time_ns, stamp_reader  # noqa: E402
from humanoid_gait.sim import build_stages, tick_once  # noqa: E402
from humanoid_gait.viz.markers import MarkerBuilder  # noqa: E402
from humanoid_gait.viz.scene import SceneBuilder  # noqa: E402

MARKERS = "/viz/walker"
MARKER_TYPE = "visualization_msgs/msg/MarkerArray"
SUBPROTOCOL = "foxglove.sdk.v1"          # what foxglove-sdk's server speaks (it refuses foxglove.websocket.v1)
DEADLINE = 15.0


@pytest.fixture(scope="module")
def skeleton_cdr(cfg):
    """A real skeleton MarkerArray of tick 3 of a run, serialized (CDR, as the recorder stores it)."""
    st = build_stages(cfg)
    scenes = SceneBuilder(st.model, st.plant.dt)
    done = []
    for k in range(4):
        phase, pts, _, ref, _, T = tick_once(st)
        q = st.plant.q.copy()
        out = st.plant.step(T)
        cop = np.full((2, 3), np.nan)
        for i, side in enumerate(("left", "right")):
            g = out.ground.get(side)
            if g is not None:
                cop[i] = g.cop
                scenes.put(k, f"wrench:{side}", g.force)
        for kind, value in (("phase", phase), ("joints", q), ("points", pts), ("reference", ref), ("cop", cop),
                            ("contact", contact_rows(out.contacts))):
            done += scenes.put(k, kind, value)
    assert [s.tick for s in done] == [0, 1, 2, 3]
    return serialize_message(MarkerBuilder().build(done[-1])), 30_000_000


@pytest.fixture
def live():
    server = FoxgloveLive(port=0)        # any free port on 127.0.0.1
    yield server
    server.close()


def wait_for_advertised(client, topics, deadline):
    """{topic: channel} from the server's advertise ops, once every topic is there."""
    channels, info = {}, None
    while not set(topics) <= set(channels):
        op, payload = client.recv(deadline)
        if op == TEXT:
            body = json.loads(payload)
            if body["op"] == "serverInfo":
                info = body
            elif body["op"] == "advertise":
                channels.update({ch["topic"]: ch for ch in body["channels"]})
    return channels, info


def subscribe(client, channels):
    """Subscribe to each channel; subscription id -> topic."""
    subs = {i + 1: topic for i, topic in enumerate(channels)}
    client.send_json({"op": "subscribe",
                      "subscriptions": [{"id": sid, "channelId": channels[topic]["id"]} for sid, topic in subs.items()]})
    return subs


def receive_until(client, subs, wanted_topic, poke, deadline):
    """Poll: call `poke()` (send a message), read what comes for a short slice, until a message of
    `wanted_topic` arrives or the deadline passes. Returns (log_time, payload)."""
    while time.monotonic() < deadline:
        poke()
        slice_end = min(time.monotonic() + 0.2, deadline)
        try:
            while True:
                op, payload = client.recv(slice_end)
                if op == BINARY and payload[0] == 0x01:
                    sub_id, log_time, data = parse_message_data(payload)
                    if subs.get(sub_id) == wanted_topic:
                        return log_time, data
                elif op == CLOSE:
                    raise AssertionError("server closed the connection")
        except TimeoutError:
            continue
    raise AssertionError(f"no message on {wanted_topic} before the deadline")


def test_server_advertises_and_sends_the_skeleton(live, skeleton_cdr):
    cdr, stamp = skeleton_cdr
    live.channel(MARKERS, MARKER_TYPE, schema_text(MARKER_TYPE))
    deadline = time.monotonic() + DEADLINE
    client = WsClient("127.0.0.1", live.port, SUBPROTOCOL)
    assert client.subprotocol == SUBPROTOCOL
    channels, info = wait_for_advertised(client, [MARKERS], deadline)
    ch = channels[MARKERS]
    assert (ch["encoding"], ch["schemaName"], ch["schemaEncoding"]) == ("cdr", MARKER_TYPE, "ros2msg")
    assert ch["schema"] == schema_text(MARKER_TYPE)
    assert info is None or "time" in info.get("capabilities", [])
    subs = subscribe(client, channels)
    log_time, data = receive_until(client, subs, MARKERS,
                                   lambda: live.forward(MARKERS, MARKER_TYPE, None, cdr, stamp), deadline)
    assert data == cdr and log_time == stamp
    msg = deserialize_message(data, MarkerArray)
    skeleton = next(m for m in msg.markers if m.ns == "skeleton")
    assert skeleton.header.frame_id == "world" and len(skeleton.points) == 2 * 12
    assert (skeleton.header.stamp.sec, skeleton.header.stamp.nanosec) == (0, 30_000_000)
    assert client.close(), "the server did not end the connection after the close frame"
    # the server outlives the client: a new one connects and is told about the channel again
    again = WsClient("127.0.0.1", live.port, SUBPROTOCOL)
    assert MARKERS in wait_for_advertised(again, [MARKERS], deadline)[0]
    assert again.close()


def test_stamps_of_serialized_messages(skeleton_cdr):
    cdr, stamp = skeleton_cdr
    assert marker_array_time_ns(cdr) == stamp
    assert marker_array_time_ns(serialize_message(MarkerArray())) is None
    from std_msgs.msg import Float64MultiArray
    from humanoid_gait.nodes.codec import ArrayCodec
    from humanoid_gait.topics import ArrayLayout
    arr = ArrayCodec(ArrayLayout((("a",),))).encode(7, 0.07, [1.0])
    assert stamp_reader("std_msgs/msg/Float64MultiArray", 10_000_000)(serialize_message(arr)) == 70_000_000
    assert isinstance(arr, Float64MultiArray)


@pytest.mark.ros
def test_live_node_forwards_ros_messages(live, skeleton_cdr, monkeypatch):
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from humanoid_gait.live.live_node import LiveNode
    from humanoid_gait.nodes.contract import DATA_QOS

    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    cdr, stamp = skeleton_cdr
    context = Context()
    rclpy.init(context=context, domain_id=int(os.environ.get("HG_TEST_DOMAIN_ID", random.randint(120, 160))))
    executor = SingleThreadedExecutor(context=context)
    nodes = []
    try:
        forwarder = LiveNode(live, [(MARKERS, MarkerArray)], context=context)
        source = rclpy.create_node("skeleton_source", context=context, start_parameter_services=False,
                                   enable_rosout=False)
        nodes += [forwarder, source]
        pub = source.create_publisher(MarkerArray, MARKERS, DATA_QOS)
        for node in nodes:
            executor.add_node(node)
        marker_msg = deserialize_message(cdr, MarkerArray)
        deadline = time.monotonic() + DEADLINE
        while pub.get_subscription_count() < 1:
            assert time.monotonic() < deadline, "the live node's subscription never matched"
            executor.spin_once(timeout_sec=0.05)
        client = WsClient("127.0.0.1", live.port, SUBPROTOCOL)
        channels, _ = wait_for_advertised(client, [MARKERS], deadline)
        subs = subscribe(client, channels)

        def poke():
            pub.publish(marker_msg)
            executor.spin_once(timeout_sec=0.05)
        log_time, data = receive_until(client, subs, MARKERS, poke, deadline)
        # the raw bytes as DDS delivered them (padding bytes may differ from serialize_message's), the
        # same message, logged at its sim-time stamp
        assert log_time == stamp and deserialize_message(data, MarkerArray) == marker_msg
        assert forwarder.forwarded >= 1 and forwarder.errors == 0
        assert client.close()
    finally:
        for node in nodes:
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        rclpy.shutdown(context=context)


def test_a_bag_streams_through_the_server(live, skeleton_cdr, tmp_path):
    from humanoid_gait.bag.writer import RawMcapWriter
    cdr, stamp = skeleton_cdr
    bag = RawMcapWriter(tmp_path / "viz.mcap")
    bag.add_topic(MARKERS, MARKER_TYPE)
    for k in range(3):
        bag.write(MARKERS, cdr, stamp + k * 10_000_000)
    path = bag.close()
    assert advertise_bag(live, path) == [MARKERS]
    deadline = time.monotonic() + DEADLINE
    client = WsClient("127.0.0.1", live.port, SUBPROTOCOL)
    channels, _ = wait_for_advertised(client, [MARKERS], deadline)
    assert not live.wait_for_subscriber(MARKERS, timeout=0.01)
    subs = subscribe(client, channels)
    assert live.wait_for_subscriber(MARKERS, timeout=DEADLINE)
    log_time, data = receive_until(client, subs, MARKERS, lambda: forward_bag(live, path, rate=0.0), deadline)
    assert data == cdr and log_time in (stamp, stamp + 10_000_000, stamp + 20_000_000)
    assert client.close()
