"""A node's side of fault handling: the fault topic, its rejected input messages, its own failure.

/humanoid_gait/fault (std_msgs/String JSON, latched) from any node:
  {"node", "pid", "kind": "stalled", "tick", "waiting_for": [topic...], "publishers": [node...], "waited_s"}
  {"node", "pid", "kind": "resumed", "tick"}            (a stalled node got its input after all)
  {"node", "pid", "kind": "failed", "tick", "message"}  (a stage could not compute its tick)
  {"node", "pid", "kind": "resource", "tick", "message"} (the recorder cannot write the bag: a full disk)
bringup answers a fault by publishing /humanoid_gait/stop with "abort": true (and "lost": [nodes that
are dead or hung]); every node then reports at once, the recorder drains what the others report and
finalises the bag. A "resource" fault instead stops the plant at the next tick boundary (a plain
stop, as for SIGINT), and the run fails naming it.
"""
from __future__ import annotations

from collections import Counter

import numpy as np

from humanoid_gait import topics as T
from humanoid_gait.errors import GaitError

FAULT = T.FAULT.name.lstrip("/")       # relative: the node's namespace applies (contract.ros_name)
MAX_LOGGED_REJECTIONS = 20        # per node: the first ones are logged and reported with their reason


class InputCounts:
    """Input messages of one node, per topic: rejected (never acted on; the first reasons kept) and
    accepted."""

    def __init__(self, logger):
        self.logger = logger
        self.rejected: Counter = Counter()
        self.total = 0
        self.reasons: list[str] = []           # the first MAX_LOGGED_REJECTIONS
        self.accepted: Counter = Counter()

    def reject(self, topic: str, reason: str) -> None:
        self.rejected[topic] += 1
        self.total += 1
        n = self.total
        text = f"{topic}: {reason}"
        if len(self.reasons) < MAX_LOGGED_REJECTIONS:
            self.reasons.append(text)
        if n <= MAX_LOGGED_REJECTIONS or n % 100 == 0:
            self.logger.error(f"rejected message #{n}: {text}")


def describe_failure(error: BaseException, tick: int) -> tuple[str, bool]:
    """(why the node cannot go on, whether it is a numerical failure rather than a bug)."""
    numerical = isinstance(error, (GaitError, np.linalg.LinAlgError, FloatingPointError))
    text = str(error)
    if not numerical:
        return f"internal error at tick {tick}: {type(error).__name__}: {text}", False
    if text.startswith("tick "):                     # NumericalFailure names tick and phase
        return f"numerical failure: {text}", True
    return f"numerical failure at tick {tick}: {text}", True
