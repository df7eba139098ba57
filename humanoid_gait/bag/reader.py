"""Reading a recorded run (pure Python, independent of rclpy), robust to damaged files.

    contents = read_bag(path)            # BagContents: .messages {topic: [(log_ns, msg)]}, .check
    print(contents.check.describe())     # "read 3360 messages (t = 0.00-2.17 s); the file is complete"
    read_messages(path, topics)          # just the messages (a BagWarning if the file is damaged)
    raw, check = raw_messages(path)      # undecoded RawMessage(topic, type_name, log_time, data) records
    check = open_bag(path)               # BagCheck without decoding (BagError if it is no bag)
    meta, problems = read_metadata(path) # {name: {key: value}} of the MCAP metadata, even of a damaged file
    partial_read(check, expected)        # "read 966 of ? messages (t = 0.00-0.62 s): the file ends early ..."

A file that is not a bag at all (missing, a directory without a bag, empty, not MCAP: a text file,
a SQLite rosbag2 .db3), or an MCAP of another program (messages that are not ROS 2 CDR), raises
BagError with a plain message. A complete MCAP file is read through its summary and index with every
chunk's CRC checked (mcap's reader); a rosbag2 directory with rosbags' AnyReader. A damaged one -- a
chunk whose CRC does not match (one flipped byte is enough), truncated (no summary, cut in the middle
of a chunk, e.g. the `.mcap.part` of a recorder that was killed), or with corrupt bytes -- is read
record by record from the start: every chunk that decompresses and checks (CRC) is used, a corrupt
chunk is skipped (its length is in its record header), the read stops where the file ends or stops
making sense, and the BagCheck says how much was read ("read 1200 messages (t = 0.00-0.74 s); the file
ends early (truncated at byte 81234 of 81234, in a chunk record); 1 chunk lost"). If nothing at all
can be read, BagError.
"""
from __future__ import annotations

import io
import struct
import warnings
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

MCAP_MAGIC = b"\x89MCAP0\r\n"
SQLITE_MAGIC = b"SQLite format 3\x00"
RECORD_HEADER = 9                     # opcode (1) + length (8)
KNOWN_OPCODES = frozenset(range(0x01, 0x10))


class BagError(ValueError):
    """The file cannot be read as a bag; the message says why, plainly (a ValueError, so command lines
    that report ValueErrors in one line report this one too)."""


class BagWarning(UserWarning):
    """The bag is damaged; what was readable was read (the message says how much)."""


@dataclass
class BagCheck:
    """What reading a bag found."""

    path: str
    size: int = 0
    complete: bool = False          # magic, data, summary and footer all intact
    truncated: bool = False         # the file ends before its footer
    data_complete: bool = False     # the data section is intact up to its Data End record
    messages: int = 0               # messages read (decoded, when decoding)
    counts: dict = field(default_factory=dict)
    first_ns: int | None = None
    last_ns: int | None = None
    stopped_at: int | None = None   # byte offset where reading stopped early
    lost_chunks: int = 0            # chunks that did not decompress or check
    lost_bytes: int = 0
    undecodable: int = 0            # messages whose CDR did not decode
    problems: list = field(default_factory=list)
    encodings: dict = field(default_factory=dict)   # topic -> "<schema encoding>/<message encoding>"

    @property
    def ok(self) -> bool:
        return self.complete and not self.problems

    def describe(self) -> str:
        """One line: how much was read and, for a damaged file, what is wrong with it."""
        span = f" (t = {self.first_ns / 1e9:.2f}-{self.last_ns / 1e9:.2f} s)" if self.first_ns is not None else ""
        head = f"read {self.messages} messages{span}"
        if self.ok:
            return f"{head}; the file is complete"
        damage = _damage(self)
        return f"{head}; {'; '.join(damage)}" if damage else head


@dataclass
class BagContents:
    messages: dict           # {topic: [(log_time_ns, decoded message), ...]} in log-time order per topic
    check: BagCheck


# --- entry points ------------------------------------------------------------------------------------
def read_bag(path: str | Path, topics: list[str] | None = None) -> BagContents:
    """Every readable message of the bag, decoded, and what was found (BagCheck). BagError if the file
    is no bag or holds nothing readable."""
    path = Path(path)
    if path.is_dir():
        return _read_with_rosbags(path, topics, BagCheck(str(path), complete=True))
    records, check = raw_messages(path, topics)
    return BagContents(_decode(records, topics, check), check)


