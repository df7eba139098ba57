"""The default gait is one a real walker could perform (docs/contact.md): over 10 gait cycles, for the
body sizes it is tested at and both integrators, every foot's contact holds (CoP inside its support area,
friction and yaw torque within mu = 0.6, a minimum load) from the end of the run's first double support
on, the load moves between the feet at most 0.1 BW per tick, and heel strike neither snaps the posture
nor adds energy."""
import sys

import numpy as np
import pytest
from ros_support import REPO

from humanoid_gait.config import load_config
from humanoid_gait.dynamics.contact import summarize_contacts
from humanoid_gait.model.phases import PHASES, Phase
from humanoid_gait.runner.metrics import phase_runs
from humanoid_gait.sim import Simulation

sys.path.insert(0, str(REPO / "scripts"))
from gait_feasibility import transition_watch  # noqa: E402

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("integrator,substeps", [("euler", 1), ("rk4", 2)])
@pytest.mark.parametrize("mass,height", [(56.0, 1.60), (45.0, 1.45), (70.0, 1.75), (90.0, 1.90)])
def test_the_default_gait_is_physically_feasible(mass, height, integrator, substeps):
    cfg = load_config(None, {"walker.mass": mass, "walker.height": height,
                             "simulation.integrator": integrator, "simulation.substeps": substeps})
    sim = Simulation(cfg)
    entries = transition_watch(sim.stages.plant)
    rec = sim.run(cycles=10)
    assert rec.status == "ok" and rec.cycles == 10, rec.message
    for key in ("q", "qd", "torques", "ground", "points"):
        assert np.all(np.isfinite(rec[key])), key
    seq = [ph for ph, _, _ in phase_runs(rec["phase"])]
    assert all(b == (a + 1) % 4 for a, b in zip(seq[:-1], seq[1:]))
    weight = sim.stages.model.params.weight
    # the whole run, its first double support (the start from the prescribed posture) included
    whole = summarize_contacts(rec["phase"], rec["contact"], weight, PHASES)
    assert whole["max_load_change_bw_per_tick"] <= 0.1
    assert set(whole["per_phase"]) == set(PHASES)
    for name, p in whole["per_phase"].items():
        assert p["cop_inside_fraction"] >= 0.99, (name, p)
        assert p["max_friction_demand"] <= 1.0 and p["max_yaw_demand"] <= 1.0, (name, p)
        assert p["min_normal_force_bw"] >= 0.02, (name, p)
    joint, point, energy = np.array(entries).T
    assert len(entries) >= 19
    assert joint.max() <= 0.05 and point.max() <= 0.01 and energy.max() <= 0.0
    z = rec["points"][:, 0, 2]
    assert np.abs(z - cfg["gait"]["o1_height"] * height / 1.60).max() <= 0.03
    for ph, a, b in phase_runs(rec["phase"]):            # every swing clears the ground by 3 cm
        if not Phase.of(ph).double_support:
            assert rec["points"][a:b, Phase.of(ph).swing_heel, 2].max() >= 0.03, (PHASES[ph], a)
