"""`humanoid-gait replay`: every recorded message is republished (a subscriber in this process counts
them per topic = the bag's counts), at the recorded pace scaled by --rate, only the chosen topics
(plus /clock) with --topics. The replay runs as a child process in a private ROS domain; every wait
polls against a deadline."""
from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest

from ros_support import REPO, end_process, private_domain_id, ros_env, run_bringup

pytestmark = pytest.mark.ros

DEADLINE = 120.0


@pytest.fixture(scope="module")
def short_bag(tmp_path_factory):
    out = tmp_path_factory.mktemp("replay-bag")
    summary, output = run_bringup(out, "short", "--composed", "--max-ticks", "40")
    assert summary["ok"], output
    from humanoid_gait.bag.rows import message_counts
    return summary["bag"], message_counts(summary["bag"])


class Listener:
    """Raw subscriptions to every topic of the bag in its own rclpy context; arrival times per topic."""

    def __init__(self, domain: int, topics: dict[str, str]):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from humanoid_gait.nodes.contract import DATA_QOS
        from humanoid_gait.replay import message_class
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("replay_listener", context=self.context, start_parameter_services=False,
                                      enable_rosout=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.arrivals: dict[str, list[float]] = {t: [] for t in topics}
        for topic, type_name in topics.items():
            self.node.create_subscription(message_class(type_name), topic,
                                          lambda data, topic=topic: self.arrivals[topic].append(time.monotonic()),
                                          DATA_QOS, raw=True)

    def counts(self) -> dict[str, int]:
        return {t: len(v) for t, v in self.arrivals.items() if v}

    def spin_until(self, done, proc, deadline: float) -> None:
        while not done():
            assert time.monotonic() < deadline, f"replay incomplete: {self.counts()}"
            assert proc.poll() is None or proc.returncode == 0, proc.stdout.read() if proc.stdout else ""
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        import rclpy
        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.executor.shutdown()
        rclpy.shutdown(context=self.context)


def replay(bag, domain: int, *args: str, summary=None) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "humanoid_gait.cli", "replay", str(bag), "--domain-id", str(domain),
           "--wait-subscribers", "1", "--quiet", *args]
    if summary is not None:
        cmd += ["--summary-json", str(summary)]
    return subprocess.Popen(cmd, cwd=REPO, env=ros_env(domain), stdin=subprocess.DEVNULL,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def bag_types(bag) -> dict[str, str]:
    from humanoid_gait.replay import bag_channels
    return bag_channels(bag)[0]


def test_replay_republishes_every_message(short_bag, tmp_path):
    bag, counts = short_bag
    assert {"/viz/walker", "/viz/tracking", "/clock", "/joint_states"} <= set(counts)
    domain = private_domain_id()
    listener = Listener(domain, bag_types(bag))
    proc = replay(bag, domain, "--rate", "4", summary=tmp_path / "replay.json")
    try:
        listener.spin_until(lambda: listener.counts() == counts, proc, time.monotonic() + DEADLINE)
        output, _ = proc.communicate(timeout=60)
    finally:
        end_process(proc)
        listener.close()
    assert proc.returncode == 0, output
    assert listener.counts() == counts
    result = json.loads((tmp_path / "replay.json").read_text())
    assert result["published"] == counts
    span = result["bag_span_s"]
    assert span == pytest.approx(0.39)                      # ticks 0..39
    assert result["first_to_last_s"] >= 0.9 * span / 4      # paced at 4 x real time ...
    assert result["first_to_last_s"] < span / 0.5 * 0.9     # ... well faster than at 0.5 x


def test_replay_honours_rate_and_topic_filter(short_bag, tmp_path):
    bag, counts = short_bag
    domain = private_domain_id()
    listener = Listener(domain, bag_types(bag))
    chosen = ["/joint_states", "/gait/phase"]
    proc = replay(bag, domain, "--rate", "0.5", "--topics", *chosen, summary=tmp_path / "replay.json")
    expected = {t: counts[t] for t in chosen + ["/clock"]}
    try:
        listener.spin_until(lambda: listener.counts() == expected, proc, time.monotonic() + DEADLINE)
        output, _ = proc.communicate(timeout=60)
        listener.executor.spin_once(timeout_sec=0.05)
    finally:
        end_process(proc)
        listener.close()
    assert proc.returncode == 0, output
    assert listener.counts() == expected                     # nothing of the other topics
    clock = listener.arrivals["/clock"]
    span = 0.39
    assert clock[-1] - clock[0] >= 0.9 * span / 0.5          # half speed: 0.78 s for 0.39 s of sim time
    result = json.loads((tmp_path / "replay.json").read_text())
    assert result["published"] == expected and result["first_to_last_s"] >= 0.9 * span / 0.5


def test_replay_live_streams_the_bag_to_foxglove(short_bag, tmp_path):
    pytest.importorskip("foxglove")
    import re
    from foxglove_ws_client import BINARY, TEXT, WsClient, parse_message_data
    bag, counts = short_bag
    domain = private_domain_id()
    cmd = [sys.executable, "-m", "humanoid_gait.cli", "replay", str(bag), "--domain-id", str(domain), "--rate", "0",
           "--live", "--live-port", "0", "--live-wait", "--summary-json", str(tmp_path / "replay.json")]
    proc = subprocess.Popen(cmd, cwd=REPO, env=ros_env(domain), stdin=subprocess.DEVNULL,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + DEADLINE
    try:
        port = None
        while port is None:
            assert time.monotonic() < deadline
            line = proc.stdout.readline()
            assert line, "replay ended before it served the bag"
            match = re.search(r"live: Foxglove WebSocket server on ws://127\.0\.0\.1:(\d+)", line)
            port = int(match.group(1)) if match else None
        client = WsClient("127.0.0.1", port, "foxglove.sdk.v1")
        channels = {}
        while "/viz/walker" not in channels:
            op, payload = client.recv(deadline)
            if op == TEXT and json.loads(payload)["op"] == "advertise":
                channels.update({ch["topic"]: ch for ch in json.loads(payload)["channels"]})
        assert set(channels) == set(counts)                 # every channel of the bag, with its schema
        client.send_json({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": channels["/viz/walker"]["id"]}]})
        got = []
        while len(got) < counts["/viz/walker"]:             # --live-wait: the replay starts once subscribed
            op, payload = client.recv(deadline)
            if op == BINARY and payload[0] == 0x01:
                sub_id, log_time, _ = parse_message_data(payload)
                assert sub_id == 7
                got.append(log_time)
        assert got == [k * 10_000_000 for k in range(counts["/viz/walker"])]
        client.close()
        output, _ = proc.communicate(timeout=60)
    finally:
        end_process(proc)
    assert proc.returncode == 0, output
    assert json.loads((tmp_path / "replay.json").read_text())["live_url"] == f"ws://127.0.0.1:{port}"


@pytest.mark.parametrize("args,fragment", [(["--rate", "-1"], "argument --rate: expected a finite number >= 0"),
                                           (["--live-linger", "-0.5"],
                                            "argument --live-linger: expected a number of seconds >= 0")])
def test_replay_refuses_bad_timing_options(short_bag, capsys, args, fragment):
    from humanoid_gait.replay import main
    with pytest.raises(SystemExit) as exit_:
        main([str(short_bag[0]), *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert exit_.value.code == 2 and len(err) == 1 and fragment in err[0], err


def test_replay_refuses_topics_not_in_the_bag(short_bag, capsys):
    from humanoid_gait.replay import main
    assert main([str(short_bag[0]), "--topics", "/no/such/topic"]) == 2         # usage: nothing published
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("replay: --topics: not in the bag: /no/such/topic"), err
