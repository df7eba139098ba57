"""The run key and the signatures of control and data messages (humanoid_gait.nodes.auth, ROS-free):
what the run's own senders sign is accepted once; anything else (unsigned, forged, another run's,
replayed, malformed, huge) is refused with a reason and the sender it claims, never an exception of
another kind."""
import json
import stat

import pytest

from humanoid_gait.nodes import auth

STOP, REPORT = "/humanoid_gait/stop", "/humanoid_gait/report"


@pytest.fixture
def key():
    return auth.new_key()


def test_a_signed_control_message_is_accepted_once(key):
    signer, inbox = auth.ControlSigner(key, "plant"), auth.ControlInbox(key, REPORT)
    text = signer.sign(REPORT, {"published": {"/clock": 3}, "ticks": 3, "t": 0.03, "runs": (1, 2)})
    assert inbox.open(text) == {"node": "plant", "published": {"/clock": 3}, "ticks": 3, "t": 0.03, "runs": [1, 2]}
    with pytest.raises(auth.AuthError, match="replayed") as error:
        inbox.open(text)
    assert error.value.claim == "plant"
    assert inbox.open(signer.sign(REPORT, {"ticks": 4}))["ticks"] == 4     # the next one is fresh


def test_each_subscription_keeps_its_own_replay_window(key):
    """Two subscriptions of one node to a topic (the plant's two on stop) both get the message."""
    text = auth.ControlSigner(key, "bringup").sign(STOP, {"abort": True})
    assert auth.ControlInbox(key, STOP).open(text) == auth.ControlInbox(key, STOP).open(text)


@pytest.mark.fault(group="intrusion", attack="forged control message (tampered, other key, other topic)")
def test_a_tampered_or_foreign_control_message_is_refused(key):
    text = auth.ControlSigner(key, "bringup").sign(STOP, {"reason": "SIGINT"})
    body = json.loads(text)
    tampered = json.dumps({**body, "abort": True})
    cases = {"tampered": tampered,
             "another run's key": auth.ControlSigner(auth.new_key(), "bringup").sign(STOP, {"abort": True}),
             "signed for another topic": auth.ControlSigner(key, "bringup").sign(REPORT, {"abort": True})}
    for what, forged in cases.items():
        with pytest.raises(auth.AuthError, match="bad signature") as error:
            auth.ControlInbox(key, STOP).open(forged)
        assert error.value.claim == "bringup", what


MALFORMED = {
    "not JSON": ("not json", "not JSON", "?"),
    "a JSON list": ("[1, 2, 3]", "a JSON list", "?"),
    "a JSON string": ('"abort"', "a JSON str", "?"),
    "a JSON number": ("1e400", "a JSON float", "?"),
    "empty": ("", "not JSON", "?"),
    "unsigned": ('{"abort": true}', "unsigned", "?"),
    "unsigned, claims a node": ('{"node": "plant", "published": {}}', "unsigned", "plant"),
    "no node": ('{"nonode": 1, "seq": 1, "mac": "00"}', "no sender", "?"),
    "node not a string": ('{"node": 5, "seq": 1, "mac": "00"}', "no sender", "?"),
    "seq a string": ('{"node": "plant", "seq": "1", "mac": "00"}', "no sender or sequence", "plant"),
    "seq a bool": ('{"node": "plant", "seq": true, "mac": "00"}', "no sender or sequence", "plant"),
    "mac not a string": ('{"node": "plant", "seq": 1, "mac": 7}', "unsigned", "plant"),
    "wrong mac": ('{"node": "plant", "seq": 1, "mac": "00"}', "bad signature", "plant"),
    "NaN inside": ('{"node": "plant", "seq": 1, "mac": "00", "t": NaN}', "bad signature", "plant"),
    "nested 100000 deep": ("[" * 100000 + "]" * 100000, "not JSON|characters", "?"),
    "huge": ('{"node": "plant", "pad": "' + "x" * (2 * auth.MAX_CONTROL_CHARS) + '"}', "characters", "?"),
    "invalid UTF-16 surrogate": ('{"node": "\\ud800", "seq": 1, "mac": "00"}', "bad signature|not canonical", "\ud800"),
}


@pytest.mark.fault(group="intrusion", attack="malformed control message (not JSON, list, ill-typed, huge)")
@pytest.mark.parametrize("what", list(MALFORMED))
def test_a_malformed_control_message_is_refused_with_its_claim(key, what):
    text, reason, claim = MALFORMED[what]
    with pytest.raises(auth.AuthError, match=reason) as error:
        auth.ControlInbox(key, STOP).open(text)
    assert error.value.claim == claim


