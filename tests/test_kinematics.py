"""Inverse kinematics: known angles back, camera pose irrelevant, singular pose, limits, NaN."""

from __future__ import annotations

import numpy as np
import pytest

from keyclone.errors import InputError
from keyclone.kinematics.ik import (
    LIMITS_HIGH_DEG,
    LIMITS_LOW_DEG,
    FrameSolver,
    IKConfig,
    forward_arms,
    solve,
    solve_angles,
    solve_frame,
)
from keyclone.kinematics.joints import JOINT_NAMES, counts_to_angles, joint_index, within_limits
from keyclone.source.skeleton import KINECT_JOINTS, Skeleton

L_P, L_R, L_E = joint_index("l_shoulder_pitch"), joint_index("l_shoulder_roll"), joint_index("l_elbow")
R_P, R_R, R_E = joint_index("r_shoulder_pitch"), joint_index("r_shoulder_roll"), joint_index("r_elbow")
NO_OFFSET = IKConfig(roll_offset_deg=0.0)


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def body(angles_deg: np.ndarray, *, rotation=None, offset_m=(0.0, 0.0, 2.5), roll_offset_deg=0.0) -> np.ndarray:
    """Skeleton positions (frames, 20, 3) in KINECT_JOINTS order for angles (frames, 6)."""
    a = np.atleast_2d(angles_deg)
    nf = a.shape[0]
    torso = {  # (forward, left, up) metres
        "hip_center": (0.0, 0.0, 0.0),
        "spine": (0.0, 0.0, 0.2),
        "shoulder_center": (0.0, 0.0, 0.45),
        "head": (0.0, 0.0, 0.65),
        "shoulder_left": (0.0, 0.18, 0.42),
        "shoulder_right": (0.0, -0.18, 0.42),
        "hip_left": (0.0, 0.1, 0.0),
        "hip_right": (0.0, -0.1, 0.0),
        "knee_left": (0.0, 0.1, -0.45),
        "knee_right": (0.0, -0.1, -0.45),
        "ankle_left": (0.0, 0.1, -0.85),
        "ankle_right": (0.0, -0.1, -0.85),
        "foot_left": (0.1, 0.1, -0.9),
        "foot_right": (0.1, -0.1, -0.9),
    }
    arms = forward_arms(a, roll_offset_deg=roll_offset_deg)
    pts = np.zeros((nf, len(KINECT_JOINTS), 3))
    for j, n in enumerate(KINECT_JOINTS):
        if n in torso:
            pts[:, j] = torso[n]
    for side in ("left", "right"):
        sh = np.array(torso[f"shoulder_{side}"])
        pts[:, KINECT_JOINTS.index(f"elbow_{side}")] = sh + arms[f"elbow_{side}"]
        w = sh + arms[f"wrist_{side}"]
        pts[:, KINECT_JOINTS.index(f"wrist_{side}")] = w
        pts[:, KINECT_JOINTS.index(f"hand_{side}")] = w + 0.3 * (arms[f"wrist_{side}"] - arms[f"elbow_{side}"])
    # torso (f, l, u) -> Kinect camera (x = -l, y = u, z = -f) for a person facing the camera
    cam = np.stack([-pts[..., 1], pts[..., 2], -pts[..., 0]], axis=-1)
    if rotation is not None:
        cam = cam @ np.asarray(rotation).T
    return cam + np.asarray(offset_m)


def skel_of(pos: np.ndarray) -> Skeleton:
    nf = pos.shape[0]
    return Skeleton(pos, KINECT_JOINTS, np.arange(nf) / 15.0, np.ones(pos.shape[:2]), "synthetic", 15.0)


def random_angles(rng, n):
    """Angles well inside the limits and away from the singular pose (roll <= 60 or pitch ~ fixed)."""
    a = np.zeros((n, 6))
    a[:, [L_P, R_P]] = rng.uniform(0, 170, size=(n, 2))
    a[:, [L_R, R_R]] = rng.uniform(-30, 60, size=(n, 2))
    a[:, [L_E, R_E]] = rng.uniform(2, 88, size=(n, 2))
    return a


