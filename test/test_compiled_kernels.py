"""The compiled kernels: the JIT warm-up covers every argument type a run passes (the AOT build
exports exactly those, and a JIT node process must never compile mid-run); the one-call stages
equal the general functions; the AOT and JIT builds agree; the backend choice."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from humanoid_gait.config import load_config
from humanoid_gait.sim import build_stages

REPO = Path(__file__).resolve().parents[1]

# Run in a process of its own on the JIT backend: warm, then an in-process run with both control
# laws and RK4, then the stages fed from decoded messages (the node path); print what got compiled.
_SIGNATURE_PROBE = r"""
import json, numpy as np
from humanoid_gait import compiled
from humanoid_gait.config import load_config
from humanoid_gait import topics as T
from humanoid_gait.nodes import codec
from humanoid_gait.nodes import contract as c
from humanoid_gait.sim import Simulation, build_stages
assert compiled.warm() == "jit"
before = compiled.jit_signatures()
Simulation().run(cycles=1)
cfg = load_config(None, {"simulation.integrator": "rk4", "simulation.substeps": 2})
Simulation(cfg, controller="resolved_acceleration").run(cycles=1)
st = build_stages(load_config())
clock = c.TickClock(0.01)
joints, points_codec, refs = codec.JointStateCodec(clock), codec.ArrayCodec(T.KEY_POINT_STATES_LAYOUT), codec.ReferenceCodec()
phases = set()
for tick in range(60):                                   # LDS into LSS
    plant = st.plant
    phase = st.selector.select(plant.phase, plant.key_points())
    plant.set_phase(phase)
    phases.add(int(phase))
    states = np.stack([plant.key_points(), plant.key_point_velocities()])
    _, _, states = codec.decode_key_point_states(points_codec.encode(tick, plant.t, states))
    ref = st.reference.update(plant.t, phase, states[0], states[1])
    _, _, ref = codec.ReferenceCodec.decode(refs.encode(tick, plant.t, ref))
    _, q, qd = joints.decode(joints.encode(tick, plant.q, plant.qd))
    u = st.controller.command(phase, q, qd, ref, states[0])
    plant.step(st.torque.compute(phase, q, qd, u))
after = compiled.jit_signatures()
print(json.dumps({"phases": sorted(phases), "kernels": sum(1 for v in before.values() if v),
                  "single": all(len(v) == 1 for v in before.values() if v),
                  "new": {f"{m}.{k}": [str(s) for s in v if s not in before[(m, k)]]
                          for (m, k), v in after.items() if len(v) > len(before[(m, k)])}}))
