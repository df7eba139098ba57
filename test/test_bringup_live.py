"""`bringup --live`: the Foxglove WebSocket server runs in the bringup process, advertises the run's
channels and streams /viz/walker while the graph runs. The server's port is chosen free by the OS
(--live-port 0; bringup prints the URL). Every wait polls against a deadline."""
from __future__ import annotations

import json
import re
import signal
import time

import pytest

pytest.importorskip("foxglove")

from foxglove_ws_client import BINARY, CLOSE, TEXT, WsClient, parse_message_data  # noqa: E402
from ros_support import end_process, start_bringup  # noqa: E402

pytestmark = pytest.mark.ros

SUBPROTOCOL = "foxglove.sdk.v1"
MARKERS = "/viz/walker"
DEADLINE = 90.0


def read_until(proc, pattern: str, deadline: float) -> re.Match:
    lines = []
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        match = re.search(pattern, line)
        if match:
            return match
    raise AssertionError(f"no line matching {pattern!r}:\n{''.join(lines)}")


def test_bringup_live_streams_the_walker(tmp_path):
    from rclpy.serialization import deserialize_message
    from visualization_msgs.msg import MarkerArray
    # real time (implied by --live), 20 s of sim time at most: ended by SIGTERM once a marker came
    # --no-bag writes nothing into the bag directory: the summary goes where --summary-json says
    proc = start_bringup(tmp_path, "live", "--composed", "--live", "--live-port", "0", "--no-bag",
                         "--summary-json", str(tmp_path / "live.summary.json"), "--cycles", "0", "--seconds", "20")
    deadline = time.monotonic() + DEADLINE
    try:
        url = read_until(proc, r"live: Foxglove WebSocket server on ws://127\.0\.0\.1:(\d+)", deadline)
        port = int(url.group(1))
        assert port > 0
        client = WsClient("127.0.0.1", port, SUBPROTOCOL)
        assert client.subprotocol == SUBPROTOCOL
        channels = {}
        while not {MARKERS, "/joint_states", "/viz/tracking", "/clock"} <= set(channels):
            op, payload = client.recv(deadline)
            if op == TEXT:
                body = json.loads(payload)
                if body["op"] == "advertise":
                    channels.update({ch["topic"]: ch for ch in body["channels"]})
        ch = channels[MARKERS]
        assert (ch["encoding"], ch["schemaName"], ch["schemaEncoding"]) == ("cdr", "visualization_msgs/msg/MarkerArray", "ros2msg")
        client.send_json({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": ch["id"]}]})
        message = None
        while message is None:
            op, payload = client.recv(deadline)
            assert op != CLOSE, "the server closed the connection"
            if op == BINARY and payload[0] == 0x01:
                sub_id, log_time, data = parse_message_data(payload)
                if sub_id == 1:
                    message = (log_time, data)
        log_time, data = message
        markers = deserialize_message(data, MarkerArray)
        stamp = markers.markers[0].header.stamp
        assert log_time == stamp.sec * 1_000_000_000 + stamp.nanosec and log_time % 10_000_000 == 0
        assert any(m.ns == "skeleton" for m in markers.markers)
        assert client.close()
        proc.send_signal(signal.SIGTERM)
        output, _ = proc.communicate(timeout=60)
    finally:
        end_process(proc)
    assert proc.returncode == 0, output
    summary = json.loads((tmp_path / "live.summary.json").read_text())
    assert summary["ok"] and summary["real_time"] and summary["stop_reason"] == "SIGTERM"
    assert summary["live_url"] == f"ws://127.0.0.1:{port}"
    assert summary["live_forwarded"][MARKERS] >= 1
    assert summary["published"][MARKERS] == summary["ticks"]
