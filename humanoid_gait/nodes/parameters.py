"""The node parameters: one table of names, defaults, types, bounds and descriptions, from which the
rclpy ParameterDescriptors are built and the ROS-free check that bringup runs before anything starts.

Every other parameter of a node is a core config key (dotted, e.g. walker.mass), handed to
humanoid_gait.config.load_config as an override.

What rclpy (7.1) enforces from a descriptor: at declare time the type and the range; at set time also
read_only. Its ranges are inclusive at both ends, so "> 0" is the range [smallest positive double, max];
an int given for a double parameter is a type error there, so node values are checked and normalised
here first (check_node_parameter, with messages naming key, value and what was expected).
"""
from __future__ import annotations

import difflib
import math
import sys
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter

from humanoid_gait.config import ConfigError, flatten, load_config
from humanoid_gait.control.parameters import load_run_config

INT64_MAX = 2 ** 63 - 1
POSITIVE_MIN = sys.float_info.min      # the smallest positive double: rclpy's ranges are inclusive


@dataclass(frozen=True)
class NodeParameter:
    name: str
    default: Any
    description: str
    low: float | None = None           # lower bound of a number (None: none)
    low_inclusive: bool = True

    @property
    def kind(self) -> type:
        return type(self.default)

    @property
    def bound(self) -> str:
        """The bound as the error messages and `ros2 param describe` say it ("" without one)."""
        if self.low is None:
            return ""
        what = "a whole number" if self.kind is int else "a number"
        return f"{what} {'>=' if self.low_inclusive else '>'} {self.low:g}"

    def descriptor(self) -> ParameterDescriptor:
        """Read-only: a node reads its parameters once, when it is built."""
        d = ParameterDescriptor(name=self.name, type=Parameter.Type.from_parameter_value(self.default).value,
                                description=self.description, read_only=True)
        d.additional_constraints = self.bound
        if self.kind is float and self.low is not None:
            low = POSITIVE_MIN if self.low == 0 and not self.low_inclusive else float(self.low)
            d.floating_point_range = [FloatingPointRange(from_value=low, to_value=sys.float_info.max, step=0.0)]
        elif self.kind is int and self.low is not None:
            d.integer_range = [IntegerRange(from_value=int(self.low) + (0 if self.low_inclusive else 1),
                                            to_value=INT64_MAX, step=0)]
        return d


PARAMETER_TABLE = (
    NodeParameter("expect_recorder", False, "count the recorder among the subscribers every link must match"),
    NodeParameter("walker_config", "", "path of the core config (ROS 2 parameter file); '' = core default"),
    NodeParameter("real_time", False, "plant: pace ticks to the wall clock instead of running flat out"),
    NodeParameter("cycles", 2, "plant: stop after this many completed gait cycles (0 = no limit)", 0),
    NodeParameter("seconds", 0.0, "plant: stop at this sim time, s (0 = no limit)", 0.0),
    NodeParameter("max_ticks", 0, "plant: stop after this many ticks (0 = no limit)", 0),
    NodeParameter("status_every", 100, "plant: ticks between status messages", 1),
    NodeParameter("bag_path", "", "recorder: output .mcap"),
    NodeParameter("drain_timeout", 10.0, "recorder: wall s to wait for messages still in flight at the end",
                  0.0, False),
    NodeParameter("expect_visualizer", False, "plant: wait for the visualizer's ready (and its links) before tick 0"),
    NodeParameter("record_viz", False, "recorder: also record /viz/walker and /viz/tracking"),
    NodeParameter("controller", "", "controller node: registry spec; '' = simulation.controller; bringup: "
                  "'external' = leave the controller node out, a node of the user's takes its place"),
    NodeParameter("switch_laws", "", "controller node: further laws (comma-separated specs) built before tick 0, "
                  "so /humanoid_gait/switch_controller can switch to them (those of simulation.switch are added)"),
    NodeParameter("switch_requests", 0, "controller node: switch requests to receive before it is ready "
                  "(bringup --switch sets it, so every scheduled switch is in before tick 0)", 0),
    NodeParameter("tick_timeout", 5.0, "wall s a stage (or the plant) waits for an input of its tick before it "
                  "reports a stall on /humanoid_gait/fault (bringup then ends the run)", 0.0, False),
    # the observers (recorder, visualizer; config/nodes.yaml) yield the CPU to the loop, whose stages
    # wait for each other
    NodeParameter("nice", 0, "niceness added to the node's own process at start (not composed)", 0),
)
PARAMETERS = {p.name: p for p in PARAMETER_TABLE}
NODE_PARAMETERS: dict[str, Any] = {p.name: p.default for p in PARAMETER_TABLE}
ROS_PARAMETERS = {"use_sim_time", "start_type_description_service"}
USE_SIM_TIME = NodeParameter("use_sim_time", False, "follow /clock (every node but the plant, its source)")


