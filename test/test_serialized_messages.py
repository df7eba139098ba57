"""The stages' hand-built CDR (bag/cdr.py, codec .cdr()) against rclpy's own serializer, and the
recorder's fast MCAP message path (bag/writer.py) against mcap's own add_message, read back by rosbags."""
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from humanoid_gait import topics as T
from humanoid_gait.gait.reference import DS_LABELS, SS_LABELS, Reference
from humanoid_gait.model.names import JOINT_NAMES
from humanoid_gait.nodes import codec
from humanoid_gait.nodes import contract as c

ARRAYS = {  # layout name -> (the layout of the topic table, payload shape)
    "phase": (T.PHASE_LAYOUT, (1,)),
    "key_points": (T.KEY_POINTS_LAYOUT, (6, 3)),
    "key_point_states": (T.KEY_POINT_STATES_LAYOUT, (2, 6, 3)),
    "joint_vector": (T.JOINT_VECTOR_LAYOUT, (12,)),
}


def _same_array_message(a: Float64MultiArray, b: Float64MultiArray) -> bool:
    return ([(d.label, d.size, d.stride) for d in a.layout.dim] == [(d.label, d.size, d.stride) for d in b.layout.dim]
            and a.layout.data_offset == b.layout.data_offset and list(a.data) == list(b.data))


@pytest.mark.parametrize("name", sorted(ARRAYS))
def test_array_bytes_read_back_by_rclpy_and_decode_like_the_message(name, rng):
    layout, shape = ARRAYS[name]
    enc = codec.ArrayCodec(layout)
    values = rng.integers(0, 4, shape).astype(float) if name == "phase" else rng.normal(size=shape)
    data, carried = enc.cdr(17, 0.17, values)
    assert _same_array_message(deserialize_message(data, Float64MultiArray), enc.encode(17, 0.17, values))
    decoder = codec.array_decoder(layout)
    assert decoder.fast(data) is not None                 # our own bytes take the fast way
    foreign = serialize_message(enc.encode(17, 0.17, values))
    for got in (decoder(data), decoder(foreign), codec.checked(enc.encode(17, 0.17, values), layout)):
        tick, t, payload, _ = got
        assert tick == 17 and t == 0.17
        np.testing.assert_array_equal(payload, values)
    assert np.isfinite(carried).all() and carried.size >= values.size


def test_a_nan_takes_the_slow_way_and_is_rejected_with_the_same_message():
    enc = codec.ArrayCodec(T.KEY_POINTS_LAYOUT)
    values = np.ones((6, 3))
    values[2, 1] = np.nan
    data = serialize_message(enc.encode(3, 0.03, values))
    decoder = codec.array_decoder(T.KEY_POINTS_LAYOUT)
    assert decoder.fast(data) is None
    with pytest.raises(codec.BadMessage) as from_bytes:
        decoder(data)
    with pytest.raises(codec.BadMessage) as from_message:
        codec.checked(enc.encode(3, 0.03, values), T.KEY_POINTS_LAYOUT)
    assert str(from_bytes.value) == str(from_message.value)


@pytest.mark.parametrize("labels", [SS_LABELS, DS_LABELS])
def test_reference_bytes_round_trip(labels, rng):
    refs = codec.ReferenceCodec()
    n = len(labels)
    ref = Reference(1 if labels == SS_LABELS else 0, tuple(labels), rng.normal(size=n), rng.normal(size=n), 0.02)
    data, _ = refs.cdr(5, 0.05, ref)
    assert _same_array_message(deserialize_message(data, Float64MultiArray), refs.encode(5, 0.05, ref))
    for msg in (data, serialize_message(refs.encode(5, 0.05, ref))):
        tick, t, back = codec.ReferenceCodec.decode(msg)
        assert (tick, t, back.phase, back.labels, back.dt) == (5, 0.05, ref.phase, tuple(labels), 0.02)
        np.testing.assert_array_equal(back.p_des, ref.p_des)
        np.testing.assert_array_equal(back.v_des, ref.v_des)


def test_joint_state_bytes_round_trip(rng):
    joints = codec.JointStateCodec(c.TickClock(0.01))
    q, qd = rng.normal(size=12), rng.normal(size=12)
    data, _ = joints.cdr(250, q, qd)
    msg = deserialize_message(data, JointState)
    assert list(msg.name) == list(JOINT_NAMES) and msg.header.stamp.sec == 2
    assert list(msg.position) == q.tolist() and list(msg.velocity) == qd.tolist() and list(msg.effort) == []
    for m in (data, serialize_message(joints.encode(250, q, qd)), joints.encode(250, q, qd)):
        tick, q2, qd2 = joints.decode(m)
        assert tick == 250
        np.testing.assert_array_equal(q2, q)
        np.testing.assert_array_equal(qd2, qd)


def test_fast_mcap_messages_equal_mcaps_own_add_message(tmp_path):
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader

    from humanoid_gait.bag.writer import RawMcapWriter
    enc = codec.ArrayCodec(T.KEY_POINTS_LAYOUT)
    clock = codec.JointStateCodec(c.TickClock(0.01))
    rng = np.random.default_rng(1)
    written = []
    for fast in (True, False):
        w = RawMcapWriter(tmp_path / f"{fast}.mcap", chunk_size=4096)       # several chunks
        assert (w._fast is not None) is True                                # attached under the pinned mcap
        if not fast:
            w._fast = None
        w.add_topic("/plant/key_points", "std_msgs/msg/Float64MultiArray")
        w.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        write_points = w.writer_for("/plant/key_points")
        for k in range(300):
            write_points(enc.cdr(k, k * 0.01, rng.normal(size=(6, 3)))[0], k * 10_000_000)
            w.write("/joint_states", clock.cdr(k, rng.normal(size=12), rng.normal(size=12))[0], k * 10_000_000 + 1)
        written.append(w.close())
        rng = np.random.default_rng(1)
    summaries, contents = [], []
    for path in written:
        with open(path, "rb") as f:
            s = make_reader(f).get_summary()
        summaries.append((s.statistics.message_count, dict(s.statistics.channel_message_counts),
                          s.statistics.message_start_time, s.statistics.message_end_time, len(s.chunk_indexes)))
        with AnyReader([path]) as reader:
            contents.append([(conn.topic, t, bytes(raw)) for conn, t, raw in reader.messages()])
    assert summaries[0] == summaries[1] and summaries[0][0] == 600 and summaries[0][4] > 3
    assert contents[0] == contents[1] and len(contents[0]) == 600
