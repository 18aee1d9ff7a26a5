"""Duplicate decisions that combine the library's angles with the person's arm positions (MSR Action3D).

Per subject, in `bench dedupe`'s order: the default's stage-2 score (per-arm LCSS of the decoded
motions) and the arm-position reference's score for every pair of that subject's actions. Then the
real sequential protocol (an action is skipped when its decision holds against a stored action; a
skip is right when that subject's same action is stored), thresholds tuned on s01-s03 (best F1 at
precision >= 0.90), held out s04+s05 and leave-one-subject-out. Without stage 1's prefilter: the
per-arm default gives the same figures with it or without it (docs/benchmarks/library.md section 3),
and the first two rows printed reproduce `keyclone bench dedupe --what dedupe` to the digit.
Then each score's ceiling on these people (every person's own best threshold, answers in view).
Prints the rows docs/benchmarks/library.md section 3 quotes ("Nor does combining the two"); ~20 s.
Usage: .venv/bin/python scripts/measure_dedupe_fusion.py [MSR_DIR]
"""

import itertools
import sys
from dataclasses import replace

import numpy as np

from keyclone.library import arm_positions as ap
from keyclone.library import evaluate as ev
from keyclone.library.dedupe import MatchConfig, decision_motion, verify_similarity

TRAIN, HELD = (1, 2, 3), (4, 5)
GRID = tuple(np.round(np.arange(0.10, 0.96, 0.02), 2))  # bench dedupe's threshold sweep
COARSE = tuple(np.round(np.arange(0.30, 0.96, 0.04), 2))  # two thresholds at once: a coarser sweep
# the 18 position settings averaged in one row: tolerance of the arm moving more, of the other arm, band
SETTINGS = tuple(itertools.product((0.2, 0.3, 0.4), (0.6, 1.2), (0.15, 0.2, 0.3)))


def matrices(items, settings=SETTINGS) -> dict:
    """Per subject: action labels in protocol order, angle scores V, position scores P, and PE averaged
    over the position ``settings`` (zeros without any)."""
    cfg, pos, cache = MatchConfig(), ap.PositionMatch(threshold=0.0), {}
    settings = [replace(pos, tolerance_torso=t, other_arm_torso=o, window=w) for t, o, w in settings]
    out = {}
    for sub in sorted({it.subject for it in items}):
        order = ev.subject_order(items, sub)
        motions = [decision_motion(*ev.storage_keyposes(it, ev.KEYCLONE, cache), cfg) for it in order]
        points = [ev.item_arm_points(it, pos, cache) for it in order]
        n = len(order)
        V, P, PE = np.zeros((n, n)), np.zeros((n, n)), np.zeros((n, n))
        for i, j in itertools.combinations(range(n), 2):
            V[i, j] = V[j, i] = verify_similarity(motions[i], motions[j], cfg)
            P[i, j] = P[j, i] = ap.similarity(points[i], points[j], pos)
            if settings:
                PE[i, j] = PE[j, i] = np.mean([ap.similarity(points[i], points[j], c) for c in settings])
        out[sub] = dict(actions=[it.action for it in order], V=V, P=P, PE=PE)
    return out


def run(m: dict, subjects, decide) -> tuple[int, int, int]:
    """True skips, false skips and misses of ``decide(m[sub], new, stored)`` over the subjects."""
    tp = fp = fn = 0
    for sub in subjects:
        acts, stored, held = m[sub]["actions"], [], set()
        for i, a in enumerate(acts):
            if stored and decide(m[sub], i, stored):
                tp, fp = tp + (a in held), fp + (a not in held)
            else:
                fn += a in held
                held.add(a)
                stored.append(i)
    return tp, fp, fn


def prf(tp, fp, fn) -> tuple[float, float, float]:
    p = tp / (tp + fp) if tp + fp else 1.0
    r = tp / (tp + fn) if tp + fn else 0.0
    return round(p, 3), round(r, 3), round(2 * p * r / (p + r) if p + r else 0.0, 3)


def tune(m, subjects, family, grid):
    """The grid point with the best F1 among those at precision >= 0.90 (else the best precision)."""

    def key(g):
        p, _, f = prf(*run(m, subjects, family(*g)))
        return (p >= 0.90, f if p >= 0.90 else p)

    return max(grid, key=key)  # max keeps the first of equal keys: the lowest thresholds


def report(m, name, family, grid):
    subjects = sorted(m)
    g = tune(m, TRAIN, family, grid)
    folds = [run(m, [s], family(*tune(m, [o for o in subjects if o != s], family, grid))) for s in subjects]
    loso = (int(c) for c in np.sum(folds, axis=0))  # each subject at the threshold tuned on the other four
    print(
        f"{name:58s} tuned {tuple(float(x) for x in g)}  train {prf(*run(m, TRAIN, family(*g)))}  "
        f"held out {prf(*run(m, HELD, family(*g)))}  LOSO {prf(*loso)}",
        flush=True,
    )


def oracle(m, name, family):
    """The ceiling of a score: each person's own best threshold, chosen with their answers in view."""
    tuned = [tune(m, [s], family, [(t,) for t in GRID]) for s in sorted(m)]
    total = np.sum([run(m, [s], family(*g)) for s, g in zip(sorted(m), tuned)], axis=0)
    print(
        f"{'oracle: ' + name:58s} thresholds {[float(g[0]) for g in tuned]}  all {prf(*(int(x) for x in total))}",
        flush=True,
    )


def best(key, combine=None):
    """A decision on the best stored action by one score, or by ``combine(V, other)``."""

    def family(*args):
        *w, t = args

        def decide(d, i, st):
            s = d[key][i, st] if combine is None else combine(d["V"][i, st], d[key][i, st], *w)
            return s.max() >= t - 1e-12

        return decide

    return family


def main(argv):
    items = ev.load_msr(argv[1] if len(argv) > 1 else None, log=lambda *a: None)
    m = matrices(items)
    one = [(t,) for t in GRID]
    report(m, "angles (the default's stage 2)", best("V"), one)
    report(m, "positions (the reference)", best("P"), one)
    report(
        m,
        "both on one stored action (angles >= a, positions >= b)",
        lambda a, b: lambda d, i, st: bool(np.any((d["V"][i, st] >= a - 1e-12) & (d["P"][i, st] >= b - 1e-12))),
        list(itertools.product(COARSE, COARSE)),
    )
    report(
        m,
        "either (angles >= a or positions >= b)",
        lambda a, b: lambda d, i, st: d["V"][i, st].max() >= a - 1e-12 or d["P"][i, st].max() >= b - 1e-12,
        list(itertools.product(COARSE, COARSE)),
    )
    report(
        m,
        "weighted mean (weight of the angles, threshold)",
        best("P", lambda v, p, w: w * v + (1 - w) * p),
        list(itertools.product((0.25, 0.4, 0.5, 0.6, 0.75), GRID)),
    )
    report(m, "geometric mean", best("P", lambda v, p: np.sqrt(v * p)), one)
    report(m, "smaller of the two", best("P", np.minimum), one)
    report(m, "positions, mean over 18 settings", best("PE"), one)
    report(m, "geometric mean with that average", best("PE", lambda v, p: np.sqrt(v * p)), one)
    oracle(m, "angles", best("V"))
    oracle(m, "positions", best("P"))
    oracle(m, "weighted mean, 0.25 of the angles", lambda t: best("P", lambda v, p, w: w * v + (1 - w) * p)(0.25, t))
    oracle(m, "geometric mean", best("P", lambda v, p: np.sqrt(v * p)))


if __name__ == "__main__":
    main(sys.argv)
