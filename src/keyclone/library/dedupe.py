"""The duplicate decision: which series represents an action, and when it is "known".

An action's *match series* is the sequence of group IDs the search compares:
- ``series="keyposes"`` (the paper): the group IDs of its stored key poses;
- ``series="resampled"`` (default, time-aware): the decoded replay motion sampled every
  ``sample_s`` seconds, each sample assigned to a codebook group, so a pose held longer
  weighs more and two executions at different speeds still align through the LCS.

Two group IDs match when their centroids are within ``match_tolerance_deg`` (0 = plain
LCS). Without verification an action whose best equation-3 similarity reaches
``threshold`` is a duplicate.

Two-stage decision (``verify_tolerance_deg > 0``): stage 1 is the exact indexed LCS
search, now a prefilter returning the ``verify_candidates`` best stored actions whose
similarity reaches ``threshold`` (ties to the lowest ids); stage 2 decodes those few and
compares motion with motion: LCSS of the resampled poses (every joint within ``verify_tolerance_deg``, the two samples
within ``verify_window`` of each other in relative time), divided by the longer length.
The best candidate reaching ``verify_threshold`` is the duplicate. With
``verify_other_arm_deg > 0`` (the default: 18 / 30 deg) stage 2 is per arm: the arm
that moves more over the two motions (summed joint ranges) is held to
``verify_tolerance_deg``, the other arm only to ``verify_other_arm_deg`` -- an arm that
barely moves is where the skeleton's IK is least stable (a hanging arm's shoulder roll
is nearly undefined). The codebook's
quantisation (groups 16 deg wide, matched at 25 deg) blurs poses by up to twice a
group's radius; stage 2 compares the stored motion itself (measured in
docs/benchmarks/library.md section 3).

Pure: no I/O; the library hands in the codebook and the index.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..kinematics.joints import DEG_PER_COUNT, JOINT_NAMES, N_JOINTS
from .similarity import NORMALISERS, SearchIndex, SearchResult, lcss

# the two arms, by joint name through the joint table (stage 2's per-arm option)
ARM_JOINTS = tuple(
    np.array([i for i, n in enumerate(JOINT_NAMES) if n.startswith(p)], dtype=np.int64) for p in ("l_", "r_")
)

SERIES = ("resampled", "keyposes")


@dataclass(frozen=True)
class MatchConfig:
    series: str = "resampled"  # "resampled" (time-aware) or "keyposes" (the paper's series)
    sample_s: float = 0.133  # sampling period of the resampled series in seconds
    match_tolerance_deg: float = 25.0  # group IDs match when centroids are this close (0 = equal IDs only)
    threshold: float = 0.5  # equation-3 similarity: a duplicate at or above it (one stage), a candidate (two stages)
    normaliser: str = "longer"  # equation 3's n: "longer", "shorter" or "new" (the new action's length)
    verify_tolerance_deg: float = 18.0  # > 0: stage 2 checks candidates by LCSS of the motion, joints this close (deg)
    verify_window: float = 0.2  # stage 2: matched samples at most this fraction of the duration apart in phase
    verify_threshold: float = 0.64  # stage 2: LCSS / longer length at or above which a candidate is a duplicate
    # (0.64: best F1 at precision >= 0.90 on s01-s03 for the per-arm default on the default storage;
    # `keyclone bench dedupe --what dedupe`)
    verify_candidates: int = 5  # stage 2 checks stage 1's best this many candidates (each is decoded: ~1 ms)
    verify_other_arm_deg: float = 30.0  # > 0: stage 2 holds only the arm moving more to verify_tolerance_deg,
    # the other arm to this (deg); 0 = every joint to verify_tolerance_deg (docs/benchmarks/library.md section 3;
    # 18 / 30 chosen on s01-s03 alone, by leave-one-subject-out within them)

    def __post_init__(self):
        rules = (
            ("series", self.series in SERIES, f"one of {', '.join(SERIES)}"),
            ("normaliser", self.normaliser in NORMALISERS, f"one of {', '.join(NORMALISERS)}"),
            ("threshold", 0.0 < self.threshold <= 1.0, "in (0, 1]"),
            ("sample_s", self.sample_s > 0, "> 0"),
            ("match_tolerance_deg", self.match_tolerance_deg >= 0, ">= 0"),
            ("verify_tolerance_deg", self.verify_tolerance_deg >= 0, ">= 0"),
            ("verify_window", 0.0 < self.verify_window <= 1.0, "in (0, 1]"),
            ("verify_threshold", 0.0 < self.verify_threshold <= 1.0, "in (0, 1]"),
            ("verify_other_arm_deg", self.verify_other_arm_deg >= 0, ">= 0"),
            ("verify_candidates", self.verify_candidates >= 1, ">= 1"),
        )
        for name, ok, what in rules:
            if not ok:
                raise ValueError(f"{name} must be {what}, got {getattr(self, name)!r}")

    @property
    def verifies(self) -> bool:
        """True when the decision has a stage 2 on the decoded motion."""
        return self.verify_tolerance_deg > 0

    def to_dict(self) -> dict:
        return asdict(self)


# the paper: plain LCS on the key poses' group IDs; threshold tuned on s01-s03 (docs/benchmarks/library.md)
PAPER_MATCH = MatchConfig(series="keyposes", match_tolerance_deg=0.0, threshold=0.28, verify_tolerance_deg=0.0)


def resample_keyposes(kp_counts: np.ndarray, kp_times_s: np.ndarray, sample_s: float) -> np.ndarray:
    """The linear-in-time replay of the key poses sampled every ``sample_s`` (always >= 1 sample)."""
    kp = np.asarray(kp_counts, dtype=np.float64).reshape(-1, N_JOINTS)
    t = np.asarray(kp_times_s, dtype=np.float64)
    if len(kp) == 1:
        return np.rint(kp).astype(np.int64)
    dur = float(t[-1] - t[0])
    n = int(np.floor(dur / sample_s + 1e-9)) + 1
    grid = t[0] + np.arange(n) * sample_s
    out = np.stack([np.interp(grid, t, kp[:, j]) for j in range(N_JOINTS)], axis=1)
    return np.rint(out).astype(np.int64)


def match_series(
    kp_counts: np.ndarray, kp_times_s: np.ndarray, keypose_groups: np.ndarray, codebook, config: MatchConfig
) -> np.ndarray:
    """The series the search compares (may open codebook groups in "resampled" mode)."""
    if config.series == "keyposes":
        return np.asarray(keypose_groups, dtype=np.int64)
    samples = resample_keyposes(kp_counts, kp_times_s, config.sample_s)
    return codebook.assign_many(samples)


def label_action(kp_counts, kp_times_s, group_ids, codebook, representation: str, config: MatchConfig):
    """Key-pose group IDs and the match series of a new action (may open codebook groups).

    Every key pose is assigned first, opening a group beyond the tolerance (Section 2.2):
    key poses are the turning points of the motion, and groups anchored on them served
    the match better than groups opened by evenly spaced samples (measured in
    docs/benchmarks/library.md). In ``"groups"`` form the series is then computed from
    the centroids (what is stored), in ``"tracks"`` form from the stored key poses.
    """
    if group_ids is None:
        group_ids = codebook.assign_many(kp_counts)
    group_ids = np.asarray(group_ids, dtype=np.int64)
    kp = codebook.centroids[group_ids] if representation == "groups" else kp_counts
    return group_ids, match_series(kp, kp_times_s, group_ids, codebook, config)


def decision_motion(kp_counts: np.ndarray, kp_times_s: np.ndarray, config: MatchConfig) -> np.ndarray:
    """The motion stage 2 compares: the replay of the key poses sampled every ``sample_s``."""
    return resample_keyposes(kp_counts, kp_times_s, config.sample_s)


def arm_ranges(motion: np.ndarray) -> np.ndarray:
    """Per arm (left, right) the sum of its joints' ranges (max - min, counts) over a motion."""
    m = np.asarray(motion, dtype=np.int64).reshape(-1, N_JOINTS)
    if len(m) == 0:
        return np.zeros(len(ARM_JOINTS), dtype=np.int64)
    r = m.max(axis=0) - m.min(axis=0)
    return np.array([int(r[j].sum()) for j in ARM_JOINTS], dtype=np.int64)


