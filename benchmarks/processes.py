"""The benchmark's child processes: their environment (a ROS domain of their own), the tree of
their descendants followed through /proc (names, peak RSS), and their end by PID. No rclpy here."""
from __future__ import annotations

import os
import random
import signal
import subprocess
import time
from pathlib import Path

import humanoid_gait
from humanoid_gait.supervision import domain_in_use
from humanoid_gait.realtime import ENV_PRIORITY
from humanoid_gait.supervision import end_processes

from .common import REPO

POLL_PERIOD = 0.1                              # s between process polls of the supervisor
EXIT_GRACE = 10.0                              # s for a process to end after SIGINT before SIGKILL
PRIVATE_DOMAINS = range(215, 233)              # valid ids above bringup's own 1..101 (supervision.valid_domain_ids)
DISCOVERY_PROFILE = Path(humanoid_gait.__file__).resolve().parent / "nodes" / "fastdds_fast_discovery.xml"
EMPTY_PIPELINE_MODULE = "benchmarks.empty_pipeline"
CLOCK_MODULE = "benchmarks.clock"
PROBE_READY = "probe ready"                    # the clock probe prints it once it subscribes
_taken_domains: set[int] = set()


def pick_domain_id() -> int:
    """A ROS domain that no participant on this machine uses (supervision.domain_in_use) and this bench
    has not used before (else one it used, once free again)."""
    rng = random.Random(os.getpid() * 7919 + time.monotonic_ns())
    fresh = [d for d in PRIVATE_DOMAINS if d not in _taken_domains]
    used = [d for d in PRIVATE_DOMAINS if d in _taken_domains]      # again once their run has ended
    rng.shuffle(fresh)
    rng.shuffle(used)
    for domain in fresh + used:
        if not domain_in_use(domain):
            _taken_domains.add(domain)
            return domain
    raise RuntimeError(f"no free ROS domain id in {PRIVATE_DOMAINS.start}..{PRIVATE_DOMAINS.stop - 1}")


def ros_environment(domain_id: int, executor: str | None) -> dict[str, str]:
    """A child's environment: its domain on loopback, the graph's discovery profile, and the checkout
    on the path (the bench's own children run `python -m benchmarks.<module>` in the checkout)."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")]))
    env.setdefault("RCUTILS_LOGGING_BUFFERED_STREAM", "1")
    if DISCOVERY_PROFILE.is_file():
        env.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(DISCOVERY_PROFILE))
    if executor:
        env["HUMANOID_GAIT_EXECUTOR"] = executor
    return env


def fifo_env(env: dict, priority: int) -> dict:
    """A child's environment asking it to take SCHED_FIFO `priority` once set up (as bringup's loop
    nodes do; humanoid_gait.realtime.ENV_PRIORITY); `env` itself for 0."""
    return dict(env, **{ENV_PRIORITY: str(priority)}) if priority else env


def _read_stat(pid: int):
    """(state, ppid, start time in clock ticks) of a process, or None."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2:].split()
    return fields[0], int(fields[1]), int(fields[19])


def _process_name(pid: int) -> str:
    try:
        args = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        args = [a.decode(errors="replace") for a in args if a]
    except OSError:
        return f"pid{pid}"
    for i, a in enumerate(args):
        if a == "-m" and i + 1 < len(args):
            module = args[i + 1]
            if module.startswith("humanoid_gait.nodes."):
                return module.rsplit(".", 1)[1]
            if module == "humanoid_gait.bringup":
                return "bringup"
            if module == EMPTY_PIPELINE_MODULE and i + 2 < len(args):
                return "empty_" + args[i + 2]                 # its first argument: the role
            if module == CLOCK_MODULE and i + 2 < len(args):
                return "clock_" + args[i + 2]                 # probe | publisher
            return module
    return Path(args[0]).name if args else f"pid{pid}"


