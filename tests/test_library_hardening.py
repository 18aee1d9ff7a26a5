"""The library against hostile and careless input: memory and time bounded by the input (and a stated limit),
a damaged file, values past SQLite's and Python's range, mis-stored actions, control characters in names."""

import json
import shutil
import sqlite3
import subprocess
import sys
import time

import numpy as np
import pytest

from keyclone.cli.main import main
from keyclone.kinematics.joints import MAX_COUNTS, MIN_COUNTS
from keyclone.library import Library
from keyclone.library.similarity import match_masks

MID = [(int(a) + int(b)) // 2 for a, b in zip(MIN_COUNTS, MAX_COUNTS)]


def motion(n: int, seed: int = 0, dt: float = 1 / 30):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    f = rng.uniform(0.05, 0.5, 6)
    c = np.array(MID) + 400 * np.sin(2 * np.pi * f * np.arange(n)[:, None] / 30 + rng.uniform(0, 6, 6))
    return np.clip(np.rint(c), MIN_COUNTS, MAX_COUNTS), t


@pytest.fixture
def lib_path(tmp_path):
    p = tmp_path / "lib.sqlite"
    with Library.open(p) as lib:
        for k in range(10):
            assert lib.memorize(*motion(150, k), name=f"a{k}", source="s" * 500, force=True).decision == "stored"
        lib._conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    return p


def run(capsys, *argv):
    rc = main([str(a) for a in argv])
    out = capsys.readouterr()
    return rc, out.out, out.err


def export_file(tmp_path, name, doc):
    p = tmp_path / f"{name}.json"
    p.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    return p


# -- 1. memory and time bounded ----------------------------------------------------------------------------
def test_an_action_past_the_limit_is_refused_in_one_line_before_anything_is_allocated(tmp_path, capsys):
    n = 100_001  # the limit: 100,000 frames (55 minutes at 30 Hz)
    with Library.open(tmp_path / "l.sqlite") as lib:
        t0 = time.perf_counter()
        res = lib.memorize(np.full((n, 6), 2048.0), np.arange(n) / 30.0)
        assert time.perf_counter() - t0 < 1.0
    assert res.decision == "rejected" and "100,000" in res.reason and "split" in res.reason
    kps = [{"t_s": k * 0.01, "counts": MID} for k in range(100_001)]
    rc, out, err = run(
        capsys, "library", "--db", tmp_path / "l.sqlite", "import", export_file(tmp_path, "big", {"keyposes": kps})
    )
    assert rc == 2 and "100,000" in out and len(out.splitlines()) == 1


def test_match_masks_hold_the_matched_symbols_only():
    from keyclone.codebook import Codebook

    rng = np.random.default_rng(0)
    cb = Codebook(rng.integers(MIN_COUNTS, MAX_COUNTS + 1, size=(20_000, 6)), 16.0)
    query = rng.integers(0, 200, size=20_000)  # 20,000 samples over 200 groups
    pm, row = match_masks(query, len(cb), cb.match_relation(25.0))
    assert pm.shape[0] == np.count_nonzero(row) + 1 < 20_000 and pm.shape[1] == 313
    assert not pm[0].any()


def test_long_inputs_stay_within_memory_and_linear_time(tmp_path, lib_path):
    """A 40,000-frame demonstration (22 minutes at 30 Hz) memorized into a non-empty library, and 100,000
    identical key poses imported, each in a child process: peak RSS and wall time bounded."""
    code = (
        "import sys, numpy as np\n"
        "from keyclone.library import Library\n"
        "n, f = int(sys.argv[2]), np.linspace(0.05, 0.5, 6)\n"
        "c = 2000 + 400 * np.sin(2 * np.pi * f * np.arange(n)[:, None] / 30)\n"
        "res = Library.open(sys.argv[1]).memorize(c, np.arange(n) / 30, force=True)\n"
        "assert res.decision == 'stored', res\n"
        "print([int(x.split()[1]) for x in open('/proc/self/status') if x[:6] == 'VmHWM:'][0] / 1024)\n"
    )
    subprocess.run([sys.executable, "-c", code, str(lib_path), "300"], check=True)  # (numba's cache filled)
    t0 = time.perf_counter()
    out = subprocess.run(
        [sys.executable, "-c", code, str(lib_path), "40000"], capture_output=True, text=True, check=True
    )
    assert float(out.stdout) < 400, out.stdout  # MB
    assert time.perf_counter() - t0 < 60
    same = export_file(tmp_path, "same", {"keyposes": [{"t_s": k * 0.03, "counts": MID} for k in range(100_000)]})
    t0 = time.perf_counter()
    out = subprocess.run(
        [sys.executable, "-m", "keyclone", "library", "--db", str(lib_path), "import", str(same)],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 0 and "stored" in out.stdout, out
    assert time.perf_counter() - t0 < 40


# -- 4. a damaged file -----------------------------------------------------------------------------------------
def test_a_page_overwritten_in_the_middle_gives_one_line_exit_2_on_every_command(lib_path, tmp_path, capsys):
    data = bytearray(lib_path.read_bytes())
    page = len(data) // 4096 // 2
    data[page * 4096 : (page + 1) * 4096] = np.random.default_rng(4).integers(0, 256, 4096, dtype=np.uint8).tobytes()
    export = tmp_path / "e.json"
    assert main(["library", "--db", str(lib_path), "export", "1", "--out", str(export)]) == 0
    for cmd in (["list"], ["stats"], ["show", "1"], ["export", "1"], ["reindex"], ["rename", "1", "x"],
                ["delete", "2"], ["import", str(export)]):  # fmt: skip
        db = tmp_path / f"{cmd[0]}.sqlite"
        db.write_bytes(bytes(data))
        rc, _, err = run(capsys, "library", "--db", db, *cmd)
        assert rc == 2 and len(err.splitlines()) == 1 and "damaged" in err and "backup" in err, (cmd, err)
    with sqlite3.connect(tmp_path / "list.sqlite") as c, pytest.raises(sqlite3.DatabaseError):
        c.execute("PRAGMA integrity_check").fetchall()  # (SQLite's own verdict: malformed)


def test_reindex_agrees_with_sqlites_integrity_check(lib_path, tmp_path, capsys):
    bad = tmp_path / "bad.sqlite"
    shutil.copy(lib_path, bad)
    with sqlite3.connect(bad) as c:  # an index page that no longer matches its table: only integrity_check sees it
        c.execute("PRAGMA writable_schema=ON")
        root = c.execute("SELECT rootpage FROM sqlite_master WHERE name='sqlite_autoindex_meta_1'").fetchone()[0]
    data = bytearray(bad.read_bytes())
    data[root * 4096 - 3] ^= 0x55  # inside the index's last cell (cells fill a page from its end)
    bad.write_bytes(bytes(data))
    with sqlite3.connect(bad) as c:
        assert c.execute("PRAGMA integrity_check").fetchone()[0] != "ok"
    assert run(capsys, "library", "--db", bad, "list")[0] == 0  # (the tables themselves still read)
    rc, out, err = run(capsys, "library", "--db", bad, "reindex")
    assert rc == 2 and "damaged" in err and "integrity" in err, (rc, out, err)
    assert run(capsys, "library", "--db", lib_path, "reindex")[0] == 0


# -- 7. one line, not a traceback ------------------------------------------------------------------------------
def test_values_past_range_deep_json_and_dev_zero_are_one_line(lib_path, tmp_path, capsys):
    good = {"name": "n", "frames": 10, "keyposes": [{"t_s": 0.1 * k, "counts": MID} for k in range(5)]}
    docs = {
        "frames63": {**good, "frames": 2**63},
        "frames400": {**good, "frames": 10**400},
        "t400": {**good, "keyposes": [*good["keyposes"][:2], {"t_s": 10**400, "counts": MID}]},
        "count400": {**good, "keyposes": [*good["keyposes"][:2], {"t_s": 9, "counts": [10**400] + MID[1:]}]},
        "count63": {**good, "keyposes": [*good["keyposes"][:2], {"t_s": 9, "counts": [2**63] + MID[1:]}]},
        "deep": "[" * 100_000 + "]" * 100_000,
    }
    for name, doc in docs.items():
        rc, out, err = run(capsys, "library", "--db", lib_path, "import", export_file(tmp_path, name, doc))
        assert rc == 2 and len(out.splitlines()) == 1 and "rejected" in out and not err, (name, out, err)
    t0 = time.perf_counter()
    rc, out, err = run(capsys, "library", "--db", lib_path, "import", "/dev/zero")
    assert rc == 2 and "larger than" in out and time.perf_counter() - t0 < 10
    for cmd in (["list"], ["stats"], ["show", "1"], ["export", "1"], ["reindex"]):
        with open("/dev/full", "w") as full:
            p = subprocess.run(
                [sys.executable, "-m", "keyclone", "library", "--db", str(lib_path), *cmd],
                stdout=full,
                stderr=subprocess.PIPE,
                text=True,
            )
        assert p.returncode == 2 and len(p.stderr.splitlines()) == 1 and "cannot write" in p.stderr, (cmd, p.stderr)


# -- 8. never stored past the error bound, never bloated ---------------------------------------------------------
def test_frames_1_ns_apart_are_refused_not_stored_past_the_bound(tmp_path):
    with Library.open(tmp_path / "l.sqlite") as lib:
        c, _ = motion(90)
        res = lib.memorize(c, np.arange(90) * 1e-9)
        assert res.decision == "rejected" and "1 us grid" in res.reason and len(lib) == 0
        ok = lib.memorize(c, np.arange(90) / 30)
        assert ok.decision == "stored" and ok.error_deg <= lib.config.tracks.max_error_deg
        for a in lib.list():
            got = lib.get(a["id"])
            assert got.record_bytes <= 140


def test_an_import_with_a_1_us_step_is_stored_small_or_refused(lib_path, tmp_path, capsys):
    c = [MID, [m + 40 for m in MID], [m - 40 for m in MID]]
    doc = {"keyposes": [{"t_s": t, "counts": x} for t, x in zip((0, 1e-6, 10), c)]}
    rc, out, _ = run(capsys, "library", "--db", lib_path, "import", "--json", export_file(tmp_path, "us", doc))
    row = json.loads(out)
    assert row["decision"] == "rejected" or 0 < row["bytes"] <= 140, row


# -- 9. names printed safe; a failed plot write fails -----------------------------------------------------------
def test_control_characters_are_escaped_when_printed_and_kept_as_given(lib_path, capsys):
    assert run(capsys, "library", "--db", lib_path, "rename", "1", "\x1b[2Jx\x07")[0] == 0
    rc, out, _ = run(capsys, "library", "--db", lib_path, "list")
    assert rc == 0 and "\x1b" not in out and "\x07" not in out and "\\x1b[2Jx\\x07" in out
    rc, out, _ = run(capsys, "library", "--db", lib_path, "list", "--json")
    assert json.loads(out.splitlines()[0])["name"] == "\x1b[2Jx\x07"
    with Library.open(lib_path) as lib:
        assert lib.get(1).name == "\x1b[2Jx\x07"


def test_show_plot_to_a_full_disk_fails_in_one_line(lib_path, capsys):
    rc, out, err = run(capsys, "library", "--db", lib_path, "show", "1", "--plot", "/dev/full")
    assert rc == 2 and "wrote" not in out and len(err.splitlines()) == 1 and "cannot write" in err
