"""`keyclone replay --input`'s mismatch warning: its two checks, and its margin measured on MSR."""

import numpy as np
import pytest

from keyclone.errors import InputError
from keyclone.kinematics.joints import DEG_PER_COUNT
from keyclone.library import Library
from keyclone.robot.session import KEYPOSE_WARN_DEG, duration_mismatch, keypose_distance_deg, load_recording


def test_duration_mismatch_needs_both_the_seconds_and_the_fraction():
    assert not duration_mismatch(2.0, 2.4)  # 0.4 s: under 0.5 s
    assert not duration_mismatch(10.0, 8.0)  # 2 s but 20 % of the longer
    assert duration_mismatch(2.0, 1.2) and duration_mismatch(1.2, 2.0)


def test_keypose_distance_is_the_rms_at_the_key_poses_times():
    t = np.linspace(0, 2, 31)
    ref = np.stack([2048 + 300 * np.sin(t + k) for k in range(6)], axis=1)
    idx = np.array([0, 7, 15, 30])
    assert keypose_distance_deg(ref, t, ref[idx], t[idx]) == pytest.approx(0.0, abs=1e-9)
    off = 10.0 / DEG_PER_COUNT
    assert keypose_distance_deg(ref, t, ref[idx] + off, t[idx]) == pytest.approx(10.0)
    # times count from each one's start: a recording that starts later lines up the same
    assert keypose_distance_deg(ref, t + 5.0, ref[idx] + off, t[idx]) == pytest.approx(10.0)


@pytest.mark.shared_data
def test_on_held_out_msr_people_the_margin_separates_own_recordings_from_others(msr_dir, tmp_path):
    """Measured on s04-s05 (people nothing was tuned on), with the key poses as the library stores them:
    no action warns against its own recording, and nearly every other recording that passes the
    duration check is warned about (docs/benchmarks/replay.md)."""
    lib = Library.open(tmp_path / "s05.db")
    recs = []
    for p in sorted(msr_dir.glob("*_s0[45]_*_skeleton3D.txt")):
        try:
            c, t = load_recording(str(p))
        except InputError:
            continue
        act = lib.get(lib.memorize(c, t, name=p.stem, force=True).action_id)
        recs.append((c, t, np.asarray(act.keyposes_counts), np.asarray(act.keyposes_t_s)))
    lib.close()
    own = np.array([keypose_distance_deg(c, t, kc, kt) for c, t, kc, kt in recs])
    other = np.array(
        [
            keypose_distance_deg(c, t, kc, kt)
            for i, (_, _, kc, kt) in enumerate(recs)
            for j, (c, t, _, _) in enumerate(recs)
            if i != j and not duration_mismatch(float(t[-1] - t[0]), float(kt[-1] - kt[0]))
        ]
    )
    assert len(own) > 90 and len(other) > 4000
    assert own.max() < KEYPOSE_WARN_DEG / 2
    assert (other > KEYPOSE_WARN_DEG).mean() > 0.9
