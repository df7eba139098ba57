"""computed_torque node: the core's inverse dynamics (command accelerations -> joint torques) on topics.

In:  /gait/phase, /joint_states, /control/command_accel (tick k)
Out: /control/torques (T, N m, theta2..theta13)
"""
from __future__ import annotations

import sys

from .. import topics as T
from ..sim import build_stage
from . import codec
from . import contract as c
from .base import StageNode, TickInputs, run_node


class ComputedTorqueNode(StageNode):
    def __init__(self, parameters=None):
        super().__init__(c.TORQUE, parameters)
        self.torque = build_stage(self.core_config(), "torque")
        self.inputs = TickInputs(["phase", "joints", "accel"])
        self.joints_in = codec.JointStateCodec(self.tick_clock)
        self.torque_out = codec.ArrayCodec(T.TORQUES.layout)
        for topic in c.outputs_of(c.TORQUE):
            self.add_output(topic)
        handlers = {T.GAIT_PHASE: self.on_phase_input, T.JOINT_STATES: self.on_joints_input,
                    T.COMMAND_ACCEL: self._on_accel}
        for topic, handler in c.wired_inputs(c.TORQUE, handlers):
            self.add_input(topic, handler, serialized=True)
        self.start_link_check()

    def _on_accel(self, msg) -> None:
        tick, t, u = codec.decode_joint_vector(msg)          # checked: BadMessage is rejected
        self.offer(tick, "accel", (t, u.reshape(-1)))

    def on_tick(self, tick, ready) -> None:
        q, qd = ready["joints"]
        t, u = ready["accel"]
        torques = self.torque.compute(ready["phase"], q, qd, u)
        self.publish_cdr(T.TORQUES.name, self.torque_out.cdr(tick, t, torques))


def main(argv=None) -> int:
    return run_node(ComputedTorqueNode, sys.argv if argv is None else argv)


if __name__ == "__main__":
    sys.exit(main())
