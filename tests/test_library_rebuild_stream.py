"""The streaming rebuild (``derived.rebuild``) against the plain reference that holds every row
(``derived._rebuild_reference``): same report, same index written, same first error naming the
same action, for both codebook stores; its pages really are ``FETCH_ROWS`` rows and its memory
does not grow with the actions."""

import shutil
import sqlite3
import tracemalloc

import numpy as np
import pytest

from keyclone.errors import InputError
from keyclone.kinematics.joints import clamp_counts
from keyclone.library import Library, LibraryConfig, MatchConfig, dbfile, derived
from keyclone.library import encoding as enc
from keyclone.library.dedupe import label_action
from keyclone.library.store import _snapper
from test_library_store import demo_motion

N_REAL = 10  # memorized actions before and after the copies (they open groups)
N_COPIES = 180  # actions inserted by SQL with the derived columns the library's rule gives them


def _motion(k):
    """A demonstrator motion moved by a few hundred counts per joint (so most open groups)."""
    c, t = demo_motion(k, n=30 + 3 * (k % 5), seed=k, noise=10.0)
    off = np.random.default_rng(1000 + k).integers(-450, 450, 6)
    return clamp_counts(c + off)[0], t


def _memorize(path, cfg, ks):
    lib = Library.open(path, cfg)
    for k in ks:
        lib.memorize(*_motion(k), name=f"m{k}", force=True)
    return lib


def _copies(path, n, verbatim):
    """``n`` more actions, copies of the first rows; a tracks copy gets the series the library's rule
    gives it against the whole codebook (no group opened, so a replay gives them back), a group-ID
    copy its original's columns (a references library only checks them against the codebook)."""
    lib = Library.open(path)
    cb, cfg = lib.codebook, lib.config
    rows = lib._conn.execute("SELECT name, source, frames, data, groups, match FROM actions ORDER BY id").fetchall()
    lib.close()
    n0, out = len(cb), []
    for j in range(n):
        name, source, frames, data, gb, mb = rows[j % len(rows)]
        if not verbatim:
            kp, kt = enc.decode_tracks(data).keyposes()
            g, s = label_action(clamp_counts(kp)[0], np.asarray(kt, float), None, cb, "tracks", cfg.match)
            gb, mb = enc.pack_series(g), enc.pack_series(s)
        out.append((f"{name}-c{j}", source, frames, data, gb, mb, derived.row_crc(data, gb, mb, b"")))
    assert len(cb) == n0
    con = sqlite3.connect(str(path))
    con.executemany(
        "INSERT INTO actions (name, tags, created, source, frames, data, groups, match, crc, opened) "
        "VALUES (?, '[]', 0, ?, ?, ?, ?, ?, ?, x'')",
        out,
    )
    con.commit()
    con.close()


def _make(path, kind):
    cfg = {
        "replay": None,
        "references": None,
        "groups": LibraryConfig(representation="groups"),
        "groups-keyposes": LibraryConfig(
            representation="groups",
            match=MatchConfig(series="keyposes", match_tolerance_deg=0.0, threshold=0.6, verify_tolerance_deg=0.0),
        ),
    }[kind]
    lib = _memorize(path, cfg, range(N_REAL))
    openers = [r[0] for r in lib._conn.execute("SELECT id FROM actions WHERE length(opened) > 0 ORDER BY id")]
    lib.delete(openers[3] if openers else 4)  # its groups become literal (and enter a replay at their IDs)
    assert bool(openers) != kind.startswith("groups")  # (a group-ID record references nothing: all literal)
    lib.close()
    _copies(path, N_COPIES, verbatim=kind.startswith("groups"))
    _memorize(path, None, range(N_REAL, 2 * N_REAL)).close()  # openers after the copies
    if kind == "references":  # a tracks library whose stored references are the truth (a schema-2 library)
        con = sqlite3.connect(str(path))
        con.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (derived.STORE_KEY, "references"))
        con.commit()
        con.close()
    for s in ("-wal", "-shm"):
        assert not (path.parent / (path.name + s)).exists()


KINDS = ("replay", "references", "groups", "groups-keyposes")


