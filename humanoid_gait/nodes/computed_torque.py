"""computed_torque node: the core's inverse dynamics (command accelerations -> joint torques) on topics.

In:  /gait/phase, /joint_states, and the law's command of tick k: /control/command_accel (u) from a
     law of the acceleration interface, or /control/command_effort (T) from one of the effort
     interface (control/api.py), which this node passes on unchanged (the inverse dynamics bypassed)
Out: /control/torques (T, N m, theta2..theta13), /control/command_check (u, for the plant's contract
     monitor; header +1: 1 acceleration, 0 effort)

Which command it waits for follows from the law (node parameter `controller`, else
simulation.controller); a message on the other command topic is rejected. The stage itself is
computed_torque.stage (control/registry.py load_torque_stage; '' = control/computed_torque.py).
"""
from __future__ import annotations

import sys

import numpy as np

from .. import topics as T
from ..control.api import EFFORT
from ..control.registry import command_interface_of
from ..sim import build_stage
from . import codec
from . import contract as c
from .base import StageNode, TickInputs, run_node


class ComputedTorqueNode(StageNode):
    def __init__(self, parameters=None):
        super().__init__(c.TORQUE, parameters)
        cfg = self.core_config()
        self.effort = command_interface_of(self.param("controller") or None, cfg) == EFFORT
        self.torque = None if self.effort else build_stage(cfg, "torque")
        self.inputs = TickInputs(["phase", "joints", "command"])
        self.joints_in = codec.JointStateCodec(self.tick_clock)
        self.torque_out = codec.ArrayCodec(T.TORQUES.layout)
        self.check_out = codec.ArrayCodec(T.COMMAND_CHECK.layout)
        for topic in c.outputs_of(c.TORQUE):
            self.add_output(topic)
        handlers = {T.GAIT_PHASE: self.on_phase_input, T.JOINT_STATES: self.on_joints_input,
                    T.COMMAND_ACCEL: self._on_accel, T.COMMAND_EFFORT: self._on_effort}
        for topic, handler in c.wired_inputs(c.TORQUE, handlers):
            self.add_input(topic, handler, serialized=True)
        # the other interface's command never comes: not an input a stall waits for
        self._lockstep_inputs.remove((T.COMMAND_ACCEL if self.effort else T.COMMAND_EFFORT).name)
        self.start_link_check()

    def _on_accel(self, msg) -> None:
        self._on_command(msg, False, T.COMMAND_ACCEL.name)

    def _on_effort(self, msg) -> None:
        self._on_command(msg, True, T.COMMAND_EFFORT.name)

    def _on_command(self, msg, effort: bool, topic: str) -> None:
        tick, t, values = codec.decode_joint_vector(msg)     # checked: BadMessage is rejected
        if effort != self.effort:
            self.reject(topic, f"tick {tick}: the law's command interface is "
                               f"{'effort' if self.effort else 'acceleration'}")
            return
        self.offer(tick, "command", (t, values.reshape(-1)))

    def on_tick(self, tick, ready) -> None:
        q, qd = ready["joints"]
        t, command = ready["command"]
        if self.effort:
            torques, u, flag = command, np.zeros(12), 0.0
        else:
            torques, u, flag = self.torque.compute(ready["phase"], q, qd, command), command, 1.0
        self.publish_cdr(T.TORQUES.name, self.torque_out.cdr(tick, t, torques))
        self.publish_cdr(T.COMMAND_CHECK.name, self.check_out.cdr(tick, t, u, [flag]))


def main(argv=None) -> int:
    return run_node(ComputedTorqueNode, sys.argv if argv is None else argv)


if __name__ == "__main__":
    sys.exit(main())
