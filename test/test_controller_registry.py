"""Controller plug-in point: built-in names, 'module:Class' specs, real entry points, and clear
errors for bad specs."""
import importlib.metadata
import textwrap

import numpy as np
import pytest

from humanoid_gait.control.opc import OptimalPredictiveController
from humanoid_gait.control.registry import (ENTRY_POINT_GROUP, Controller, ControllerLoadError,
                                            available_controllers, load_controller)
from humanoid_gait.control.resolved_acceleration import ResolvedAccelerationController
from humanoid_gait.sim import Simulation

TINY_MODULE = textwrap.dedent('''
    """A tiny plug-in controller: the OPC's law, counting its calls (it reads cfg['opc'])."""
    import numpy as np
    from humanoid_gait.control.opc import OptimalPredictiveController


    class TinyController:
        name = "tiny"
        config_section = "opc"

        def __init__(self, model, cfg_section, rtol):
            self.inner = OptimalPredictiveController(model, cfg_section, rtol)
            self.commands = []

        def command(self, phase, q, qd, ref, points):
            u = self.inner.command(phase, q, qd, ref, points)
            self.commands.append(u.copy())
            return u


    class NoCommand:
        name = "no_command"

        def __init__(self, model, cfg_section, rtol):
            pass


    class Exploding:
        name = "exploding"

        def __init__(self, model, cfg_section, rtol):
            raise RuntimeError("gain matrix not positive definite")

        def command(self, phase, q, qd, ref, points):
            return np.zeros(12)
''')


@pytest.fixture
def plugin_dir(tmp_path, monkeypatch):
    """A throwaway distribution on sys.path: module tiny_ctl and its dist-info whose
    entry_points.txt registers two controllers in the humanoid_gait.controllers group."""
    (tmp_path / "tiny_ctl.py").write_text(TINY_MODULE)
    info = tmp_path / "tiny_ctl-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: tiny-ctl\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(
        f"[{ENTRY_POINT_GROUP}]\n"
        "tiny = tiny_ctl:TinyController\n"
        "broken = tiny_ctl_missing_module:Whatever\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    yield tmp_path
    import sys
    sys.modules.pop("tiny_ctl", None)


def test_builtin_names_and_default(model, cfg):
    for spec in (None, "", "opc"):
        ctl = load_controller(spec, model, cfg)
        assert isinstance(ctl, OptimalPredictiveController) and ctl.name == "opc"
    ra = load_controller("resolved_acceleration", model, cfg)
    assert isinstance(ra, ResolvedAccelerationController)
    assert ra.tick_period == cfg["simulation"]["dt"]
    assert isinstance(ra, Controller) and isinstance(ctl, Controller)
    assert {"opc", "resolved_acceleration"} <= set(available_controllers())


def test_entry_point_controller_runs_in_the_loop(plugin_dir, model, cfg):
    names = [ep.name for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)]
    assert "tiny" in names
    assert "tiny" in available_controllers()
    ctl = load_controller("tiny", model, cfg)
    assert type(ctl).__name__ == "TinyController" and ctl.name == "tiny"
    rec = Simulation(cfg, controller=ctl).run(duration=0.4)      # the first LDS lasts 0.31 s
    assert rec.status == "ok", rec.message
    assert rec.n_ticks == 40 == len(ctl.commands)
    np.testing.assert_array_equal(rec["u"], np.array(ctl.commands))
    assert len(set(rec["phase"].tolist())) >= 2          # LDS and at least LSS


def test_module_class_spec(plugin_dir, model, cfg):
    ctl = load_controller("tiny_ctl:TinyController", model, cfg)
    assert ctl.name == "tiny"
    opc = load_controller("humanoid_gait.control.opc:OptimalPredictiveController", model, cfg)
    assert isinstance(opc, OptimalPredictiveController)


def test_unknown_name_lists_the_available_ones(plugin_dir, model, cfg):
    with pytest.raises(ControllerLoadError) as err:
        load_controller("mpc_deluxe", model, cfg)
    msg = str(err.value)
    assert "'mpc_deluxe'" in msg
    for name in ("opc", "resolved_acceleration", "tiny"):
        assert name in msg


@pytest.mark.parametrize("spec,expected", [
    ("no_such_pkg_4711.mod:Thing", "cannot import module 'no_such_pkg_4711.mod'"),
    ("humanoid_gait.control.opc:NoSuchClass", "has no attribute 'NoSuchClass'"),
    ("tiny_ctl:NoCommand", "has no update(tick, t, dt, phase, state, reference) method"),
    ("tiny_ctl:Exploding", "gain matrix not positive definite"),
    ("broken", "entry point 'tiny_ctl_missing_module:Whatever'"),
    (":Thing", "expected 'package.module:Class'"),
])
def test_bad_specs_say_what_is_wrong(plugin_dir, model, cfg, spec, expected):
    with pytest.raises(ControllerLoadError) as err:
        load_controller(spec, model, cfg)
    assert expected in str(err.value)
    assert repr(spec) in str(err.value) or spec in str(err.value)


def test_import_error_keeps_its_cause(plugin_dir, model, cfg):
    with pytest.raises(ControllerLoadError) as err:
        load_controller("no_such_pkg_4711:Thing", model, cfg)
    assert isinstance(err.value.__cause__, ImportError)