class ProcessTree:
    """The descendants of some root processes, found from /proc and followed while they live:
    name, peak RSS (VmHWM, read at every poll; the last read before exit is the peak), so that
    leftovers can be ended by PID (start time checked against PID reuse)."""

    def __init__(self, roots):
        self.procs: dict[int, dict] = {}
        self._last_scan = 0.0
        for pid in roots:
            self._add(pid)

    def _add(self, pid: int) -> None:
        st = _read_stat(pid)
        if st is not None and pid not in self.procs:
            self.procs[pid] = {"name": _process_name(pid), "start": st[2], "peak_kb": 0, "alive": True}

    def _scan(self) -> None:
        children: dict[int, list[int]] = {}
        for entry in os.scandir("/proc"):
            if entry.name.isdigit():
                st = _read_stat(int(entry.name))
                if st is not None:
                    children.setdefault(st[1], []).append(int(entry.name))
        stack = [p for p, info in self.procs.items() if info["alive"]]
        while stack:
            for child in children.get(stack.pop(), ()):
                if child not in self.procs:
                    self._add(child)
                    stack.append(child)

    def poll(self, force_scan: bool = False) -> None:
        now = time.monotonic()
        if force_scan or now - self._last_scan > 0.5:
            self._last_scan = now
            self._scan()
        for pid, info in self.procs.items():
            if not info["alive"]:
                continue
            st = _read_stat(pid)
            if st is None or st[2] != info["start"] or st[0] in ("Z", "X"):
                info["alive"] = False
                continue
            if info["name"].startswith("pid") or info["name"] == "python":
                info["name"] = _process_name(pid)
            try:
                for line in Path(f"/proc/{pid}/status").read_text().splitlines():
                    if line.startswith("VmHWM:"):
                        info["peak_kb"] = max(info["peak_kb"], int(line.split()[1]))
                        break
            except OSError:
                info["alive"] = False

    def name(self, pid: int) -> str:
        info = self.procs.get(pid)
        return info["name"] if info else _process_name(pid)

    def rename(self, names: dict[int, str]) -> None:
        """Names by PID (e.g. the ROS node names bringup reports)."""
        for pid, name in names.items():
            if pid in self.procs:
                self.procs[pid]["name"] = name

    def peak_rss_bytes(self) -> dict[str, float]:
        out: dict[str, float] = {}
        for info in self.procs.values():
            if info["peak_kb"]:
                out[info["name"]] = max(out.get(info["name"], 0.0), info["peak_kb"] * 1024.0)
        return out

    def kill_alive(self) -> list[str]:
        """SIGKILL every followed process still alive (by PID). Returns their names."""
        self.poll()
        killed = []
        for pid, info in self.procs.items():
            if info["alive"]:
                try:
                    os.kill(pid, signal.SIGKILL)
                    killed.append(f"{info['name']} ({pid})")
                except ProcessLookupError:
                    pass
        self.poll()
        return killed


def wait_all(procs: list[subprocess.Popen], tree: ProcessTree, deadline: float) -> bool:
    """Poll until every process has exited (True) or the deadline passes (False). On Ctrl-C every
    followed process is ended (by PID) before the interrupt goes on."""
    try:
        return _poll_exit(procs, tree, deadline)
    except KeyboardInterrupt:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        tree.kill_alive()
        raise


def _poll_exit(procs: list[subprocess.Popen], tree: ProcessTree, deadline: float) -> bool:
    while True:
        tree.poll()
        running = [p for p in procs if p.poll() is None]
        if not running:
            return True
        if time.monotonic() > deadline:
            return False
        try:
            running[0].wait(timeout=POLL_PERIOD)
        except subprocess.TimeoutExpired:
            pass


def end(procs: list[subprocess.Popen], tree: ProcessTree) -> list[str]:
    """End the processes (humanoid_gait.supervision.end_processes: SIGINT, a grace period, SIGKILL),
    then SIGKILL whatever else of the tree lives on. Returns the names of the killed ones."""
    tree.poll()
    killed = end_processes({f"{tree.name(p.pid)} ({p.pid})": p for p in procs}, EXIT_GRACE)
    return killed + tree.kill_alive()


def tail(path: Path, n: int = 2000) -> str:
    try:
        return path.read_text(errors="replace")[-n:]
    except OSError:
        return ""
