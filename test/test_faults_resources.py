"""Where a run writes: a missing, file-typed or read-only bag directory, a bag path that is a
directory, an existing bag and an unwritable summary are refused with exit 2 before anything starts
(bringup.main returns before any process or ROS participant exists); --overwrite replaces a bag; a
full disk (a small tmpfs, mounted where this machine permits, else the test is skipped) stops the run
at a tick boundary with the partial bag named, exit 1 and "no space left on device" (where no tmpfs can
be mounted, the bag writer's injected ENOSPC stands in for it)."""
from __future__ import annotations

import contextlib
import json
import subprocess
from pathlib import Path

import pytest

from ros_support import (OutputReader, end_process, kill_leftovers, private_domain_id, ros_env, run_bringup,
                         start_bringup)

from humanoid_gait import bringup
from humanoid_gait.bag.reader import open_bag
from humanoid_gait.bag.writer import TEST_ENOSPC_ENV


def run_main(capsys, *args):
    # a domain no other run holds: the existing-bag check comes after the domain's lock
    code = bringup.main(["--domain-id", str(private_domain_id()), "--quiet", "--run-name", "r", *args])
    out = capsys.readouterr()
    return code, out.out + out.err


def mount_tmpfs(directory: Path, *options: str) -> bool:
    directory.mkdir(parents=True, exist_ok=True)
    try:
        done = subprocess.run(["mount", "-t", "tmpfs", "-o", ",".join(options), "tmpfs", str(directory)],
                              capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return done.returncode == 0


@contextlib.contextmanager
def tmpfs(directory: Path, *options: str):
    """A tmpfs mounted at `directory` for the block (skips the test where mounting is not permitted);
    always unmounted."""
    if not mount_tmpfs(directory, *options):
        pytest.skip("cannot mount a tmpfs here")
    try:
        yield directory
    finally:
        subprocess.run(["umount", "-l", str(directory)], check=False)


@contextlib.contextmanager
def full_disk(directory: Path, size: int, how: str):
    """(bag directory, extra environment): "tmpfs", a tmpfs of `size` bytes (skipped where mounting is
    not permitted); "injected", a plain directory and the writer's ENOSPC after `size` bytes
    (bag.writer.TEST_ENOSPC_ENV)."""
    if how == "injected":
        directory.mkdir(parents=True, exist_ok=True)
        yield directory, {TEST_ENOSPC_ENV: str(size)}
        return
    if not mount_tmpfs(directory, f"size={size}"):
        pytest.skip("cannot mount a tmpfs here")
    try:
        yield directory, {}
    finally:
        subprocess.run(["umount", "-l", str(directory)], check=False)


def assert_refused(code, out, message):
    assert code == 2, out
    assert message in out and "Traceback" not in out and "started" not in out, out


@pytest.mark.fault(group="resources", attack="bag directory missing")
def test_a_missing_bag_directory_is_refused(tmp_path, capsys):
    code, out = run_main(capsys, "--bag-dir", str(tmp_path / "nowhere"))
    assert_refused(code, out, f"--bag-dir {tmp_path / 'nowhere'}: the directory does not exist")
    assert not (tmp_path / "nowhere").exists()


@pytest.mark.fault(group="resources", attack="bag directory is a file")
def test_a_bag_directory_that_is_a_file_is_refused(tmp_path, capsys):
    (tmp_path / "f").write_text("x")
    code, out = run_main(capsys, "--bag-dir", str(tmp_path / "f"))
    assert_refused(code, out, f"--bag-dir {tmp_path / 'f'}: not a directory")


@pytest.mark.fault(group="resources", attack="read-only bag directory")
def test_a_read_only_bag_directory_is_refused(tmp_path, capsys):
    with tmpfs(tmp_path / "ro", "ro", "size=64k") as ro:
        code, out = run_main(capsys, "--bag-dir", str(ro))
    assert_refused(code, out, f"--bag-dir {ro}: cannot write into the directory (Read-only file system)")


@pytest.mark.fault(group="resources", attack="bag path is a directory")
def test_a_bag_path_that_is_a_directory_is_refused(tmp_path, capsys):
    (tmp_path / "r.mcap").mkdir()
    code, out = run_main(capsys, "--bag-dir", str(tmp_path))
    assert_refused(code, out, f"bag {tmp_path / 'r.mcap'}: is a directory")


@pytest.mark.fault(group="resources", attack="existing bag")
@pytest.mark.parametrize("name", ["r.mcap", "r.mcap.part"])
def test_an_existing_bag_is_never_overwritten(tmp_path, capsys, name):
    (tmp_path / name).write_bytes(b"an earlier run")
    code, out = run_main(capsys, "--bag-dir", str(tmp_path))
    assert_refused(code, out, f"bag {tmp_path / name} exists: pass another --run-name, or --overwrite")
    assert (tmp_path / name).read_bytes() == b"an earlier run"
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]


@pytest.mark.fault(group="resources", attack="--summary-json into a read-only directory")
def test_a_summary_that_cannot_be_written_is_refused_before_the_start(tmp_path, capsys):
    with tmpfs(tmp_path / "ro", "ro", "size=64k") as ro:
        code, out = run_main(capsys, "--bag-dir", str(tmp_path), "--summary-json", str(ro / "s.json"))
    assert_refused(code, out, f"summary {ro / 's.json'}: cannot write into {ro} (Read-only file system)")
    code, out = run_main(capsys, "--bag-dir", str(tmp_path), "--summary-json", str(tmp_path))
    assert_refused(code, out, f"--summary-json {tmp_path}: is a directory")


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.fault(group="resources", attack="existing bag with --overwrite")
def test_overwrite_replaces_an_existing_bag(tmp_path):
    (tmp_path / "again.mcap").write_bytes(b"an earlier run")
    summary, _ = run_bringup(tmp_path, "again", "--composed", "--no-viz", "--cycles", "0", "--max-ticks", "5",
                             "--overwrite")
    assert summary["ok"] and open_bag(tmp_path / "again.mcap").counts["/joint_states"] == 5


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.fault(group="resources", attack="full disk (1 MiB tmpfs, or an injected ENOSPC)")
@pytest.mark.parametrize("how", ["tmpfs", "injected"])
def test_a_full_disk_stops_the_run_at_a_tick_boundary_and_names_the_partial_bag(tmp_path, record_property, how):
    with full_disk(tmp_path / "disk", 1 << 20, how) as (disk, extra_env):
        summary_path = tmp_path / "s.json"        # off the full disk, so the test can read it
        domain = private_domain_id()
        proc = start_bringup(disk, "full", "--no-viz", "--cycles", "0", "--seconds", "600",
                             "--summary-json", str(summary_path), domain_id=domain,
                             env=dict(ros_env(domain), **extra_env))
        out = OutputReader(proc)
        try:
            output = out.finish(600)
        finally:
            end_process(proc)
            kill_leftovers(out.pids().values())
        summary = json.loads(summary_path.read_text())
        part = disk / "full.mcap.part"
        assert proc.returncode == 1, output
        assert "no space left on device" in summary["failure"] and "no space left on device" in output
        assert summary["failure"].startswith(f"recorder: cannot write the bag {part}")
        # stopped at a tick boundary (the graceful stop, not an abort), the partial bag named
        assert summary["stop_reason"].startswith("recorder: cannot write the bag")
        assert summary["bag"] is None and summary["bag_part"] == str(part)
        assert f"bag not finalised: {part}" in output
        check = open_bag(part)
        assert 0 < check.counts.get("/joint_states", 0) <= summary["ticks"] + 1
        record_property("lost", summary["lost_messages"])
        assert "Traceback" not in output
