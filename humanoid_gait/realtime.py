"""Real-time tuning of a paced run (bringup --real-time), the way real-time Linux tools do it.

Two measures, each taken only where the process is permitted to (root, or CAP_SYS_NICE and write
access to /dev/cpu_dma_latency); otherwise the run goes on without it and says why:

- a PM QoS request of 0 µs CPU wake-up latency (/dev/cpu_dma_latency, held open for the run, as
  cyclictest does): idle CPUs poll instead of halting. On this project's 2-core VM a halted vCPU
  took up to 6-12 ms to wake, so a subscriber of a 100 Hz topic saw p99 jitter of 1.4-2.4 ms with
  nothing else running; with the request, 0.44 ms. The price: idle CPUs stay busy for the run.
- SCHED_FIFO for the loop's processes (the plant and the four stages; not the recorder or the
  visualizer): a woken stage preempts any normal process at once. With both measures the same
  subscriber saw p99 0.28 ms, max 0.56 ms.

A SCHED_FIFO process that never blocks would starve its CPU; the kernel's real-time throttling
(kernel.sched_rt_runtime_us, 95 % by default) still leaves the other processes 5 % of every second.
"""
from __future__ import annotations

import os
import struct
import time

PM_QOS_DEVICE = "/dev/cpu_dma_latency"
DEFAULT_PRIORITY = 10          # SCHED_FIFO priority of the loop's processes (1..99)
SPIN_S = 5e-4                  # paced waits spin the last 0.5 ms instead of sleeping (wait_until)


def hold_wakeup_latency(microseconds: int = 0):
    """Ask the kernel for at most `microseconds` of CPU wake-up latency for as long as the returned
    file descriptor stays open (closing it, or the process ending, releases the request).
    Returns (fd, "") or (None, why not)."""
    try:
        fd = os.open(PM_QOS_DEVICE, os.O_WRONLY)
    except OSError as error:
        return None, f"{PM_QOS_DEVICE}: {error.strerror}"
    try:
        os.write(fd, struct.pack("i", int(microseconds)))
    except OSError as error:
        os.close(fd)
        return None, f"{PM_QOS_DEVICE}: {error.strerror}"
    return fd, ""


def fifo_permitted(priority: int) -> tuple[bool, str]:
    """Can this process give itself (and so its children) SCHED_FIFO `priority`? Tried on the
    calling thread and undone at once."""
    if not 1 <= priority <= 99:
        return False, f"SCHED_FIFO priority {priority} is outside 1..99"
    before = os.sched_getscheduler(0), os.sched_getparam(0)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        return False, "SCHED_FIFO not permitted (needs root or CAP_SYS_NICE with an rtprio limit)"
    except OSError as error:
        return False, f"SCHED_FIFO: {error.strerror}"
    os.sched_setscheduler(0, before[0], before[1])
    return True, ""


def set_fifo(priority: int) -> None:
    """SCHED_FIFO `priority` for the calling thread and every thread it starts from now on."""
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))


def set_process_fifo(priority: int) -> None:
    """SCHED_FIFO `priority` for every thread of this process (the middleware's too) and, through
    the main thread, every thread started later. Called once a node is set up, not at fork: a
    process importing numpy, scipy and rclpy at real-time priority would hold a CPU for a second
    and starve the rest of the start-up (bringup, the other nodes)."""
    for tid in sorted(int(t) for t in os.listdir("/proc/self/task")):
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
        except ProcessLookupError:       # a thread that has ended meanwhile
            pass


ENV_PRIORITY = "HUMANOID_GAIT_RT_PRIORITY"     # bringup -> a loop node process: its SCHED_FIFO priority


def tune(priority: int, low_latency: bool = True):
    """What of the tuning this process may apply: holds the wake-up latency request (if
    `low_latency`) and checks SCHED_FIFO `priority` (if > 0). Returns (the request's fd or None,
    {"wakeup_latency_us": 0 or None, "fifo_priority": priority or 0, "notes": [why not, ...]});
    closing the fd releases the request."""
    tuning = {"wakeup_latency_us": None, "fifo_priority": 0, "notes": []}
    fd = None
    if low_latency:
        fd, why = hold_wakeup_latency(0)
        if fd is not None:
            tuning["wakeup_latency_us"] = 0
        else:
            tuning["notes"].append(f"wake-up latency not held ({why})")
    if priority:
        ok, why = fifo_permitted(priority)
        if ok:
            tuning["fifo_priority"] = priority
        else:
            tuning["notes"].append(why)
    return fd, tuning


def describe(tuning: dict | None, fifo_only: bool = False) -> str:
    """One line for a tune() result, e.g. "wake-up latency 0 µs, SCHED_FIFO 10"."""
    if not tuning:
        return "none"
    parts = [] if fifo_only else ["wake-up latency " + (f"{tuning['wakeup_latency_us']} µs"
                                                         if tuning.get("wakeup_latency_us") is not None
                                                         else "not held")]
    parts.append(f"SCHED_FIFO {tuning['fifo_priority']}" if tuning.get("fifo_priority") else "normal scheduling")
    return ", ".join(parts) + (f" ({'; '.join(tuning['notes'])})" if tuning.get("notes") else "")


def take_priority_from_env() -> None:
    """A process started with ENV_PRIORITY (a loop node of a tuned bringup, a bench probe): take
    SCHED_FIFO for all its threads, now that it is set up."""
    priority = int(os.environ.get(ENV_PRIORITY, "0") or 0)
    if priority:
        set_process_fifo(priority)


def wait_until(due: float, spin_s: float = SPIN_S) -> None:
    """Block until time.perf_counter() reaches `due`: sleep to `spin_s` before it (the kernel's
    timer wakes a sleeper a little late, more so on a busy machine), then spin."""
    rest = due - time.perf_counter() - spin_s
    if rest > 0:
        time.sleep(rest)
    while time.perf_counter() < due:
        pass


def policy() -> str:
    """This thread's scheduling policy, e.g. "fifo:10" or "other"."""
    kind = os.sched_getscheduler(0)
    if kind == os.SCHED_FIFO:
        return f"fifo:{os.sched_getparam(0).sched_priority}"
    return {os.SCHED_OTHER: "other", os.SCHED_RR: "rr", os.SCHED_BATCH: "batch",
            os.SCHED_IDLE: "idle"}.get(kind, str(kind))
