"""The run key and what is signed with it (ROS-free; docs/security.md).

Every run has a random 32-byte key (bringup draws it with `secrets`). Node processes find it through
HUMANOID_GAIT_RUN_KEY_FILE (a 0600 file in a 0700 directory bringup creates and removes; the path is
no secret, the key never appears on a command line, in a log or in the bag) or, for tools that hold it
already, HUMANOID_GAIT_RUN_KEY (hex); composed nodes share bringup's process (set_run_key). A process
given neither draws a key of its own, so nodes composed in it still agree with one another.

Control messages (std_msgs/String JSON on /humanoid_gait/*): the body gains "node" (the sender),
"seq" (the sender's message counter) and "mac" = HMAC-SHA256(key, topic, canonical JSON of the rest).
Data messages: the serialized CDR gets a 36-byte trailer MAGIC | signer id (8 random bytes) | seq
(uint64 LE) | MAC, the MAC a keyed BLAKE2b-128 of topic, signer id, seq and the CDR. CDR readers stop at the last field, so other tools read
the messages as before; the recorder and the stages verify and strip it (the bag holds the bytes
without trailer). A seq not above the last one seen from that sender (control: the node, data: the
signer id) on that topic is a replay and refused like a bad MAC.
"""
from __future__ import annotations

import hashlib
import hmac
import json
import os
import secrets
import shutil
import struct
import tempfile
from collections import Counter
from pathlib import Path

from humanoid_gait import topics as T

ENV_KEY = "HUMANOID_GAIT_RUN_KEY"
ENV_KEY_FILE = "HUMANOID_GAIT_RUN_KEY_FILE"
KEY_BYTES = 32
MAX_CONTROL_CHARS = 256 * 1024        # a larger control message is refused before it is parsed
MAX_LOGGED = 20                      # the first ignored messages are logged, then every 100th
DATA_MAGIC = b"HGA1"
SIGNER_ID_BYTES = 8
TRAILER_BYTES = 4 + SIGNER_ID_BYTES + 8 + 16          # 36
_SEQ = struct.Struct("<Q")

_process_key: bytes | None = None
_key_source = ""


class AuthError(ValueError):
    """A message that is not the run's own: `claim` is who it says it is from ("?" if it says nothing)."""

    def __init__(self, reason: str, claim: str = "?"):
        super().__init__(reason)
        self.reason, self.claim = reason, claim


# --- the key ------------------------------------------------------------------------------------------
def new_key() -> bytes:
    return secrets.token_bytes(KEY_BYTES)


def write_key_file(key: bytes) -> Path:
    """The key in a new private directory (0700), file 0600; remove_key_file() deletes both."""
    directory = Path(tempfile.mkdtemp(prefix="humanoid_gait-key-"))
    path = directory / "run.key"
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(key.hex())
    return path


def remove_key_file(path: Path | None) -> None:
    if path is not None:
        shutil.rmtree(Path(path).parent, ignore_errors=True)


class RunKeyError(ValueError):
    """The run key given by the environment cannot be used."""


def _parse_key(text: str, where: str) -> bytes:
    try:
        key = bytes.fromhex(text.strip())
    except ValueError:
        raise RunKeyError(f"{where}: expected the run key as hex") from None
    if len(key) < 16:
        raise RunKeyError(f"{where}: the run key is shorter than 16 bytes")
    return key


def set_run_key(key: bytes, source: str = "bringup") -> None:
    """The key of every node created in this process from now on (bringup's composed mode)."""
    global _process_key, _key_source
    _process_key, _key_source = bytes(key), source


def run_key() -> bytes:
    """This process's run key: set_run_key(), else $HUMANOID_GAIT_RUN_KEY, else the file named by
    $HUMANOID_GAIT_RUN_KEY_FILE, else one drawn here (key_source() says which). RunKeyError (a
    ValueError) if the variable or file is there but unusable."""
    global _process_key, _key_source
    if _process_key is None:
        if os.environ.get(ENV_KEY):
            set_run_key(_parse_key(os.environ[ENV_KEY], ENV_KEY), ENV_KEY)
        elif os.environ.get(ENV_KEY_FILE):
            path = os.environ[ENV_KEY_FILE]
            try:
                text = Path(path).read_text()
            except (OSError, UnicodeDecodeError) as error:
                raise RunKeyError(f"{ENV_KEY_FILE} = {path}: cannot read the run key ({error})") from None
            set_run_key(_parse_key(text, f"{ENV_KEY_FILE} = {path}"), ENV_KEY_FILE)
        else:
            set_run_key(new_key(), "drawn in this process")
    return _process_key