@pytest.fixture(scope="module")
def libs(tmp_path_factory):
    d = tmp_path_factory.mktemp("stream")
    out = {}
    for kind in KINDS:
        out[kind] = d / f"{kind}.db"
        _make(out[kind], kind)
    return out


def _ids(p):
    con = sqlite3.connect(str(p))
    ids = [r[0] for r in con.execute("SELECT id FROM actions ORDER BY id")]
    con.close()
    return ids


def _outcome(p, write):
    """(report or error message, the groups table and index digest afterwards)."""
    try:
        res = Library.reindex(p, write=write)
    except InputError as e:
        res = ("error", str(e).replace(str(p), "LIB"))  # (each run has its own copy)
    con = sqlite3.connect(str(p))
    after = (
        con.execute("SELECT id, centroid FROM groups ORDER BY id").fetchall(),
        con.execute("SELECT value FROM meta WHERE key=?", (derived.INDEX_KEY,)).fetchone(),
    )
    con.close()
    return res, after


def _both(src, tmp_path, monkeypatch, damage=None, write=False, rows=3):
    """Both rebuilds on identical copies of ``src`` (damaged alike); asserts they agree, returns the outcome."""
    monkeypatch.setattr(derived, "FETCH_ROWS", rows)
    got = []
    for name, fn in (("stream", derived.rebuild), ("reference", derived._rebuild_reference)):
        p = tmp_path / f"{name}.db"
        shutil.copy(src, p)
        if damage:
            con = sqlite3.connect(str(p))
            damage(con, _ids(p))
            con.commit()
            con.close()
        with monkeypatch.context() as m:
            m.setattr(derived, "rebuild", fn)  # Library.reindex calls derived.rebuild
            got.append(_outcome(p, write))
    assert got[0] == got[1]
    return got[0][0]


# -- the damage (each in the middle of the copies unless said) --------------------------------
def _row(con, aid):
    return con.execute("SELECT data, groups, match, opened FROM actions WHERE id=?", (aid,)).fetchone()


def _set(con, aid, **cols):
    r = dict(zip(("data", "groups", "match", "opened"), _row(con, aid)))
    r.update(cols)
    con.execute(
        "UPDATE actions SET data=?, groups=?, match=?, opened=?, crc=? WHERE id=?",
        (r["data"], r["groups"], r["match"], r["opened"], derived.row_crc(*r.values()), aid),
    )