def read_messages(path: str | Path, topics: list[str] | None = None) -> dict[str, list]:
    """{topic: [(log_time_ns, decoded message), ...]} in log-time order. A damaged file gives what is
    readable, with a BagWarning saying how much; BagError if nothing is."""
    contents = read_bag(path, topics)
    if not contents.check.ok:
        warnings.warn(f"{path}: {contents.check.describe()}", BagWarning, stacklevel=2)
    return contents.messages


def open_bag(path: str | Path) -> BagCheck:
    """Scan the bag (no decoding): counts per topic, time span, damage; BagError if it is no bag or
    holds nothing readable."""
    path = Path(path)
    if path.is_dir():
        return BagCheck(str(path), complete=True)
    check = _sniff(path)
    _, check = _scan(path, check)
    return check


check_bag = open_bag


def raw_messages(path: str | Path, topics: list[str] | None = None) -> tuple[list["RawMessage"], BagCheck]:
    """Every readable message undecoded (topic, type name, log time, CDR bytes), in log-time order, and
    the BagCheck; a complete file through its index with every chunk's CRC checked (mcap), a damaged one
    (a CRC that does not match included) record by record, skipping the chunks that do not check."""
    path = Path(path)
    check = _sniff(path)
    if check.complete:
        try:
            from mcap.reader import make_reader
            out = []
            with open(path, "rb") as f:
                reader = make_reader(f, validate_crcs=True)
                for schema, channel, message in reader.iter_messages(topics=topics, log_time_order=True):
                    out.append(RawMessage(channel.topic, schema.name if schema else "", message.log_time,
                                          message.data))
                    check.encodings.setdefault(channel.topic, _encoding(schema, channel))
            _count(check, {t: [(r.log_time, None) for r in out if r.topic == t] for t in {r.topic for r in out}})
        except Exception as error:           # e.g. a chunk CRC that does not match: read record by record
            check = _sniff(path)
            check.complete = False
            check.problems.append(f"the indexed read failed ({_short(error)})")
        else:
            _require_ros2(check)
            return out, check
    records, check = _scan(path, check)
    if topics is not None:
        records = [r for r in records if r.topic in topics]
    records.sort(key=lambda r: r.log_time)
    _require_ros2(check)
    return records, check


ROS2_ENCODING = "ros2msg/cdr"       # what a humanoid_gait bag holds (and any rosbag2 MCAP)


def _encoding(schema, channel) -> str:
    return f"{schema.encoding if schema else ''}/{channel.message_encoding}"


def _require_ros2(check: BagCheck) -> None:
    """BagError (one line) unless every channel read holds ROS 2 messages (ros2msg schemas, CDR data):
    an MCAP of another program (JSON, protobuf, ... messages) is no humanoid_gait bag."""
    foreign = sorted((topic, enc) for topic, enc in check.encodings.items() if enc != ROS2_ENCODING)
    if foreign:
        kinds = sorted({enc for _, enc in foreign})
        raise BagError(f"{check.path}: not a humanoid_gait bag: {len(foreign)} of {len(check.encodings)} "
                       f"topics hold {', '.join(kinds)} messages (e.g. {foreign[0][0]}), not ROS 2 CDR "
                       f"({ROS2_ENCODING})")


def summary_counts(path: str | Path) -> dict[str, int] | None:
    """Messages per topic as the file's summary states them (channels without messages: 0); None when
    the summary is missing or unreadable (a truncated or damaged file)."""
    try:
        from mcap.reader import make_reader
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
    except Exception:
        return None
    if summary is None or summary.statistics is None:
        return None
    counts: dict[str, int] = {channel.topic: 0 for channel in summary.channels.values()}
    for cid, n in summary.statistics.channel_message_counts.items():
        if cid in summary.channels:
            counts[summary.channels[cid].topic] += n
    return counts


def partial_read(check: BagCheck, expected: int | None = None) -> str:
    """One line for a damaged file: how much was read (of how many, when the summary says so) and what
    is wrong, e.g. "read 966 of ? messages (t = 0.00-0.62 s): the file ends early (truncated ...)"."""
    span = f" (t = {check.first_ns / 1e9:.2f}-{check.last_ns / 1e9:.2f} s)" if check.first_ns is not None else ""
    damage = _damage(check)
    return (f"read {check.messages} of {expected if expected is not None else '?'} messages{span}"
            + (f": {'; '.join(damage)}" if damage else ""))