def key_source() -> str:
    return _key_source


def table_name(topic: str) -> str:
    """The topic table's name of a handshake or data topic, whether a node holds it absolute or relative
    (nodes create their topics relative, so that a namespace applies): what a MAC and the field table
    are keyed by."""
    return "/" + topic.lstrip("/")


def _canonical(topic: str, body: dict) -> bytes:
    return table_name(topic).encode() + b"\n" + json.dumps(body, sort_keys=True, separators=(",", ":")).encode()


# the fields of each handshake topic's messages the receivers read, and their types (a field may be
# missing; one of another type makes the message unusable)
_NAMES, _MAPPING, _NUMBER, _INT = "list of names", "mapping", "number", "whole number"
CONTROL_FIELDS = {
    T.READY.name: {"node": str, "pid": _INT},
    T.SWITCH_CONTROLLER.name: {"node": str, "tick": _INT, "controller": str},
    T.STOP.name: {"node": str, "abort": bool, "reason": str, "lost": _NAMES},
    T.STATUS.name: {"node": str, "tick": _INT, "t": _NUMBER, "phase": _INT, "cycles": _INT, "wall_s": _NUMBER},
    T.FAULT.name: {"node": str, "kind": str, "tick": _INT, "waiting_for": _NAMES, "publishers": _NAMES,
                   "message": str, "waited_s": _NUMBER},
    T.REPORT.name: {"node": str, "published": _MAPPING, "ticks": _INT, "t_end": _NUMBER, "cycles": _INT,
                    "wall_s": _NUMBER, "ticks_per_s": _NUMBER, "rejected": _MAPPING, "ignored": _MAPPING,
                    "failure": str, "lost": _NAMES},
}


def _has_type(value, kind) -> bool:
    if kind == _INT:
        return isinstance(value, int) and not isinstance(value, bool)
    if kind == _NUMBER:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if kind == _NAMES:
        return isinstance(value, list) and all(isinstance(v, str) for v in value)
    if kind == _MAPPING:
        return isinstance(value, dict)
    return isinstance(value, kind)


def check_fields(topic: str, body: dict) -> None:
    """AuthError naming the first field of `body` that is not of its type on `topic`."""
    topic = table_name(topic)
    for field, kind in CONTROL_FIELDS.get(topic, {}).items():
        if field in body and not _has_type(body[field], kind):
            name = kind if isinstance(kind, str) else kind.__name__
            raise AuthError(f"field {field!r} is a {type(body[field]).__name__}, expected a {name}",
                            str(body.get("node", "?"))[:40])
    published = body.get("published", {})
    if topic == T.REPORT.name and not all(_has_type(n, _INT) for n in published.values()):
        raise AuthError("'published' is not {topic: count}", str(body.get("node", "?"))[:40])


# --- control messages ---------------------------------------------------------------------------------
class ControlSigner:
    """Signs the control messages one sender (a node name) publishes."""

    def __init__(self, key: bytes, sender: str):
        self.key, self.sender, self.seq = key, sender, 0

    def sign(self, topic: str, body: dict) -> str:
        self.seq += 1
        # signed as the receiver will read it back (JSON turns tuples into lists, int keys into str)
        signed = json.loads(json.dumps({"node": self.sender, **body, "seq": self.seq}))
        signed["mac"] = hmac.new(self.key, _canonical(topic, signed), hashlib.sha256).hexdigest()
        return json.dumps(signed)


class ControlInbox:
    """Verifies the control messages of one subscription (each keeps its own replay window)."""

    def __init__(self, key: bytes, topic: str):
        self.key, self.topic = key, topic
        self.last_seq: dict[str, int] = {}

    def open(self, text) -> dict:
        """The body of a message of the run (without seq and mac) whose fields have their types
        (CONTROL_FIELDS); AuthError otherwise."""
        if not isinstance(text, str):
            raise AuthError(f"not a string but {type(text).__name__}")
        if len(text) > MAX_CONTROL_CHARS:
            raise AuthError(f"{len(text)} characters, more than {MAX_CONTROL_CHARS}")
        try:
            body = json.loads(text)
        except (ValueError, RecursionError) as error:
            raise AuthError(f"not JSON ({str(error)[:60]})") from None
        if not isinstance(body, dict):
            raise AuthError(f"a JSON {type(body).__name__}, expected an object")
        claim = body.get("node")
        claim = claim[:40] if isinstance(claim, str) else "?"
        mac, seq = body.pop("mac", None), body.get("seq")
        if not isinstance(mac, str):
            raise AuthError("unsigned", claim)
        if claim == "?" or not isinstance(seq, int) or isinstance(seq, bool):
            raise AuthError("no sender or sequence number", claim)
        try:
            want = hmac.new(self.key, _canonical(self.topic, body), hashlib.sha256).hexdigest()
        except (ValueError, TypeError, RecursionError):       # e.g. a NaN key, an unsortable body
            raise AuthError("not canonical JSON", claim) from None
        if not hmac.compare_digest(want, mac):
            raise AuthError("bad signature", claim)
        if seq <= self.last_seq.get(claim, 0):
            raise AuthError(f"replayed (seq {seq})", claim)
        self.last_seq[claim] = seq
        del body["seq"]
        check_fields(self.topic, body)
        return body