def test_a_control_message_that_is_not_a_string_is_refused(key):
    with pytest.raises(auth.AuthError, match="not a string"):
        auth.ControlInbox(key, STOP).open(b'{"abort": true}')


def test_a_signed_data_message_is_accepted_once_and_stripped(key):
    signer, inbox = auth.DataSigner(key, "/control/torques"), auth.DataInbox(key, "/control/torques")
    cdr = bytes(range(200))
    signed = signer.sign(cdr)
    assert len(signed) == len(cdr) + auth.TRAILER_BYTES and signed.startswith(cdr)
    assert auth.strip_trailer(signed) == cdr and auth.strip_trailer(cdr) == cdr
    assert inbox.open(signed) == cdr
    with pytest.raises(auth.AuthError, match="replayed"):
        inbox.open(signed)
    assert inbox.open(signer.sign(cdr)) == cdr


@pytest.mark.fault(group="intrusion", attack="forged data message (unsigned, tampered, other key, other topic)")
def test_a_forged_data_message_is_refused(key):
    cdr = bytes(range(100))
    signed = auth.DataSigner(key, "/control/torques").sign(cdr)
    flipped = bytearray(signed)
    flipped[50] ^= 1
    cases = {"unsigned": (cdr, "unsigned"), "empty": (b"", "unsigned"), "trailer only": (signed[-28:], "unsigned"),
             "a byte flipped": (bytes(flipped), "bad signature"),
             "another run's key": (auth.DataSigner(auth.new_key(), "/control/torques").sign(cdr), "bad signature"),
             "another topic's": (auth.DataSigner(key, "/joint_states").sign(cdr), "bad signature"),
             "truncated": (signed[:-1], "unsigned")}
    for what, (data, reason) in cases.items():
        with pytest.raises(auth.AuthError, match=reason):
            auth.DataInbox(key, "/control/torques").open(data)


def test_the_key_file_is_private_and_removed(key, monkeypatch):
    path = auth.write_key_file(key)
    try:
        assert stat.S_IMODE(path.stat().st_mode) == 0o600
        assert stat.S_IMODE(path.parent.stat().st_mode) == 0o700
        monkeypatch.setattr(auth, "_process_key", None)
        monkeypatch.delenv(auth.ENV_KEY, raising=False)
        monkeypatch.setenv(auth.ENV_KEY_FILE, str(path))
        assert auth.run_key() == key and auth.key_source() == auth.ENV_KEY_FILE
    finally:
        auth.remove_key_file(path)
    assert not path.parent.exists()


@pytest.mark.parametrize("env, reason", [({auth.ENV_KEY: "zz"}, "expected the run key as hex"),
                                         ({auth.ENV_KEY: "00ff"}, "shorter than 16 bytes"),
                                         ({auth.ENV_KEY_FILE: "/nonexistent/run.key"}, "cannot read the run key")])
def test_an_unusable_key_is_a_one_line_error(monkeypatch, env, reason):
    monkeypatch.setattr(auth, "_process_key", None)
    for var in (auth.ENV_KEY, auth.ENV_KEY_FILE):
        monkeypatch.delenv(var, raising=False)
    for var, value in env.items():
        monkeypatch.setenv(var, value)
    with pytest.raises(ValueError, match=reason):
        auth.run_key()


def test_without_a_key_a_process_draws_one_its_nodes_share(monkeypatch):
    monkeypatch.setattr(auth, "_process_key", None)
    for var in (auth.ENV_KEY, auth.ENV_KEY_FILE):
        monkeypatch.delenv(var, raising=False)
    first = auth.run_key()
    assert len(first) == auth.KEY_BYTES and auth.run_key() == first and auth.key_source() == "drawn in this process"


def test_ignored_messages_are_counted_per_kind_and_claim_and_logged_rate_limited():
    lines = []
    ignored = auth.Ignored(lines.append)
    for _ in range(250):
        ignored.add("/control/torques", auth.AuthError("unsigned"))
    ignored.add(STOP, auth.AuthError("bad signature", "bringup"))
    assert ignored.as_dict() == {"/control/torques from ?": 250, f"{STOP} from bringup": 1}
    assert len(lines) == auth.MAX_LOGGED + 2          # the first 20, then #100 and #200
    assert "claims ?" in lines[0] and "unsigned" in lines[0]



