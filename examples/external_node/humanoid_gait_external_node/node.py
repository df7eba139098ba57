"""An external controller node: takes the place of the built-in one in `bringup controller:=external`.

    humanoid-gait-external-node --ros-args --params-file <bag-dir>/<run>.logs/opc_controller.params.yaml \
        [-p law:=opc] [-r __ns:=/robot1]

It is built on the package's node base (humanoid_gait.nodes.controller.ControllerNode), so it honours
the lockstep contract of docs/external_node.md as the built-in node does: it is named opc_controller,
subscribes to /gait/phase, /joint_states, /plant/key_points and /gait/reference, publishes
/control/command_accel and /control/active_law stamped with tick k, announces itself on the latched
/humanoid_gait/ready once every link is matched and reports on /humanoid_gait/report when the plant
has. What it brings is its own law, built here through the package's API: by default the
resolved-acceleration law (`-p law:=SPEC` picks another registry spec).
"""
from __future__ import annotations

import sys

from humanoid_gait.control.registry import load_controller
from humanoid_gait.nodes.base import run_node
from humanoid_gait.nodes.controller import ControllerNode

DEFAULT_LAW = "resolved_acceleration"


def law_spec(argv: list[str]) -> tuple[str, list[str]]:
    """This node's own `-p law:=SPEC` (not a graph parameter: taken out before rclpy sees it)."""
    out, spec, i = [], DEFAULT_LAW, 0
    while i < len(argv):
        if argv[i] in ("-p", "--param") and i + 1 < len(argv) and argv[i + 1].startswith("law:="):
            spec = argv[i + 1].split(":=", 1)[1]
            i += 2
            continue
        out.append(argv[i])
        i += 1
    return spec, out


def main(argv: list[str] | None = None) -> int:
    spec, argv = law_spec(list(sys.argv if argv is None else argv))
    # the factory is called with the graph's core config and walker model, once the node has read them
    return run_node(lambda: ControllerNode(law=lambda cfg, model: load_controller(spec, model, cfg)), argv)


if __name__ == "__main__":
    sys.exit(main())
