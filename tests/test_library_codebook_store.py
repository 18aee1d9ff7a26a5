"""The codebook as the library stores it: a table of literal centroids, checked by a digest at open."""

import re
import sqlite3

import numpy as np
import pytest

from keyclone.cli.main import main
from keyclone.errors import InputError
from keyclone.library import Library
from keyclone.library import encoding as enc
from test_library_store import demo_motion


def _filled(path, n=4):
    lib = Library.open(path)
    for k in range(n):
        lib.memorize(*demo_motion(k, seed=k), force=True)
    return lib


def _tables(path):
    con = sqlite3.connect(str(path))
    try:
        names = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        cols = [r[1] for r in con.execute("PRAGMA table_info(actions)")]
        groups = con.execute("SELECT id, centroid FROM groups ORDER BY id").fetchall()
        meta = dict(con.execute("SELECT key, value FROM meta"))
    finally:
        con.close()
    return names, cols, groups, meta


def test_the_file_holds_exactly_the_documented_tables(tmp_path):
    p = tmp_path / "t.db"
    lib = _filled(p)
    cents = lib.codebook.centroids.copy()
    lib.close()
    names, cols, groups, meta = _tables(p)
    assert names - {"sqlite_sequence"} == {"meta", "groups", "actions"}
    assert cols == ["id", "name", "tags", "created", "source", "frames", "data", "groups", "match", "crc"]
    assert (
        set(meta) == {"schema_version", "config", "deletions", "created", "codebook"} and meta["schema_version"] == "1"
    )
    assert [g for g, _ in groups] == list(range(len(cents))) > []
    assert np.array_equal([enc.centroid_from_blob(b, "t") for _, b in groups], cents)  # the centroids, literally


def test_deleting_an_action_keeps_every_group_and_later_adds_extend_the_table(tmp_path):
    p = tmp_path / "d.db"
    lib = _filled(p)
    before = lib.codebook.centroids.copy()
    lib.delete(1)
    lib.delete(2)
    assert np.array_equal(lib.codebook.centroids, before)
    lib.memorize(*demo_motion(5, n=60, seed=50, noise=30.0), force=True)
    lib.close()
    again = Library.open(p)
    assert np.array_equal(again.codebook.centroids[: len(before)], before)
    assert Library.reindex(p) == dict(actions=3, groups=len(again.codebook))
    again.close()


@pytest.mark.parametrize(
    "damage, words",
    [
        ("UPDATE groups SET centroid = x'000102030405' WHERE id = 1", "codebook fails its check"),
        ("DELETE FROM groups WHERE id = 2", "codebook is corrupt (missing group IDs)"),
        ("DELETE FROM groups WHERE id = (SELECT max(id) FROM groups)", "codebook fails its check"),
        ("UPDATE meta SET value = '1 1' WHERE key = 'codebook'", "codebook fails its check"),
    ],
)
def test_a_damaged_codebook_is_refused_at_open_in_one_line(tmp_path, capsys, damage, words):
    p = tmp_path / "c.db"
    _filled(p).close()
    con = sqlite3.connect(str(p))
    con.execute(damage)
    con.commit()
    con.close()
    with pytest.raises(InputError, match=re.escape(words)):
        Library.open(p)
    assert main(["library", "--db", str(p), "stats"]) == 2
    err = capsys.readouterr().err
    assert words in err and "restore a backup" in err and len(err.strip().splitlines()) == 1


def test_reindex_names_the_first_corrupt_row_and_writes_nothing(tmp_path, capsys):
    p = tmp_path / "r.db"
    _filled(p).close()
    assert main(["library", "--db", str(p), "reindex", "--json"]) == 0
    assert capsys.readouterr().out.strip().startswith('{"actions": 4, "groups": ')
    con = sqlite3.connect(str(p))
    before = con.execute("SELECT data FROM actions WHERE id = 3").fetchone()[0] + b"\x00"
    con.execute("UPDATE actions SET data = ? WHERE id = 3", (before,))
    con.commit()
    con.close()
    with pytest.raises(InputError, match="action 3.*CRC"):
        Library.reindex(p)
    assert main(["library", "--db", str(p), "reindex"]) == 2
    assert "action 3" in capsys.readouterr().err
    con = sqlite3.connect(str(p))
    assert con.execute("SELECT data FROM actions WHERE id = 3").fetchone()[0] == before
    con.close()


def test_given_group_ids_are_stored_as_given(tmp_path):
    lib = _filled(tmp_path / "g.db", 2)
    kp = lib.codebook.centroids[[0, 3, 1]]
    r = lib.add_keyposes(kp, np.array([0.0, 0.5, 1.0]), group_ids=[0, 3, 1], force=True)
    assert r.decision == "stored" and lib.get(r.action_id).group_ids.tolist() == [0, 3, 1]
    lib.close()