def read_metadata(path: str | Path) -> tuple[dict[str, dict[str, str]], list[str]]:
    """({name: {key: value}} of the file's MCAP metadata records, problems). A complete file through its
    summary's index; a damaged one (or when the index fails) by walking the top-level records from the
    start, where the recorder writes its configuration: every metadata record before the damage is
    kept. BagError if the file is no MCAP file."""
    path = Path(path)
    check = _sniff(path)
    problems: list[str] = []
    if check.complete:
        try:
            from mcap.reader import make_reader
            with open(path, "rb") as f:
                return {r.name: dict(r.metadata) for r in make_reader(f).iter_metadata()}, problems
        except Exception as error:
            problems.append(f"the metadata index failed ({_short(error)})")
    from mcap.data_stream import ReadDataStream
    from mcap.records import Metadata
    data = path.read_bytes()
    out: dict[str, dict[str, str]] = {}
    pos = len(MCAP_MAGIC)
    while pos + RECORD_HEADER <= len(data):
        opcode = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        end = pos + RECORD_HEADER + length
        if opcode not in KNOWN_OPCODES or end > len(data):
            problems.append(f"metadata after byte {pos} not read (the file ends or is corrupt there)")
            break
        if opcode == 0x0C:
            try:
                record = Metadata.read(ReadDataStream(io.BytesIO(data[pos + RECORD_HEADER:end])))
                out[record.name] = dict(record.metadata)
            except Exception as error:
                problems.append(f"an unreadable metadata record at byte {pos} ({_short(error)})")
        if opcode == 0x02:            # footer
            break
        pos = end
    return out, problems


# --- opening ---------------------------------------------------------------------------------------
def _sniff(path: Path) -> BagCheck:
    """BagError unless `path` is a file that starts like an MCAP file; complete if it also ends like one
    (footer and closing magic)."""
    if not path.exists():
        raise BagError(f"{path}: no such file")
    if not path.is_file():
        raise BagError(f"{path}: not a regular file")
    size = path.stat().st_size
    check = BagCheck(str(path), size=size)
    if size == 0:
        raise BagError(f"{path}: the file is empty (0 bytes), not a bag")
    with open(path, "rb") as f:
        head = f.read(len(SQLITE_MAGIC))
        if size >= 2 * len(MCAP_MAGIC) + RECORD_HEADER + 20:
            f.seek(size - len(MCAP_MAGIC))
            tail = f.read(len(MCAP_MAGIC))
        else:
            tail = b""
    if not head.startswith(MCAP_MAGIC):
        if MCAP_MAGIC.startswith(head[:len(MCAP_MAGIC)]):
            raise BagError(f"{path}: truncated to {size} bytes, inside the MCAP magic; nothing to read")
        if head.startswith(SQLITE_MAGIC):
            raise BagError(f"{path}: a SQLite file (a rosbag2 .db3 bag?), not MCAP; this tool reads MCAP "
                           f"(convert with `ros2 bag convert` or open the bag directory)")
        raise BagError(f"{path}: not an MCAP file ({_kind_of(head)}, starts with {head[:16]!r})")
    check.complete = tail == MCAP_MAGIC
    return check


def _kind_of(head: bytes) -> str:
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError:
        return "binary data"
    return "text" if all(ch.isprintable() or ch in "\r\n\t" for ch in text) else "binary data"


def _short(error: BaseException) -> str:
    text = str(error).strip().splitlines()[0] if str(error).strip() else ""
    return f"{type(error).__name__}: {text}"[:160] if text else type(error).__name__


# --- the indexed read (complete files) ---------------------------------------------------------------
def _read_with_rosbags(path: Path, topics, check: BagCheck) -> BagContents:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    out: dict[str, list] = defaultdict(list)
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            conns = [c for c in reader.connections if topics is None or c.topic in topics]
            for conn, log_time, raw in reader.messages(connections=conns):
                out[conn.topic].append((log_time, reader.deserialize(raw, conn.msgtype)))
    except Exception as error:
        if path.is_dir():
            raise BagError(f"{path}: cannot be read as a bag ({_short(error)})") from None
        raise
    _count(check, out)
    return BagContents(dict(out), check)


def _count(check: BagCheck, messages: dict) -> None:
    check.counts = {t: len(v) for t, v in messages.items()}
    check.messages = sum(check.counts.values())
    times = [t for items in messages.values() for t, _ in items]
    if times:
        check.first_ns, check.last_ns = min(times), max(times)


