"""Reading damaged bags: truncated, corrupt, empty and non-MCAP files are said so plainly, and whatever is
readable is read (and how much is reported). Made from a real short bag of a composed run."""
from __future__ import annotations

import warnings

import pytest

from ros_support import run_bringup

from humanoid_gait.bag.reader import (BagError, BagWarning, open_bag, raw_messages, read_bag, read_messages)

pytestmark = pytest.mark.ros


@pytest.fixture(scope="module")
def real_bag(tmp_path_factory):
    """A real bag (composed run, 80 ticks) and the same messages re-chunked into 8 KiB chunks, so that a
    cut or a flipped byte hits one chunk of many."""
    from humanoid_gait.bag.writer import RawMcapWriter
    from mcap.writer import CompressionType
    out = tmp_path_factory.mktemp("reader")
    summary, _ = run_bringup(out, "short", "--composed", "--no-viz", "--max-ticks", "80")
    bag = out / "short.mcap"
    raw, check = raw_messages(bag)
    assert check.ok
    chunked = RawMcapWriter(out / "chunked.mcap", compression=CompressionType.ZSTD, chunk_size=8192)
    for record in raw:
        chunked.add_topic(record.topic, record.type_name)
    for record in raw:
        chunked.write(record.topic, record.data, record.log_time)
    chunked.close()
    return summary, bag, out / "chunked.mcap"


def cut(src, dst, size):
    dst.write_bytes(src.read_bytes()[:size])
    return dst


def test_a_complete_bag_reads_completely(real_bag):
    summary, bag, chunked = real_bag
    for path in (bag, chunked):
        contents = read_bag(path)
        assert contents.check.ok and contents.check.describe().endswith("; the file is complete")
        assert {t: len(v) for t, v in contents.messages.items()} == {t: n for t, n in summary["published"].items() if n}
    with warnings.catch_warnings():
        warnings.simplefilter("error")               # no warning for an intact bag
        read_messages(bag, ["/joint_states"])


@pytest.mark.parametrize("content,fragment", [
    (b"", "the file is empty (0 bytes), not a bag"),
    (b"walker: 56 kg\nheight: 1.60 m\n", "not an MCAP file (text, starts with b'walker: 56 kg"),
    (b"SQLite format 3\x00" + bytes(100), "a SQLite file (a rosbag2 .db3 bag?), not MCAP"),
    (b"\x00\x01\x02\xff" * 10, "not an MCAP file (binary data"),
    (b"\x89MCA", "truncated to 4 bytes, inside the MCAP magic"),
])
def test_files_that_are_no_bag_are_said_so(tmp_path, content, fragment):
    path = tmp_path / "x.mcap"
    path.write_bytes(content)
    for read in (read_bag, open_bag, read_messages):
        with pytest.raises(BagError) as err:
            read(path)
        assert fragment in str(err.value)
    with pytest.raises(BagError, match="no such file"):
        read_bag(tmp_path / "missing.mcap")


def test_a_truncated_bag_gives_what_it_holds(real_bag, tmp_path):
    summary, _, chunked = real_bag
    full = read_bag(chunked)
    total, size = full.check.messages, chunked.stat().st_size
    stamps = [t for t, _ in full.messages["/joint_states"]]
    previous = 0
    for fraction in (0.2, 0.4, 0.6):
        part = cut(chunked, tmp_path / f"cut-{fraction}.mcap.part", int(size * fraction))
        contents = read_bag(part)
        check = contents.check
        assert check.truncated and not check.ok
        assert previous <= check.messages < total                  # more of the file, more messages
        previous = check.messages
        text = check.describe()
        assert text.startswith(f"read {check.messages} messages (t = 0.00-") and "the file ends early (truncated" in text
        got = [t for t, _ in contents.messages.get("/joint_states", [])]
        assert got == stamps[:len(got)]                            # a prefix of the run, nothing invented
        with pytest.warns(BagWarning, match="the file ends early"):
            read_messages(part)
    assert previous > total // 3


def first_chunk(path) -> tuple[int, int]:
    """(offset, length) of the first chunk record of an MCAP file."""
    import struct
    data, pos = path.read_bytes(), 8
    while data[pos] != 0x06:
        pos += 9 + struct.unpack_from("<Q", data, pos + 1)[0]
    return pos, struct.unpack_from("<Q", data, pos + 1)[0]


def chunk_at(path, near: int) -> tuple[int, int]:
    """(offset, length) of the chunk record of an MCAP file nearest to byte `near`."""
    import struct
    data, pos, chunks = path.read_bytes(), 8, []
    while pos + 9 <= len(data) and data[pos] != 0x02:
        length = struct.unpack_from("<Q", data, pos + 1)[0]
        if data[pos] == 0x06:
            chunks.append((pos, length))
        pos += 9 + length
    return min(chunks, key=lambda c: abs(c[0] + c[1] // 2 - near))


def test_a_bag_cut_inside_its_first_chunk_is_read_from_the_chunk_start(real_bag, tmp_path):
    _, bag, _ = real_bag
    start, length = first_chunk(bag)
    contents = read_bag(cut(bag, tmp_path / "half.mcap", start + length * 3 // 4))
    assert 0 < contents.check.messages and "messages recovered from its beginning" in contents.check.describe()
    with pytest.raises(BagError, match="no message could be read: the file ends early"):
        read_bag(cut(bag, tmp_path / "head.mcap", 100))


def test_a_corrupt_chunk_is_skipped_and_reported(real_bag, tmp_path):
    _, _, chunked = real_bag
    full = read_bag(chunked)
    data = bytearray(chunked.read_bytes())
    start, length = chunk_at(chunked, len(data) // 2)         # flip bytes inside a chunk in the middle
    middle = start + 9 + length // 2
    for offset in range(middle, middle + 64, 8):
        data[offset] ^= 0xA5
    flipped = tmp_path / "flipped.mcap"
    flipped.write_bytes(bytes(data))
    contents = read_bag(flipped)
    check = contents.check
    assert not check.ok and check.lost_chunks >= 1
    assert "a corrupt chunk at bytes" in check.describe() and "was skipped" in check.describe()
    assert 0 < check.messages < full.check.messages


def test_damage_after_the_data_loses_no_message(real_bag, tmp_path):
    _, _, chunked = real_bag
    full = read_bag(chunked).check.messages
    data = chunked.read_bytes()
    contents = read_bag(cut(chunked, tmp_path / "nosummary.mcap", len(data) - 40))
    assert contents.check.messages == full
    assert "in the summary section: every message was read" in contents.check.describe()
    raw, check = raw_messages(tmp_path / "nosummary.mcap", ["/joint_states"])
    assert len(raw) == len(read_bag(chunked).messages["/joint_states"]) and not check.ok
