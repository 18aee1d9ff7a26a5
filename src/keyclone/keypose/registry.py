"""The detector registry: one name -> a detector with a threshold mode, a budget mode (exactly K key poses) and,
where the algorithm allows, a streaming form (docs/keypose.md). Pure."""

from __future__ import annotations

import numpy as np

from .budget import k_from_budget, search_threshold
from .error import check_inputs, keypose_error_deg
from .lookahead import LookaheadConfig, LookaheadStream, lookahead_indices
from .optimal import optimal_indices, optimal_many
from .paper import (
    Algorithm1Config,
    Algorithm1Stream,
    ConditionConfig,
    ConditionStream,
    UniformStream,
    algorithm1_from_parts,
    algorithm1_indices,
    algorithm1_scores,
    condition_indices,
    condition_scores,
    direction_changes,
    joint_speeds_deg_s,
    uniform_indices,
    uniform_step_indices,
)
from .types import KeyPoses, StreamingDetector

DEFAULT_ALGORITHM = "keyclone"
# Tuned on MSR Action3D subjects s01-s03 only (docs/benchmarks/keypose.md, "Tuning").
REVISED_DEADBAND_DEG = 3.0
ORIGINAL_DEADBAND_DEG = 5.0
# Budget mode with search_deadband=1: the deadbands tried (deg), the rules alone then reach K.
DEADBAND_GRID_DEG = (0.0, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 12.0, 15.0, 20.0, 30.0, 50.0, 1e9)


def local_deviation(counts: np.ndarray, times_s: np.ndarray) -> np.ndarray:
    """Per frame, sum over joints of |c_i - interpolation of c_{i-1}, c_{i+1}| (0 at the ends)."""
    c, t = check_inputs(counts, times_s)
    s = np.zeros(c.shape[0])
    if c.shape[0] >= 3:
        w = ((t[1:-1] - t[:-2]) / (t[2:] - t[:-2]))[:, None]
        s[1:-1] = np.sum(np.abs(c[:-2] + w * (c[2:] - c[:-2]) - c[1:-1]), axis=1)
    return s


def _quantile_grid(values: np.ndarray, n: int = 48) -> np.ndarray:
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return np.array([0.0, 1.0])
    return np.unique(np.concatenate([[v.min() - 1e-9], np.quantile(v, np.linspace(0.0, 1.0, n)), [v.max() + 1e-9]]))


