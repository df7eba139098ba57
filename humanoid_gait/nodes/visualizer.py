"""visualizer node: the walker as markers, from what the plant and the stages publish. Not a stage:
it only subscribes and publishes markers, so it never holds up the lockstep loop.

In:  /gait/phase, /joint_states, /plant/key_points, /gait/reference, /plant/ground_cop,
     /plant/ground_wrench/{left,right}
Out: /viz/walker    visualization_msgs/MarkerArray, one per tick (see humanoid_gait.viz.markers)
     /viz/tracking  std_msgs/Float64MultiArray, header (tick, t), 2 x 3 x 3: [reference, actual] x
                    [O1, G1, heel] x [x, y, z] at the tick's own time t_k (heel: the phase's swing
                    heel in SS, pivot heel in DS, z only); NaN where there is no reference for t_k

Stamps are the tick's sim time; frame "world" (REP-103). QoS: the graph's data QoS (reliable, depth
1000). A tick is drawn once all of its inputs have arrived (humanoid_gait.viz.scene).

Start and end follow the graph's handshake: the node announces ready on /humanoid_gait/ready once it
has a publisher on every input (and, with expect_recorder, the recorder on its outputs); when the
plant reports the end of the run, it waits (up to drain_timeout) until it has received every message
the publishers report, draws what is left and reports what it published.
"""
from __future__ import annotations

import sys
import time

import numpy as np

from .. import topics as T
from ..sim import build_model
from ..viz.markers import MarkerBuilder
from ..viz.scene import SceneBuilder
from . import codec
from . import contract as c
from .base import GraphNode, run_node, wall_clock

DRAIN_POLL_PERIOD = 0.02   # s
INPUTS = tuple(t.name for t in T.observed_by(c.VISUALIZER))


class VisualizerNode(GraphNode):
    def __init__(self, parameters=None):
        super().__init__(c.VISUALIZER, parameters)
        self.scenes = SceneBuilder(build_model(self.core_config()), self.tick_clock.period_ns / c.NS_PER_S)
        self.markers = MarkerBuilder()
        self.tracking_out = codec.ArrayCodec(T.VIZ_TRACKING.layout)
        self.joints_in = codec.JointStateCodec(self.tick_clock)
        self.received: dict[str, int] = {name: 0 for name in INPUTS}
        self.drain_timeout = float(self.param("drain_timeout"))

        for topic in T.VIZ_TOPICS:
            pub = self.add_output(topic)
            if self.param("expect_recorder"):
                # not an in-loop link, but the bag should hold every tick: wait for the recorder too
                self._link_checks.append((f"{topic.name} -> recorder", lambda pub=pub: pub.get_subscription_count() >= 1))
        handlers = {
            T.GAIT_PHASE.name: self._on_phase, T.JOINT_STATES.name: self._on_joints,
            T.KEY_POINT_STATES.name: self._on_points, T.GAIT_REFERENCE.name: self._on_reference,
            T.GROUND_COP.name: self._on_cop, T.CONTACT.name: self._on_contact,
            **{topic.name: self._wrench_handler(foot) for foot, topic in T.GROUND_WRENCH.items()},
        }
        for name in INPUTS:
            self.add_input(c.TOPIC[name], self._counted(name, handlers[name]))

        self.reports: dict[str, dict] = {}
        self.expected: dict[str, int] | None = None
        self._drain_timer = None
        self._drain_deadline = 0.0
        self.add_control_input(c.REPORT, self._on_report)
        self.start_link_check()

    # --- inputs ---------------------------------------------------------------------------------------
    def _counted(self, name, handler):
        def callback(msg) -> None:
            self.received[name] += 1
            if self.reported:
                return
            try:
                self._draw(handler(msg))
            except Exception as error:      # a drawing problem must never take the node (or the run) down
                self.get_logger().error(f"{name}: {error!r}")
        return callback

    def _on_phase(self, msg):
        tick, _, phase = codec.decode_phase(msg)
        return self.scenes.put(tick, "phase", phase)

    def _on_joints(self, msg):
        tick, q, _ = self.joints_in.decode(msg)
        return self.scenes.put(tick, "joints", q)

    def _on_points(self, msg):
        tick, _, payload, _ = codec.decode_array(msg)
        return self.scenes.put(tick, "points", payload[0])       # positions (payload[1]: velocities)

    def _on_reference(self, msg):
        tick, _, ref = codec.ReferenceCodec.decode(msg)
        return self.scenes.put(tick, "reference", ref)

    def _on_cop(self, msg):
        tick, _, payload, _ = codec.decode_array(msg)
        return self.scenes.put(tick, "cop", payload)

    def _on_contact(self, msg):
        tick, _, payload, _ = codec.decode_array(msg)
        return self.scenes.put(tick, "contact", payload)

    def _wrench_handler(self, side: str):
        def on_wrench(msg):
            f = msg.wrench.force
            return self.scenes.put(self.tick_clock.tick_of(msg.header.stamp), f"wrench:{side}",
                                   np.array([f.x, f.y, f.z]))
        return on_wrench

    # --- outputs ---------------------------------------------------------------------------------------
    def _draw(self, scenes) -> None:
        for scene in scenes:
            self.publish_data(T.VIZ_WALKER.name, self.markers.build(scene))
            self.publish_data(T.VIZ_TRACKING.name, self.tracking_out.encode(scene.tick, scene.t, scene.tracking))

    # --- the end -------------------------------------------------------------------------------------
    def _on_report(self, body: dict) -> None:
        node = body.get("node")
        if node in c.STAGE_NODES:
            self.reports[node] = body
        if self.expected is not None or c.PLANT not in self.reports:
            return
        publishers = {c.TOPIC[name].publisher for name in INPUTS}
        if not publishers <= set(self.reports) and self._drain_timer is None:
            # the plant has ended; the other publishers report right after it. Wait for them (bounded).
            self._drain_deadline = time.monotonic() + self.drain_timeout
            self._drain_timer = self.create_timer(DRAIN_POLL_PERIOD, self._drain, clock=wall_clock())
            return
        if publishers <= set(self.reports):
            self.expected = {}
            for name in INPUTS:
                self.expected[name] = int(self.reports[c.TOPIC[name].publisher].get("published", {}).get(name, 0))
            if self._drain_timer is None:
                self._drain_deadline = time.monotonic() + self.drain_timeout
                self._drain_timer = self.create_timer(DRAIN_POLL_PERIOD, self._drain, clock=wall_clock())
            self._drain()

    def missing(self) -> dict[str, int]:
        return {t: n - self.received[t] for t, n in (self.expected or {}).items() if self.received[t] < n}

    def _drain(self) -> None:
        if self.reported:
            return
        timed_out = time.monotonic() >= self._drain_deadline
        if (self.expected is None or self.missing()) and not timed_out:
            return
        if self._drain_timer is not None:
            self.destroy_timer(self._drain_timer)
            self._drain_timer = None
        try:
            self._draw(self.scenes.flush())
        except Exception as error:
            self.get_logger().error(f"final ticks: {error!r}")
        self.report(ticks=self.scenes.emitted, dropped_ticks=self.scenes.dropped,
                    missing=self.missing() if self.expected is not None else {"reports": "timed out"})


def main(argv=None) -> int:
    return run_node(VisualizerNode, sys.argv if argv is None else argv)


if __name__ == "__main__":
    sys.exit(main())
