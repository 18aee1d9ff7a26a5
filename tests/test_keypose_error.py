"""Equation 4 and the reconstruction by linear interpolation in time."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from keyclone.keypose.error import keypose_error_deg, per_joint_error_deg, reconstruct
from keyclone.kinematics.joints import DEG_PER_COUNT


def test_hand_computed_error_one_joint_of_six():
    c = np.full((3, 6), 2048, dtype=np.int64)
    c[1, 0] += 10  # one bump on the first joint
    t = np.array([0.0, 1.0, 2.0])
    per = per_joint_error_deg(c, t, [0, 2])
    assert per[0] == pytest.approx(10 / 3 * DEG_PER_COUNT)
    assert np.all(per[1:] == 0)
    assert keypose_error_deg(c, t, [0, 2]) == pytest.approx(10 / 18 * DEG_PER_COUNT)
    assert keypose_error_deg(c, t, [0, 1, 2]) == 0.0


def test_interpolation_is_in_time_not_in_frames():
    c = np.array([[0.0], [10.0], [30.0]])
    t = np.array([0.0, 1.0, 3.0])  # irregular: frame 1 is a third of the way in time
    rec = reconstruct(c, t, [0, 2])
    assert rec[1, 0] == pytest.approx(10.0)
    assert keypose_error_deg(c, t, [0, 2]) == pytest.approx(0.0)
    t2 = np.array([0.0, 1.5, 3.0])
    assert reconstruct(c, t2, [0, 2])[1, 0] == pytest.approx(15.0)


@pytest.mark.parametrize("bad", [[1, 2], [0, 1], [0, 2, 1, 2], []])
def test_bad_indices_rejected(bad):
    c = np.zeros((3, 6))
    with pytest.raises(ValueError):
        keypose_error_deg(c, np.arange(3.0), bad)


def test_bad_arrays_rejected():
    with pytest.raises(ValueError):
        keypose_error_deg(np.full((3, 6), np.nan), np.arange(3.0), [0, 2])
    with pytest.raises(ValueError):
        keypose_error_deg(np.zeros((3, 6)), np.array([0.0, 0.0, 1.0]), [0, 2])
    with pytest.raises(ValueError):
        keypose_error_deg(np.zeros((3, 6)), np.arange(4.0), [0, 2])


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 30), st.integers(0, 2**31 - 1))
def test_reconstruction_exact_at_key_poses_and_error_nonnegative(n, seed):
    rng = np.random.default_rng(seed)
    c = 2048 + np.cumsum(rng.integers(-20, 21, size=(n, 6)), axis=0)
    t = np.cumsum(rng.uniform(0.03, 0.3, n))
    k = rng.integers(2, n + 1)
    idx = np.unique(np.concatenate([[0, n - 1], rng.choice(n, size=k, replace=True)]))
    rec = reconstruct(c, t, idx)
    assert np.allclose(rec[idx], c[idx])
    e = keypose_error_deg(c, t, idx)
    assert e >= 0
    assert keypose_error_deg(c, t, np.arange(n)) == 0.0
    # every reconstructed value lies between the two key poses around it
    seg = np.searchsorted(idx, np.arange(n), side="right") - 1
    a, b = idx[np.minimum(seg, len(idx) - 2)], idx[np.minimum(seg, len(idx) - 2) + 1]
    assert np.all(rec >= np.minimum(c[a], c[b]) - 1e-9)
    assert np.all(rec <= np.maximum(c[a], c[b]) + 1e-9)