class Detector:
    """Subclasses define ``run``, ``grid`` and, where they have them, ``score`` (the budget fix-up's ranking)
    and ``stream``."""

    name = ""
    delay_frames: int | None = None  # None: offline only
    default_threshold = 0.0

    @property
    def streaming(self) -> bool:
        return self.delay_frames is not None

    def run(self, counts: np.ndarray, times_s: np.ndarray, threshold: float) -> np.ndarray:
        raise NotImplementedError

    def grid(self, counts: np.ndarray, times_s: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def score(self, counts: np.ndarray, times_s: np.ndarray) -> np.ndarray:
        return local_deviation(counts, times_s)

    def stream(self, threshold: float | None = None) -> StreamingDetector:
        raise NotImplementedError(f"{self.name} has no streaming form (it needs the whole action)")

    def budget(self, counts: np.ndarray, times_s: np.ndarray, k: int) -> tuple[np.ndarray, dict]:
        run = lambda th: self.run(counts, times_s, th)  # noqa: E731
        idx, th, fix = search_threshold(run, k, self.grid(counts, times_s), self.score(counts, times_s))
        return idx, {"threshold": th, "fixup_frames": fix}

    def _threshold(self, threshold: float | None) -> float:
        return self.default_threshold if threshold is None else threshold


class _Algorithm1(Detector):
    default_threshold = 0.35

    def __init__(self, name: str, formula: str, stats: str, deadband_deg: float, search_deadband: bool = False):
        self.name, self.formula, self.stats, self.deadband_deg = name, formula, stats, deadband_deg
        self.search_deadband = search_deadband
        self.delay_frames = 1 if stats == "running" else None

    def cfg(self, threshold: float) -> Algorithm1Config:
        return Algorithm1Config(threshold, self.deadband_deg, self.formula, self.stats)

    def run(self, counts, times_s, threshold):
        return algorithm1_indices(counts, self.cfg(threshold))

    def score(self, counts, times_s):
        return algorithm1_scores(counts, self.cfg(self.default_threshold))

    def grid(self, counts, times_s):
        return _quantile_grid(self.score(counts, times_s)[1:-1])

    def budget(self, counts, times_s, k):
        rho = self.score(counts, times_s)  # rho and the direction rule do not depend on the threshold
        grid = _quantile_grid(rho[1:-1])
        best = None
        for db in DEADBAND_GRID_DEG if self.search_deadband else (self.deadband_deg,):
            dirs = direction_changes(counts, db)
            idx, th, fix = search_threshold(lambda th: algorithm1_from_parts(rho, dirs, th), k, grid, rho)
            # least fix-up first, then the deadband nearest the tuned one (the error is never consulted)
            cand = (fix, abs(db - self.deadband_deg), idx, th, db)
            if best is None or cand[:2] < best[:2]:
                best = cand
        fix, _, idx, th, db = best
        return idx, {"threshold": th, "deadband_deg": db, "fixup_frames": fix}

    def stream(self, threshold=None):
        return Algorithm1Stream(self.cfg(self._threshold(threshold)))


class _Condition(Detector):
    name = "condition"
    delay_frames = 1
    default_threshold = ConditionConfig().threshold

    def run(self, counts, times_s, threshold):
        return condition_indices(counts, times_s, ConditionConfig(max(0.0, threshold)))

    def score(self, counts, times_s):
        return condition_scores(counts, times_s)

    def grid(self, counts, times_s):
        return np.maximum(0.0, _quantile_grid(np.abs(joint_speeds_deg_s(counts, times_s)).ravel(), 64))

    def stream(self, threshold=None):
        return ConditionStream(ConditionConfig(self._threshold(threshold)))


class _Uniform(Detector):
    name = "uniform"
    delay_frames = 0
    default_threshold = 3.0  # frames between key poses

    def run(self, counts, times_s, threshold):
        return uniform_step_indices(np.asarray(counts).shape[0], int(round(threshold)))

    def budget(self, counts, times_s, k):
        return uniform_indices(np.asarray(counts).shape[0], k), {}

    def stream(self, threshold=None):
        return UniformStream(int(round(self._threshold(threshold))))


class _Optimal(Detector):
    name = "optimal"
    default_threshold = 1.0  # the largest equation-4 error (deg): the fewest key poses reaching it

    def run(self, counts, times_s, threshold):
        c, t = check_inputs(counts, times_s)
        n = c.shape[0]
        opt = optimal_many(c, t, range(min(2, n), n + 1))  # the optimal error falls as K grows
        return next((opt[k][0] for k in sorted(opt) if opt[k][1] <= threshold), np.arange(n, dtype=np.int64))

    def budget(self, counts, times_s, k):
        return optimal_indices(counts, times_s, k), {}


class _Keyclone(Detector):
    default_threshold = LookaheadConfig().threshold

    def __init__(self, name: str = "keyclone", delay_frames: int = 3, max_segment_frames: int = 48):
        self.name, self.delay_frames, self.max_segment_frames = name, delay_frames, max_segment_frames

    def cfg(self, threshold: float) -> LookaheadConfig:
        return LookaheadConfig(max(0.0, threshold), self.delay_frames, self.max_segment_frames)

    def run(self, counts, times_s, threshold):
        return lookahead_indices(counts, times_s, self.cfg(threshold))

    def grid(self, counts, times_s):
        return np.concatenate([[0.0], np.geomspace(0.02, 20000.0, 28)])

    def stream(self, threshold=None):
        return LookaheadStream(self.cfg(self._threshold(threshold)), n_joints=6)


_DETECTORS: dict[str, Detector] = {
    d.name: d
    for d in (
        _Keyclone(),
        _Keyclone("keyclone-d1", delay_frames=1),
        _Algorithm1("revised", "eq2", "offline", REVISED_DEADBAND_DEG),
        _Algorithm1("revised-live", "eq2", "running", REVISED_DEADBAND_DEG),
        _Algorithm1("original", "eq1", "offline", ORIGINAL_DEADBAND_DEG),
        _Algorithm1("original-live", "eq1", "running", ORIGINAL_DEADBAND_DEG),
        _Condition(),
        _Uniform(),
        _Optimal(),
    )
}
ALGORITHMS: tuple[str, ...] = tuple(_DETECTORS)
# Parameters a variant may set: ``get_detector("revised:deadband_deg=3")``.
_VARIANT_PARAMS = {_Algorithm1: ("deadband_deg", "search_deadband"), _Keyclone: ("delay_frames", "max_segment_frames")}


def get_detector(name: str) -> Detector:
    """The detector ``name``, or a variant ``NAME:key=value,...`` (``revised:deadband_deg=3``); else a KeyError."""
    base_name, _, spec = str(name).partition(":")
    try:
        base = _DETECTORS[base_name]
    except KeyError:
        raise KeyError(f"unknown key-pose algorithm {base_name!r}; expected one of {', '.join(ALGORITHMS)}") from None
    if not spec:
        return base
    allowed = _VARIANT_PARAMS.get(type(base), ())
    p: dict[str, float] = {}
    for item in spec.split(","):
        key, eq, val = item.partition("=")
        key = key.strip()
        if not eq or key not in allowed:
            raise KeyError(
                f"{base_name} variant parameter {item!r} not understood; "
                f"allowed: {', '.join(k + '=VALUE' for k in allowed) or 'none'}"
            )
        try:
            p[key] = float(val)
        except ValueError:
            raise KeyError(f"{base_name} variant parameter {key} needs a number, got {val!r}") from None
    if isinstance(base, _Algorithm1):
        db, search = p.get("deadband_deg", base.deadband_deg), bool(p.get("search_deadband", base.search_deadband))
        return _Algorithm1(name, base.formula, base.stats, db, search)
    d, w = int(p.get("delay_frames", base.delay_frames)), int(p.get("max_segment_frames", base.max_segment_frames))
    try:
        LookaheadConfig(delay_frames=d, max_segment_frames=w)
    except ValueError as e:
        raise KeyError(f"{name}: {e}") from None
    return _Keyclone(name, d, w)


def detect(
    counts: np.ndarray,
    times_s: np.ndarray,
    algorithm: str = DEFAULT_ALGORITHM,
    *,
    count: int | None = None,
    budget: float | None = None,
    threshold: float | None = None,
) -> KeyPoses:
    """Run one detector offline on a whole action: at most one of count / budget / threshold."""
    c, t = check_inputs(counts, times_s)
    det = get_detector(algorithm)
    if sum(x is not None for x in (count, budget, threshold)) > 1:
        raise ValueError("give at most one of count=, budget=, threshold=")
    if count is not None or budget is not None:
        k = k_from_budget(c.shape[0], count=count, budget=budget)
        idx, params = det.budget(c, t, k)
        params = {"mode": "budget", "count": k, **({"budget": float(budget)} if budget is not None else {}), **params}
    else:
        th = det._threshold(None if threshold is None else float(threshold))
        if not np.isfinite(th):
            raise ValueError(f"threshold must be finite, got {threshold}")
        idx = det.run(c, t, th)
        params = {"mode": "threshold", "threshold": th}
    idx = np.asarray(idx, dtype=np.int64)
    return KeyPoses(indices=idx, algorithm=det.name, params=params, error_deg=keypose_error_deg(c, t, idx))


def run_stream(det: StreamingDetector, counts: np.ndarray, times_s: np.ndarray) -> np.ndarray:
    """Feed a whole action to a streaming detector; the sorted key-pose indices it decided."""
    out: list[int] = []
    for i in range(len(times_s)):
        out.extend(det.push(counts[i], float(times_s[i])))
    out.extend(det.finish())
    return np.array(sorted(set(out)), dtype=np.int64)
