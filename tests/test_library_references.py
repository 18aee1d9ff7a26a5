"""The codebook stored as references: derivation, reindex, migration from schema 1, corruption, deletion."""

import shutil
import sqlite3

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from keyclone.cli.main import main
from keyclone.errors import InputError
from keyclone.library import SCHEMA_VERSION, Library, LibraryConfig, MatchConfig, derived
from keyclone.library import encoding as enc
from test_library_store import demo_motion

PROBES = [demo_motion(k, n=40 + 3 * k, seed=100 + k, noise=8.0) for k in range(6)]


def _build(path, n=8, cfg=None):
    lib = Library.open(path, cfg)
    for k in range(n):
        lib.memorize(*demo_motion(k, n=35 + 4 * k, seed=k, noise=10.0), name=f"m{k}", force=True)
    return lib


def _decisions(path):
    """What a library answers for the probes (each sees the ones before), on a throw-away copy."""
    tmp = str(path) + ".probe"
    for s in ("", "-wal", "-shm"):
        shutil.copy(str(path) + s, tmp + s) if (path.parent / (path.name + s)).exists() else None
    lib = Library.open(tmp)
    out = [
        (r.decision, r.matched_id, round(r.similarity, 9), r.groups_opened) for r in (lib.memorize(*p) for p in PROBES)
    ]
    cents = lib.codebook.centroids.copy()
    lib.close()
    return out, cents


def _checkpoint(lib):
    lib._conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    lib.close()


@pytest.fixture
def built(tmp_path):
    p = tmp_path / "lib.db"
    lib = _build(p)
    cents = lib.codebook.centroids.copy()
    _checkpoint(lib)
    return p, cents


# -- the code -------------------------------------------------------------------------------
@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(1, 5000), max_size=60))
def test_references_round_trip(gaps):
    idx = np.cumsum(gaps) - 1
    blob = enc.pack_references(idx)
    assert np.array_equal(enc.unpack_references(blob), idx)
    assert (blob == b"") == (len(idx) == 0)


@settings(max_examples=300, deadline=None)
@given(st.binary(min_size=1, max_size=12))
def test_references_random_bytes_parse_canonically_or_fail(blob):
    try:
        idx = enc.unpack_references(blob)
    except InputError as e:
        assert "references" in str(e)
        return
    assert enc.pack_references(idx) == blob  # nothing else is accepted


def test_pack_references_refuses_non_increasing():
    with pytest.raises(ValueError):
        enc.pack_references([3, 3])
    with pytest.raises(ValueError):
        enc.pack_references([-1])


# -- the library -------------------------------------------------------------------------------
def test_every_opened_group_is_a_reference(tmp_path):
    lib = _build(tmp_path / "r.db")
    st_ = lib.stats()
    assert st_["groups"] == len(lib.codebook) > 8
    assert st_["groups_referenced"] == st_["groups"] and st_["groups_literal"] == 0
    b = st_["breakdown"]
    # a tracks library replays its codebook from the records: the references are derived, not stored truth
    assert st_["codebook_store"] == "replay" and b["codebook_bytes"] == b["codebook_literal_bytes"] == 0
    assert 0 < b["codebook_reference_bytes"] <= 3 * st_["groups"]  # a quarter of literal centroids or less
    assert b["centroid_index_bytes"] >= 6 * st_["groups"]  # derived, not in bytes_per_frame
    frames = st_["frames"]
    assert st_["bytes_per_frame"] == pytest.approx((b["record_bytes"] + b["codebook_bytes"]) / frames)
    # each reference gives back its centroid from the record alone
    rep = Library.reindex(lib.path, write=False)
    assert rep["index_was_valid"] and rep["referenced"] == st_["groups"] and rep["replay_checked"]
    lib.close()


