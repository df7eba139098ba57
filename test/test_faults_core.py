"""Numerical failures stop a run cleanly with tick, phase and reason; bad inputs never move
the plant."""
import numpy as np
import pytest

from humanoid_gait.config import load_config
from humanoid_gait.dynamics.plant import PlantError
from humanoid_gait.sim import Simulation


def test_the_plant_never_integrates_a_non_finite_torque(cfg):
    sim = Simulation(cfg)
    plant = sim.stages.plant
    q, qd = plant.q.copy(), plant.qd.copy()
    T = np.zeros(12)
    T[3] = np.nan
    with pytest.raises(PlantError, match="tick 0, LDS: non-finite torque on theta5"):
        plant.step(T)
    with pytest.raises(PlantError, match="12 entries"):
        plant.step(np.zeros(11))
    np.testing.assert_array_equal(plant.q, q)
    np.testing.assert_array_equal(plant.qd, qd)
    assert plant.tick == 0


def test_a_diverging_state_stops_the_run():
    cfg = load_config(None, {"simulation.max_joint_speed": 2.0})
    rec = Simulation(cfg).run(cycles=2)
    assert rec.status == "failed"
    assert "diverging state" in rec.message and "tick" in rec.message
    assert rec.n_ticks > 0                        # everything up to the failure is recorded
    assert np.all(np.abs(rec["qd"]) <= 2.0 + 1e-12)


def test_a_loop_that_cannot_be_closed_stops_the_run():
    cfg = load_config(None, {"simulation.loop_failure": 1e-30, "simulation.loop_tolerance": 1e-30})
    rec = Simulation(cfg).run(cycles=1)
    assert rec.status == "failed"
    assert "LDS: the double-support loop cannot be closed" in rec.message
