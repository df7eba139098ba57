"""The compiled kernels: `compiled.warm()` covers every argument type a run passes, so a node
process never compiles (a compile takes seconds and would stall the lockstep loop)."""
import numpy as np

from humanoid_gait import compiled
from humanoid_gait.config import load_config
from humanoid_gait.nodes import codec
from humanoid_gait.nodes import contract as c
from humanoid_gait.sim import Simulation, build_stages


def _new_signatures(before, after):
    return {k: [s for s in v if s not in before.get(k, [])] for k, v in after.items()
            if len(v) > len(before.get(k, []))}


def test_warm_covers_an_in_process_run_with_both_control_laws_and_rk4():
    compiled.warm()
    before = compiled.signatures()
    assert sum(len(v) for v in before.values()) >= 15
    Simulation().run(cycles=1)
    cfg = load_config(None, {"simulation.integrator": "rk4", "simulation.substeps": 2})
    Simulation(cfg, controller="resolved_acceleration").run(cycles=1)
    assert _new_signatures(before, compiled.signatures()) == {}


def test_warm_covers_the_stage_inputs_as_nodes_decode_them():
    """The controller, computed torque and plant fed from decoded messages (the node path)."""
    compiled.warm()
    before = compiled.signatures()
    st = build_stages(load_config())
    clock = c.TickClock(0.01)
    joints = codec.JointStateCodec(clock)
    points_codec = codec.key_point_states_codec()
    refs = codec.ReferenceCodec()
    phases = set()
    for tick in range(60):                       # LDS into LSS
        plant = st.plant
        phase = st.selector.select(plant.phase, plant.key_points())
        plant.set_phase(phase)
        phases.add(phase)
        states = np.stack([plant.key_points(), plant.key_point_velocities()])
        _, _, states = codec.decode_key_point_states(points_codec.encode(tick, plant.t, states))
        ref = st.reference.update(plant.t, phase, states[0], states[1])
        _, _, ref = codec.ReferenceCodec.decode(refs.encode(tick, plant.t, ref))
        _, q, qd = joints.decode(joints.encode(tick, plant.q, plant.qd))
        u = st.controller.command(phase, q, qd, ref, states[0])
        T = st.torque.compute(phase, q, qd, u)
        plant.step(T)
    assert {0, 1} <= phases
    assert _new_signatures(before, compiled.signatures()) == {}
