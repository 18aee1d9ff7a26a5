"""The SQLite library: add/get/list/rename/delete, limits, corruption, crashes, concurrent readers."""

import json
import os
import random
import signal
import sqlite3
import subprocess
import sys
import time

import numpy as np
import pytest

from keyclone.errors import InputError
from keyclone.kinematics.joints import MAX_COUNTS, MIN_COUNTS, within_limits
from keyclone.library import Library, LibraryConfig, MatchConfig
from keyclone.library import encoding as enc
from keyclone.library.tracks import TrackConfig, choose_tracks, replay_error_deg


def demo_motion(kind: int, n: int = 45, seed: int = 0, noise: float = 6.0):
    """A synthetic arm motion: kind selects the shape, seed the noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 15.0
    ph = np.linspace(0, 1, n)
    base = np.array([2048, 1500, 2300, 1800, 2600, 1700], dtype=float)
    amp = np.array([[300, 0, 500, 0, 0, 0], [0, 0, 0, -300, 600, -500], [200, -300, 300, 200, 300, -300]])[kind % 3]
    shape = np.sin(np.pi * ph * (1 + kind // 3))[:, None]
    c = base + amp * shape + rng.normal(0, noise, (n, 6))
    return np.clip(np.rint(c), MIN_COUNTS, MAX_COUNTS).astype(np.int64), t


@pytest.fixture
def lib(tmp_path):
    lb = Library.open(tmp_path / "lib.db")
    yield lb
    lb.close()


def test_memorize_get_round_trip(lib):
    c, t = demo_motion(0)
    r = lib.memorize(c, t, name="wave", source="unit", tags=("a", "b"))
    assert r.decision == "stored" and r.action_id == 1 and r.bytes > 0 and r.keyposes >= 2
    a = lib.get(r.action_id)
    assert a.name == "wave" and a.tags == ("a", "b") and a.source == "unit" and a.frames == len(c)
    assert a.keyposes_counts.dtype == np.int64 and a.keyposes_counts.shape == (r.keyposes, 6)
    assert within_limits(a.keyposes_counts)
    assert a.keyposes_t_s[0] == 0 and a.keyposes_t_s[-1] == pytest.approx(t[-1], abs=1e-3)
    assert len(a.group_ids) == len(a.keyposes_counts) and np.all(a.group_ids < len(lib.codebook))
    assert np.all(a.intervals_ms > 0)
    err = replay_error_deg(a.keyposes_counts, a.keyposes_t_s, c, t)
    assert err <= lib.config.tracks.max_error_deg + 1e-6
    assert err == pytest.approx(r.error_deg)


def test_duplicate_then_force_then_different(lib):
    c, t = demo_motion(0, seed=1)
    assert lib.memorize(c, t).decision == "stored"
    c2, t2 = demo_motion(0, seed=2)
    r = lib.memorize(c2, t2)
    assert r.decision == "duplicate" and r.matched_id == 1 and r.similarity >= lib.config.match.threshold
    assert r.action_id is None and len(lib) == 1
    groups_before = len(lib.codebook)
    r = lib.memorize(c2, t2, force=True)
    assert r.decision == "stored" and r.matched_id == 1 and len(lib) == 2
    c3, t3 = demo_motion(1, seed=3)
    r3 = lib.memorize(c3, t3)
    assert r3.decision == "stored" and r3.matched_id is None
    assert len(lib.codebook) >= groups_before


def test_duplicate_does_not_grow_codebook(lib):
    c, t = demo_motion(2, seed=1)
    lib.memorize(c, t)
    n = len(lib.codebook)
    rows = lib._conn.execute("SELECT count(*) FROM groups").fetchone()[0]
    r = lib.memorize(*demo_motion(2, seed=9))
    assert r.decision == "duplicate"
    assert len(lib.codebook) == n == rows


def test_rejected_input_stores_nothing(lib):
    c, t = demo_motion(0)
    c = c.astype(float)
    c[3, 2] = np.nan
    r = lib.memorize(c, t)
    assert r.decision == "rejected" and "NaN" in r.reason and len(lib) == 0
    r = lib.memorize(np.zeros((5, 5)), np.arange(5.0))
    assert r.decision == "rejected" and len(lib) == 0
    r = lib.memorize(*demo_motion(0)[:1], np.zeros(45))
    assert r.decision == "rejected"


def test_out_of_range_input_is_clamped(lib):
    c, t = demo_motion(1)
    c = c.copy()
    c[:, 5] = 99999
    a = lib.get(lib.memorize(c, t).action_id)
    assert within_limits(a.keyposes_counts)
    assert np.all(np.abs(a.keyposes_counts[:, 5] - MAX_COUNTS[5]) <= lib.config.tracks.quantum)


def test_add_keyposes_exact_and_groups_given(lib):
    kp = np.array(
        [
            [2048, 1500, 2300, 1800, 2600, 1700],
            [2200, 1400, 2700, 1700, 2900, 1500],
            [2100, 1500, 2500, 1800, 2600, 1600],
        ]
    )
    kt = np.array([0.0, 0.6, 1.25])
    r = lib.add_keyposes(kp, kt, name="kp")
    assert r.decision == "stored" and r.keyposes == 3
    a = lib.get(r.action_id)
    assert np.array_equal(a.keyposes_counts, kp)
    assert list(a.intervals_ms) == [600, 650]
    r2 = lib.add_keyposes(kp, kt, group_ids=a.group_ids, force=True)
    assert np.array_equal(lib.get(r2.action_id).group_ids, a.group_ids)
    bad = lib.add_keyposes(kp, kt, group_ids=[0, 1, 999])
    assert bad.decision == "rejected" and "codebook" in bad.reason


def test_paper_groups_representation(tmp_path):
    cfg = LibraryConfig(
        representation="groups", match=MatchConfig(series="keyposes", match_tolerance_deg=0.0, threshold=0.6)
    )
    lb = Library.open(tmp_path / "p.db", cfg)
    c, t = demo_motion(0)
    r = lb.memorize(c, t)
    a = lb.get(r.action_id)
    assert np.array_equal(a.keyposes_counts, lb.codebook.centroids[a.group_ids])
    assert enc.blob_kind(lb._conn.execute("SELECT data FROM actions").fetchone()[0]) == enc.KIND_GROUPS
    lb.close()
    lb = Library.open(tmp_path / "p.db")  # the configuration is the library's
    assert lb.config.representation == "groups"
    lb.close()


def test_list_rename_delete_stats_export_import(lib, tmp_path):
    for k in range(3):
        lib.memorize(*demo_motion(k, seed=k), name=f"m{k}", force=True)
    assert [r["name"] for r in lib.list()] == ["m0", "m1", "m2"]
    lib.rename(2, "renamed")
    assert lib.get(2).name == "renamed"
    doc = lib.export_json(2)
    assert doc["id"] == 2 and doc["name"] == "renamed"
    assert all(len(k["counts"]) == 6 and "t_s" in k and "group" in k for k in doc["keyposes"])
    lib.delete(2)
    with pytest.raises(InputError, match="no action 2"):
        lib.get(2)
    st = lib.stats()
    assert st["actions"] == 2 and st["groups"] == len(lib.codebook) and st["db_bytes"] > 0
    assert 0 < st["bytes_per_frame"] < 12 and st["bytes_per_action"] > 0
    other = Library.open(tmp_path / "other.db")
    r = other.import_json(json.loads(json.dumps(doc)))
    assert r.decision == "stored"
    assert np.array_equal(other.get(r.action_id).keyposes_counts, np.array([k["counts"] for k in doc["keyposes"]]))
    assert other.import_json(doc).decision == "duplicate"
    assert other.import_json({"nope": 1}).decision == "rejected"
    other.close()


@pytest.mark.parametrize("version", ["0", "2", "3", "99"])
def test_a_library_of_another_schema_is_refused_in_one_line(tmp_path, capsys, version):
    from keyclone.cli.main import main

    p = tmp_path / "v.db"
    Library.open(p).close()
    con = sqlite3.connect(p)
    con.execute("UPDATE meta SET value=? WHERE key='schema_version'", (version,))
    con.commit()
    con.close()
    for read_only in (False, True):
        with pytest.raises(InputError) as e:
            Library.open(p, read_only=read_only)
        line = e.value.one_line()
        assert "\n" not in line and f"library schema {version} is not the one this keyclone reads (1)" in line
        assert "`keyclone library export`" in line and "`import`" in line
    assert main(["library", "--db", str(p), "list"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"library schema {version}" in err and "Traceback" not in err
    con = sqlite3.connect(p)  # and the file is left as it was
    assert con.execute("SELECT value FROM meta WHERE key='schema_version'").fetchone()[0] == version
    con.close()


def test_not_a_library(tmp_path):
    q = tmp_path / "x.db"
    q.write_bytes(b"hello world, not sqlite at all" * 10)
    with pytest.raises(InputError, match="not a keyclone library"):
        Library.open(q)
    with pytest.raises(InputError, match="no library"):
        Library.open(tmp_path / "missing.db", create=False)


def test_truncated_file(tmp_path):
    p = tmp_path / "t.db"
    lb = Library.open(p)
    for k in range(6):
        lb.memorize(*demo_motion(k, seed=k), force=True)
    lb._conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    lb.close()
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError):
        lb2 = Library.open(p)
        for k in range(1, 7):
            lb2.get(k)


@pytest.mark.parametrize("column", ["data", "groups", "crc"])
def test_corrupt_row_is_an_error(tmp_path, column):
    p = tmp_path / "c.db"
    lb = Library.open(p)
    lb.memorize(*demo_motion(0))
    lb.close()
    con = sqlite3.connect(p)
    if column == "crc":
        con.execute("UPDATE actions SET crc = crc + 1")
    else:
        blob = bytearray(con.execute(f"SELECT {column} FROM actions").fetchone()[0])
        blob[len(blob) // 2] ^= 0x5A
        con.execute(f"UPDATE actions SET {column}=?", (bytes(blob),))
    con.commit()
    con.close()
    lb = Library.open(p)
    with pytest.raises(InputError, match="corrupt|CRC"):
        lb.get(1)
    lb.close()


def test_decoder_never_leaves_table6_on_random_bytes():
    rng = np.random.default_rng(0)
    c, t = demo_motion(1)
    tr, _ = choose_tracks(c, t, TrackConfig())
    blob = bytearray(enc.encode_tracks(tr))
    for _ in range(300):
        b = bytearray(blob)
        for _ in range(rng.integers(1, 4)):
            b[rng.integers(len(b))] = rng.integers(256)
        try:
            kp, _ = enc.decode_tracks(bytes(b)).keyposes()
        except InputError:
            continue
        assert within_limits(kp)


def test_readers_work_while_a_writer_adds(tmp_path):
    p = tmp_path / "w.db"
    writer = Library.open(p)
    writer.memorize(*demo_motion(0))
    reader = Library.open(p)
    writer._conn.execute("BEGIN IMMEDIATE")  # a writer holds the write lock mid-transaction
    writer._conn.execute("INSERT INTO meta VALUES ('x', 'y')")
    assert reader.get(1).id == 1 and len(reader.list()) == 1  # readers are not blocked (WAL)
    writer._conn.execute("ROLLBACK")
    writer.memorize(*demo_motion(1, seed=4))
    assert [r["id"] for r in reader.list()] == [1, 2]  # the reader sees committed work
    assert reader.search(np.asarray(reader.index.series(2))).action_id == 2
    reader.close()
    writer.close()


_WRITER = r"""
import sys, numpy as np
sys.path.insert(0, sys.argv[2])
from test_library_store import demo_motion
from keyclone.library import Library
lib = Library.open(sys.argv[1])
print("ready", flush=True)
for k in range(10000):
    lib.memorize(*demo_motion(k % 6, n=30 + k % 20, seed=k), force=True, name=f"k{k}")
