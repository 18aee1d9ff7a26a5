"""Tables 3 and 4 of the paper on recordings ``(name, counts (frames, 6), times_s)``: every detector against
the exact optimum, as the rows of ``keyclone evaluate --json``. Pure."""

from __future__ import annotations

import numpy as np

from .budget import k_from_budget
from .optimal import optimal_many
from .registry import detect

# Table 3 / Table 4 defaults: the paper's detectors, the baselines, keyclone's own.
ALGORITHMS = ("keyclone", "keyclone-d1", "uniform", "revised", "revised-live", "original", "condition")
BUDGETS = (0.4, 0.28)
_RHO = (0.1, 0.15, 0.21, 0.25, 0.3, 0.35, 0.4, 0.5)
_RHO1 = (0.01, 0.02, 0.05, 0.1, 0.21, 0.35, 0.5)
_LAM = (3.0, 6.0, 12.0, 25.0, 35.0, 50.0, 100.0)
# Table 4 threshold grids per detector (--sweep-threshold), in each detector's unit.
SWEEP_GRIDS = {
    "revised": _RHO,
    "revised-live": _RHO,
    "original": _RHO1,
    "original-live": _RHO1,
    "condition": (20.0, 40.0, 80.0, 160.0, 240.0, 320.0, 480.0),
    "uniform": (2, 3, 4, 5, 8),
    "keyclone": _LAM,
    "keyclone-d1": _LAM,
    "optimal": (0.5, 1.0, 1.5, 2.0, 3.0),
}


def _ratio(err: float, opt: float) -> float:
    return float(err / opt) if opt > 0 else float("nan")


def evaluate_budgets(recordings, algorithms, budgets) -> tuple[list[dict], list[dict]]:
    """Table 3: ``(rows, per_file)``, each detector at each budget (a fraction of the frames)."""
    per_file = []
    for name, c, t in recordings:
        n = len(t)
        ks = {b: k_from_budget(n, budget=b) for b in budgets}
        opt = optimal_many(c, t, ks.values())
        for b, k in ks.items():
            row = dict(input=name, frames=n, algorithm="optimal", budget=b, keyposes=k)
            per_file.append({**row, "error_deg": opt[k][1], "optimal_deg": opt[k][1], "fixup_frames": 0})
            for a in algorithms:
                if a == "optimal":
                    continue
                kp = detect(c, t, a, budget=b)
                row.update(algorithm=a, keyposes=int(len(kp.indices)))
                fix = int(kp.params.get("fixup_frames", 0))
                per_file.append(
                    {**row, "error_deg": float(kp.error_deg), "optimal_deg": opt[k][1], "fixup_frames": fix}
                )
    rows = []
    for b in budgets:
        for a in ["optimal"] + [a for a in algorithms if a != "optimal"]:
            sel = [r for r in per_file if r["algorithm"] == a and r["budget"] == b]
            err = np.array([r["error_deg"] for r in sel])
            opt = np.array([r["optimal_deg"] for r in sel])
            ok = opt > 0
            rows.append(
                dict(
                    algorithm=a,
                    budget=b,
                    files=len(sel),
                    mean_frames=float(np.mean([r["frames"] for r in sel])),
                    mean_keyposes=float(np.mean([r["keyposes"] for r in sel])),
                    mean_error_deg=float(err.mean()),
                    mean_optimal_deg=float(opt.mean()),
                    ratio_to_optimal=_ratio(err.mean(), opt.mean()),
                    median_file_ratio=float(np.median(err[ok] / opt[ok])) if ok.any() else float("nan"),
                    mean_fixup_frames=float(np.mean([r["fixup_frames"] for r in sel])),
                )
            )
    return rows, per_file


def sweep_thresholds(recordings, algorithms, grids) -> list[dict]:
    """Table 4: each detector in threshold mode at each threshold of ``grids[algorithm]``."""
    per: dict[tuple, list] = {}
    for _name, c, t in recordings:
        runs = []
        for a in algorithms:
            for th in grids[a]:
                kp = detect(c, t, a, threshold=float(th))
                runs.append((a, th, len(kp.indices), kp.error_deg))
        opt = optimal_many(c, t, {r[2] for r in runs})
        for a, th, k, e in runs:
            per.setdefault((a, th), []).append((len(t), k, e, opt[k][1]))
    rows = []
    for (a, th), vals in per.items():
        v = np.array(vals, dtype=np.float64)
        rows.append(
            dict(
                algorithm=a,
                threshold=float(th),
                files=len(vals),
                mean_frames=float(v[:, 0].mean()),
                mean_keyposes=float(v[:, 1].mean()),
                kept_fraction=float((v[:, 1] / v[:, 0]).mean()),
                mean_error_deg=float(v[:, 2].mean()),
                mean_optimal_deg=float(v[:, 3].mean()),
                ratio_to_optimal=_ratio(v[:, 2].mean(), v[:, 3].mean()),
            )
        )
    return rows
