"""Helpers of the ROS tests: a private domain per run, bringup as a child process, clean-up by PID."""
from __future__ import annotations

import json
import os
import queue
import random
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from humanoid_gait.supervision import domain_in_use

REPO = Path(__file__).resolve().parents[1]
_used_domains: set[int] = set()


def private_domain_id() -> int:
    """A ROS domain id for one run: one bringup accepts (supervision.valid_domain_ids: 0..101 or
    215..232 on Linux), not 0 (every ROS 2 tool's default), free on this host: no participant on it and
    no bringup holding its lock; 215..232 first (`--domain-id auto` picks from 1..101)."""
    from humanoid_gait import supervision
    rng = random.Random(os.getpid() * 1000 + time.monotonic_ns())
    usable = [d for d in supervision.valid_domain_ids() if d != 0]
    high = [d for d in usable if d > 101]
    candidates = rng.sample(high, len(high)) + rng.sample([d for d in usable if d <= 101], len(usable) - len(high))
    # domains this process used before come last: their runs have ended, so they may be used again
    candidates.sort(key=lambda d: d in _used_domains)
    for _ in range(120):
        for domain in candidates:
            # an in-process bringup.main of this test process keeps its domain lock for the process's life
            held_here = f"domain-{domain}" in supervision._HELD_LOCKS
            if not held_here and not supervision.domain_in_use(domain) and not _locked_elsewhere(domain):
                _used_domains.add(domain)
                return domain
        time.sleep(1.0)                   # every domain busy: wait for a run to end
    raise RuntimeError("no free ROS domain on this host for 120 s")


def _locked_elsewhere(domain: int) -> bool:
    """Whether another process holds bringup's lock of `domain` (probed, not taken)."""
    import fcntl
    from humanoid_gait import supervision
    path = supervision.LOCK_DIR / f"humanoid_gait-domain-{domain}.lock"
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        fcntl.flock(fd, fcntl.LOCK_UN)
        return False
    except OSError:
        return True
    finally:
        os.close(fd)


def ros_env(domain_id: int) -> dict[str, str]:
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    return env


def start_bringup(out_dir: Path, run_name: str, *args: str, domain_id: int | None = None,
                  command: list[str] | None = None, env: dict | None = None) -> subprocess.Popen:
    domain_id = private_domain_id() if domain_id is None else domain_id
    cmd = (command or [sys.executable, "-m", "humanoid_gait.bringup"]) + [
        "--bag-dir", str(out_dir), "--run-name", run_name, "--domain-id", str(domain_id), *args]
    return subprocess.Popen(cmd, cwd=REPO, env=env or ros_env(domain_id), stdin=subprocess.DEVNULL,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def end_process(proc: subprocess.Popen, deadline: float = 30.0) -> None:
    """SIGTERM, a deadline, then SIGKILL: a test never leaves its bringup behind."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=deadline)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def run_bringup(out_dir: Path, run_name: str, *args: str, timeout: float = 600.0) -> tuple[dict, str]:
    """Run bringup to its end; (summary, output)."""
    proc = start_bringup(out_dir, run_name, *args)
    try:
        output, _ = proc.communicate(timeout=timeout)
    finally:
        end_process(proc)
    summary_path = out_dir / f"{run_name}.summary.json"
    assert proc.returncode == 0, f"bringup exited {proc.returncode}:\n{output}\n{_child_logs(out_dir, run_name)}"
    return json.loads(summary_path.read_text()), output


def _child_logs(out_dir: Path, run_name: str) -> str:
    logs = sorted((out_dir / f"{run_name}.logs").glob("*.log"))
    return "\n".join(f"--- {p.name}\n{p.read_text()[-3000:]}" for p in logs)


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:   # a zombie is dead for our purposes
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


# Reading bringup's output against deadlines, its children, clean-up.
class OutputReader:
    """Collects a process's output lines on a thread, so a test can wait for a line with a deadline
    (a plain readline() would block past it)."""

    def __init__(self, proc: subprocess.Popen):
        self.proc, self.lines, self._queue = proc, [], queue.Queue()
        self._thread = threading.Thread(target=self._pump, daemon=True)
        self._thread.start()

    def _pump(self) -> None:
        for line in self.proc.stdout:
            self._queue.put(line)
        self._queue.put(None)

    def _drain(self, timeout: float) -> bool:
        try:
            line = self._queue.get(timeout=timeout)
        except queue.Empty:
            return True
        if line is None:
            self._queue.put(None)
            return False
        self.lines.append(line)
        return True

    def wait_for(self, pattern: str, deadline_s: float) -> str:
        deadline = time.monotonic() + deadline_s
        seen = 0
        while time.monotonic() < deadline:
            for line in self.lines[seen:]:
                if re.search(pattern, line):
                    return line
            seen = len(self.lines)
            if not self._drain(0.1):
                break
        for line in self.lines[seen:]:
            if re.search(pattern, line):
                return line
        raise AssertionError(f"no line matching {pattern!r} within {deadline_s} s:\n{self.text()}")

    def finish(self, deadline_s: float) -> str:
        """Wait for the process to end (its output too); the whole output."""
        self.proc.wait(timeout=deadline_s)
        self._thread.join(timeout=10)
        while self._drain(0):
            if self._queue.empty():
                break
        return self.text()

    def text(self) -> str:
        return "".join(self.lines)

    def pids(self) -> dict[str, int]:
        return {m.group(1): int(m.group(2)) for m in
                (re.search(r"started (\w+) \(pid (\d+)\)", line) for line in self.lines) if m}


def kill_leftovers(pids) -> list[int]:
    """SIGCONT + SIGKILL any of `pids` still alive (a test's clean-up); the ones that were alive."""
    alive = [pid for pid in pids if pid_alive(pid)]
    for pid in alive:
        for sig in (signal.SIGCONT, signal.SIGKILL):
            try:
                os.kill(pid, sig)
            except ProcessLookupError:
                pass
    return alive