"""


def test_kill9_mid_batch_leaves_whole_actions(tmp_path):
    p = tmp_path / "k.db"
    rnd = random.Random(7)
    here = os.path.dirname(__file__)
    for _trial in range(3):
        proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(p), here], stdout=subprocess.PIPE, text=True)
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(rnd.uniform(0.2, 0.8))
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        con = sqlite3.connect(p)
        assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        con.close()
        lb = Library.open(p)
        n = len(lb)
        for row in lb.list():
            a = lb.get(row["id"])  # CRC, decode and codebook references all check out
            assert within_limits(a.keyposes_counts) and len(a.group_ids) == len(a.keyposes_counts)
        groups_rows = lb._conn.execute("SELECT count(*), coalesce(max(id), -1) FROM groups").fetchone()
        assert groups_rows[0] == groups_rows[1] + 1 == len(lb.codebook)
        lb.close()
        assert Library.reindex(p) == dict(actions=n, groups=groups_rows[0])  # every row checks out
    assert n > 0


def test_reader_process_view_while_another_process_writes(tmp_path):
    p = tmp_path / "rw.db"
    Library.open(p).close()
    here = os.path.dirname(__file__)
    proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(p), here], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "ready"
        reader = Library.open(p)
        seen = []
        deadline = time.monotonic() + 30  # bounded wait for the writer to get going (busy CI machines)
        while time.monotonic() < deadline and not (seen and seen[-1] > max(1, seen[0])):
            rows = reader.list()
            seen.append(len(rows))
            if rows:
                a = reader.get(rows[-1]["id"])
                assert within_limits(a.keyposes_counts)
            time.sleep(0.01)
        reader.close()
    finally:
        proc.kill()
        proc.wait()
    assert seen == sorted(seen) and seen[-1] > seen[0]


def test_paper_config_uses_the_detector_and_group_ids(tmp_path):
    lb = Library.open(tmp_path / "paper.db", LibraryConfig.paper())
    c, t = demo_motion(0, n=60)
    r = lb.memorize(c, t)
    assert r.decision == "stored"
    a = lb.get(r.action_id)
    assert np.array_equal(a.keyposes_counts, lb.codebook.centroids[a.group_ids])
    assert lb.config.keypose_algorithm == "revised" and lb.config.match.match_tolerance_deg == 0.0
    lb.close()
    assert Library.open(tmp_path / "paper.db").config.representation == "groups"