def smooth_angles(rng, n):
    """A smooth random motion inside the limits, away from the singular pose."""
    t = np.linspace(0, 1, n)[:, None]
    lo = np.array([2, -30, 0, 2, -30, 0.0])
    hi = np.array([88, 60, 170, 88, 60, 170.0])
    ph = rng.uniform(0, 2 * np.pi, size=(3, 6))
    w = 0.5 + 0.5 * np.mean([np.sin(2 * np.pi * (k + 1) * t + ph[k]) for k in range(3)], axis=0)
    return lo + (hi - lo) * w


def test_known_angles_come_back_frame_by_frame():
    rng = np.random.default_rng(1)
    truth = random_angles(rng, 300)
    pos = body(truth)
    got = np.array([solve_frame(p, KINECT_JOINTS, config=NO_OFFSET) for p in pos])
    np.testing.assert_allclose(got, truth, atol=1e-6)


def test_known_angles_come_back_on_a_sequence():
    rng = np.random.default_rng(11)
    truth = smooth_angles(rng, 400)
    got = solve_angles(body(truth), KINECT_JOINTS, NO_OFFSET)
    np.testing.assert_allclose(got, truth, atol=1e-6)


def test_roll_offset_is_consistent_between_fk_and_ik():
    rng = np.random.default_rng(2)
    truth = smooth_angles(rng, 100)
    got = solve_angles(body(truth, roll_offset_deg=10.0), KINECT_JOINTS)  # default config: offset 10
    np.testing.assert_allclose(got, truth, atol=1e-6)


def test_hanging_arms_read_zero_and_signs():
    zero = np.zeros((1, 6))
    np.testing.assert_allclose(solve_angles(body(zero), KINECT_JOINTS, NO_OFFSET)[0], 0.0, atol=1e-9)
    # left arm raised forward 45 deg: the left elbow is in front of the body (towards the camera: -z)
    a = np.zeros((1, 6))
    a[0, L_P] = 45.0
    pos = body(a)
    el = pos[0, KINECT_JOINTS.index("elbow_left")]
    sh = pos[0, KINECT_JOINTS.index("shoulder_left")]
    assert el[2] < sh[2] - 0.1
    # right arm abducted 30 deg: the right elbow moves to the person's right (+x for the camera)
    a = np.zeros((1, 6))
    a[0, R_R] = 30.0
    pos = body(a)
    assert pos[0, KINECT_JOINTS.index("elbow_right"), 0] > pos[0, KINECT_JOINTS.index("shoulder_right"), 0] + 0.1
    got = solve_angles(pos, KINECT_JOINTS, NO_OFFSET)[0]
    assert got[R_R] == pytest.approx(30.0, abs=1e-6) and got[L_R] == pytest.approx(0.0, abs=1e-6)


def test_camera_pose_does_not_matter():
    rng = np.random.default_rng(3)
    truth = smooth_angles(rng, 50)
    base = solve_angles(body(truth), KINECT_JOINTS)
    for _ in range(5):
        rot = random_rotation(rng)
        moved = body(truth, rotation=rot, offset_m=rng.normal(size=3) * 3)
        np.testing.assert_allclose(solve_angles(moved, KINECT_JOINTS), base, atol=1e-6)


def test_reference_and_vectorised_agree_on_noisy_sequences():
    rng = np.random.default_rng(4)
    n = 200
    t = np.linspace(0, 1, n)
    a = np.zeros((n, 6))
    a[:, L_R] = 100 * np.sin(np.pi * t)  # through the singular pose and beyond
    a[:, L_P] = 20 * t
    a[:, R_P] = 150 * np.sin(np.pi * t)
    a[:, R_R] = 40 * t
    a[:, [L_E, R_E]] = 30
    pos = body(a) + rng.normal(scale=0.01, size=(n, 20, 3))
    vec = solve_angles(pos, KINECT_JOINTS)
    prev = None
    ref = []
    for k in range(n):
        out = solve_frame(pos[k], KINECT_JOINTS, prev_angles_deg=prev)
        prev = out
        ref.append(out)
    np.testing.assert_allclose(vec, np.array(ref), atol=1e-9)
    solver = FrameSolver()
    live = np.array([solver.step(pos[k], KINECT_JOINTS) for k in range(n)])
    np.testing.assert_allclose(live, vec, atol=1e-9)


