"""A tracks library's codebook is a function of its records: replaying them gives back every
group, series and reference (so the references are a derived index, not stored bytes)."""

import sqlite3

import numpy as np
import pytest

from keyclone.codebook import Codebook
from keyclone.errors import InputError
from keyclone.library import Library, LibraryConfig, MatchConfig, derived
from keyclone.library import encoding as enc
from test_library_store import demo_motion


def _rows(path):
    con = sqlite3.connect(str(path))
    rows = con.execute("SELECT id, data, groups, match, opened FROM actions ORDER BY id").fetchall()
    lit = {
        int(g): derived.centroid_from_blob(b, "t") for g, b in con.execute("SELECT id, centroid FROM literal_groups")
    }
    cents = [derived.centroid_from_blob(b, "t") for _, b in con.execute("SELECT id, centroid FROM groups ORDER BY id")]
    con.close()
    return rows, lit, np.array(cents, dtype=np.int64).reshape(-1, 6)


def _forced(path, n):
    """A new library at ``path`` holding ``n`` demonstrator motions (stored with force)."""
    lib = Library.open(path)
    for k in range(n):
        lib.memorize(*demo_motion(k, seed=k), force=True)
    return lib


def _assert_replay_gives_back(path, cfg):
    rows, lit, cents = _rows(path)
    got_c, got = derived.replay([(aid, data) for aid, data, *_ in rows], lit, cfg, str(path))
    assert np.array_equal(got_c, cents)
    for aid, _data, gb, mb, ob in rows:
        gids, series, idx = got[aid]
        assert np.array_equal(gids, enc.unpack_series(gb)) and np.array_equal(series, enc.unpack_series(mb))
        assert np.array_equal(idx, enc.unpack_references(ob))
    return len(rows), len(lit)


def test_records_alone_give_back_the_codebook_series_and_references(tmp_path):
    p = tmp_path / "r.db"
    lib = Library.open(p)
    assert lib.codebook_store == "replay"
    for k in range(10):  # duplicates are skipped (their groups rolled back), some forced, one by key poses
        lib.memorize(*demo_motion(k % 7, n=30 + 5 * k, seed=k, noise=9.0), force=k % 3 == 0)
    kp = np.array([[2048, 1500, 2300, 1800, 2600, 1700], [2600, 1200, 2900, 1500, 3000, 1400]])
    assert lib.add_keyposes(kp, np.array([0.0, 0.8])).decision == "stored"
    n_groups = len(lib.codebook)
    lib.close()
    lib = Library.open(p)
    cfg = lib.config
    assert _assert_replay_gives_back(p, cfg) == (lib.stats()["actions"], 0) and n_groups > 10
    # deleting openers: their groups become literal and enter the replay at their IDs
    openers = [r[0] for r in lib._conn.execute("SELECT id FROM actions WHERE length(opened) > 0 ORDER BY id")]
    lib.delete(openers[1])
    lib.delete(openers[-1])
    lib.memorize(*demo_motion(3, n=50, seed=77, noise=12.0), force=True)  # after the deletions
    lib.close()
    n, n_lit = _assert_replay_gives_back(p, cfg)
    assert n_lit > 0
    rep = Library.reindex(p, write=False)
    assert rep["replay_checked"] and rep["index_was_valid"] and rep["literal"] == n_lit


def test_initial_codebook_enters_the_replay_as_literals(tmp_path):
    init = Codebook(np.array([[2048, 2000, 2000, 2000, 2000, 2000], [2400, 2000, 2000, 2000, 2000, 2000]]), 16.0)
    p = tmp_path / "i.db"
    lib = Library.open(p, initial_codebook=init)
    for k in range(3):
        lib.memorize(*demo_motion(k, seed=k), force=True)
    cfg = lib.config
    lib.close()
    assert _assert_replay_gives_back(p, cfg)[1] == 2
    assert Library.reindex(p)["replay_checked"]


def test_bytes_per_frame_counts_no_references_when_replayed(tmp_path):
    p = tmp_path / "b.db"
    lib = _forced(p, 4)
    st = lib.stats()
    b = st["breakdown"]
    assert b["codebook_reference_bytes"] > 0 and b["codebook_bytes"] == 0
    assert st["bytes_per_frame"] == pytest.approx(b["record_bytes"] / st["frames"])
    lib.close()
    # the paper's group form keeps its codebook literally (the records are group IDs)
    cfg = LibraryConfig(
        representation="groups",
        match=MatchConfig(series="keyposes", match_tolerance_deg=0.0, threshold=0.6, verify_tolerance_deg=0.0),
    )
    g = Library.open(tmp_path / "g.db", cfg)
    g.memorize(*demo_motion(1))
    st = g.stats()
    assert st["codebook_store"] == "references" and st["breakdown"]["codebook_bytes"] > 0
    assert not Library.reindex(g.path, write=False)["replay_checked"]
    g.close()