def test_paper_form_and_initial_codebook_stay_literal(tmp_path):
    cfg = LibraryConfig(
        representation="groups",
        match=MatchConfig(series="keyposes", match_tolerance_deg=0.0, threshold=0.6, verify_tolerance_deg=0.0),
    )
    lib = _build(tmp_path / "g.db", 4, cfg)
    st_ = lib.stats()
    assert st_["groups_literal"] == st_["groups"] > 0 and st_["breakdown"]["codebook_reference_bytes"] == 0
    assert Library.reindex(lib.path)["index_was_valid"]
    lib.close()
    from keyclone.codebook import Codebook

    init = Codebook(np.array([[2048, 2000, 2000, 2000, 2000, 2000], [2100, 2000, 2000, 2000, 2000, 2000]]), 16.0)
    lib = Library.open(tmp_path / "i.db", initial_codebook=init)
    lib.memorize(*demo_motion(1))
    st_ = lib.stats()
    assert st_["groups_literal"] == 2 and st_["groups_referenced"] == st_["groups"] - 2
    assert Library.reindex(lib.path)["index_was_valid"]
    lib.close()


@pytest.mark.parametrize("damage", ["drop_rows", "alter_centroid", "alter_digest", "drop_one"])
def test_reindex_rebuilds_the_same_centroids_and_decisions(built, damage):
    p, cents = built
    want_decisions, want_cents = _decisions(p)
    con = sqlite3.connect(p)
    if damage == "drop_rows":
        con.execute("DELETE FROM groups")
    elif damage == "drop_one":
        con.execute("DELETE FROM groups WHERE id = (SELECT max(id) FROM groups)")
    elif damage == "alter_centroid":
        b = bytearray(con.execute("SELECT centroid FROM groups WHERE id=3").fetchone()[0])
        b[0] ^= 0x01
        con.execute("UPDATE groups SET centroid=? WHERE id=3", (bytes(b),))
    else:
        con.execute("UPDATE meta SET value='1 2' WHERE key='centroid_index'")
    con.commit()
    con.close()
    with pytest.raises(InputError, match="reindex"):
        Library.open(p)
    assert Library.reindex(p, write=False)["written"] is False
    with pytest.raises(InputError, match="reindex"):  # --check wrote nothing
        Library.open(p)
    rep = Library.reindex(p)
    assert rep["written"] and not rep["index_was_valid"] and rep["index_rows_differing"] >= (damage != "alter_digest")
    lib = Library.open(p)
    assert np.array_equal(lib.codebook.centroids, cents)
    lib.close()
    assert Library.reindex(p)["index_was_valid"]
    got_decisions, got_cents = _decisions(p)
    assert got_decisions == want_decisions and np.array_equal(got_cents, want_cents)


def test_reindex_cli(built, capsys):
    p, _ = built
    assert main(["library", "--db", str(p), "reindex"]) == 0
    assert "was valid" in capsys.readouterr().out
    con = sqlite3.connect(p)
    con.execute("DELETE FROM groups")
    con.commit()
    con.close()
    assert main(["library", "--db", str(p), "stats", "--json"]) == 2
    assert "reindex" in capsys.readouterr().err
    assert main(["library", "--db", str(p), "reindex", "--check", "--json"]) == 1
    assert main(["library", "--db", str(p), "reindex", "--json"]) == 0
    assert main(["library", "--db", str(p), "stats", "--json"]) == 0


# -- corrupt references --------------------------------------------------------------------------
def _first_opener(con):
    return con.execute(
        "SELECT id, data, groups, match, opened FROM actions WHERE length(opened) > 0 ORDER BY id LIMIT 1"
    ).fetchone()