def test_two_signers_on_one_topic_keep_their_own_sequence(key):
    """A second holder of the key on a topic (an external node) neither blocks nor is blocked by the first."""
    first, second = auth.DataSigner(key, "/gait/phase"), auth.DataSigner(key, "/gait/phase")
    inbox = auth.DataInbox(key, "/gait/phase")
    a = [first.sign(b"a%d" % i) for i in range(3)]
    b = second.sign(b"b0")
    assert [inbox.open(m) for m in a] == [b"a0", b"a1", b"a2"] and inbox.open(b) == b"b0"
    for old in (a[1], b):
        with pytest.raises(auth.AuthError, match="replayed"):
            inbox.open(old)


def test_the_trailer_is_found_behind_the_transport_padding(key):
    """Between processes Fast DDS pads a payload to a multiple of 4 bytes with zeros."""
    signed = auth.DataSigner(key, "/viz/walker").sign(b"\x00\x01\x00\x00abcde")
    inbox = auth.DataInbox(key, "/viz/walker")
    assert auth.strip_trailer(signed + b"\0\0\0") == b"\x00\x01\x00\x00abcde"
    assert inbox.open(signed + b"\0\0\0") == b"\x00\x01\x00\x00abcde"
    with pytest.raises(auth.AuthError, match="unsigned"):
        inbox.open(signed + b"\0\0\0\0")


class _Endpoint:
    def __init__(self, node, gid, namespace="/"):
        self.node_name, self.node_namespace, self.endpoint_gid = node, namespace, list(gid)


class _Graph:
    """A fake rclpy node: the endpoints of each topic, as the graph API gives them."""

    def __init__(self):
        self.publishers, self.subscribers = {}, {}

    def get_publishers_info_by_topic(self, topic):
        return self.publishers.get(topic, [])

    def get_subscriptions_info_by_topic(self, topic):
        return self.subscribers.get(topic, [])

    def get_namespace(self):
        return "/"

    def resolve_topic_name(self, name):
        return "/" + name.lstrip("/")


class _Sup:
    def __init__(self):
        self.lines, self.failure, self.aborted = [], "", []
        self.faults = self

    def say(self, text):
        self.lines.append(text)

    def record_failure(self, text):
        self.failure = self.failure or text

    def abort(self, reason):
        self.aborted.append(reason)


@pytest.mark.parametrize("mode", ["fail", "warn"])
def test_the_intrusion_watch_names_foreign_endpoints_only(monkeypatch, mode):
    from humanoid_gait import supervision
    graph, sup = _Graph(), _Sup()
    run_gid, foreign_gid = bytes(range(12)) + b"\0\0\1\3", bytes(range(100, 112)) + b"\0\0\1\3"
    graph.publishers["/control/torques"] = [_Endpoint("computed_torque", run_gid)]
    # a run process's endpoint before its node's name is known; a bare DDS writer elsewhere
    graph.publishers["/joint_states"] = [_Endpoint("_NODE_NAME_UNKNOWN_", run_gid[:12] + b"\0\0\2\3",
                                                   "_NODE_NAMESPACE_UNKNOWN_"),
                                         _Endpoint("_NODE_NAME_UNKNOWN_", foreign_gid, "_NODE_NAMESPACE_UNKNOWN_")]
    graph.subscribers["/humanoid_gait/stop"] = [_Endpoint("plant", run_gid), _Endpoint("plant", foreign_gid, "/other")]
    watch = supervision.IntrusionWatch(sup, graph, ["plant", "computed_torque"], mode)
    now = [1000.0]
    monkeypatch.setattr(supervision.time, "monotonic", lambda: now[0])
    watch.check()
    assert [(i["node"], i["namespace"], i["topic"], i["kind"]) for i in watch.intruders] == [
        ("plant", "/other", "/humanoid_gait/stop", "subscriber")]
    now[0] += watch.UNNAMED_GRACE
    watch.check()
    watch.check()                                       # each one named once
    assert [(i["node"], i["topic"]) for i in watch.intruders] == [
        ("plant", "/humanoid_gait/stop"), ("_NODE_NAME_UNKNOWN_", "/joint_states")]
    assert sup.lines[0].startswith("INTRUSION: foreign subscriber /other/plant on /humanoid_gait/stop")
    if mode == "fail":
        assert sup.failure == "intrusion: foreign subscriber /other/plant on /humanoid_gait/stop" and sup.aborted
    else:
        assert not sup.failure and not sup.aborted and "going on" in sup.lines[0]