def verify_tolerances_deg(a: np.ndarray, b: np.ndarray, config: MatchConfig) -> np.ndarray:
    """Stage 2's tolerance per joint (deg) for motions a and b.

    Every joint gets ``verify_tolerance_deg``, unless ``verify_other_arm_deg > 0``: then
    the arm whose joints move less over both motions (summed ranges) gets that instead
    (a tie keeps both arms tight). Symmetric in a and b.
    """
    tol = np.full(N_JOINTS, float(config.verify_tolerance_deg))
    if config.verify_other_arm_deg > 0:
        ra, rb = arm_ranges(a) + arm_ranges(b)
        if ra != rb:
            tol[ARM_JOINTS[0] if ra < rb else ARM_JOINTS[1]] = config.verify_other_arm_deg
    return tol


def verify_similarity(a: np.ndarray, b: np.ndarray, config: MatchConfig) -> float:
    """Stage 2 similarity of two decision motions: LCSS / longer length (0 when either is empty)."""
    nn = max(len(a), len(b))
    if nn == 0:
        return 0.0
    if config.verify_other_arm_deg > 0:
        tol = verify_tolerances_deg(a, b, config) / DEG_PER_COUNT
    else:
        tol = config.verify_tolerance_deg / DEG_PER_COUNT
    return lcss(a, b, tol, config.verify_window) / nn


def find_duplicate(
    series: np.ndarray,
    index: SearchIndex,
    codebook,
    config: MatchConfig,
    match_matrix: np.ndarray | None = None,
    motion: np.ndarray | None = None,
    stored_motion=None,
) -> SearchResult:
    """Best stored action that is a duplicate (exact; ties to the lowest id).

    One-stage configurations: the best action at or above ``threshold``. Two-stage ones
    (``config.verifies``) with ``motion`` (the new action's :func:`decision_motion`) and
    ``stored_motion(action_id)`` (a stored action's): the candidate with the best stage-2
    similarity at or above ``verify_threshold``, its ``similarity`` being that figure.
    Without ``motion`` a two-stage configuration answers stage 1 only (the prefilter).
    """
    if match_matrix is None and config.match_tolerance_deg:
        match_matrix = codebook.match_relation(config.match_tolerance_deg)
    kw = dict(match=match_matrix, n_symbols=len(codebook), threshold=config.threshold, normaliser=config.normaliser)
    if not config.verifies or motion is None or stored_motion is None:
        return index.search(series, **kw)
    cands = index.candidates(series, **kw, limit=config.verify_candidates)
    best_id, best_s = None, -1.0
    for aid, _ in cands:
        s = verify_similarity(motion, stored_motion(aid), config)
        if s > best_s or (s == best_s and aid < best_id):
            best_id, best_s = aid, s
    if best_id is None or best_s < config.verify_threshold - 1e-12:
        return SearchResult(None, 0.0, 0, len(cands), len(cands))
    return SearchResult(best_id, best_s, 0, len(cands), len(cands))