# --- the record-by-record read (damaged files) ------------------------------------------------------
@dataclass
class RawMessage:
    topic: str
    type_name: str
    log_time: int
    data: bytes


def _scan(path: Path, check: BagCheck) -> tuple[list[RawMessage], BagCheck]:
    """Every message record that can be read, in file order, and what was found."""
    from mcap.data_stream import ReadDataStream
    from mcap.records import Channel, Chunk, Message, Schema
    from mcap.stream_reader import breakup_chunk

    data = path.read_bytes()
    size = len(data)
    check.size = size
    schemas: dict[int, str] = {}
    schema_encodings: dict[int, str] = {}
    channels: dict[int, tuple[str, int]] = {}
    channel_encodings: dict[int, str] = {}
    pending: list[Message] = []       # messages whose channel is not known yet
    out: list[RawMessage] = []
    counts: Counter = Counter()
    footer = False
    pos = len(MCAP_MAGIC)

    def stream(body: bytes) -> ReadDataStream:
        return ReadDataStream(io.BytesIO(body))

    def take(record) -> None:
        if isinstance(record, Schema):
            schemas[record.id] = record.name
            schema_encodings[record.id] = record.encoding
        elif isinstance(record, Channel):
            channels[record.id] = (record.topic, record.schema_id)
            channel_encodings[record.id] = record.message_encoding
        elif isinstance(record, Message):
            pending.append(record)

    def flush() -> None:
        keep = []
        for m in pending:
            if m.channel_id in channels:
                topic, schema_id = channels[m.channel_id]
                out.append(RawMessage(topic, schemas.get(schema_id, ""), m.log_time, m.data))
                check.encodings.setdefault(
                    topic, f"{schema_encodings.get(schema_id, '')}/{channel_encodings[m.channel_id]}")
                counts[topic] += 1
            else:
                keep.append(m)
        pending[:] = keep

    while pos < size:
        if pos + RECORD_HEADER > size:
            check.truncated, check.stopped_at = True, pos
            break
        opcode = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        start, end = pos + RECORD_HEADER, pos + RECORD_HEADER + length
        if opcode not in KNOWN_OPCODES:
            check.problems.append(f"corrupt data at byte {pos} (no MCAP record there: opcode {opcode:#04x}); "
                                  f"the remaining {size - pos} bytes were not read")
            check.stopped_at = pos
            break
        if end > size:
            if length > 4 * size + (1 << 20):
                check.problems.append(f"corrupt record length at byte {pos} ({length} bytes); "
                                      f"the remaining {size - pos} bytes were not read")
                check.stopped_at = pos
            else:
                check.truncated, check.stopped_at = True, pos
                if opcode == 0x06:            # the cut-off chunk: its compressed prefix is still good
                    before = len(pending) + len(out)
                    for record in _chunk_prefix(data[start:]):
                        take(record)
                    flush()
                    got = len(out) - before + len(pending)
                    check.problems.append(f"the last chunk is cut off ({size - start} of {length} bytes); "
                                          f"{got} messages recovered from its beginning")
            break
        body = data[start:end]
        try:
            if opcode == 0x06:            # chunk
                chunk = Chunk.read(stream(body))
                try:
                    for record in breakup_chunk(chunk, validate_crc=True):
                        take(record)
                except Exception as error:
                    check.lost_chunks += 1
                    check.lost_bytes += length
                    check.problems.append(f"a corrupt chunk at bytes {pos}-{end} was skipped ({_short(error)})")
            elif opcode == 0x03:
                take(Schema.read(stream(body)))
            elif opcode == 0x04:
                take(Channel.read(stream(body)))
            elif opcode == 0x05:
                take(Message.read(stream(body), length))
            elif opcode == 0x02:          # footer: the end
                footer = True
            elif opcode == 0x0F:          # data end: the summary section follows
                check.data_complete = True
        except Exception as error:
            check.problems.append(f"an unreadable record at byte {pos} ({_short(error)}) was skipped")
        flush()
        pos = end
        if footer:
            break
    if footer and data[pos:pos + len(MCAP_MAGIC)] != MCAP_MAGIC:
        check.problems.append("the closing magic after the footer is missing")
    if not footer and not check.truncated and check.stopped_at is None:
        check.truncated, check.stopped_at = True, pos
    if pending:
        check.problems.append(f"{len(pending)} messages of unknown channels were skipped")
    check.complete = footer and not check.truncated and not check.problems
    check.counts = dict(counts)
    check.messages = sum(counts.values())
    times = [r.log_time for r in out]
    if times:
        check.first_ns, check.last_ns = min(times), max(times)
    if not out and not check.complete:
        raise BagError(f"{path}: no message could be read: {'; '.join(_damage(check))}")
    return out, check


