"""controller node: any control law of the registry (humanoid_gait.control.registry) on topics.

In:  /gait/phase, /joint_states, /plant/key_points, /gait/reference (tick k);
     /humanoid_gait/switch_controller (signed latched requests, runner/switching.py)
Out: /control/command_accel (u, rad/s^2, theta2..theta13) from a law of the acceleration interface,
     /control/command_effort (T, N m) from one of the effort interface (control/api.py);
     /control/active_law (the index of the law of tick k)

The law is chosen by the node parameter `controller` (a registry spec: "opc", "resolved_acceleration",
"package.module:Class" or an entry-point name in the group humanoid_gait.controllers); when it is
empty, by the core config's simulation.controller (default "opc"). The laws of `switch_laws` and of
simulation.switch are built too, before tick 0 (all of one command interface). Per tick, once all four
inputs of tick k are in (lockstep), the law due at tick k is selected (a switch requested for k is
applied first, with the law's configure/reset) and its stage runs (control/law_stage.py: reset at a
phase switch, then update(tick, t, dt, phase, state, reference)) with phase the id of tick k (0 LDS,
1 LSS, 2 RDS, 3 RSS), q/qd from /joint_states (rad, rad/s, theta2..theta13), the reference rebuilt
from /gait/reference (p_des, v_des for t_k + ref.dt, labels, phase, dt) and the key points and their
velocities of /plant/key_points (O1, G1, A10, A11, O12, O13; m, m/s); it publishes the command and the
law's index. The ROS node name stays "opc_controller" (the handshake key of the contract) whatever the
law; its report names the law (`controller`), every law built (`laws`, the indices of
/control/active_law) and the switches applied. A request for a tick already computed, or for a law not
built, is refused (logged, in the report).
Executables: `controller` and, for compatibility, `opc_controller`.

An external controller node (docs/external_node.md) can be this class with a law of its own:
`ControllerNode(law=factory)`, factory(cfg, model) -> law (or a registry spec, or a law object).
"""
from __future__ import annotations

import sys

import numpy as np

from .. import topics as T
from ..control.api import EFFORT
from ..kernel_backend import prime
from ..runner.stages import build_model
from ..runner.switching import SwitchError, SwitchRequest
from ..sim import build_switcher
from . import codec
from . import contract as c
from .base import StageNode, TickInputs, run_node


class ControllerNode(StageNode):
    def __init__(self, parameters=None, law=None):
        super().__init__(c.CONTROLLER, parameters)
        cfg = self.core_config()
        spec = str(self.param("controller") or "")
        if spec in ("", "external"):          # external: bringup's word for "a node like this one"
            spec = str(cfg["simulation"]["controller"])
        extra = [s.strip() for s in str(self.param("switch_laws")).split(",") if s.strip()]
        prime()                        # the laws run compiled kernels: load LAPACK now, not in tick 0
        model = build_model(cfg)
        if isinstance(law, type) or (callable(law) and not hasattr(law, "update") and not hasattr(law, "command")):
            law = law(cfg, model)                                   # a factory of the node's own law
        self.controller_spec = spec if law is None else str(getattr(law, "name", law))
        self.switcher = build_switcher(cfg, model, law if law is not None else spec, None, extra)
        self.controller = self.switcher.law                     # the first law (control/law_stage.py LawStage)
        self.refused: list[str] = []
        self.get_logger().info(f"control law: {self.controller.name} (spec {self.controller_spec!r})"
                               + (f"; built for switching: {', '.join(self.switcher.names[1:])}"
                                  if len(self.switcher.names) > 1 else ""))
        self.inputs = TickInputs(["phase", "joints", "key_points", "reference"])
        self.joints_in = codec.JointStateCodec(self.tick_clock)
        effort = self.controller.command_interface == EFFORT     # one interface for every law of the run
        self.command_topic = T.COMMAND_EFFORT if effort else T.COMMAND_ACCEL
        self.command_out = codec.ArrayCodec(self.command_topic.layout)
        self.law_out = codec.ArrayCodec(T.ACTIVE_LAW.layout)
        for topic in c.outputs_of(c.CONTROLLER):
            self.add_output(topic)
        handlers = {T.GAIT_PHASE: self.on_phase_input, T.JOINT_STATES: self.on_joints_input,
                    T.KEY_POINT_STATES: self._on_key_points, T.GAIT_REFERENCE: self._on_reference}
        for topic, handler in c.wired_inputs(c.CONTROLLER, handlers):
            self.add_input(topic, handler, serialized=True)
        self.requests_received = 0
        self.add_control_input(c.SWITCH, self._on_switch_request, c.REQUEST_QOS)
        wanted = int(self.param("switch_requests"))
        if wanted:
            self.add_link_check(f"{T.SWITCH_CONTROLLER.name}: {wanted} switch requests",
                                lambda: self.requests_received >= wanted)
        self.start_link_check()

    def _on_switch_request(self, body: dict) -> None:
        """A switch request (JSON {"tick": k, "controller": spec}; without a tick: the next tick boundary,
        the tick whose inputs are being collected)."""
        self.requests_received += 1
        try:
            law = str(body.get("controller", ""))
            tick = body.get("tick")
            tick = max(self.inputs.next_tick, self.switcher.next_tick) if tick is None else int(tick)
            request = SwitchRequest(tick, law)
            self.switcher.request(request)
        except (ValueError, TypeError, AttributeError, SwitchError) as error:
            text = f"switch request {body!r} refused: {error}"
            self.refused.append(text)
            self.get_logger().warning(text)
            return
        self.get_logger().info(f"switch to {law} at tick {tick} scheduled")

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
        law = self.switcher.select(tick, int(ready["phase"]))
        command = law.step(tick, t, ready["phase"], q, qd, points[0], points[1], ref)
        self.publish_cdr(self.command_topic.name, self.command_out.cdr(tick, t, command))
        self.publish_cdr(T.ACTIVE_LAW.name, self.law_out.cdr(tick, t, np.array([float(self.switcher.index)])))

    def report(self, **extra) -> dict:
        extra.setdefault("controller", getattr(self.controller, "name", self.controller_spec))
        extra.setdefault("controller_spec", self.controller_spec)
        extra.setdefault("laws", list(self.switcher.names))
        extra.setdefault("switches", self.switcher.switches())
        extra.setdefault("switches_refused", self.refused)
        return super().report(**extra)


def main(argv=None) -> int:
    return run_node(ControllerNode, sys.argv if argv is None else argv)


if __name__ == "__main__":
    sys.exit(main())
