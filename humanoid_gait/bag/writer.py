"""MCAP writer for serialized (CDR) ROS 2 messages, as rosbag2 writes them (profile "ros2")."""
from __future__ import annotations

import array
import errno
import itertools
import os
import struct
import sys
from collections import Counter
from pathlib import Path

from mcap.opcode import Opcode
from mcap.records import MessageIndex
from mcap.writer import CompressionType, Writer

from .schema import schema_text

# The MCAP metadata records of a run's bag (the recorder writes them, humanoid_gait.bag.rows reads them).
METADATA_NAME = "humanoid_gait"          # resolved configuration of the run
RUN_METADATA_NAME = "humanoid_gait.run"  # the run's end: plant and controller reports
# fault injection for tests: the bag file fails with ENOSPC after this many bytes (never set in use)
TEST_ENOSPC_ENV = "HUMANOID_GAIT_TEST_ENOSPC_AFTER_BYTES"


def best_compression() -> CompressionType:
    """zstd if its module is importable, else lz4, else none (what mcap can use here)."""
    try:
        import zstandard  # noqa: F401
        return CompressionType.ZSTD
    except ImportError:
        pass
    try:
        import lz4.frame  # noqa: F401
        return CompressionType.LZ4
    except ImportError:
        return CompressionType.NONE


