"""Damaged and foreign bags: a flipped byte inside a chunk is damage (its chunk is skipped and named, the
rest is read unchanged), an MCAP of another program is one line and exit 2 in replay, analyze and
compare, and analyze and compare work on the bags of failed runs (marking where and why they failed).
The damaged-file cases use bags written here with the project's writer; the failed runs are real."""
from __future__ import annotations

import json
import struct

import numpy as np
import pytest

from ros_support import REPO, end_process, start_bringup

from humanoid_gait.bag.reader import BagError, raw_messages, read_bag

def bag_fault(attack: str):
    return pytest.mark.fault(group="bags", attack=attack)


def write_bag(path, compression: str, n: int = 400, chunk_size: int = 2048):
    """n Float64MultiArray messages on one topic, in chunks of about `chunk_size` bytes: {log time: data}."""
    from mcap.writer import CompressionType
    from rosbags.typesys import Stores, get_typestore

    from humanoid_gait.bag.writer import RawMcapWriter
    store = get_typestore(Stores.ROS2_JAZZY)
    Array, Layout = store.types["std_msgs/msg/Float64MultiArray"], store.types["std_msgs/msg/MultiArrayLayout"]
    writer = RawMcapWriter(path, compression=CompressionType[compression], chunk_size=chunk_size)
    writer.add_topic("/plant/loop_error", "std_msgs/msg/Float64MultiArray")
    sent = {}
    for k in range(n):
        data = store.serialize_cdr(Array(layout=Layout(dim=[], data_offset=0),
                                         data=np.array([k, 0.01 * k, np.sin(k)], dtype=np.float64)),
                                   "std_msgs/msg/Float64MultiArray")
        writer.write("/plant/loop_error", bytes(data), 10_000_000 * k)
        sent[10_000_000 * k] = bytes(data)
    writer.close()
    return sent


def chunks(path) -> list[tuple[int, int, int]]:
    """(record start, records start, records end) of every chunk record of the file."""
    data = path.read_bytes()
    out, pos = [], 8
    while pos + 9 <= len(data):
        opcode, length = data[pos], struct.unpack_from("<Q", data, pos + 1)[0]
        if opcode == 0x06:
            body = pos + 9
            (n,) = struct.unpack_from("<I", data, body + 28)      # compression string length
            records = body + 28 + 4 + n + 8
            out.append((pos, records, body + length))
        if opcode == 0x02:
            break
        pos += 9 + length
    return out


@pytest.mark.parametrize("compression", [
    pytest.param(c, id=c, marks=bag_fault(f"one flipped byte inside a chunk ({c.lower()} compression)"))
    for c in ("NONE", "ZSTD", "LZ4")])