def _mid(ids):
    return ids[len(ids) // 2]


def crc_fails(con, ids):
    data = bytearray(_row(con, _mid(ids))[0])
    data[len(data) // 2] ^= 0x20
    con.execute("UPDATE actions SET data=? WHERE id=?", (bytes(data), _mid(ids)))


def series_changed(con, ids):
    g = enc.unpack_series(_row(con, _mid(ids))[1]).copy()
    g[-1] = 0 if g[-1] != 0 else 1
    _set(con, _mid(ids), groups=enc.pack_series(g))


def match_changed(con, ids):
    s = enc.unpack_series(_row(con, _mid(ids))[2]).copy()
    s[len(s) // 2] = 0 if s[len(s) // 2] != 0 else 5
    _set(con, _mid(ids), match=enc.pack_series(s))


def beyond_the_codebook(con, ids):
    s = enc.unpack_series(_row(con, _mid(ids))[2]).copy()
    s[0] = 65000
    _set(con, _mid(ids), match=enc.pack_series(s))


def references_garbled(con, ids):
    _set(con, _mid(ids), opened=b"\x00\x01")


def data_swapped(con, ids):
    _set(con, _mid(ids), data=_row(con, ids[-1])[0])


def an_opener_reference_moved(con, ids):
    aid = [a for a in ids if len(_row(con, a)[3])][-2]
    r = enc.unpack_references(_row(con, aid)[3]).copy()
    r[-1] += 1
    _set(con, aid, opened=enc.pack_references(r))


def early_series_then_late_beyond(con, ids):  # the pass order decides which error is first
    series_changed(con, ids[: len(ids) // 3])
    s = enc.unpack_series(_row(con, ids[-3])[2]).copy()
    s[-1] = 65000
    _set(con, ids[-3], match=enc.pack_series(s))


def two_beyond_the_codebook(con, ids):  # the first is named, not the farthest
    for aid, g in ((_mid(ids[: len(ids) // 3]), 64000), (ids[-3], 65000)):
        s = enc.unpack_series(_row(con, aid)[2]).copy()
        s[-1] = g
        _set(con, aid, match=enc.pack_series(s))


def early_series_then_late_crc(con, ids):
    series_changed(con, ids[: len(ids) // 3])
    crc_fails(con, ids[len(ids) // 2 :])


def early_series_then_late_group_record(con, ids):  # the replay raises at the later record, not the mismatch
    series_changed(con, ids[: len(ids) // 3])
    g = enc.unpack_series(_row(con, ids[-3])[1])
    _set(con, ids[-3], data=enc.encode_groups(g, np.full(len(g) - 1, 400)))


def literal_out_of_range(con, ids):
    con.execute("INSERT INTO literal_groups VALUES (?, ?)", (60000, derived.centroid_blob(np.full(6, 2048))))


def index_damaged(con, ids):
    con.execute("DELETE FROM groups WHERE id = (SELECT max(id) FROM groups)")
    con.execute("UPDATE groups SET centroid=? WHERE id=3", (derived.centroid_blob(np.full(6, 2000)),))


DAMAGE = [
    crc_fails,
    series_changed,
    match_changed,
    beyond_the_codebook,
    references_garbled,
    data_swapped,
    an_opener_reference_moved,
    early_series_then_late_beyond,
    two_beyond_the_codebook,
    early_series_then_late_crc,
    early_series_then_late_group_record,
    literal_out_of_range,
]


# -- tests --------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("rows", [1, 3, 10_000])
def test_a_healthy_library_gives_the_same_report(libs, kind, rows, tmp_path, monkeypatch):
    rep = _both(libs[kind], tmp_path, monkeypatch, rows=rows)
    n = len(_ids(libs[kind]))
    assert rep["actions"] == n == 2 * N_REAL - 1 + N_COPIES and rep["index_was_valid"] and not rep["written"]
    assert rep["literal"] > 0 and rep["codebook_store"] == ("replay" if kind == "replay" else "references")


@pytest.mark.parametrize("kind", KINDS)
def test_a_damaged_index_is_rewritten_the_same(libs, kind, tmp_path, monkeypatch):
    rep = _both(libs[kind], tmp_path, monkeypatch, damage=index_damaged, write=True)
    assert rep["written"] and rep["index_rows_differing"] == 2
    assert _both(libs[kind], tmp_path, monkeypatch, damage=index_damaged)["written"] is False


REPLAYED = "replayed from the records disagrees"
ENCODING = "group series disagrees with its encoding"
# damage -> {kind: (what the first error says, at which action: "mid", "early", "late", "crc", "opener")}
EXPECT = {
    crc_fails: dict.fromkeys(("replay", "references", "groups"), ("fails its CRC", "mid")),
    series_changed: {
        "replay": (REPLAYED, "mid"),
        "groups": (ENCODING, "mid"),
        "references": None,
    },  # a key pose's group, with no reference on it: only a replay can tell
    match_changed: {
        "replay": (REPLAYED, "mid"),
        "references": ("match series disagrees", "mid"),
        "groups": ("match series disagrees", "mid"),
    },
    beyond_the_codebook: dict.fromkeys(("replay", "references", "groups"), ("codebook does not have", "mid")),
    references_garbled: dict.fromkeys(("replay", "references", "groups"), ("references are corrupt", "mid")),
    data_swapped: {"replay": (REPLAYED, "mid"), "references": ("key poses but", "mid"), "groups": (ENCODING, "mid")},
    an_opener_reference_moved: {"replay": (REPLAYED, "opener"), "references": ("references disagree", "opener")},
    early_series_then_late_beyond: {
        "replay": ("codebook does not have", "late"),
        "references": ("codebook does not have", "late"),
        "groups": (ENCODING, "early"),
    },
    two_beyond_the_codebook: dict.fromkeys(("replay", "references", "groups"), ("codebook does not have", "early")),
    early_series_then_late_crc: dict.fromkeys(("replay", "references", "groups"), ("fails its CRC", "crc")),
    early_series_then_late_group_record: {
        "replay": ("a group-ID record in a library whose codebook is replayed", "late"),
        "references": ("codebook references on a group-ID record", "late"),
        "groups": (ENCODING, "early"),
    },
    literal_out_of_range: dict.fromkeys(("replay", "references", "groups"), ("literal group table is corrupt", None)),
}


@pytest.mark.parametrize("kind", ["replay", "references", "groups"])
@pytest.mark.parametrize("damage", DAMAGE, ids=lambda f: f.__name__)
def test_a_corrupt_row_gives_the_same_first_error(libs, kind, damage, tmp_path, monkeypatch):
    if kind not in EXPECT[damage]:
        pytest.skip("a group-ID library has no opener")
    got = _both(libs[kind], tmp_path, monkeypatch, damage=damage, write=True)
    ids = _ids(libs[kind])
    con = sqlite3.connect(str(libs[kind]))
    at = dict(
        mid=_mid(ids),
        early=_mid(ids[: len(ids) // 3]),
        late=ids[-3],
        crc=_mid(ids[len(ids) // 2 :]),
        opener=([a for a in ids if len(_row(con, a)[3])] or [None])[-2:][0],
    )
    con.close()
    if EXPECT[damage][kind] is None:  # (the store cannot tell; the two rebuilds agreeing is what is tested)
        assert got["index_was_valid"] and not got["written"]
        return
    what, where = EXPECT[damage][kind]
    assert got[0] == "error" and what in got[1], got
    if where is None:
        assert got[1].startswith("LIB: ")
    elif what == REPLAYED:  # the library-wide check names the first action that disagrees
        assert got[1].startswith("LIB: ") and f"(first at action {at[where]})" in got[1], got
    else:
        assert got[1].startswith(f"LIB action {at[where]}: "), got


def test_pages_are_fetch_rows_rows(libs, monkeypatch):
    p = libs["replay"]
    n = len(_ids(p))
    conn, cfg = Library._connect(str(p), None, False, None)
    sql = []
    conn.set_trace_callback(sql.append)
    for rows in (3, 7):
        monkeypatch.setattr(derived, "FETCH_ROWS", rows)
        sql.clear()
        with dbfile.write_tx(conn, str(p), "check the index"):
            rep = derived.rebuild(conn, cfg, str(p), _snapper(cfg), write=False)
        assert rep["index_was_valid"] and rep["actions"] == n
        pages = [s for s in sql if "FROM actions" in s]
        assert all(f"LIMIT {rows}" in s for s in pages)  # every read of the actions is one page
        assert len(pages) == 2 * (n // rows + 1)  # two passes (the checks, the replay), each read page by page
    conn.close()


def _peak_bytes(fn, p):
    conn, cfg = Library._connect(str(p), None, False, None)
    snap = _snapper(cfg)
    try:
        with dbfile.write_tx(conn, str(p), "check the index"):
            fn(conn, cfg, str(p), snap, write=False)  # warm (imports, caches, statements)
            tracemalloc.start()
            fn(conn, cfg, str(p), snap, write=False)
            peak = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
    finally:
        conn.close()
    return peak


@pytest.mark.parametrize("kind", ["replay", "references"])
def test_memory_does_not_grow_with_the_actions(libs, kind, tmp_path, monkeypatch):
    monkeypatch.setattr(derived, "FETCH_ROWS", 16)
    big = tmp_path / "big.db"
    shutil.copy(libs[kind], big)
    _copies(big, 600, verbatim=False)  # 600 more actions, no group opened
    grow = {
        fn.__name__: _peak_bytes(fn, big) - _peak_bytes(fn, libs[kind])
        for fn in (derived.rebuild, derived._rebuild_reference)
    }
    assert grow["_rebuild_reference"] > 600 * 500, grow  # the reference holds every row (the measure works)
    assert grow["rebuild"] < 600 * 50, grow  # the stream: a page, not the rows
