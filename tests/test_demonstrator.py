"""The built-in demonstrator: ground truth through the IK, the experiment's structure, noise."""

from __future__ import annotations

import numpy as np
import pytest

from keyclone.errors import InputError
from keyclone.kinematics import JOINT_NAMES, solve
from keyclone.kinematics.ik import LIMITS_HIGH_DEG, LIMITS_LOW_DEG
from keyclone.source import demonstrator as D
from keyclone.source import load
from keyclone.source.demonstrator import DEMO_ACTIONS, demo_action


@pytest.mark.parametrize("name", DEMO_ACTIONS)
def test_noise_free_ik_returns_ground_truth(name):
    for seed in (0, 1):
        sk = demo_action(name, seed=seed, noise=False)
        gt = sk.meta["angles_deg"]
        assert gt.shape == (sk.n_frames, 6)
        tr = solve(sk)
        assert np.max(np.abs(tr.angles_deg - gt)) < 1.0
        assert tr.n_clamped == 0


@pytest.mark.parametrize("name", DEMO_ACTIONS)
def test_shape_rate_rests_and_limits(name):
    sk = demo_action(name)
    assert 235 <= sk.n_frames <= 265 and sk.rate_hz == 15.0
    np.testing.assert_allclose(np.diff(sk.times_s), 1 / 15.0)
    gt = sk.meta["angles_deg"]
    # rests with arms down at both ends (pitch and roll 0)
    for k in (0, 1, -1, -2):
        assert np.all(np.abs(gt[k, [1, 2, 4, 5]]) < 1e-6)
    assert np.all(gt >= LIMITS_LOW_DEG - 1e-9) and np.all(gt <= LIMITS_HIGH_DEG + 1e-9)
    assert np.all(np.ptp(gt, axis=0) > 10)  # every joint moves


def test_noisy_ik_error_is_small_and_joints_get_inferred():
    errs = []
    for name in DEMO_ACTIONS:
        sk = demo_action(name, seed=3)
        tr = solve(sk)
        errs.append(np.mean(np.abs(tr.angles_deg - sk.meta["angles_deg"])))
        assert (sk.confidence == 0).any()  # some inferred joints
    assert max(errs) < 4.0
    assert min(errs) > 0.3  # the noise is real


def test_experiment_structure():
    a1 = demo_action("I", noise=False).meta["angles_deg"]
    a2 = demo_action("II", noise=False).meta["angles_deg"]
    a3 = demo_action("III", noise=False).meta["angles_deg"]
    # (IV's later part and its different start: test_action_iv_shares_only_is_later_part)
    # II is unlike I
    m = min(len(a1), len(a2))
    assert np.mean(np.abs(a2[:m] - a1[:m])) > 15
    # III repeats I with variation: close after time-normalising, not identical
    t = np.linspace(0, 1, 200)
    r1 = np.array([np.interp(t, np.linspace(0, 1, len(a1)), a1[:, j]) for j in range(6)]).T
    r3 = np.array([np.interp(t, np.linspace(0, 1, len(a3)), a3[:, j]) for j in range(6)]).T
    d13 = np.mean(np.abs(r3 - r1))
    r2 = np.array([np.interp(t, np.linspace(0, 1, len(a2)), a2[:, j]) for j in range(6)]).T
    assert 1.0 < d13 < 0.5 * np.mean(np.abs(r2 - r1))
    b3 = demo_action("III", seed=1, noise=False).meta["angles_deg"]
    assert b3.shape != a3.shape or not np.allclose(b3, a3)


def test_deterministic_and_seeded():
    a = demo_action("I", seed=4)
    b = demo_action("I", seed=4)
    c = demo_action("I", seed=5)
    np.testing.assert_array_equal(a.positions_m, b.positions_m)
    assert not np.allclose(a.positions_m, c.positions_m)
    np.testing.assert_array_equal(a.meta["angles_deg"], c.meta["angles_deg"])  # only III varies its script


def test_rate_hz_changes_sampling_not_duration():
    a = demo_action("I", rate_hz=30.0, noise=False)
    b = demo_action("I", noise=False)
    assert a.n_frames == pytest.approx(2 * b.n_frames, abs=2)
    assert a.times_s[-1] == pytest.approx(b.times_s[-1], abs=0.1)