def test_one_flipped_byte_inside_a_chunk_is_damage_not_data(tmp_path, compression):
    bag = tmp_path / "run.mcap"
    sent = write_bag(bag, compression)
    assert read_bag(bag).check.ok
    found = chunks(bag)
    assert len(found) >= 5
    start, records, end = found[len(found) // 2]
    data = bytearray(bag.read_bytes())
    data[(records + end) // 2] ^= 0x01                                   # one bit of one byte
    bag.write_bytes(bytes(data))
    contents = read_bag(bag)
    check = contents.check
    assert not check.ok and not check.complete and check.lost_chunks == 1, check.describe()
    assert f"a corrupt chunk at bytes {start}-{end} was skipped" in check.describe()
    assert 0 < check.messages < len(sent)
    raw, _ = raw_messages(bag)
    assert len(raw) == check.messages and all(r.data == sent[r.log_time] for r in raw)   # nothing changed
    lost = set(sent) - {r.log_time for r in raw}
    assert lost and max(lost) - min(lost) == 10_000_000 * (len(lost) - 1)               # one run of messages


@bag_fault("chunk CRC field overwritten")
def test_a_wrong_chunk_crc_is_damage(tmp_path):
    bag = tmp_path / "run.mcap"
    sent = write_bag(bag, "ZSTD")
    start, _, end = chunks(bag)[1]
    data = bytearray(bag.read_bytes())
    data[start + 9 + 24] ^= 0xFF                                           # the chunk's uncompressed CRC
    bag.write_bytes(bytes(data))
    check = read_bag(bag).check
    assert check.lost_chunks == 1 and "was skipped" in check.describe() and check.messages < len(sent)


def foreign_mcap(path):
    """An MCAP as another program writes it: JSON schemas and JSON messages."""
    from mcap.writer import Writer
    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start(profile="", library="some other program")
        schema = writer.register_schema(name="Pose", encoding="jsonschema",
                                        data=json.dumps({"type": "object"}).encode())
        channel = writer.register_channel(topic="/pose", message_encoding="json", schema_id=schema)
        for k in range(20):
            writer.add_message(channel, log_time=k * 1000, publish_time=k * 1000,
                               data=json.dumps({"x": k}).encode())
        writer.finish()
    return path


def one_line(capsys) -> str:
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1, err
    return err[0]


@bag_fault("MCAP of another program (JSON messages)")
def test_an_mcap_of_another_program_is_one_line_and_exit_2(tmp_path, capsys):
    from humanoid_gait.bag.report import analyze_main, compare_main
    from humanoid_gait.replay import main as replay_main
    other = foreign_mcap(tmp_path / "other.mcap")
    with pytest.raises(BagError, match="not a humanoid_gait bag: 1 of 1 topics hold jsonschema/json messages"):
        read_bag(other)
    ours = tmp_path / "ours.mcap"
    write_bag(ours, "ZSTD")
    for main, prog, argv in ((analyze_main, "analyze", [str(other), "--no-gif", "--quiet"]),
                             (compare_main, "compare", [str(other), str(ours), "--quiet"]),
                             (compare_main, "compare", [str(ours), str(other), "--quiet"]),
                             (replay_main, "replay", [str(other), "--quiet"])):
        assert main(argv) == 2
        line = one_line(capsys)
        assert line.startswith(f"{prog}: ") and "not a humanoid_gait" in line, line
    assert not (tmp_path / "other-analysis").exists() or not any((tmp_path / "other-analysis").iterdir())


@bag_fault("ROS 2 bag without a run's topics")
def test_a_ros2_bag_that_is_no_run_is_exit_2_in_analyze(tmp_path, capsys):
    from humanoid_gait.bag.report import analyze_main
    bag = tmp_path / "ours.mcap"
    write_bag(bag, "NONE")
    assert analyze_main([str(bag), "--no-gif", "--quiet"]) == 2
    assert "no /joint_states messages; not a humanoid_gait run bag" in one_line(capsys)


# --- the bags of failed runs (ROS) -------------------------------------------------------------------
THESIS = REPO / "config" / "thesis.yaml"


@pytest.fixture(scope="module")
def failed_bag(tmp_path_factory):
    """A composed run of the thesis gait that ends in a numerical failure (a joint speed limit it
    exceeds in its first single support): (bag, summary)."""
    out = tmp_path_factory.mktemp("failed")
    proc = start_bringup(out, "diverge", "--composed", "--no-viz", "--quiet", "--walker-config", str(THESIS),
                         "simulation.max_joint_speed:=2.0")
    try:
        output, _ = proc.communicate(timeout=600)
    finally:
        end_process(proc)
    assert proc.returncode == 1, output
    summary = json.loads((out / "diverge.summary.json").read_text())
    assert not summary["ok"] and "numerical failure" in summary["failure"], summary
    return out / "diverge.mcap", summary


@pytest.mark.ros
@pytest.mark.slow
@bag_fault("analyze and compare a run ended by a numerical failure")
def test_analyze_and_compare_work_on_a_failed_runs_bag(failed_bag, tmp_path, capsys):
    from humanoid_gait.bag.report import analyze_main, compare_main
    bag, summary = failed_bag
    assert analyze_main([str(bag), "--out", str(tmp_path / "a"), "--no-gif", "--quiet"]) == 0
    err = capsys.readouterr().err
    assert "the run failed after tick 19 (t = 0.19 s" in err and "numerical failure: tick 20" in err, err
    metrics = json.loads((tmp_path / "a" / "metrics.json").read_text())
    assert metrics["failure"]["last_tick"] == metrics["ticks"] - 1 and "numerical failure" in metrics["failure"]["reason"]
    assert "torque_Nm" in metrics and (tmp_path / "a" / "fig5_01_O1_trajectory.png").is_file()
    assert compare_main([str(bag), str(bag), "--out", str(tmp_path / "c"), "--quiet"]) == 0
    table = (tmp_path / "c" / "compare.md").read_text()
    assert "| failed after | s |" in table and (tmp_path / "c" / "compare_torques.png").is_file()


@pytest.mark.ros
@pytest.mark.slow
@bag_fault("analyze a recording cut mid-way (recorder killed)")
def test_analyze_works_on_a_recording_cut_mid_way(failed_bag, tmp_path, capsys):
    from humanoid_gait.bag.report import analyze_main
    bag, _ = failed_bag
    from mcap.writer import CompressionType

    from humanoid_gait.bag.reader import read_metadata
    from humanoid_gait.bag.writer import METADATA_NAME, RawMcapWriter
    # the run's messages and config in 8 KiB chunks, as a recorder writes them until it is killed
    raw, _ = raw_messages(bag)
    chunked = tmp_path / "chunked.mcap"
    writer = RawMcapWriter(chunked, compression=CompressionType.ZSTD, chunk_size=8192)
    writer.add_metadata(METADATA_NAME, read_metadata(bag)[0][METADATA_NAME])
    for record in raw:
        writer.add_topic(record.topic, record.type_name)
    for record in raw:
        writer.write(record.topic, record.data, record.log_time)
    writer.close()
    part = tmp_path / "killed.mcap.part"
    _, records, end = chunks(chunked)[-2]                    # cut inside a chunk: no end, no run reports
    part.write_bytes(chunked.read_bytes()[: (records + end) // 2])
    assert analyze_main([str(part), "--out", str(tmp_path / "k"), "--no-gif", "--quiet"]) == 0
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and "the file ends early" in err[0], err
    metrics = json.loads((tmp_path / "k" / "metrics.json").read_text())
    assert not metrics["bag_complete"] and metrics["failure"]["reason"].startswith("the recording ends early")
