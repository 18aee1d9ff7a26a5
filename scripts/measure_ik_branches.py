"""The IK's branch hysteresis on MSR Action3D: shoulder jumps against how far the robot's arm points off the person's.

For each `IKConfig.branch_hysteresis_deg`: frame-to-frame shoulder jumps over 120 deg (a branch switch:
the other (pitch +- 180, 180 - roll) solution, or a pass near the pitch singularity) in the stored
counts, and the angle between the person's upper arm and the robot's (forward kinematics of the
counts, after the Table 6 limits). Prints the rows docs/benchmarks/kinematics.md quotes.
Usage: .venv/bin/python scripts/measure_ik_branches.py [MSR_DIR]
"""

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from keyclone.bench.dedupe import DEFAULT_DATA
from keyclone.errors import InputError
from keyclone.kinematics.ik import ARMS, DEFAULT_CONFIG, _arm_vectors, forward_arms, solve, torso_frames
from keyclone.kinematics.joints import JOINT_NAMES, counts_to_angles
from keyclone.source import load

SHOULDERS = [i for i, n in enumerate(JOINT_NAMES) if "shoulder" in n]


def measure(skeletons, hysteresis_deg: float) -> dict:
    cfg = replace(DEFAULT_CONFIG, branch_hysteresis_deg=hysteresis_deg)
    jumps = recordings = 0
    errs = []
    for sk in skeletons:
        a = counts_to_angles(solve(sk, cfg).counts)
        n = int((np.abs(np.diff(a, axis=0))[:, SHOULDERS] > 120).sum())
        jumps, recordings = jumps + n, recordings + (n > 0)
        fk = forward_arms(a)
        R = torso_frames(sk.positions_m, sk.joint_names)
        for (_s, _ip, _ir, _ie, _sh, el, _wr), (d, _) in zip(ARMS, _arm_vectors(sk.positions_m, sk.joint_names, R)):
            u = fk[el] / np.linalg.norm(fk[el], axis=1, keepdims=True)
            ok = np.all(np.isfinite(d), axis=1)
            errs.append(np.degrees(np.arccos(np.clip(np.sum(u[ok] * d[ok], axis=1), -1, 1))))
    e = np.concatenate(errs)
    return dict(
        hysteresis_deg=hysteresis_deg,
        jumps=jumps,
        recordings=recordings,
        median_deg=float(np.median(e)),
        mean_deg=float(e.mean()),
        p95_deg=float(np.percentile(e, 95)),
    )


def main(data=None):
    skeletons = []
    for p in sorted(Path(data or DEFAULT_DATA).glob("*_skeleton3D.txt")):
        try:
            skeletons.append(load(p))
        except InputError:
            pass
    print(f"{len(skeletons)} recordings")
    for h in (0.0, 10.0, 25.0, 45.0, 90.0, float("inf")):
        r = measure(skeletons, h)
        print(
            f"hysteresis {h:>4g} deg: {r['jumps']:4d} shoulder jumps > 120 deg in {r['recordings']:3d} recordings; "
            f"upper-arm direction off the person's: median {r['median_deg']:.2f}, mean {r['mean_deg']:.2f}, "
            f"p95 {r['p95_deg']:.1f} deg",
            flush=True,
        )


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else None)