"""


@pytest.mark.slow
def test_warm_covers_every_argument_type_of_a_run_and_of_the_node_decode_path():
    env = dict(os.environ, HUMANOID_GAIT_KERNELS="jit")
    out = subprocess.run([sys.executable, "-c", _SIGNATURE_PROBE], cwd=REPO, env=env,
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert {0, 1} <= set(res["phases"])
    assert res["kernels"] >= 18 and res["single"]          # one signature each: what the AOT build exports
    assert res["new"] == {}


def _state_in(cfg, phase_wanted, ticks_after=3):
    """Stages advanced to a few ticks into the first occurrence of phase `phase_wanted`."""
    st = build_stages(cfg)
    from humanoid_gait.sim import tick_once
    seen = 0
    for _ in range(400):
        phase, *_rest, T = tick_once(st)
        if phase == phase_wanted:
            seen += 1
            if seen > ticks_after:
                return st, T
        st.plant.step(T)
    raise AssertionError(f"phase {phase_wanted} not reached")


def _rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / max(float(np.max(np.abs(b))), 1e-9))


@pytest.mark.parametrize("integrator,substeps", [("euler", 1), ("rk4", 2)])
@pytest.mark.parametrize("phase", [0, 1, 2, 3])
def test_compiled_plant_step_equals_the_reference_step(phase, integrator, substeps, monkeypatch):
    from humanoid_gait.dynamics import kernels
    cfg = load_config(None, {"simulation.integrator": integrator, "simulation.substeps": substeps})
    st, T = _state_in(cfg, phase)
    plant = st.plant
    state = plant.state()
    calls = []
    kernel = kernels.plant_step
    monkeypatch.setattr(kernels, "plant_step", lambda *a: calls.append(1) or kernel(*a))
    outs = {}
    for compiled_path in (True, False):
        plant.set_state(**state)
        plant.compiled = compiled_path
        out = plant.step(T)
        outs[compiled_path] = (out, plant.q.copy(), plant.qd.copy())
    assert len(calls) == 1                    # the compiled path ran once, the reference once
    (a, qa, qda), (b, qb, qdb) = outs[True], outs[False]
    assert a.phase == b.phase == phase
    assert _rel(a.qdd, b.qdd) < 1e-10 and _rel(a.reactions, b.reactions) < 1e-10
    assert _rel(qa, qb) < 1e-12 and _rel(qda, qdb) < 1e-10
    assert a.ground.keys() == b.ground.keys() and len(a.ground) == (2 if phase in (0, 2) else 1)
    for side in a.ground:
        for field in ("force", "moment", "cop"):
            assert _rel(getattr(a.ground[side], field), getattr(b.ground[side], field)) < 1e-9
    assert a.joints.keys() == b.joints.keys()
    for name in a.joints:
        for field in ("force", "moment", "point"):
            assert _rel(getattr(a.joints[name], field), getattr(b.joints[name], field)) < 1e-9
    assert abs(a.loop_error - b.loop_error) < 1e-12


@pytest.mark.parametrize("phase", [0, 1, 2, 3])
def test_compiled_computed_torque_equals_inverse_dynamics(phase):
    """The compiled weighted minimum norm (the thesis's distribution; contact_qp is checked in
    test_contact_distribution.py) equals the general inverse dynamics."""
    from humanoid_gait.dynamics.kinematics import ChainKinematics
    from humanoid_gait.dynamics.solve import dynamics_origin, inverse_dynamics
    st, _ = _state_in(load_config(None, {"computed_torque.distribution": "min_norm"}), phase)
    plant, torque, model = st.plant, st.torque, st.model
    rng = np.random.default_rng(phase)
    u = np.zeros(12)
    chain = model.chain(phase)
    u[chain.active] = rng.uniform(-3.0, 3.0, chain.n)
    if chain.closed:               # a command on the loop: Phi u = -gamma
        from humanoid_gait.control.opc import loop_acceleration_terms
        kin = ChainKinematics(model, chain, plant.q, plant.qd, plant.root_origin)
        Phi, rhs = loop_acceleration_terms(kin)
        ua = u[chain.active]
        u[chain.active] = ua - np.linalg.pinv(Phi) @ (Phi @ ua - rhs)
    T = torque.compute(phase, plant.q, plant.qd, u)
    kin = ChainKinematics(model, chain, plant.q, plant.qd, dynamics_origin(model))
    T_ref, _, _ = inverse_dynamics(model, kin, u, model.params.gravity, torque.weighting(plant.qd),
                                   torque.rtol)
    assert _rel(T, T_ref) < 1e-9
    assert np.all(T[np.setdiff1d(np.arange(12), chain.active)] == 0.0)


@pytest.mark.slow
def test_per_chain_caches_never_serve_another_model():
    """Models built and dropped one after another (CPython hands a new object the id of a freed
    one) each get their own kinematics: standing straight, O1 sits thigh + shank + ankle height
    above the welded heel."""
    import gc

    from humanoid_gait.dynamics import kinematics
    from humanoid_gait.dynamics.kinematics import chain_kinematics
    from humanoid_gait.sim import build_model
    cfgs = [load_config(None, {"walker.height": 1.45 + 0.004 * i}) for i in range(100)]
    zeros = np.zeros(12)
    seen, repeats = set(), 0
    for cfg in cfgs:
        model = build_model(cfg)
        p = model.params
        kin = chain_kinematics(model, model.chain("LSS"), zeros, zeros, (0.0, 0.0, p.a_ankle))
        assert abs(kin.origin(1)[2] - (p.a_thigh + p.a_shank + p.a_ankle)) < 1e-12
        repeats += id(model) in seen
        seen.add(id(model))
        kinematics._CACHE.clear()            # nothing else holds the model: it is freed
        del model, kin
        gc.collect()
    assert repeats > 0                       # ids came round again (what a stale cache needs)


def test_aot_and_jit_kernels_agree_on_a_plant_tick_and_a_computed_torque():
    from humanoid_gait import kernel_backend
    if kernel_backend.BACKEND != "aot":
        pytest.skip("the AOT kernels are not built here (python -m humanoid_gait.build_kernels)")
    from humanoid_gait.dynamics import jit_kernels
    from humanoid_gait.dynamics.solve import stage_kernel_args
    aot = kernel_backend._AOT
    for phase in (0, 1):
        st, T = _state_in(load_config(), phase)
        plant, model = st.plant, st.model
        chain = model.chain(phase)
        geo, ne, moments_args, ground_args, _, origin = stage_kernel_args(model, chain)
        act = chain.active
        tc = plant._tick_constants(phase)
        args = (geo, ne, moments_args, ground_args, plant.q[act], plant.qd[act], origin, plant.root_origin,
                plant.toe_anchor, model.params.gravity, T, plant.dt, 1, False, plant.loop_tol, plant.rtol, 20,
                act, tc.reaction_slots(plant))
        outs = []
        for kernel in (aot.dynamics__plant_step, jit_kernels.plant_step):
            arrays = (np.full(tc.out_size, np.nan), plant.q.copy(), plant.qd.copy(), np.zeros(12),
                      np.zeros(len(plant.reaction_labels)))
            outs.append((kernel(*args, *arrays), arrays))
        (a, arrays_a), (b, arrays_b) = outs
        assert a[0] and b[0] and a[5] and b[5]
        assert np.isfinite(arrays_a[0]).all()        # every entry written
        for x, y in zip(arrays_a, arrays_b):
            np.testing.assert_allclose(x, y, rtol=1e-11, atol=1e-11)
        np.testing.assert_allclose(a[1:5], b[1:5], rtol=1e-11, atol=1e-11)


def test_backend_choice(monkeypatch, capsys):
    from humanoid_gait import kernel_backend
    monkeypatch.setenv("HUMANOID_GAIT_KERNELS", "gpu")
    with pytest.raises(ValueError, match="HUMANOID_GAIT_KERNELS='gpu'"):
        kernel_backend._choose()
    monkeypatch.setenv("HUMANOID_GAIT_KERNELS", "jit")
    assert kernel_backend._choose() == ("jit", None)
    # an AOT module built from other kernel source is refused: a note and JIT, or an error if asked for
    monkeypatch.setattr(kernel_backend, "source_hash", lambda: "0" * 64)
    monkeypatch.delenv("HUMANOID_GAIT_KERNELS")
    assert kernel_backend._choose()[0] == "jit"
    if (kernel_backend.PACKAGE / kernel_backend.HASH_FILE).exists():
        assert "another version of the kernel source" in capsys.readouterr().err
    monkeypatch.setenv("HUMANOID_GAIT_KERNELS", "aot")
    with pytest.raises(ImportError, match="build_kernels"):
        kernel_backend._choose()