def test_singular_arm_out_sideways_keeps_pitch_continuous():
    rng = np.random.default_rng(5)
    n = 120
    a = np.zeros((n, 6))
    a[:, L_R] = np.linspace(0, 120, n)  # sideways raise through horizontal (roll 90) to 120
    a[:, L_E] = 10
    pos = body(a, roll_offset_deg=0.0) + rng.normal(scale=0.008, size=(n, 20, 3))
    got = solve_angles(pos, KINECT_JOINTS, NO_OFFSET)
    # pitch stays near 0 (held through the singular pose, no flip to 180)
    assert np.max(np.abs(got[:, L_P])) < 20.0
    assert np.max(np.abs(np.diff(got[:, L_P]))) < 25.0
    # near the singular pose (roll 80..100) holding beats trusting the ill-defined pitch
    raw = solve_angles(pos, KINECT_JOINTS, IKConfig(roll_offset_deg=0.0, hold_band_deg=0.0, blend_band_deg=0.0))
    win = (a[:, L_R] > 80) & (a[:, L_R] < 100)
    assert np.std(got[win, L_P]) < 0.5 * np.std(raw[win, L_P])
    # roll follows through 90 and beyond
    assert np.max(np.abs(got[:, L_R] - a[:, L_R])) < 8.0
    assert got[-1, L_R] > 110.0


def test_backwards_swing_and_overbent_elbow_are_clamped_and_counted():
    a = np.zeros((3, 6))
    a[0, L_P] = -30.0  # arm swung backwards: the robot's pitch cannot
    a[1, R_E] = 130.0  # elbow beyond the 90 deg limit
    a[2, L_R] = -60.0  # adduction across the body beyond -45
    traj = solve(skel_of(body(a)), NO_OFFSET)
    assert traj.clamped[0, L_P] and traj.clamped[1, R_E] and traj.clamped[2, L_R]
    assert traj.n_clamped == 3
    assert within_limits(traj.counts)
    ang = counts_to_angles(traj.counts)
    assert ang[0, L_P] == pytest.approx(0.0, abs=0.1)
    assert ang[1, R_E] == pytest.approx(90.0, abs=0.1)
    a = traj.angles_deg
    exc = np.maximum(LIMITS_LOW_DEG - a, 0.0) + np.maximum(a - LIMITS_HIGH_DEG, 0.0)
    assert exc[0, L_P] == pytest.approx(30.0, abs=1e-6) and exc[1, R_E] == pytest.approx(40.0, abs=1e-6)


def test_nan_and_inf_never_pass():
    rng = np.random.default_rng(6)
    truth = random_angles(rng, 20)
    pos = body(truth)
    pos[3, KINECT_JOINTS.index("elbow_left")] = np.nan
    pos[7] = np.inf
    pos[0, KINECT_JOINTS.index("hip_left")] = np.nan
    traj = solve(skel_of(pos))
    assert np.isfinite(traj.angles_deg).all()
    assert within_limits(traj.counts)
    assert traj.clamped[7].all() and traj.clamped[3, L_P] and traj.clamped[3, L_E]
    # frame 7 holds frame 6's angles (the robot keeps still)
    np.testing.assert_allclose(traj.angles_deg[7], traj.angles_deg[6])
    solver = FrameSolver()
    out = solver.step(np.full((20, 3), np.nan), KINECT_JOINTS)
    assert np.isfinite(out).all() and solver.last_held.all()


def test_missing_joint_is_input_error():
    pos = body(np.zeros((2, 6)))
    keep = [i for i, n in enumerate(KINECT_JOINTS) if n != "wrist_left"]
    sk = Skeleton(pos[:, keep], tuple(KINECT_JOINTS[i] for i in keep), np.arange(2.0), np.ones((2, 19)), "x.csv")
    with pytest.raises(InputError, match="wrist_left"):
        solve(sk)


