"""A rogue node in the run's ROS domain (test/rogue_node.py) forges torques, joint states, stop, fault,
report, ready and status messages at the current tick, sends malformed JSON on every handshake topic
and replays the run's own signed messages. Under --on-intrusion warn the run completes, its bag holds
exactly the data of a clean run of the same config, the summary names the rogue and counts what each
receiver ignored; the run key shows up in no command line, environment, log, bag or summary. Under
--on-intrusion fail (the default) the run ends at once with exit 1 naming the rogue."""
from __future__ import annotations

import contextlib
import json
import re
import sys
from pathlib import Path

import pytest
from rogue_node import NAME, Rogue
from ros_support import REPO, OutputReader, end_process, kill_leftovers, private_domain_id, run_bringup, start_bringup

from humanoid_gait import topics as T
from humanoid_gait.nodes import auth
from humanoid_gait.nodes import contract as c

sys.path.insert(0, str(REPO / "scripts"))
from bag_digest import digests  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]

SECONDS = "6"               # paced at 100 Hz: the rogue forges for 600 ticks
RUN = ("--no-viz", "--seconds", SECONDS, "--real-time", "--no-rt-tuning")


def summary_of(out_dir: Path, run: str) -> dict:
    return json.loads((out_dir / f"{run}.summary.json").read_text())


@contextlib.contextmanager
def rogue_run(tmp_path, monkeypatch, run: str, *args: str):
    """Start the rogue, then bringup in its domain: (rogue, process, output reader); both ended after."""
    domain = private_domain_id()
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    rogue = Rogue()
    rogue.start(domain)
    proc = start_bringup(tmp_path, run, *RUN, *args, domain_id=domain)
    out = OutputReader(proc)
    try:
        yield rogue, proc, out
    finally:
        end_process(proc)
        kill_leftovers(out.pids().values())
        rogue.stop()


def intruders_named(summary: dict) -> set[tuple[str, str]]:
    return {(i["kind"], i["topic"]) for i in summary["intruders"] if i["node"] == NAME and i["namespace"] == "/"}


@pytest.mark.fault(group="intrusion", attack="rogue node forging torques, joint states, stop, fault, report, "
                                             "malformed JSON, replays (--on-intrusion warn)")
def test_a_rogue_node_is_named_and_ignored_and_the_bag_equals_a_clean_run(tmp_path, monkeypatch, record_property):
    environ = {}
    with rogue_run(tmp_path, monkeypatch, "rogue", "--on-intrusion", "warn") as (rogue, proc, out):
        line = out.wait_for(rf"{auth.ENV_KEY_FILE}=\S+", 180)
        key_file = Path(re.search(rf"{auth.ENV_KEY_FILE}=(\S+)", line).group(1))
        out.wait_for(r"all \d+ nodes ready", 180)
        key_hex = key_file.read_text().strip()
        for name, pid in out.pids().items():
            try:
                environ[name] = Path(f"/proc/{pid}/environ").read_bytes()
            except OSError:
                pass                                   # already gone: nothing to look at
        rogue.wait(lambda: rogue.ticks_forged > 0, "forging at the run's ticks", 180)
        output = out.finish(300)
    assert proc.returncode == 0, output
    summary = summary_of(tmp_path, "rogue")
    assert summary["ok"], output
    assert not summary["faults"] and not summary["lost"] and not summary["node_failures"]
    # named, in the summary and the printed summary
    assert {("publisher", T.TORQUES.name), ("publisher", T.JOINT_STATES.name), ("publisher", T.STOP.name),
            ("publisher", T.FAULT.name), ("publisher", T.REPORT.name), ("subscriber", T.CLOCK.name)} <= intruders_named(summary)
    assert f"INTRUDER: publisher /{NAME} on {T.TORQUES.name}" in output
    # every receiver ignored the forgeries, counted per kind and claimed sender
    ignored = summary["ignored"]
    assert 0 < ignored["plant"][f"{T.TORQUES.name} from ?"] <= rogue.sent[T.TORQUES.name] + rogue.replayed[T.TORQUES.name]
    for node in (c.CONTROLLER, c.TORQUE, c.RECORDER):
        assert ignored[node][f"{T.JOINT_STATES.name} from ?"] > 0, node
    assert ignored[c.RECORDER][f"{T.TORQUES.name} from ?"] > 0
    for node in (*c.STAGE_NODES, c.RECORDER):
        assert ignored[node][f"{T.STOP.name} from ?"] > 0, node
    assert ignored["bringup"][f"{T.FAULT.name} from {c.TORQUE}"] > 0 and ignored["bringup"][f"{T.FAULT.name} from {c.CONTROLLER}"] > 0
    assert ignored["bringup"][f"{T.REPORT.name} from {c.PLANT}"] > 0 and ignored["bringup"][f"{T.READY.name} from ghost"] > 0
    assert ignored["bringup"][f"{T.STATUS.name} from {c.PLANT}"] > 0          # the replayed status
    assert "ignored messages (not of the run): bringup" in output
    record_property("lost", 0)
    # the bag holds what the run's own nodes published, as a clean run of the same config does
    clean, clean_output = run_bringup(tmp_path, "clean", "--composed", "--no-viz", "--seconds", SECONDS)
    assert clean["ok"] and not clean["intruders"] and not clean["ignored"], clean_output
    got, want = digests(summary["bag"]), digests(clean["bag"])
    assert got == want, {t: (got.get(t), want.get(t)) for t in set(got) | set(want) if got.get(t) != want.get(t)}
    assert summary["ticks"] == clean["ticks"] > 0
    # the key: in no environment (only its file's path), log, bag or summary; the file is gone
    assert len(key_hex) == 2 * auth.KEY_BYTES and not key_file.exists()
    assert environ and all(key_hex.encode() not in env and auth.ENV_KEY_FILE.encode() in env
                           for env in environ.values())
    logs = [p.read_text(errors="replace") for p in (tmp_path / "rogue.logs").glob("*")]
    assert logs and all(key_hex not in text for text in logs)
    assert key_hex not in output and key_hex not in json.dumps(summary)
    assert bytes.fromhex(key_hex) not in Path(summary["bag"]).read_bytes()
    assert key_hex.encode() not in Path(summary["bag"]).read_bytes()


@pytest.mark.fault(group="intrusion", attack="rogue node forging torques, joint states, stop, fault, report, "
                                             "malformed JSON, replays (--on-intrusion fail)")
def test_a_rogue_node_ends_the_run_at_once_naming_it(tmp_path, monkeypatch, record_property):
    with rogue_run(tmp_path, monkeypatch, "caught") as (_, proc, out):
        output = out.finish(300)
    assert proc.returncode == 1, output
    summary = summary_of(tmp_path, "caught")
    assert not summary["ok"] and summary["failure"].startswith("intrusion: foreign "), summary["failure"]
    assert f"/{NAME} on /" in summary["failure"] and summary["on_intrusion"] == "fail"
    assert intruders_named(summary)
    assert "FAILED: intrusion: foreign" in output and f"/{NAME} on " in output
    assert summary["ticks"] < 100 * int(SECONDS)                 # it did not run to its end
    record_property("lost", 0)
