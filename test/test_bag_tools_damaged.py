"""`humanoid-gait analyze` / `compare` / `replay` on damaged bags, and the plant's joint wrenches in a bag.

Damaged files are made from a real bag (the session's opc_bag: two gait cycles, composed, visualizer on):
cut at ~50 % and ~90 % (truncated), bytes flipped inside a chunk in the middle (corrupt), empty, text.
The tools say so in one plain line on stderr; a file with nothing readable exits 2; of a damaged one
the readable part is used (analyze: metrics of fewer ticks; replay: every message read is republished).

The joint wrenches (/plant/joint_wrench/<joint>, /plant/joint_points) obey Newton's third law across
the walker's contact with the ground: at every tick the ground reaction topics equal what the ankle of
the welded foot (minus the foot's weight) and the welded toe carry, computed here from the bag with
rosbags alone.
"""
from __future__ import annotations

import json
import struct
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from ros_support import REPO, end_process, private_domain_id, ros_env

pytestmark = pytest.mark.ros

JOINTS = ("left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle", "left_toe", "right_toe")
FLAT = {0: "left", 1: "left", 2: "right", 3: "right"}      # the welded (flat) foot of each phase
OTHER = {"left": "right", "right": "left"}


def chunk_offsets(data: bytes) -> list[tuple[int, int]]:
    """(offset, length) of every chunk record of an MCAP file."""
    out, pos = [], 8
    while pos + 9 <= len(data):
        opcode, (length,) = data[pos], struct.unpack_from("<Q", data, pos + 1)
        if opcode == 0x06:
            out.append((pos, length))
        if opcode == 0x02:
            break
        pos += 9 + length
    return out