@pytest.mark.parametrize("how", ["garbage", "truncated", "past_the_points", "shifted", "one_fewer", "no_crc_update"])
def test_corrupt_references_are_an_error_never_a_wrong_centroid(built, how):
    p, cents = built
    con = sqlite3.connect(p)
    aid, data, gb, mb, ob = _first_opener(con)
    idx = enc.unpack_references(ob)
    if how in ("garbage", "no_crc_update"):
        new = bytes(b ^ 0xA5 for b in ob) + b"\x01"
    elif how == "truncated":
        new = enc.pack_references(idx)[:-1] + b"\x00" if len(ob) > 1 else b"\x00"
    elif how == "past_the_points":
        new = enc.pack_references(np.concatenate([idx, [idx[-1] + 10_000]]))
    elif how == "shifted":  # a later point, which may even carry the same group: not where it was opened
        lab = derived.labels_of(enc.unpack_series(gb), enc.unpack_series(mb), LibraryConfig().match)
        later = [i for i in range(idx[-1] + 1, len(lab)) if lab[i] == lab[idx[-1]]]
        new = enc.pack_references(np.concatenate([idx[:-1], [later[0] if later else idx[-1] + 1]]))
    else:
        new = enc.pack_references(idx[:-1])
    crc = (
        derived.row_crc(data, gb, mb, new)
        if how != "no_crc_update"
        else con.execute("SELECT crc FROM actions WHERE id=?", (aid,)).fetchone()[0]
    )
    con.execute("UPDATE actions SET opened=?, crc=? WHERE id=?", (new, crc, aid))
    con.commit()
    con.close()
    # (one reference fewer shifts the runs: the next opener is the first to disagree)
    with pytest.raises(InputError, match=f"action {aid}" if how != "one_fewer" else r"action \d+") as e:
        Library.reindex(p)
    assert "corrupt" in str(e.value)
    lib = Library.open(p)  # the index (verified) still answers; it was not rewritten
    assert np.array_equal(lib.codebook.centroids, cents)
    if how == "no_crc_update":
        with pytest.raises(InputError, match="CRC"):
            lib.get(aid)
    lib.close()