def test_given_group_ids_must_be_the_librarys_own(tmp_path):
    lib = Library.open(tmp_path / "k.db")
    kp = np.array(
        [
            [2048, 1500, 2300, 1800, 2600, 1700],
            [2200, 1400, 2700, 1700, 2900, 1500],
            [2100, 1500, 2500, 1800, 2600, 1600],
        ]
    )
    kt = np.array([0.0, 0.6, 1.25])
    a = lib.get(lib.add_keyposes(kp, kt).action_id)
    n = len(lib.codebook)
    same = lib.add_keyposes(kp, kt, group_ids=a.group_ids, force=True)
    assert same.decision == "stored"
    other = a.group_ids[::-1].copy()
    assert not np.array_equal(other, a.group_ids)
    bad = lib.add_keyposes(kp, kt, group_ids=other, force=True)
    assert bad.decision == "rejected" and "without IDs" in bad.reason and bad.action_id is None
    assert len(lib.codebook) == n and lib.stats()["actions"] == 2  # nothing of it stayed
    lib.close()


def test_a_changed_series_is_caught_by_the_replay(tmp_path):
    p = tmp_path / "c.db"
    lib = _forced(p, 4)
    lib.close()
    con = sqlite3.connect(str(p))
    aid, data, gb, mb, ob = con.execute(
        "SELECT id, data, groups, match, opened FROM actions ORDER BY id DESC"
    ).fetchone()
    g = enc.unpack_series(gb).copy()
    g[-1] = 0 if g[-1] != 0 else 1  # a key pose's group changed, CRC recomputed: only the replay can tell
    gb2 = enc.pack_series(g)
    con.execute("UPDATE actions SET groups=?, crc=? WHERE id=?", (gb2, derived.row_crc(data, gb2, mb, ob), aid))
    con.commit()
    con.close()
    with pytest.raises(InputError, match=f"replayed from the records disagrees .*first at action {aid}"):
        Library.reindex(p, write=False)


def test_replay_refuses_inconsistent_literals():
    cfg = LibraryConfig()
    lib_kp = np.array([[2048, 1500, 2300, 1800, 2600, 1700], [2600, 1200, 2900, 1500, 3000, 1400]])
    from keyclone.library.tracks import tracks_from_keyposes

    data = enc.encode_tracks(tracks_from_keyposes(lib_kp, np.array([0.0, 0.8]), 1, "t"))
    cents, out = derived.replay([(1, data)], {}, cfg, "t")
    assert len(cents) >= 2 and len(out[1][2]) == len(cents)
    with pytest.raises(InputError, match="inside"):  # a literal where the record opens a group
        derived.replay([(1, data)], {1: cents[0]}, cfg, "t")
    with pytest.raises(InputError, match="past the codebook"):
        derived.replay([(1, data)], {len(cents) + 3: cents[0]}, cfg, "t")
    with pytest.raises(InputError, match="group-ID record"):
        derived.replay(
            [(1, enc.encode_groups(np.array([0, 1]), np.array([500])))], {0: cents[0], 1: cents[1]}, cfg, "t"
        )


def test_schema_2_library_keeps_its_references_as_truth(tmp_path):
    p = tmp_path / "old.db"
    lib = _forced(p, 3)
    lib.close()
    con = sqlite3.connect(str(p))  # what a schema-2 keyclone wrote: no codebook_store key
    con.execute("DELETE FROM meta WHERE key=?", (derived.STORE_KEY,))
    con.execute("UPDATE meta SET value='2' WHERE key='schema_version'")
    con.commit()
    con.close()
    lib = Library.open(p)
    st = lib.stats()
    assert (
        lib.codebook_store == "references"
        and st["breakdown"]["codebook_bytes"] == st["breakdown"]["codebook_reference_bytes"] > 0
    )
    lib.close()
    con = sqlite3.connect(str(p))
    con.execute("UPDATE meta SET value='sometimes' WHERE key=?", (derived.STORE_KEY,))
    con.commit()
    con.close()
    with pytest.raises(InputError, match="codebook_store"):
        Library.open(p)


@pytest.mark.shared_data
def test_msr_records_give_back_their_codebook(msr_files, tmp_path):
    from keyclone.kinematics import solve
    from keyclone.source import load

    p = tmp_path / "msr.db"
    lib = Library.open(p)
    for f in msr_files[::9]:  # 30 recordings, every subject and many actions
        try:
            tr = solve(load(f))
        except InputError:  # the five recordings with long tracking gaps
            continue
        lib.memorize(tr.counts, tr.times_s, source=str(f))
    cfg = lib.config
    stored = lib.stats()["actions"]
    lib.close()
    n, _ = _assert_replay_gives_back(p, cfg)
    assert n == stored > 10
