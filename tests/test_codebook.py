"""Codebook: agglomerative build, incremental assignment, persistence."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from keyclone.bench.codebook import assign_plain
from keyclone.codebook import Codebook, CodebookConfig, build_codebook, chebyshev_deg
from keyclone.kinematics.joints import DEG_PER_COUNT, MAX_COUNTS, MIN_COUNTS, within_limits


def _poses(rng, n, centre, spread_counts):
    return np.clip(centre + rng.integers(-spread_counts, spread_counts + 1, size=(n, 6)), MIN_COUNTS, MAX_COUNTS)


def test_build_cuts_at_tolerance_and_members_are_within_it():
    rng = np.random.default_rng(0)
    a = _poses(rng, 30, np.array([2000, 1500, 2500, 1800, 2500, 1500]), 20)
    b = _poses(rng, 30, np.array([2600, 1000, 3500, 1300, 3300, 600]), 20)
    cb = build_codebook(np.concatenate([a, b]), CodebookConfig(tolerance_deg=10.0))
    assert len(cb) == 2
    ids, d = zip(*(cb.nearest(x) for x in np.concatenate([a, b])))
    assert set(ids[:30]) == {ids[0]} and set(ids[30:]) == {ids[30]} and ids[0] != ids[30]
    assert max(d) <= 10.0
    assert within_limits(cb.centroids)


def test_assign_opens_groups_beyond_tolerance_and_never_renumbers():
    cb = Codebook(np.array([[2000, 1500, 2500, 1800, 2500, 1500]]), tolerance_deg=5.0)
    before = cb.centroids.copy()
    near = before[0] + np.array([40, -40, 0, 0, 0, 0])  # 3.5 deg
    far = before[0] + np.array([0, 0, 0, 0, 100, 0])  # 8.8 deg
    assert cb.assign(near) == 0
    assert cb.assign(far) == 1
    assert cb.assign(far + 1) == 1
    assert np.array_equal(cb.centroids[0], before[0])
    assert len(cb) == 2 and cb.opened == [1]
    cb.truncate(1)
    assert len(cb) == 1


def test_assign_clamps_new_centroids_into_table6():
    cb = Codebook(None, 5.0)
    g = cb.assign(np.array([99999, -5, 0, 4095, 0, 4095]))
    assert within_limits(cb.centroids[g])


def test_match_relation_is_centroid_tolerance():
    c = np.array([[2000] * 6, [2050] * 6, [2400] * 6])
    cb = Codebook(c, 5.0)
    rel = cb.match_relation(5.0)
    mat = cb.match_matrix(5.0)
    assert rel[0, 1] and not rel[0, 2] and mat[0, 1] and not mat[1, 2]
    assert cb.match_relation(0) is None
    assert chebyshev_deg(c[0], c[1]) == pytest.approx(50 * DEG_PER_COUNT)


def test_config_validates():
    with pytest.raises(ValueError):
        CodebookConfig(tolerance_deg=-1)
    with pytest.raises(ValueError, match="centroid_step"):
        CodebookConfig(centroid_step=4)


def test_centroid_grid_of_16_stays_inside_table6():
    cb = Codebook(None, 5.0, centroid_step=16)
    for pose in (
        [1300, 512, 4095, 2700, 3584, 0],
        [1301, 2560, 2048, 1024, 1536, 2048],
        [2222, 1111, 3333, 2000, 2500, 1000],
    ):
        g = cb.assign(pose)
        c = cb.centroids[g]
        assert within_limits(c) and np.all(c % 16 == 0)
        assert np.all(np.abs(c - np.clip(pose, MIN_COUNTS, MAX_COUNTS)) <= 16)
    with pytest.raises(ValueError):
        CodebookConfig(centroid_step=3)


@settings(max_examples=60, deadline=None)
@given(
    st.integers(0, 2**32 - 1),
    st.integers(0, 40),
    st.integers(1, 60),
    st.sampled_from([4.0, 12.0, 16.0, 30.0]),
    st.sampled_from([1, 16]),
)
def test_assign_many_is_assign_pose_by_pose(seed, n_initial, n_poses, tol_deg, step):
    rng = np.random.default_rng(seed)
    base = np.array([2048, 2048, 2048, 2048, 2048, 2048], dtype=np.float64)
    init = base + rng.integers(-4, 5, (n_initial, 6)) * round(tol_deg / DEG_PER_COUNT / 2) if n_initial else None
    # clustered poses (ties and near-ties at the tolerance), some beyond Table 6 (clamped)
    lattice = round(tol_deg / DEG_PER_COUNT / 2)  # poses on a lattice of half the tolerance: exact ties are common
    poses = (
        base
        + rng.integers(-4, 5, (n_poses, 6)) * lattice
        + (rng.random((n_poses, 6)) < 0.1) * rng.normal(0, 40, (n_poses, 6))
    )
    poses[rng.random(n_poses) < 0.3] = poses[0]
    poses[rng.random(poses.shape) < 0.02] = -3000
    poses[rng.random(poses.shape) < 0.02] = 5000
    a = Codebook(None if init is None else init, tol_deg, step)
    b = a.copy()
    ga, gb = a.assign_many(poses), assign_plain(b, poses)
    assert ga.tolist() == gb.tolist()
    assert np.array_equal(a.centroids, b.centroids) and a.opened == b.opened


def test_assign_many_breaks_ties_to_the_older_group():
    cb = Codebook(np.array([[2048] * 6]), 10.0)
    t = int(10.0 / DEG_PER_COUNT) - 1  # just inside the tolerance
    # the second pose opens a group 2t away; the third is t from both: the older (lower) ID wins
    got = cb.assign_many(np.array([[2048] * 6, [2048 + 2 * t] + [2048] * 5, [2048 + t] + [2048] * 5]))
    assert got.tolist() == [0, 1, 0]
