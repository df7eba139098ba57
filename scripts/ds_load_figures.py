"""Double-support load figures of a 2-cycle in-process run, the run's first tick left out:

    python scripts/ds_load_figures.py [--params FILE] [key:=value ...]   (e.g. computed_torque.distribution:=contact_qp)
"""
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from humanoid_gait.config import load_config, parse_override
from humanoid_gait.sim import build_stages, tick_once
from humanoid_gait.model.phases import is_double_support
args = sys.argv[1:]
params = None
if args[:1] == ["--params"]:                 # a parameter file first (e.g. config/thesis.yaml), then key:=value
    params, args = args[1], args[2:]
cfg = load_config(params, dict(parse_override(o) for o in args))
st = build_stages(cfg); W = st.model.params.weight; d = st.torque.distribution
start = st.plant.phase; pp = start; done = 0; prev = {}; prevph = None
ds_change = []; first = []; last = []; exitj = []; inside = {"flat": [], "pivot": []}; free = 0; nds = 0; slack = []
rows = []
while st.plant.t < 30:
    phase, pts, vel, ref, u, T = tick_once(st)
    if phase == start and pp != start:
        done += 1
        if done >= 2: break
    pp = phase
    out = st.plant.step(T)
    now = {s: c.normal_force / W for s, c in out.contacts.items()}
    ch = {s: abs(now.get(s, 0) - prev.get(s, 0)) for s in set(now) | set(prev)}
    rows.append((out.tick, phase, now, ch, out.contacts, dict(d.info) if d else {}))
    prev = now
for i, (tick, ph, now, ch, con, info) in enumerate(rows):
    if tick == 0: continue
    ds = is_double_support(ph)
    pds = is_double_support(rows[i-1][1])
    if ds:
        nds += 1
        ds_change.append(max(ch.values()))
        flat = "left" if ph == 0 else "right"; piv = "right" if ph == 0 else "left"
        inside["flat"].append(con[flat].cop_margin >= 0); inside["pivot"].append(con[piv].cop_margin >= 0)
        if rows[i-1][1] != ph: first.append(now[flat])
        if i + 1 < len(rows) and rows[i+1][1] != ph: last.append(now[piv])
        if info.get("status") == "ok": free += 1
        if info.get("slack"): slack.append(info["slack"])
    elif pds:
        exitj.append(max(ch.values()))
print(" ".join(sys.argv[1:]) or "default")
print(f"  DS load change max {max(ds_change):.3f} BW; lead first {min(first):.3f}..{max(first):.3f}; trail last {min(last):.3f}..{max(last):.3f}; DS->SS change max {max(exitj):.3f}")
print(f"  CoP inside flat {np.mean(inside['flat']):.2f} pivot {np.mean(inside['pivot']):.2f}; slack-free {free}/{nds}" + (f"; slack {min(slack):.0f}..{max(slack):.0f} N" if slack else ""))
