"""The user's path on held-out people: `keyclone library add` (raw IK, Library.memorize) then
`keyclone replay ID --db L --backend sim --json` both ways (reference: the stored key poses).

    .venv/bin/python scripts/replay_library_check.py s04,s05      # docs/benchmarks/replay.md
"""

import glob
import os
import sys
import tempfile

import numpy as np

from keyclone.kinematics.ik import solve
from keyclone.library import Library
from keyclone.robot.backends import make_backend
from keyclone.robot.replay import ReplayConfig, run_replay
from keyclone.robot.safety import SafetyLayer
from keyclone.source.loader import load

subs = sys.argv[1].split(",")
msr = os.environ.get(
    "KEYCLONE_MSR_DIR", os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data", "msr-action3d")
)
files = [f for f in sorted(glob.glob(os.path.join(msr, "*_skeleton3D.txt"))) if f.split("/")[-1].split("_")[1] in subs]
lib = Library.open(os.path.join(tempfile.mkdtemp(), "c.db"))
rows = []
for f in files:
    try:
        tr = solve(load(f))
    except Exception:  # the loader rejects a few recordings with long tracking gaps
        continue
    r = lib.memorize(tr.counts, tr.times_s, force=True)
    a = lib.get(r.action_id)
    out = []
    for cb in (True, False):
        cfg = ReplayConfig(continuous=cb)
        b = make_backend("sim")
        b.connect()
        rep = run_replay(b, SafetyLayer(b), cfg.plan(a.keyposes_counts, a.keyposes_t_s), cfg)
        b.disconnect()
        out.append(rep)
    rows.append(
        (
            f.split("/")[-1][:11],
            out[0].standstills,
            out[1].standstills,
            out[0].tracking_rms_deg,
            out[1].tracking_rms_deg,
        )
    )
on = np.array([r[3] for r in rows])
off = np.array([r[4] for r in rows])
print(
    len(rows),
    "standstills on",
    sum(r[1] for r in rows),
    "off",
    sum(r[2] for r in rows),
    "actions off>0",
    sum(r[2] > 0 for r in rows),
)
print(
    f"vs key poses: median on {np.median(on):.2f} off {np.median(off):.2f} mean on {on.mean():.2f}; "
    f"on<=3: {(on <= 3).sum()}/{len(on)}; lower with CB {(on < off).sum()}"
)
print("worst", sorted(rows, key=lambda r: -r[3])[:8])
