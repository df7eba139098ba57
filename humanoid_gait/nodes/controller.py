"""controller node: any control law of the registry (humanoid_gait.control.registry) on topics.

In:  /gait/phase, /joint_states, /plant/key_points, /gait/reference (tick k)
Out: /control/command_accel (u, rad/s^2, theta2..theta13) from a law of the acceleration interface,
     /control/command_effort (T, N m) from one of the effort interface (control/api.py)

The law is chosen by the node parameter `controller` (a registry spec: "opc", "resolved_acceleration",
"package.module:Class" or an entry-point name in the group humanoid_gait.controllers); when it is
empty, by the core config's simulation.controller (default "opc"). Per tick, once all four inputs
of tick k are in (lockstep), it runs the law's stage (control/law_stage.py: reset at a phase switch,
then update(tick, t, dt, phase, state, reference)) with phase the id of tick k (0 LDS, 1 LSS, 2 RDS,
3 RSS), q/qd from /joint_states (rad, rad/s, theta2..theta13), the reference rebuilt from
/gait/reference (p_des, v_des for t_k + ref.dt, labels, phase, dt) and the key points and their
velocities of /plant/key_points (O1, G1, A10, A11, O12, O13; m, m/s), and publishes the command. The ROS node name stays "opc_controller" (the
handshake key of the contract) whatever the law; its report names the law (`controller`).
Executables: `controller` and, for compatibility, `opc_controller`.
"""
from __future__ import annotations

import sys

from .. import topics as T
from ..control.api import EFFORT
from ..sim import build_stage
from . import codec
from . import contract as c
from .base import StageNode, TickInputs, run_node


class ControllerNode(StageNode):
    def __init__(self, parameters=None):
        super().__init__(c.CONTROLLER, parameters)
        cfg = self.core_config()
        self.controller_spec = str(self.param("controller") or cfg["simulation"]["controller"])
        self.controller = build_stage(cfg, "controller", controller=self.controller_spec)
        self.get_logger().info(f"control law: {self.controller.name} (spec {self.controller_spec!r})")
        self.inputs = TickInputs(["phase", "joints", "key_points", "reference"])
        self.joints_in = codec.JointStateCodec(self.tick_clock)
        effort = self.controller.command_interface == EFFORT
        self.command_topic = T.COMMAND_EFFORT if effort else T.COMMAND_ACCEL
        self.command_out = codec.ArrayCodec(self.command_topic.layout)
        for topic in c.outputs_of(c.CONTROLLER):
            self.add_output(topic)
        handlers = {T.GAIT_PHASE: self.on_phase_input, T.JOINT_STATES: self.on_joints_input,
                    T.KEY_POINT_STATES: self._on_key_points, T.GAIT_REFERENCE: self._on_reference}
        for topic, handler in c.wired_inputs(c.CONTROLLER, handlers):
            self.add_input(topic, handler, serialized=True)
        self.start_link_check()

    def _on_key_points(self, msg) -> None:
        tick, _, point_states = codec.decode_key_point_states(msg)   # checked: BadMessage is rejected
        self.offer(tick, "key_points", point_states)

    def _on_reference(self, msg) -> None:
        tick, t, ref = codec.ReferenceCodec.decode(msg)
        self.offer(tick, "reference", (t, ref))

    def on_tick(self, tick, ready) -> None:
        q, qd = ready["joints"]
        t, ref = ready["reference"]
        points = ready["key_points"]
        command = self.controller.step(tick, t, ready["phase"], q, qd, points[0], points[1], ref)
        self.publish_cdr(self.command_topic.name, self.command_out.cdr(tick, t, command))

    def report(self, **extra) -> dict:
        extra.setdefault("controller", getattr(self.controller, "name", self.controller_spec))
        extra.setdefault("controller_spec", self.controller_spec)
        return super().report(**extra)


def main(argv=None) -> int:
    return run_node(ControllerNode, sys.argv if argv is None else argv)


if __name__ == "__main__":
    sys.exit(main())
