"""Stage construction: the walker model and the five stages of the loop, from the config."""
from __future__ import annotations

from types import SimpleNamespace

from ..control.computed_torque import ComputedTorque
from ..control.registry import build_law, load_torque_stage
from ..dynamics.plant import Plant
from ..gait.phase_selector import PhaseSelector
from ..gait.reference import ReferenceGenerator
from ..gait.scaling import scaled_gait
from ..gait.zmp_reference import build_preview_reference, preview_selector
from ..kernel_backend import prime
from ..model.parameters import WalkerParameters
from ..model.tree import WalkerModel

STAGES = ("controller", "plant", "selector", "reference", "torque")   # the order they are built in


def build_model(cfg: dict) -> WalkerModel:
    return WalkerModel.from_parameters(WalkerParameters.from_config(cfg["walker"]))


def build_stages(cfg: dict, model: WalkerModel | None = None, controller=None) -> SimpleNamespace:
    """The five stages of the loop, each a small object with explicit inputs and outputs.
    `controller` is a law (control/api.py), a spec for control.registry.build_law or an object of
    the earlier interface; by default `simulation.controller` (the OPC). The controller stage is a
    control.law_stage.LawStage."""
    model = model or build_model(cfg)
    return SimpleNamespace(model=model, gait=scaled_gait(cfg["gait"], model.params.height),
                           **{name: build_stage(cfg, name, model, controller) for name in STAGES})


def build_stage(cfg: dict, name: str, model: WalkerModel | None = None, controller=None):
    """One stage of build_stages (a node needs only its own: the plant alone solves the starting
    posture, the controller alone loads a plug-in)."""
    if name == "selector":
        if cfg["gait"]["reference"] == "preview":
            # the DS -> SS rule fits the plan's double-support duration (gait/zmp_reference.py)
            return preview_selector(cfg, model or build_model(cfg))
        return PhaseSelector.from_config(cfg["phase_selector"])
    if name in ("plant", "torque", "controller"):
        prime()                        # the stage runs compiled kernels: load LAPACK now, not in tick 0
    model = model or build_model(cfg)
    gait = scaled_gait(cfg["gait"], model.params.height)
    if name == "plant":
        return Plant(model, cfg["simulation"], gait, cfg["contact"],
                     float(cfg["phase_selector"]["heel_contact_height"]))
    if name == "reference":
        if gait["reference"] == "preview":
            return build_preview_reference(cfg, model, gait)
        return ReferenceGenerator(gait, cfg["opc"], model.params.c_hat)
    if name == "torque":
        # the contact-aware distribution predicts the end of double support by the selector's rule
        spec = str(cfg["computed_torque"].get("stage", "") or "")
        if spec:                       # a plug-in stage (control/registry.py load_torque_stage)
            return load_torque_stage(spec, model, cfg)
        exit_distance = build_stage(cfg, "selector", model).heel_o1_distance
        return ComputedTorque(model, cfg["computed_torque"], float(cfg["simulation"]["rank_tolerance"]),
                              cfg["contact"], float(cfg["simulation"]["dt"]), exit_distance,
                              float(cfg["phase_selector"]["heel_contact_height"]))
    if name == "controller":
        return build_law(controller, model, cfg)                  # None: simulation.controller
    raise ValueError(f"unknown stage {name!r}; expected one of {STAGES}")