def check_node_parameter(key: str, value: Any) -> Any:
    """The value of node parameter `key`, normalised (an int for a float parameter becomes a float), or
    ConfigError naming key, value and what was expected."""
    rule = USE_SIM_TIME if key == "use_sim_time" else PARAMETERS.get(key)
    if rule is None:
        return value
    kind, given = rule.kind, value

    def fail(expected: str):
        raise ConfigError(f"{key} = {given!r}: expected {expected}")

    if kind is bool:
        if not isinstance(value, bool):
            fail("true or false")
        return value
    if kind is str:
        if not isinstance(value, str):
            fail("a string")
        return value
    what = "a whole number" if kind is int else "a number"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        fail(what)
    if not math.isfinite(value):
        fail("a finite number")
    if kind is int:
        if value != int(value):
            fail(what)
        value = int(value)
    else:
        value = float(value)
    low = rule.low
    if low is not None and (value < low or (value == low and not rule.low_inclusive)):
        fail(rule.bound)
    return value


def split_parameters(params: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """(node parameters, checked and normalised; core overrides, left to load_config) of a node's
    parameters. A key that is neither a node parameter, a ROS one nor a dotted core key is unknown."""
    node, core = {}, {}
    for key, value in params.items():
        if key in NODE_PARAMETERS or key in ROS_PARAMETERS:
            node[key] = check_node_parameter(key, value) if key != "start_type_description_service" else value
        elif "." in key or key.startswith("qos_overrides"):
            core[key] = value
        else:
            near = difflib.get_close_matches(key, list(NODE_PARAMETERS), n=1, cutoff=0.7)
            if not near:                      # a core key without its section: mass -> walker.mass
                near = sorted((k for k in flatten(load_config()) if k.endswith("." + key)), key=len)[:2]
            hint = f" (did you mean {' or '.join(near)}?)" if near else ""
            raise ConfigError(f"{key} = {value!r}: unknown parameter{hint}; node parameters are "
                              f"{', '.join(sorted(NODE_PARAMETERS))}, core keys are dotted (walker.mass)")
    return node, core


def declare_node_parameters(node: Node, sim_time_default: bool) -> None:
    """Declare every node parameter of `node` with its descriptor, from the value given (a parameter
    override, declared from the overrides when the node was built) or its default, checked first.
    use_sim_time takes `sim_time_default` unless an override gives it."""
    for rule in PARAMETER_TABLE:
        value = rule.default
        if node.has_parameter(rule.name):              # declared from an override, with its own type
            value = node.get_parameter(rule.name).value
            node.undeclare_parameter(rule.name)
        node.declare_parameter(rule.name, check_node_parameter(rule.name, value), rule.descriptor(),
                               ignore_override=True)
    check_node_parameter("use_sim_time", node.get_parameter("use_sim_time").value)
    # rclpy's time source declared use_sim_time already (False unless overridden); declared again here,
    # an override still wins over this node's default
    node.undeclare_parameter("use_sim_time")
    node.declare_parameter("use_sim_time", sim_time_default,
                           ParameterDescriptor(name="use_sim_time", type=Parameter.Type.BOOL.value,
                                               description=USE_SIM_TIME.description))


def core_overrides(node: Node) -> dict[str, Any]:
    """Every parameter of `node` that is neither the node's nor ROS's own: a dotted core config key."""
    names = node.list_parameters([], 0).names
    return {n: node.get_parameter(n).value for n in names
            if n not in NODE_PARAMETERS and n not in ROS_PARAMETERS and not n.startswith("qos_overrides")}


def core_config_of(params: dict[str, Any]):
    """The core config a node with parameters `params` runs on (its walker_config and dotted overrides)."""
    node_params, core = split_parameters(dict(params))
    return load_run_config(node_params.get("walker_config") or None, overrides=core,
                           controller=node_params.get("controller") or None)


def load_core_config(node: Node, overrides: dict[str, Any]):
    """The node's core config with the control law's own parameters (control/parameters.py)."""
    path = node.get_parameter("walker_config").value
    return load_run_config(path or None, overrides=overrides, controller=node.get_parameter("controller").value or None)