@pytest.fixture(scope="module")
def damaged(opc_bag, tmp_path_factory):
    """{kind: path} of damaged copies of a real bag, and the bag's summary."""
    summary, bag = opc_bag
    out = tmp_path_factory.mktemp("damaged")
    data = bag.read_bytes()
    files = {"cut50": data[:len(data) // 2], "cut90": data[:len(data) * 9 // 10], "empty": b"",
             "text": b"walker: 56 kg\nthis is no bag\n"}
    chunks = chunk_offsets(data)
    assert len(chunks) >= 3
    start, length = chunks[len(chunks) // 2]
    flipped = bytearray(data)
    for offset in range(start + length // 2, start + length // 2 + 64, 8):   # inside the chunk's compressed data
        flipped[offset] ^= 0xA5
    files["corrupt"] = bytes(flipped)
    paths = {}
    for kind, content in files.items():
        paths[kind] = out / (f"{kind}.mcap.part" if kind.startswith("cut") else f"{kind}.mcap")
        paths[kind].write_bytes(content)
    return summary, bag, paths


def readable(path) -> Counter:
    from humanoid_gait.bag.reader import raw_messages
    return Counter(r.topic for r in raw_messages(path)[0])


def err_lines(capsys) -> list[str]:
    return [line for line in capsys.readouterr().err.splitlines() if line.strip()]


@pytest.mark.parametrize("kind,fragment", [("empty", "the file is empty (0 bytes), not a bag"),
                                           ("text", "not an MCAP file (text, starts with b'walker: 56 kg")])
def test_files_with_nothing_readable_are_one_line_and_exit_2(damaged, tmp_path, capsys, kind, fragment):
    from humanoid_gait.cli import main
    _, bag, paths = damaged
    path = paths[kind]
    head = tmp_path / "head.mcap"
    head.write_bytes(bag.read_bytes()[:100])               # cut inside the first record: nothing to read
    for target, expected in ((path, fragment), (head, "no message could be read: the file ends early")):
        for argv, prefix in ((["analyze", str(target), "--out", str(tmp_path / "a"), "--quiet", "--no-gif"], "analyze: "),
                             (["compare", str(bag), str(target), "--out", str(tmp_path / "c"), "--quiet"], "compare: "),
                             (["replay", str(target), "--quiet"], "replay: ")):
            assert main(argv) == 2, argv
            lines = err_lines(capsys)
            assert len(lines) == 1 and lines[0].startswith(prefix + str(target)) and expected in lines[0], lines
    assert not (tmp_path / "a" / "metrics.json").exists()


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["cut50", "corrupt"])
def test_analyze_uses_the_readable_part_of_a_damaged_bag(damaged, tmp_path, capsys, kind):
    from humanoid_gait.cli import main
    summary, _, paths = damaged
    path = paths[kind]
    assert main(["analyze", str(path), "--out", str(tmp_path), "--quiet", "--no-gif"]) == 0
    lines = err_lines(capsys)
    assert len(lines) == 1 and lines[0].startswith(f"warning: {path}: read "), lines
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    ticks = metrics["ticks"]
    if kind == "cut50":
        assert "of ? messages (t = 0.00-" in lines[0] and "the file ends early (truncated" in lines[0]
        assert 0.3 * summary["ticks"] < ticks < 0.7 * summary["ticks"]
        assert metrics["stop_reason"] == ""                  # the run's end report was in the lost part
    else:
        from humanoid_gait.bag.rows import TOPICS
        stated = sum(n for t, n in summary["published"].items() if t in TOPICS)
        assert f" of {stated} messages" in lines[0] and "a corrupt chunk at bytes" in lines[0]
        assert 0.5 * summary["ticks"] < ticks < summary["ticks"]
    assert metrics["bag_complete"] is False and metrics["bag_read"] in lines[0]
    assert metrics["config_from_bag"] is True and metrics["mass_kg"] == 56.0     # the config metadata survived
    assert len((tmp_path / "ticks.csv").read_text().splitlines()) == ticks + 1
    assert any(tmp_path.glob("fig5_01*.png")) and (tmp_path / "fig_contact.png").exists()


def run_replay(path, domain: int, *args: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "humanoid_gait.cli", "replay", str(path), "--domain-id", str(domain), "--rate", "0",
           "--quiet", *args]
    return subprocess.Popen(cmd, cwd=REPO, env=ros_env(domain), stdin=subprocess.DEVNULL,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def test_replay_republishes_the_readable_part_of_a_truncated_bag(damaged, tmp_path):
    from test_replay import Listener
    from humanoid_gait.bag.reader import raw_messages
    _, _, paths = damaged
    path = paths["cut50"]
    raw, _ = raw_messages(path)
    expected = dict(Counter(r.topic for r in raw))
    domain = private_domain_id()
    listener = Listener(domain, {r.topic: r.type_name for r in raw})
    proc = run_replay(path, domain, "--wait-subscribers", "1", "--summary-json", str(tmp_path / "replay.json"))
    try:
        listener.spin_until(lambda: listener.counts() == expected, proc, time.monotonic() + 120)
        output, _ = proc.communicate(timeout=60)
    finally:
        end_process(proc)
        listener.close()
    assert proc.returncode == 0, output
    assert listener.counts() == expected
    result = json.loads((tmp_path / "replay.json").read_text())
    assert result["published"] == expected and result["bag_complete"] is False
    warning = [line for line in output.splitlines() if line.startswith("replay: warning:")]
    assert len(warning) == 1 and f"read {len(raw)} of ? messages" in warning[0] and result["bag_read"] in warning[0]


@pytest.mark.parametrize("kind", ["cut90", "corrupt"])
def test_replay_of_other_damage_publishes_what_is_readable(damaged, tmp_path, kind):
    _, _, paths = damaged
    path = paths[kind]
    proc = run_replay(path, private_domain_id(), "--summary-json", str(tmp_path / "replay.json"))
    try:
        output, _ = proc.communicate(timeout=120)
    finally:
        end_process(proc)
    assert proc.returncode == 0, output
    result = json.loads((tmp_path / "replay.json").read_text())
    expected = readable(path)
    assert result["published"] == {t: n for t, n in expected.items()} and result["bag_complete"] is False
    assert "replay: warning:" in output and ("the file ends early" if kind == "cut90" else "a corrupt chunk") in output


# --- joint wrenches -----------------------------------------------------------------------------------
def bag_topics(path, topics) -> dict[str, dict[int, object]]:
    """{topic: {tick: message}} straight from the bag with rosbags."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    out: dict[str, dict[int, object]] = {t: {} for t in topics}
    with AnyReader([Path(path)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for conn, log_time, raw in reader.messages(connections=[c for c in reader.connections if c.topic in topics]):
            out[conn.topic][log_time // 10_000_000] = reader.deserialize(raw, conn.msgtype)
    return out


def vec(v) -> np.ndarray:
    return np.array([v.x, v.y, v.z])


def test_joint_wrenches_obey_newtons_third_law_at_the_ground(opc_bag):
    from humanoid_gait.bag.rows import bag_config
    from humanoid_gait.sim import build_model
    summary, bag = opc_bag
    wrench_topics = [f"/plant/joint_wrench/{j}" for j in JOINTS]
    ground_topics = ["/plant/ground_wrench/left", "/plant/ground_wrench/right"]
    msgs = bag_topics(bag, ["/gait/phase", "/plant/joint_points", "/plant/ground_cop"] + wrench_topics + ground_topics)
    model = build_model(bag_config(bag)[0])
    g_vec = np.array([0.0, 0.0, -model.params.gravity])
    foot_mass = {"left": model.bodies[10].mass, "right": model.bodies[11].mass}
    ticks = sorted(msgs["/plant/joint_points"])
    assert len(ticks) == summary["ticks"] == len(msgs["/plant/ground_cop"])
    for topic in wrench_topics + ground_topics:
        assert set(msgs[topic]) <= set(ticks), topic
    for joint, topic in zip(JOINTS, wrench_topics):            # a frame at the joint point, world axes
        assert {m.header.frame_id for m in msgs[topic].values()} == {joint}, topic
    checked = Counter()
    for k in ticks:
        phase = int(np.asarray(msgs["/gait/phase"][k].data)[2])
        flat, other = FLAT[phase], OTHER[FLAT[phase]]
        ds = phase in (0, 2)
        data = np.asarray(msgs["/plant/joint_points"][k].data)
        points = data[int(msgs["/plant/joint_points"][k].layout.data_offset):].reshape(8, 3)
        cop = np.asarray(msgs["/plant/ground_cop"][k].data)[2:].reshape(2, 3)
        present = {j for j in JOINTS if k in msgs[f"/plant/joint_wrench/{j}"]}
        # every joint of the phase, and no other: hips, knees, ankles; the welded (pivoting) toe in DS
        assert present == set(JOINTS[:6]) | ({f"{other}_toe"} if ds else set()), (k, phase, present)
        assert np.isfinite(points[[JOINTS.index(j) for j in present]]).all()
        assert np.isnan(points[[JOINTS.index(j) for j in set(JOINTS) - present]]).all()
        assert set(s for s in ("left", "right") if k in msgs[f"/plant/ground_wrench/{s}"]) == ({flat, other} if ds else {flat})

        # the welded foot: ground on foot + shank on foot (the ankle wrench) + weight = 0
        ankle = msgs[f"/plant/joint_wrench/{flat}_ankle"][k].wrench
        ground = msgs[f"/plant/ground_wrench/{flat}"][k].wrench
        f_ground = -vec(ankle.force) - foot_mass[flat] * g_vec
        np.testing.assert_allclose(vec(ground.force), f_ground, atol=1e-7)
        # moments about the vertical: the weight has none, so the ground's about the CoP follows
        o = points[JOINTS.index(f"{flat}_ankle")]
        i = ("left", "right").index(flat)
        m_cop_z = -ankle.torque.z + np.cross(o - cop[i], f_ground)[2]
        assert vec(ground.torque)[2] == pytest.approx(m_cop_z, abs=1e-7)
        checked["ankle"] += 1
        if ds:
            # the welded toe is massless: the ground's wrench on it is minus the foot's, moved to the CoP
            toe = msgs[f"/plant/joint_wrench/{other}_toe"][k].wrench
            ground = msgs[f"/plant/ground_wrench/{other}"][k].wrench
            f_toe = -vec(toe.force)
            p = points[JOINTS.index(f"{other}_toe")]
            i = ("left", "right").index(other)
            np.testing.assert_allclose(vec(ground.force), f_toe, atol=1e-7)
            np.testing.assert_allclose(vec(ground.torque), -vec(toe.torque) + np.cross(p - cop[i], f_toe), atol=1e-6)
            checked["toe"] += 1
    assert checked["ankle"] == len(ticks) and checked["toe"] > 40
    # every published joint wrench was recorded, the toes on their double-support ticks only
    for topic in wrench_topics + ["/plant/joint_points"]:
        assert summary["recorded"][topic] == summary["published"][topic] == len(msgs[topic]), topic
