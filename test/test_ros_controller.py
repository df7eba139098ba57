"""Swapping the control law in the ROS loop: resolved-acceleration control reproduces the in-process
run with the same law, and a controller registered through a real entry point (a throwaway
dist-info on the children's PYTHONPATH) runs in the separate-process graph."""
from __future__ import annotations

import json
import os
import sys
import textwrap

import numpy as np
import pytest

from ros_support import end_process, private_domain_id, ros_env, start_bringup

from humanoid_gait.bag.reader import array_payload, joint_positions, read_messages

pytestmark = pytest.mark.ros

TICK_NS = 10_000_000


def test_resolved_acceleration_walks_in_the_loop(ra_bag):
    from humanoid_gait.config import load_config
    from humanoid_gait.sim import Simulation, summarize
    summary, bag = ra_bag
    assert summary["controller"] == "resolved_acceleration"
    assert summary["cycles"] == 2 and summary["stop_reason"] == "2 gait cycles"
    assert summary["lockstep_errors"] == {} and summary["missing"] == {}
    rec = Simulation(load_config(), controller="resolved_acceleration").run(cycles=2)
    assert rec.status == "ok", rec.message
    assert summary["phases"] == summarize(rec)["phases"] == ["LDS", "LSS", "RDS", "RSS", "LDS", "LSS", "RDS", "RSS"]
    msgs = read_messages(bag, ["/joint_states", "/gait/phase", "/control/command_accel"])
    stamps, q = joint_positions(msgs["/joint_states"])
    n = rec.n_ticks
    assert summary["ticks"] == n == len(q)
    np.testing.assert_array_equal(stamps, np.arange(n) * TICK_NS)
    assert np.max(np.abs(q - rec["q"])) <= 1e-9
    u = np.array([array_payload(m)[2].reshape(-1) for _, m in msgs["/control/command_accel"]])
    assert np.max(np.abs(u - rec["u"])) <= 1e-9
    phases = [int(array_payload(m)[2].reshape(-1)[0]) for _, m in msgs["/gait/phase"]]
    assert phases[:n] == [int(p) for p in rec["phase"]]
    # and it is another law than the OPC: the commands differ
    opc = Simulation(load_config()).run(duration=0.3)
    assert np.max(np.abs(u[:30] - opc["u"])) > 1e-3


PLUGIN = textwrap.dedent('''
    """A user's control law: the resolved-acceleration law with a call counter."""
    from humanoid_gait.control.resolved_acceleration import ResolvedAccelerationController


    class CountingController:
        name = "counting"
        config_section = "resolved_acceleration"

        def __init__(self, model, cfg_section, rtol, tick_period=0.01):
            self.inner = ResolvedAccelerationController(model, cfg_section, rtol, tick_period=tick_period)
            self.calls = 0

        def command(self, phase, q, qd, ref, points):
            self.calls += 1
            return self.inner.command(phase, q, qd, ref, points)
''')


@pytest.fixture
def plugin_path(tmp_path):
    """A throwaway distribution: module counting_ctl and its dist-info registering the entry point
    `counting` in the group humanoid_gait.controllers."""
    from humanoid_gait.control.registry import ENTRY_POINT_GROUP
    site = tmp_path / "site"
    site.mkdir()
    (site / "counting_ctl.py").write_text(PLUGIN)
    info = site / "counting_ctl-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: counting-ctl\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[{ENTRY_POINT_GROUP}]\ncounting = counting_ctl:CountingController\n")
    return site


@pytest.mark.slow
def test_entry_point_controller_runs_in_separate_processes(plugin_path, tmp_path, monkeypatch):
    from humanoid_gait.config import load_config
    from humanoid_gait.control.registry import load_controller
    from humanoid_gait.sim import Simulation, build_model
    ticks = 40
    domain = private_domain_id()
    env = ros_env(domain)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(plugin_path), env.get("PYTHONPATH")]))
    proc = start_bringup(tmp_path, "counting", "--max-ticks", str(ticks), "--no-viz", "controller:=counting",
                         domain_id=domain, env=env)
    try:
        output, _ = proc.communicate(timeout=300)
    finally:
        end_process(proc)
    assert proc.returncode == 0, output
    summary = json.loads((tmp_path / "counting.summary.json").read_text())
    assert summary["mode"] == "processes" and summary["ok"], output
    assert summary["controller"] == "counting" and summary["controller_spec"] == "counting"
    assert summary["ticks"] == ticks and summary["lockstep_errors"] == {}
    # the same law in-process, loaded through the same entry point
    monkeypatch.syspath_prepend(str(plugin_path))
    cfg = load_config()
    ctl = load_controller("counting", build_model(cfg), cfg)
    rec = Simulation(cfg, controller=ctl).run(duration=ticks * 0.01)
    assert ctl.calls == ticks == rec.n_ticks
    _, q = joint_positions(read_messages(summary["bag"], ["/joint_states"])["/joint_states"])
    assert np.max(np.abs(q - rec["q"])) <= 1e-9
    sys.modules.pop("counting_ctl", None)
