"""reference_generator node: the core's reference paths on topics.

In:  /gait/phase, /plant/key_points (positions and velocities of tick k, after the switch; the
     header carries the plant's t)
Out: /gait/reference (p_des, v_des for t_k + dt, labelled)
"""
from __future__ import annotations

import sys

from .. import topics as T
from ..sim import build_stage
from . import codec
from . import contract as c
from .base import StageNode, TickInputs, run_node


class ReferenceGeneratorNode(StageNode):
    def __init__(self, parameters=None):
        super().__init__(c.REFERENCE, parameters)
        self.reference = build_stage(self.core_config(), "reference")
        self.inputs = TickInputs(["phase", "key_points"])
        self.reference_out = codec.ReferenceCodec()
        for topic in c.outputs_of(c.REFERENCE):
            self.add_output(topic)
        for topic, handler in c.wired_inputs(c.REFERENCE, {T.GAIT_PHASE: self.on_phase_input,
                                                           T.KEY_POINT_STATES: self._on_key_points}):
            self.add_input(topic, handler, serialized=True)
        self.start_link_check()

    def _on_key_points(self, msg) -> None:
        tick, t, point_states = codec.decode_key_point_states(msg)   # checked: BadMessage is rejected
        self.offer(tick, "key_points", (t, point_states))

    def on_tick(self, tick, ready) -> None:
        t, point_states = ready["key_points"]
        ref = self.reference.update(t, ready["phase"], point_states[0], point_states[1])
        self.publish_cdr(T.GAIT_REFERENCE.name, self.reference_out.cdr(tick, t, ref))


def main(argv=None) -> int:
    return run_node(ReferenceGeneratorNode, sys.argv if argv is None else argv)


if __name__ == "__main__":
    sys.exit(main())
