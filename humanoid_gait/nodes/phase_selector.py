"""phase_selector node: the core's phase selector (the thesis's four switching rules) on topics.

In:  /plant/pre_switch/phase, /plant/pre_switch/key_points (tick k, before any switch)
Out: /gait/phase (phase id of tick k)
"""
from __future__ import annotations

import sys

from .. import topics as T
from ..sim import build_stage
from . import codec
from . import contract as c
from .base import StageNode, TickInputs, run_node


class PhaseSelectorNode(StageNode):
    def __init__(self, parameters=None):
        super().__init__(c.SELECTOR, parameters)
        self.selector = build_stage(self.core_config(), "selector")
        self.inputs = TickInputs(["phase", "key_points"])
        self.phase_out = codec.ArrayCodec(T.GAIT_PHASE.layout)
        for topic in c.outputs_of(c.SELECTOR):
            self.add_output(topic)
        for topic, handler in c.wired_inputs(c.SELECTOR, {T.PRE_SWITCH_PHASE: self._on_plant_phase,
                                                          T.PRE_SWITCH_KEY_POINTS: self._on_key_points}):
            self.add_input(topic, handler, serialized=True)
        self.start_link_check()

    def _on_plant_phase(self, msg) -> None:
        tick, t, phase = codec.decode_phase(msg)
        self.offer(tick, "phase", (t, phase))

    def _on_key_points(self, msg) -> None:
        tick, t, points = codec.decode_key_points(msg)      # checked: BadMessage is rejected
        self.offer(tick, "key_points", points)

    def on_tick(self, tick, ready) -> None:
        t, plant_phase = ready["phase"]
        phase = self.selector.select(plant_phase, ready["key_points"])
        self.publish_cdr(T.GAIT_PHASE.name, self.phase_out.cdr(tick, t, [int(phase)]))


def main(argv=None) -> int:
    return run_node(PhaseSelectorNode, sys.argv if argv is None else argv)


if __name__ == "__main__":
    sys.exit(main())
