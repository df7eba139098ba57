"""The control-law API (control/api.py, context.py, parameters.py, contract.py) in-process: the context's
terms, a law's own parameters, the effort interface, the contract monitor and the torque-stage plug-in."""
import sys
from pathlib import Path

import numpy as np
import pytest

from humanoid_gait.config import ConfigError
from humanoid_gait.control.api import ControlState, Parameter
from humanoid_gait.control.context import ControlContext
from humanoid_gait.control.parameters import load_run_config
from humanoid_gait.sim import Simulation, main as sim_main

REPO = Path(__file__).resolve().parents[1]
HERE = Path(__file__).resolve().parent


@pytest.fixture
def examples(monkeypatch):
    """The example laws importable from their source trees (the ROS tests install them as packages)."""
    for name in ("effort_pd", "task_pd"):
        monkeypatch.syspath_prepend(str(REPO / "examples" / name))
    monkeypatch.syspath_prepend(str(HERE))
    yield
    for name in ("effort_pd", "task_pd", "loop_ignoring_controller"):
        sys.modules.pop(name, None)


def _context_at(model, cfg, phase):
    """A context at the starting posture of a run, brought to `phase` by the runner's own stages."""
    sim = Simulation(cfg)
    st = sim.stages
    st.plant.set_phase(phase)
    ctx = ControlContext.from_config(model, cfg)
    state = ControlState(st.plant.q.copy(), st.plant.qd.copy() + 0.1, st.plant.key_points())
    return ctx.at(0, phase, state)


def test_context_terms_agree_with_each_other(model, cfg):
    ctx = _context_at(model, cfg, 0)                          # LDS: the loop closed
    q, qd, act = ctx.state.q, ctx.state.qd, ctx.active
    Phi, gamma = ctx.loop_closure()
    assert Phi.shape == (6, 12) and np.all(Phi[:, np.setdiff1d(np.arange(12), act)] == 0)
    # the key points' positions are the measured ones, the Jacobian maps qd to their velocity
    np.testing.assert_allclose(ctx.point("O1"), ctx.state.points[0], atol=1e-12)
    np.testing.assert_allclose(ctx.point("flat_heel"), ctx.state.points[ctx.phase_info.flat_heel], atol=1e-12)
    np.testing.assert_allclose(ctx.jacobian("G1") @ qd, ctx.velocity("G1"), atol=1e-12)
    # J-dot qd by a finite difference of J along the motion
    h = 1e-6
    ahead = ControlContext.from_config(model, cfg).at(1, 0, ControlState(q + h * qd, qd, ctx.state.points))
    ahead_jac = ahead.kinematics.point_jacobian(1, ahead.kinematics.com(1))
    dJ = (ahead_jac - ctx.kinematics.point_jacobian(1, ctx.point("G1"))) / h
    np.testing.assert_allclose(dJ @ qd[act], ctx.bias("G1"), rtol=1e-4, atol=1e-5)
    M = ctx.mass_matrix()                     # symmetric, positive semi-definite (the toe body is massless)
    assert np.allclose(M, M.T) and np.linalg.eigvalsh(M[np.ix_(act, act)]).min() > -1e-9
    assert 0.5 * qd @ M @ qd > 0


def test_single_support_dynamics_are_m_qdd_plus_bias(model, cfg):
    ctx = _context_at(model, cfg, 1)                          # LSS
    with pytest.raises(ValueError, match="single support"):
        ctx.loop_closure()
    qdd = np.zeros(12)
    qdd[ctx.active] = np.linspace(-1.0, 1.0, len(ctx.active))
    np.testing.assert_allclose(ctx.inverse_dynamics(qdd), ctx.mass_matrix() @ qdd + ctx.bias_torques(),
                               rtol=1e-8, atol=1e-8)
    assert not np.allclose(ctx.gravity_torques(), ctx.bias_torques())     # qd != 0: velocity terms


def test_parameter_checks_name_the_key():
    p = Parameter("wn", float, 20.0, (0.0, None), "natural frequency")
    assert p.check(25) == 25.0 and isinstance(p.check(25), float)
    with pytest.raises(ConfigError, match=r"task_pd.wn = -1: expected a number >= 0"):
        p.check(-1, "task_pd.wn")
    with pytest.raises(ConfigError, match="one of a, b"):
        Parameter("mode", str, "a", choices=("a", "b")).check("c")