def test_torso_without_hips_uses_spine():
    rng = np.random.default_rng(7)
    truth = random_angles(rng, 10)
    pos = body(truth)
    keep = [i for i, n in enumerate(KINECT_JOINTS) if n not in ("hip_left", "hip_right", "hip_center")]
    names = tuple(KINECT_JOINTS[i] for i in keep)
    np.testing.assert_allclose(solve_angles(pos[:, keep], names, NO_OFFSET), truth, atol=1e-6)


def test_config_validation():
    with pytest.raises(ValueError):
        IKConfig(hold_band_deg=30, blend_band_deg=10)
    with pytest.raises(ValueError):
        IKConfig(up_from="neck")
    with pytest.raises(ValueError):
        IKConfig(roll_offset_deg=float("nan"))


@pytest.mark.shared_data
def test_real_msr_hanging_arms_near_zero(msr_files):
    from keyclone.source import load

    first = []
    for f in msr_files:
        try:
            sk = load(f)
        except InputError:
            continue  # a few files have long tracking gaps (see test_source_msr)
        first.append(solve(sk).angles_deg[:3].mean(axis=0))
    med = np.median(np.array(first), axis=0)
    for name in ("l_shoulder_pitch", "r_shoulder_pitch", "l_shoulder_roll", "r_shoulder_roll"):
        assert abs(med[JOINT_NAMES.index(name)]) < 7.0, (name, med)
    for name in ("l_elbow", "r_elbow"):  # relaxed arms are a little bent, never hyper-extended
        assert 0.0 <= med[JOINT_NAMES.index(name)] < 30.0, (name, med)


def test_reference_equals_vectorised_on_random_bodies():
    from hypothesis import given, settings
    from hypothesis import strategies as st

    @settings(max_examples=40, deadline=None)
    @given(st.integers(0, 2**31 - 1), st.integers(1, 30), st.floats(0.0, 0.08))
    def check(seed, n, noise_m):
        rng = np.random.default_rng(seed)
        a = rng.uniform([-20, -60, -40, -20, -60, -40], [140, 160, 220, 140, 160, 220], size=(n, 6))
        pos = body(a, rotation=random_rotation(rng)) + rng.normal(scale=noise_m, size=(n, 20, 3))
        if n > 3:
            pos[rng.integers(n), rng.integers(20)] = np.nan
        vec = solve_angles(pos, KINECT_JOINTS)
        solver_prev = np.full(6, np.nan)
        for k in range(n):
            ref = solve_frame(pos[k], KINECT_JOINTS, prev_angles_deg=solver_prev)
            np.testing.assert_allclose(ref, vec[k], atol=1e-9, equal_nan=True)
            solver_prev = np.where(np.isfinite(ref), ref, solver_prev)

    check()


def test_source_declared_roll_offset():
    from keyclone.kinematics import config_for

    truth = smooth_angles(np.random.default_rng(8), 30)
    sk = skel_of(body(truth))  # anatomical shoulders: no Kinect bias
    assert config_for(sk).roll_offset_deg == 10.0
    sk.meta["ik_roll_offset_deg"] = 0.0
    np.testing.assert_allclose(solve(sk).angles_deg, truth, atol=1e-6)
    sk.meta["ik_roll_offset_deg"] = "x"
    with pytest.raises(InputError):
        solve(sk)


def test_inf_elbow_is_not_a_number_but_held():
    pos = body(np.zeros((3, 6)))
    pos[1, KINECT_JOINTS.index("wrist_left")] = np.inf
    raw = solve_angles(pos, KINECT_JOINTS)
    assert np.isnan(raw[1, L_E]) and np.isfinite(raw[1, R_E])
    ref = solve_frame(pos[1], KINECT_JOINTS)
    assert np.isnan(ref[L_E])
    traj = solve(skel_of(pos))
    assert traj.clamped[1, L_E] and traj.angles_deg[1, L_E] == traj.angles_deg[0, L_E]
