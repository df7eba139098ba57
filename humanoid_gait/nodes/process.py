"""A node's process: the executor, spinning until the end, the wall clock of the handshake timers, and
the entry point `python -m humanoid_gait.nodes.<name> [--ros-args ...]`."""
from __future__ import annotations

import gc
import os
import signal
import sys
from typing import Callable

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

try:
    from rclpy.experimental import EventsExecutor
except ImportError:                       # not in every rclpy release
    EventsExecutor = None

from humanoid_gait.config import ConfigError
from humanoid_gait.errors import GaitError
from humanoid_gait.realtime import take_priority_from_env

SPIN_SLICE = 0.25   # s; see spin_until


def wall_clock() -> Clock:
    """Timers on this clock run before /clock exists and regardless of use_sim_time."""
    return Clock(clock_type=ClockType.STEADY_TIME)


def make_executor(kind: str | None = None):
    """rclpy's EventsExecutor (several times faster here), else the SingleThreadedExecutor.
    Never the MultiThreadedExecutor: it stalls in this rclpy release."""
    kind = kind or os.environ.get("HUMANOID_GAIT_EXECUTOR", "events")
    if kind == "events" and EventsExecutor is not None:
        return EventsExecutor()
    return SingleThreadedExecutor()


def freeze_heap() -> None:
    """Once a process is set up: collect, then move every object alive into the collector's
    permanent generation (gc.freeze), so the full collections of the run walk only what the run
    allocates, not the ~10^5 objects of numpy, scipy and rclpy (a pause of several ms each)."""
    gc.collect()
    gc.freeze()


def spin_until(executor, future=None) -> None:
    """Spin until `future` is done or the context shuts down (Ctrl-C, SIGTERM: rclpy's handlers).

    In slices with a timeout: this release's EventsExecutor runs no timers under spin() and
    busy-waits in spin_until_future_complete() without a timeout; with one it behaves."""
    future = future if future is not None else Future()
    try:
        while rclpy.ok() and not future.done():
            executor.spin_until_future_complete(future, timeout_sec=SPIN_SLICE)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass


def run_node(node_factory: Callable[[], Node], argv: list[str] | None = None) -> int:
    """Entry point of a node process; 2 for a configuration mistake (one line, nothing spun).

    SIGINT and SIGTERM (bringup ends its children with SIGINT once they have reported) end the spin
    between two callbacks, never inside one: rclpy's own handlers raise KeyboardInterrupt wherever the
    process is, e.g. in the middle of the recorder publishing its report, which rclpy then logs as a
    FATAL exception in the callback."""
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    stop = Future()

    def on_signal(signum, frame) -> None:
        if not stop.done():
            stop.set_result(signal.Signals(signum).name)
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    node = executor = None
    try:
        try:
            node = node_factory()
        except (ConfigError, GaitError, ValueError) as error:   # ConfigError, StartPostureError, ...
            print(f"configuration error: {error}", file=sys.stderr, flush=True)
            return 2
        executor = make_executor()
        executor.add_node(node)
        freeze_heap()
        take_priority_from_env()          # a loop node of a tuned bringup: SCHED_FIFO, now it is set up
        spin_until(executor, stop)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.close()
            if executor is not None:
                # no callback may run on the node once it is being destroyed (the executor's thread
                # would hand rclpy a dead entity: "Unable to convert call argument" at exit)
                executor.remove_node(node)
                executor.shutdown()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