# -- deleting an opener -----------------------------------------------------------------------------
@pytest.mark.parametrize("corrupt_row", [False, True])
def test_delete_of_an_opener_keeps_its_groups_literally(built, corrupt_row):
    p, cents = built
    con = sqlite3.connect(p)
    openers = [r[0] for r in con.execute("SELECT id FROM actions WHERE length(opened) > 0 ORDER BY id")]
    aid = openers[len(openers) // 2]
    n_refs = len(enc.unpack_references(con.execute("SELECT opened FROM actions WHERE id=?", (aid,)).fetchone()[0]))
    if corrupt_row:  # its references garbled: delete still finds its groups (those no other action names)
        con.execute("UPDATE actions SET opened=? WHERE id=?", (b"\xff\xff\xff", aid))
    con.commit()
    con.close()
    lib = Library.open(p)
    before = {r["id"]: lib.get(r["id"]).keyposes_counts for r in lib.list() if r["id"] != aid}
    lib.delete(aid)
    st_ = lib.stats()
    assert st_["groups_literal"] == n_refs and st_["groups"] == len(cents)
    assert st_["breakdown"]["codebook_literal_bytes"] >= 6 * n_refs
    lib.close()
    assert Library.reindex(p)["index_was_valid"]
    con = sqlite3.connect(p)
    con.execute("DELETE FROM groups")  # the deleted opener's groups come back from their literal rows
    con.commit()
    con.close()
    assert Library.reindex(p)["written"]
    lib = Library.open(p)
    assert np.array_equal(lib.codebook.centroids, cents)
    assert all(np.array_equal(lib.get(i).keyposes_counts, kp) for i, kp in before.items())
    r = lib.memorize(*demo_motion(7, n=50, seed=77, noise=10.0), force=True)  # grows on, still derivable
    assert r.decision == "stored"
    lib.close()
    assert Library.reindex(p)["index_was_valid"]


# -- schema 1 -> 2 ---------------------------------------------------------------------------------
_V1_SCHEMA = """
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE groups (id INTEGER PRIMARY KEY, centroid BLOB NOT NULL);
CREATE TABLE actions (
    id INTEGER PRIMARY KEY AUTOINCREMENT, name TEXT NOT NULL, tags TEXT NOT NULL DEFAULT '[]',
    created REAL NOT NULL, source TEXT NOT NULL DEFAULT '', frames INTEGER NOT NULL DEFAULT 0,
    data BLOB NOT NULL, groups BLOB NOT NULL, match BLOB NOT NULL, crc INTEGER NOT NULL
);
"""


def _as_schema1(src, dst, drop_ids=()):
    """A schema-1 file (the layout and CRC of the first version) holding ``src``'s actions and codebook."""
    s = sqlite3.connect(src)
    d = sqlite3.connect(dst)
    d.executescript(_V1_SCHEMA)
    for k, v in s.execute("SELECT key, value FROM meta WHERE key != 'centroid_index'"):
        d.execute("INSERT INTO meta VALUES (?, ?)", (k, "1" if k == "schema_version" else v))
    d.executemany("INSERT INTO groups VALUES (?, ?)", s.execute("SELECT id, centroid FROM groups").fetchall())
    for row in s.execute("SELECT id, name, tags, created, source, frames, data, groups, match FROM actions"):
        if row[0] not in drop_ids:  # a schema-1 delete left the groups behind
            d.execute("INSERT INTO actions VALUES (?,?,?,?,?,?,?,?,?,?)", (*row, derived.row_crc(*row[6:9])))
    d.commit()
    d.close()
    s.close()


@pytest.mark.parametrize("deleted", [False, True])
def test_migration_from_schema1(built, tmp_path, deleted):
    p, cents = built
    con = sqlite3.connect(p)
    want = dict(con.execute("SELECT id, opened FROM actions"))
    con.close()
    openers = sorted(i for i, o in want.items() if o)
    drop = {openers[1]} if deleted else set()
    q = tmp_path / "v1.db"
    _as_schema1(p, q, drop)
    lib = Library.open(q)
    assert lib._conn.execute("SELECT value FROM meta WHERE key='schema_version'").fetchone()[0] == str(SCHEMA_VERSION)
    assert np.array_equal(lib.codebook.centroids, cents)
    got = dict(lib._conn.execute("SELECT id, opened FROM actions"))
    assert {i: o for i, o in want.items() if i not in drop} == got  # the same references the add path writes
    st_ = lib.stats()
    n_dropped = sum(len(enc.unpack_references(want[i])) for i in drop)
    assert st_["groups_literal"] == n_dropped and st_["groups_referenced"] == len(cents) - n_dropped
    for r in lib.list():
        lib.get(r["id"])  # CRCs were rewritten with the references
    lib.close()
    assert Library.reindex(q)["index_was_valid"]
    a, _ = _decisions(p)
    if not deleted:
        assert _decisions(q)[0] == a


def test_migration_keeps_a_corrupt_row_corrupt_and_literal(built, tmp_path):
    p, cents = built
    q = tmp_path / "v1c.db"
    _as_schema1(p, q)
    con = sqlite3.connect(q)
    con.execute("UPDATE actions SET crc = crc + 1 WHERE id = 1")
    con.commit()
    con.close()
    lib = Library.open(q)
    assert np.array_equal(lib.codebook.centroids, cents)
    n1 = len(enc.unpack_references(sqlite3.connect(p).execute("SELECT opened FROM actions WHERE id=1").fetchone()[0]))
    assert lib.stats()["groups_literal"] == n1 > 0
    with pytest.raises(InputError, match="CRC"):
        lib.get(1)
    lib.close()


def test_newer_schema_and_reindex_of_nothing(tmp_path):
    p = tmp_path / "n.db"
    Library.open(p).close()
    con = sqlite3.connect(p)
    con.execute("UPDATE meta SET value=? WHERE key='schema_version'", (str(SCHEMA_VERSION + 1),))
    con.commit()
    con.close()
    with pytest.raises(InputError, match="newer"):
        Library.open(p)
    with pytest.raises(InputError, match="newer"):
        Library.reindex(p)
    with pytest.raises(InputError, match="no library"):
        Library.reindex(tmp_path / "missing.db")


def test_corrupt_literal_group_table_is_an_error(built):
    p, cents = built
    lib = Library.open(p)
    opener = lib._conn.execute("SELECT id FROM actions WHERE length(opened) > 0 ORDER BY id LIMIT 1").fetchone()[0]
    lib.delete(opener)
    assert lib.stats()["groups_literal"] > 0
    lib.close()
    con = sqlite3.connect(p)
    con.execute("UPDATE literal_groups SET id = 60000 WHERE id = (SELECT min(id) FROM literal_groups)")
    con.commit()
    con.close()
    with pytest.raises(InputError, match="literal group table is corrupt"):
        Library.reindex(p)
    lib = Library.open(p)  # the verified index still answers
    assert np.array_equal(lib.codebook.centroids, cents)
    lib.close()
