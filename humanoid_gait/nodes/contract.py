"""The node layer's face of the topic table (humanoid_gait.topics): rclpy QoS profiles, the handshake's
message type and topic names, and the tick clock of the stamps. Every node and the recorder take their
wiring from here; the table's rows (`TOPICS`, `TOPIC`, `inputs_of`, `outputs_of`) and the node names are
handed on as they are.
"""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from .. import topics as T
from ..bag.cdr import NS_PER_S
from ..topics import (CONTROLLER, HEADER_LEN, PLANT, RECORDER, REFERENCE, SELECTOR, STAGE_NODES, TOPIC,
                      TOPICS, TORQUE, VISUALIZER, VIZ_TOPICS, Topic, inputs_of, observed_by, outputs_of)

__all__ = ["CONTROLLER", "HEADER_LEN", "NS_PER_S", "PLANT", "RECORDER", "REFERENCE", "SELECTOR", "STAGE_NODES",
           "TOPIC", "TOPICS", "TORQUE", "VISUALIZER", "VIZ_TOPICS", "Topic", "inputs_of", "observed_by",
           "outputs_of", "qos_profile", "DATA_QOS", "LATCHED_QOS", "CONTROL_TYPE", "READY", "REPORT", "STOP",
           "STATUS", "FAULT", "SWITCH", "REQUEST_QOS", "TickClock", "wired_inputs", "ros_name"]


def qos_profile(qos: T.Qos) -> QoSProfile:
    """rclpy's profile of a QoS of the table."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=qos.depth, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if qos.latched else DurabilityPolicy.VOLATILE)


DATA_QOS = qos_profile(T.DATA_LINK)
LATCHED_QOS = qos_profile(T.HANDSHAKE)


def ros_name(table_name: str) -> str:
    """The name a node creates a publisher or subscription with: the table's name made relative, so
    that the node's namespace (`-r __ns:=/robot1`) applies; in the root namespace it resolves to the
    table's name. Remaps (`-r /joint_states:=/x/joint_states`) apply to it as to any topic name."""
    return table_name.lstrip("/")


# The handshake: std_msgs/String (JSON), latched; not recorded.
CONTROL_TYPE = String
READY = ros_name(T.READY.name)
REPORT = ros_name(T.REPORT.name)
STOP = ros_name(T.STOP.name)
STATUS = ros_name(T.STATUS.name)
FAULT = ros_name(T.FAULT.name)
SWITCH = ros_name(T.SWITCH_CONTROLLER.name)
REQUEST_QOS = qos_profile(T.CONTROL_REQUEST)


def wired_inputs(node: str, handlers: dict) -> list:
    """(topic, handler) for each lockstep input of `node` in the table's order; ValueError unless the
    node handles exactly the inputs the table gives it (so the table and the node cannot disagree)."""
    wanted = inputs_of(node)
    if set(handlers) != set(wanted):
        raise ValueError(f"{node} handles {sorted(t.name for t in handlers)}, the topic table gives it "
                         f"{sorted(t.name for t in wanted)}")
    return [(topic, handlers[topic]) for topic in wanted]


class TickClock:
    """tick <-> stamp for a fixed tick period (integer nanoseconds, so stamps never drift)."""

    def __init__(self, tick_period_s: float):
        self.period_ns = int(round(tick_period_s * NS_PER_S))
        if self.period_ns <= 0:
            raise ValueError("tick_period must be positive")

    def stamp_ns(self, tick: int) -> int:
        return tick * self.period_ns

    def fill(self, stamp, tick: int) -> None:
        """Set a builtin_interfaces/Time to t_k."""
        stamp.sec, stamp.nanosec = divmod(self.stamp_ns(tick), NS_PER_S)

    def tick_of(self, stamp) -> int:
        ns = stamp.sec * NS_PER_S + stamp.nanosec
        tick, rest = divmod(ns, self.period_ns)
        if rest:
            raise ValueError(f"stamp {ns} ns is not on the {self.period_ns} ns tick grid")
        return tick
