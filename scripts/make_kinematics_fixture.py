#!/usr/bin/env python3
"""Writes crates/control/tests/fixtures/puma560.json: forward kinematics and base-frame geometric
Jacobians of roboticstoolbox-python's standard-DH Puma560 at seeded random joint vectors, for
binpick's kinematics tests (dev-only; roboticstoolbox is never a runtime dependency).

    python3 scripts/make_kinematics_fixture.py
"""
import json
import pathlib

import numpy as np
import roboticstoolbox as rtb

robot = rtb.models.DH.Puma560()
rng = np.random.default_rng(560)
cases = []
for k in range(40):
    lo, hi = robot.qlim[0], robot.qlim[1]
    q = lo + (hi - lo) * rng.random(6)
    if k == 0:
        q = np.zeros(6)
    t = robot.fkine(q).A
    j = robot.jacob0(q)
    cases.append({"q": q.tolist(), "pose": t.tolist(), "jacobian": j.tolist()})
out = pathlib.Path(__file__).resolve().parents[1] / "crates/control/tests/fixtures/puma560.json"
out.write_text(json.dumps({
    "source": f"roboticstoolbox-python {rtb.__version__}, models.DH.Puma560(), fkine and jacob0",
    "links": [{"d": float(l.d), "a": float(l.a), "alpha": float(l.alpha), "qlim": [float(v) for v in l.qlim]}
              for l in robot.links],
    "cases": cases,
}, indent=1))
print(f"wrote {len(cases)} cases to {out}")