def test_loader_demo_paths():
    sk = load("demo:II")
    assert sk.source == "demo:II" and sk.meta["action"] == "II"
    part = load("demo:I", frames=(10, 19))
    assert part.n_frames == 10 and part.meta["angles_deg"].shape == (10, 6)
    np.testing.assert_array_equal(part.frame_ids, np.arange(10, 20))
    np.testing.assert_allclose(part.meta["angles_deg"], demo_action("I").meta["angles_deg"][10:20])
    assert load("demo:III:2").meta["seed"] == 2
    with pytest.raises(InputError, match="unknown demo action"):
        load("demo:V")
    with pytest.raises(InputError):
        load("demo:I:x")
    assert JOINT_NAMES[0] == "l_elbow"


def _seconds(steps):
    return sum(d for d, _ in steps)


@pytest.mark.parametrize("rate_hz", [15.0, 30.0])
def test_action_iv_shares_only_is_later_part(rate_hz):
    """Paper 3.3.3: IV is partially similar to I - it does I's later part after a start of its own."""
    a1 = demo_action("I", noise=False, rate_hz=rate_hz).meta["angles_deg"]
    a4 = demo_action("IV", noise=False, rate_hz=rate_hz).meta["angles_deg"]
    # where each reaches the shared part: the pose at the end of I's first later move
    join1_s = _seconds(D._I_EARLY) + D._I_LATE[0][0]
    join4_s = _seconds(D._IV_OWN) + D._I_LATE[0][0]
    shift = (join4_s - join1_s) * rate_hz
    assert shift == pytest.approx(round(shift), abs=1e-6)  # whole frames: both sample it alike
    k1, shift = int(np.ceil(join1_s * rate_hz - 1e-6)), int(round(shift))
    late1, late4 = a1[k1:], a4[k1 + shift :]
    assert len(late1) == len(late4) and len(late1) >= 8.0 * rate_hz  # the whole later part, ~8 s
    np.testing.assert_allclose(late4, late1, atol=1e-6)
    pose = dict(D.REST_DEG)  # IV's join pose is where I's script is at the join
    for _, tgt in D._I_EARLY + D._I_LATE[:1]:
        pose.update(tgt)
    assert pose == D._JOIN_DEG and set(D._JOIN_DEG) == set(D._K)
    # its own part (after the opening rest, before it heads for the join) is unlike I's
    # early part under ANY alignment: each of its frames is compared with the nearest
    # frame of I before the join (a lower bound on every alignment's mean difference)
    own = a4[int(round(D._IV_OWN[0][0] * rate_hz)) : int(round(_seconds(D._IV_OWN) * rate_hz))]
    near_early = np.abs(own[:, None, :] - a1[None, :k1, :]).mean(axis=2).min(axis=1)
    assert near_early.mean() > 20.0
    near_all = np.abs(own[:, None, :] - a1[None, :, :]).mean(axis=2).min(axis=1)
    assert near_all.mean() > 15.0  # nor a copy of I's later part
    # and it is longer and busier: about a third more motion than I overall (Table 7: 93 vs 69)
    assert len(own) > len(a1[int(round(D._I_EARLY[0][0] * rate_hz)) : k1]) - 2 * rate_hz
    path1 = np.abs(np.diff(a1, axis=0)).sum()
    path4 = np.abs(np.diff(a4, axis=0)).sum()
    assert path4 > 1.33 * path1
    assert np.abs(np.diff(own, axis=0)).sum() > 2.0 * np.abs(np.diff(a1[:k1], axis=0)).sum()


@pytest.mark.parametrize("argv", [["library", "--db", "DB", "add", "demo:I:-1"], ["keyposes", "demo:I:-1"]])
def test_a_negative_demo_seed_is_one_clear_line(tmp_path, capsys, argv):
    from keyclone.cli.main import main

    assert main([str(tmp_path / "x.db") if a == "DB" else a for a in argv]) == 2
    cap = capsys.readouterr()  # (library add reports a rejected input on stdout, keyposes' error on stderr)
    out = cap.out + cap.err
    assert "demo seed must be >= 0, got -1" in out and "Traceback" not in out


def test_load_demo_refuses_a_negative_seed():
    with pytest.raises(InputError, match="demo seed must be >= 0"):
        load("demo:II:-3")
