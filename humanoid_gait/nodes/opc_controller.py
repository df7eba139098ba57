"""opc_controller node: the core's optimal predictive controller on topics.

In:  /gait/phase, /joint_states, /plant/key_points, /gait/reference (tick k)
Out: /control/command_accel (u, rad/s^2, theta2..theta13)
"""
from __future__ import annotations

import sys

from . import codec
from . import contract as c
from .base import LockstepError, StageNode, TickInputs, run_node


class OpcControllerNode(StageNode):
    def __init__(self, parameters=None):
        super().__init__(c.CONTROLLER, parameters)
        from humanoid_gait.sim import build_stages
        self.controller = build_stages(self.core_config()).controller
        self.inputs = TickInputs(["phase", "joints", "key_points", "reference"])
        self.joints_in = codec.JointStateCodec(self.tick_clock)
        self.accel_out = codec.joint_vector_codec()
        for topic in c.outputs_of(c.CONTROLLER):
            self.add_output(topic)
        self.add_input(c.TOPIC["/gait/phase"], self._on_phase)
        self.add_input(c.TOPIC["/joint_states"], self._on_joints)
        self.add_input(c.TOPIC["/plant/key_points"], self._on_key_points)
        self.add_input(c.TOPIC["/gait/reference"], self._on_reference)
        self.start_link_check()

    def _on_phase(self, msg) -> None:
        tick, _, phase = codec.decode_phase(msg)
        self._offer(tick, "phase", phase)

    def _on_joints(self, msg) -> None:
        tick, q, qd = self.joints_in.decode(msg)
        self._offer(tick, "joints", (q, qd))

    def _on_key_points(self, msg) -> None:
        tick, _, point_states, _ = c.decode_array(msg)
        self._offer(tick, "key_points", point_states[0])

    def _on_reference(self, msg) -> None:
        tick, t, ref = codec.ReferenceCodec.decode(msg)
        self._offer(tick, "reference", (t, ref))

    def _offer(self, tick, name, value) -> None:
        try:
            ready = self.inputs.put(tick, name, value)
        except LockstepError as error:
            self.lockstep_error(error)
            return
        if ready is None:
            return
        q, qd = ready["joints"]
        t, ref = ready["reference"]
        u = self.controller.command(ready["phase"], q, qd, ref, ready["key_points"])
        self.publish_data("/control/command_accel", self.accel_out.encode(tick, t, u))

    def ticks_done(self) -> int:
        return self.inputs.next_tick


def main(argv=None) -> int:
    return run_node(OpcControllerNode, sys.argv if argv is None else argv)


if __name__ == "__main__":
    sys.exit(main())