class RawMcapWriter:
    """Writes already-serialized CDR messages; one channel per topic, one schema per type."""

    def __init__(self, path: str | os.PathLike, compression: CompressionType | None = None,
                 chunk_size: int = 1 << 18):
        # 256 KiB chunks (uncompressed; about 0.5 s of a run): a recorder that is killed loses at most
        # the chunk it was filling, and a truncated file is read up to its last complete chunk
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp_path = self.path.with_suffix(self.path.suffix + ".part")
        self._file = open(self._tmp_path, "wb")
        limit = os.environ.get(TEST_ENOSPC_ENV)
        if limit:
            self._file = _FullAfter(self._file, int(limit))
        self.compression = best_compression() if compression is None else compression
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=self.compression)
        self._writer.start(profile="ros2", library="humanoid_gait")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._sequence: Counter = Counter()
        self.counts: Counter = Counter()
        self.closed = False
        self._fast = _FastMessages.attach(self._writer, chunk_size)

    def add_topic(self, topic: str, type_name: str, offered_qos: str = "") -> None:
        """Register a channel for `topic` carrying `type_name` ('pkg/msg/Type')."""
        if topic in self._channels:
            return
        if type_name not in self._schemas:
            self._schemas[type_name] = self._writer.register_schema(
                name=type_name, encoding="ros2msg", data=schema_text(type_name).encode())
        metadata = {"offered_qos_profiles": offered_qos} if offered_qos else {}
        self._channels[topic] = self._writer.register_channel(
            topic=topic, message_encoding="cdr", schema_id=self._schemas[type_name], metadata=metadata)
        self.counts[topic] += 0

    def write(self, topic: str, cdr: bytes, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        if self._fast is not None:
            self._fast.add(self._channels[topic], log_time_ns,
                           log_time_ns if publish_time_ns is None else publish_time_ns, self._sequence[topic], cdr)
            self._sequence[topic] += 1
            self.counts[topic] += 1
            return
        self._writer.add_message(
            channel_id=self._channels[topic], log_time=log_time_ns, data=cdr,
            publish_time=log_time_ns if publish_time_ns is None else publish_time_ns,
            sequence=self._sequence[topic])
        self._sequence[topic] += 1
        self.counts[topic] += 1

    def writer_for(self, topic: str):
        """write(topic, ...) bound to one topic: a function (cdr, log_time_ns) for the hot path."""
        if self._fast is None:
            return lambda cdr, log_time_ns: self.write(topic, cdr, log_time_ns)
        channel, add, sequence, counts = self._channels[topic], self._fast.add, self._sequence, self.counts

        def write(cdr: bytes, log_time_ns: int) -> None:
            n = sequence[topic]
            add(channel, log_time_ns, log_time_ns, n, cdr)
            sequence[topic] = n + 1
            counts[topic] += 1
        return write

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """An MCAP metadata record (name -> string map), e.g. the run's resolved configuration."""
        if not self.closed:
            self._writer.add_metadata(name=name, data={str(k): str(v) for k, v in data.items()})

    @property
    def part_path(self) -> Path:
        """The file being written (`<bag>.part`, renamed to the bag by close())."""
        return self._tmp_path

    def close(self) -> Path:
        """Write the summary and index (`finish()`), then move the file into place. An OSError (a
        full disk) leaves the partial file and the writer closed (abandon())."""
        if not self.closed:
            self.closed = True
            try:
                self._writer.finish()
                self._file.close()
            except OSError:
                self.abandon()
                raise
            os.replace(self._tmp_path, self.path)
        return self.path

    def abandon(self) -> None:
        """Stop writing, leaving `<bag>.part` with what reached the disk (every chunk written before
        the failure; humanoid_gait.bag.reader reads it). Write errors on the way out are ignored."""
        self.closed = True
        try:
            self._file.close()
        except OSError:
            pass


class _FullAfter:
    """Tests only (TEST_ENOSPC_ENV): a file that fails with ENOSPC once `limit` bytes are written, as a
    full disk does, where a small tmpfs cannot be mounted."""

    def __init__(self, file, limit: int):
        self._file, self._left = file, limit

    def write(self, data) -> int:
        n = len(data)
        if n > self._left:
            self._file.write(bytes(data[:self._left]))
            self._left = 0
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        self._left -= n
        return self._file.write(data)

    def __getattr__(self, name):
        return getattr(self._file, name)


class _PackedMessageIndex(MessageIndex):
    """MessageIndex whose records are written in one pack (mcap's writes two struct calls each)."""

    def write(self, stream) -> None:
        stream.start_record(Opcode.MESSAGE_INDEX)
        stream.write2(self.channel_id)
        stream.write4(len(self.records) * 16)
        stream.write(array.array("Q", itertools.chain.from_iterable(self.records)).tobytes())
        stream.finish_record()


_MESSAGE_HEAD = struct.Struct("<BQHIQQ")     # opcode, record length, channel, sequence, log, publish time
_MESSAGE_OPCODE = 0x05


class _FastMessages:
    """mcap.Writer.add_message for a chunked writer with its per-message overhead cut: the Message
    record is packed in one struct call straight into the chunk being filled, with the same
    bookkeeping (statistics, the chunk's time range and message index, chunk finalisation) as
    mcap 1.6's add_message. It works on the writer's private state, so it attaches only where that
    state is as expected (else the writer's own add_message is used)."""

    def __init__(self, writer: Writer, chunk_size: int):
        self.writer = writer
        self.chunk = writer._Writer__chunk_builder
        self.stats = writer._Writer__statistics
        self.finalize = writer._Writer__finalize_chunk
        self.chunk_size = chunk_size

    @classmethod
    def attach(cls, writer: Writer, chunk_size: int) -> "_FastMessages | None":
        try:
            fast = cls(writer, chunk_size)
            chunk = fast.chunk
            ok = (chunk is not None and hasattr(chunk, "record_writer") and hasattr(chunk.record_writer, "_buffer")
                  and hasattr(chunk, "message_indices") and hasattr(fast.stats, "channel_message_counts"))
        except AttributeError:
            return None
        return fast if ok and sys.byteorder == "little" else None

    def add(self, channel_id: int, log_time: int, publish_time: int, sequence: int, data: bytes) -> None:
        stats, chunk = self.stats, self.chunk
        if stats.message_count == 0:
            stats.message_start_time = log_time
        elif log_time < stats.message_start_time:
            stats.message_start_time = log_time
        if log_time > stats.message_end_time:
            stats.message_end_time = log_time
        stats.channel_message_counts[channel_id] += 1
        stats.message_count += 1
        if chunk.num_messages == 0:
            chunk.message_start_time = log_time
        elif log_time < chunk.message_start_time:
            chunk.message_start_time = log_time
        if log_time > chunk.message_end_time:
            chunk.message_end_time = log_time
        buffer = chunk.record_writer._buffer
        index = chunk.message_indices.get(channel_id)
        if not index:
            index = chunk.message_indices[channel_id] = _PackedMessageIndex(channel_id=channel_id, records=[])
        offset = buffer.tell()
        index.records.append((log_time, offset))
        chunk.num_messages += 1
        buffer.write(_MESSAGE_HEAD.pack(_MESSAGE_OPCODE, 22 + len(data), channel_id, sequence, log_time, publish_time))
        buffer.write(data)
        if offset + 31 + len(data) > self.chunk_size:
            self.finalize()
