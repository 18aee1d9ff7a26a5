"""scripts/measure_dedupe_fusion.py: its protocol on hand-made scores, and on MSR against `bench dedupe`'s."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from keyclone.library import evaluate as ev

REPO = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("mdf", REPO / "scripts" / "measure_dedupe_fusion.py")
mdf = importlib.util.module_from_spec(spec)
spec.loader.exec_module(mdf)


def _subject(actions, scores):
    n = len(actions)
    V = np.zeros((n, n))
    for (i, j), s in scores.items():
        V[i, j] = V[j, i] = s
    return dict(actions=actions, V=V, P=V.copy(), PE=V.copy())


def test_the_protocol_counts_true_and_false_skips_and_misses():
    # a (stored), a again (0.9 to 0: a true skip), b (0.8 to 0: a false skip), b again (0.1: stored, and
    # rightly, since the library never got b), c (0.95 to 3, the stored b: a false skip)
    m = {1: _subject(["a", "a", "b", "b", "c"], {(1, 0): 0.9, (2, 0): 0.8, (3, 0): 0.1, (4, 3): 0.95})}
    decide = mdf.best("V")(0.7)
    assert mdf.run(m, [1], decide) == (1, 2, 0)
    # at 0.85 the b is stored, so the second b is a miss (its 0.1 does not reach)
    assert mdf.run(m, [1], mdf.best("V")(0.85)) == (1, 1, 1)
    assert mdf.prf(1, 1, 1) == (0.5, 0.5, 0.5)
    assert mdf.prf(0, 0, 0) == (1.0, 0.0, 0.0)


def test_tuning_keeps_precision_first():
    m = {1: _subject(["a", "a", "b", "c"], {(1, 0): 0.9, (2, 0): 0.6, (3, 1): 0.5})}
    # 0.6 finds the repetition and a false skip (P 0.5); 0.9 finds it alone (P 1.0)
    assert mdf.tune(m, [1], mdf.best("V"), [(0.5,), (0.6,), (0.9,)]) == (0.9,)


def test_combined_decisions_take_both_scores():
    m = {1: _subject(["a", "a"], {(1, 0): 0.9})}
    m[1]["P"][1, 0] = m[1]["P"][0, 1] = 0.1
    geo = mdf.best("P", lambda v, p: np.sqrt(v * p))
    assert mdf.run(m, [1], geo(0.3)) == (1, 0, 0)  # sqrt(0.09) = 0.3
    assert mdf.run(m, [1], geo(0.31)) == (0, 0, 1)


@pytest.mark.skipif(not ev.DEFAULT_DATA.is_dir(), reason=f"MSR Action3D not found at {ev.DEFAULT_DATA}")
def test_its_single_scores_reproduce_bench_dedupe_on_a_subject():
    items = [it for it in ev.load_msr(log=lambda *a: None) if it.subject == 4]
    m = mdf.matrices(items, settings=())
    cache = {}
    for method, key, th in ((ev.KEYCLONE, "V", 0.64), (ev.KEYCLONE, "V", 0.56), (ev.ARM_POSITIONS, "P", 0.56)):
        want = ev.score([ev.simulate(ev.subject_order(items, 4), method, th, cache)])
        assert mdf.run(m, [4], mdf.best(key)(th)) == (want["tp"], want["fp"], want["fn"])