def _chunk_prefix(body: bytes) -> list:
    """The complete records at the start of a chunk whose end is missing (a truncated file): the
    compressed data is a good prefix, so a streaming decompressor yields the records written first."""
    from mcap.data_stream import ReadDataStream
    from mcap.records import Channel, Message, Schema
    try:
        start = 8 + 8 + 8 + 4                  # start time, end time, uncompressed size, crc
        (n,) = struct.unpack_from("<I", body, start)
        compression = body[start + 4:start + 4 + n].decode()
        payload = body[start + 4 + n + 8:]     # after the data length
        if compression == "zstd":
            import zstandard
            raw = zstandard.ZstdDecompressor().decompressobj().decompress(payload)
        elif compression == "lz4":
            import lz4.frame
            raw = lz4.frame.LZ4FrameDecompressor().decompress(payload)
        else:
            raw = payload
    except Exception:
        return []
    records, pos = [], 0
    readers = {0x03: Schema.read, 0x04: Channel.read}
    while pos + RECORD_HEADER <= len(raw):
        opcode = raw[pos]
        (length,) = struct.unpack_from("<Q", raw, pos + 1)
        end = pos + RECORD_HEADER + length
        if end > len(raw):
            break
        stream = ReadDataStream(io.BytesIO(raw[pos + RECORD_HEADER:end]))
        try:
            if opcode == 0x05:
                records.append(Message.read(stream, length))
            elif opcode in readers:
                records.append(readers[opcode](stream))
        except Exception:
            break
        pos = end
    return records


def _damage(check: BagCheck) -> list[str]:
    found = []
    if check.truncated and check.data_complete:
        found.append(f"the file ends early (truncated at byte {check.size}, in the summary section: "
                     f"every message was read)")
    elif check.truncated:
        where = "" if check.stopped_at in (None, check.size) else f", inside the record at byte {check.stopped_at}"
        found.append(f"the file ends early (truncated at byte {check.size}{where}: no summary, no footer)")
    return found + check.problems


def _decode(records: list[RawMessage], topics, check: BagCheck) -> dict[str, list]:
    from rosbags.typesys import Stores, get_typestore
    typestore = get_typestore(Stores.ROS2_JAZZY)
    out: dict[str, list] = defaultdict(list)
    failed: Counter = Counter()
    for record in records:
        if topics is not None and record.topic not in topics:
            continue
        try:
            msg = typestore.deserialize_cdr(record.data, record.type_name)
        except Exception:
            failed[record.topic] += 1
            continue
        out[record.topic].append((record.log_time, msg))
    for items in out.values():
        items.sort(key=lambda item: item[0])
    if failed:
        check.undecodable = sum(failed.values())
        check.problems.append(f"{check.undecodable} messages did not decode (" +
                              ", ".join(f"{t} {n}" for t, n in sorted(failed.items())) + ")")
        check.complete = False
    check.counts = {t: len(v) for t, v in out.items()}
    check.messages = sum(check.counts.values())
    times = [t for items in out.values() for t, _ in items]
    check.first_ns, check.last_ns = (min(times), max(times)) if times else (None, None)
    return dict(out)


# --- payload helpers -----------------------------------------------------------------------------------
def array_payload(msg) -> tuple[int, float, np.ndarray, tuple[tuple[str, ...], ...]]:
    """(tick, t, payload shaped by the layout, labels per dim) of a decoded Float64MultiArray."""
    data = np.asarray(msg.data, dtype=np.float64)
    shape = tuple(int(d.size) for d in msg.layout.dim)
    payload = data[msg.layout.data_offset:]
    labels = tuple(tuple(d.label.split(",")) for d in msg.layout.dim)
    return int(data[0]), float(data[1]), payload.reshape(shape) if shape else payload, labels


def joint_positions(messages) -> tuple[np.ndarray, np.ndarray]:
    """(stamps in ns, q per tick) from decoded JointState messages."""
    stamps = np.array([m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for _, m in messages])
    return stamps, np.array([np.asarray(m.position, dtype=np.float64) for _, m in messages])