def test_law_parameters_from_overrides_and_yaml(examples, tmp_path):
    cfg = load_run_config(controller="task_pd:TaskPD")
    assert cfg["task_pd"]["wn"] == 25.0                     # the declared defaults, recorded in the config
    cfg = load_run_config(overrides={"task_pd.wn": 30}, controller="task_pd:TaskPD")
    assert cfg["task_pd"]["wn"] == 30.0
    f = tmp_path / "walker.yaml"
    f.write_text("/**:\n  ros__parameters:\n    simulation: {controller: 'task_pd:TaskPD'}\n"
                 "    task_pd: {zeta: 0.8}\n")
    assert load_run_config(f)["task_pd"]["zeta"] == 0.8
    with pytest.raises(ConfigError, match=r"^task_pd.wn = -1: expected a number >= 0"):
        load_run_config(overrides={"task_pd.wn": -1}, controller="task_pd:TaskPD")
    with pytest.raises(ConfigError, match="task_pd.wm = 1: unknown parameter of law task_pd"):
        load_run_config(overrides={"task_pd.wm": 1}, controller="task_pd:TaskPD")
    with pytest.raises(ConfigError, match="dikpd.wn = 20: unknown parameter"):
        load_run_config(overrides={"dikpd.wn": 20})


def test_sim_refuses_bad_law_parameters(examples, capsys):
    assert sim_main(["--cycles", "1", "--controller", "task_pd:TaskPD", "task_pd.wn:=-1"]) == 2
    err = capsys.readouterr().err
    assert err.strip() == "python -m humanoid_gait.sim: configuration error: task_pd.wn = -1: expected a number >= 0"


def test_effort_law_bypasses_the_computed_torque(examples, cfg):
    sim = Simulation(cfg, controller="effort_pd:EffortPD")
    assert sim.stages.controller.command_interface == "effort"
    calls = []
    sim.stages.torque.compute = lambda *a: calls.append(a)     # never reached
    rec = sim.run(duration=0.4)
    assert rec.status == "ok", rec.message
    assert not calls and np.isnan(rec["u"]).all() and np.isnan(rec["accel_residual"]).all()
    assert len(set(rec["phase"].tolist())) >= 2


def test_contract_monitor_names_the_law_that_breaks_the_loop(examples, cfg):
    rec = Simulation(cfg, controller="loop_ignoring_controller:LoopIgnoring").run(duration=0.3)
    assert rec.status == "failed"
    assert "contract violation by law 'loop_ignoring' at tick 0 (LDS)" in rec.message
    assert "simulation.contract_tolerance" in rec.message
    # the built-in law keeps the contract
    rec = Simulation(cfg).run(duration=0.3)
    assert rec.status == "ok" and np.nanmax(rec["accel_residual"]) < 1e-6
    assert np.nanmax(rec["loop_violation"]) < 1e-6


class CountingTorque:
    """A computed-torque plug-in: the built-in stage, counting its calls."""
    calls = 0

    def __init__(self, model, cfg):
        from humanoid_gait.runner.stages import build_stage
        self.inner = build_stage(dict(cfg, computed_torque=dict(cfg["computed_torque"], stage="")), "torque", model)

    def compute(self, phase, q, qd, u):
        CountingTorque.calls += 1
        return self.inner.compute(phase, q, qd, u)


def test_the_computed_torque_stage_is_a_plug_in(cfg):
    from humanoid_gait.config import load_config
    plug = load_config(overrides={"computed_torque.stage": f"{__name__}:CountingTorque"})
    CountingTorque.calls = 0
    rec = Simulation(plug).run(duration=0.2)
    ref = Simulation(cfg).run(duration=0.2)
    assert CountingTorque.calls == rec.n_ticks == ref.n_ticks == 20
    np.testing.assert_array_equal(rec["torques"], ref["torques"])


def test_the_documented_minimal_law_walks(tmp_path, monkeypatch, cfg):
    text = (REPO / "docs" / "stage_api.md").read_text()
    start = text.index("# my_walker_ctl/__init__.py")
    package = tmp_path / "my_walker_ctl"
    package.mkdir()
    (package / "__init__.py").write_text(text[start:text.index("```", start)])
    monkeypatch.syspath_prepend(str(tmp_path))
    try:
        rec = Simulation(load_run_config(controller="my_walker_ctl:TaskP"), controller="my_walker_ctl:TaskP").run(
            duration=0.5)
    finally:
        sys.modules.pop("my_walker_ctl", None)
    assert rec.status == "ok", rec.message
    assert len(set(rec["phase"].tolist())) >= 2 and np.nanmax(rec["accel_residual"]) < 1e-6
