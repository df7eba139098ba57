"""opc_controller: the controller node under its original executable name (compatibility).

The node itself is humanoid_gait.nodes.controller.ControllerNode: it runs the OPC by default and any
registry control law with `controller:=<spec>` (or simulation.controller).
"""
from __future__ import annotations

import sys

from .controller import ControllerNode, main

OpcControllerNode = ControllerNode       # the old class name

__all__ = ["ControllerNode", "OpcControllerNode", "main"]

if __name__ == "__main__":
    sys.exit(main())