# --- data messages ------------------------------------------------------------------------------------
MAX_SIGNERS = 64                     # per subscription: the replay windows kept (the run: one per topic)


def _data_mac(key: bytes, topic_b: bytes, id_seq: bytes, data) -> bytes:
    h = hashlib.blake2b(topic_b, key=key, digest_size=16)
    h.update(id_seq)
    h.update(data)
    return h.digest()


class DataSigner:
    """Appends the trailer to the serialized messages of one topic (one publisher)."""

    def __init__(self, key: bytes, topic: str):
        self.key, self.topic_b, self.seq = key[:64], table_name(topic).encode() + b"\0", 0
        self.tag = DATA_MAGIC + secrets.token_bytes(SIGNER_ID_BYTES)

    def sign(self, data: bytes) -> bytes:
        self.seq += 1
        id_seq = self.tag[4:] + _SEQ.pack(self.seq)
        return b"".join((data, self.tag, id_seq[SIGNER_ID_BYTES:], _data_mac(self.key, self.topic_b, id_seq, data)))


class DataInbox:
    """Verifies and strips the trailer of the messages of one subscription."""

    def __init__(self, key: bytes, topic: str):
        self.key, self.topic_b = key[:64], table_name(topic).encode() + b"\0"
        self.last_seq: dict[bytes, int] = {}        # signer id -> the last seq accepted

    def open(self, data) -> bytes:
        """The CDR without the trailer; AuthError unless it carries a valid, fresh one."""
        n = trailer_at(data)
        if n < 0:
            raise AuthError("unsigned")
        view = memoryview(data)
        id_seq, mac = bytes(view[n + 4:n + 20]), bytes(view[n + 20:n + TRAILER_BYTES])
        body = view[:n]
        if not hmac.compare_digest(_data_mac(self.key, self.topic_b, id_seq, body), mac):
            raise AuthError("bad signature")
        signer, seq = id_seq[:SIGNER_ID_BYTES], _SEQ.unpack(id_seq[SIGNER_ID_BYTES:])[0]
        if seq <= self.last_seq.get(signer, 0):
            raise AuthError(f"replayed (seq {seq})")
        if signer not in self.last_seq and len(self.last_seq) >= MAX_SIGNERS:
            raise AuthError(f"more than {MAX_SIGNERS} signers on one topic")
        self.last_seq[signer] = seq
        return bytes(body)


def trailer_at(data) -> int:
    """Where the trailer starts, -1 if there is none. Between processes Fast DDS pads a payload to a
    multiple of 4 bytes with up to 3 zeros after it."""
    end = len(data)
    for _ in range(4):
        n = end - TRAILER_BYTES
        if n < 0:
            return -1
        if data[n:n + 4] == DATA_MAGIC:
            return n
        if data[end - 1] != 0:
            return -1
        end -= 1
    return -1


def strip_trailer(data: bytes) -> bytes:
    """The CDR of a signed message without its trailer, unverified (a forwarder's view)."""
    n = trailer_at(data)
    return data[:n] if n >= 0 else data


# --- what was ignored ---------------------------------------------------------------------------------
class Ignored:
    """Messages refused by an inbox, counted per kind (topic) and sender claim; the first MAX_LOGGED
    and every 100th are logged (`log` takes one line)."""

    def __init__(self, log):
        self.log = log
        self.counts: Counter = Counter()
        self.total = 0

    def add(self, kind: str, error: AuthError) -> None:
        kind = table_name(kind)                  # one key per topic, however the subscriber named it
        self.counts[f"{kind} from {error.claim}"] += 1
        self.total += 1
        if self.total <= MAX_LOGGED or self.total % 100 == 0:
            self.log(f"ignored message #{self.total} on {kind} (claims {error.claim}): {error.reason}")

    def as_dict(self) -> dict[str, int]:
        return dict(sorted(self.counts.items()))
