"""The library under a user's audit: read-only files and folders, missing folders, two creators
at once, import/export checks and their exact round trip, --paper, names, and --help."""

import base64
import json
import os
import shutil
import sqlite3
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from keyclone.cli.main import main
from keyclone.errors import InputError
from keyclone.kinematics.joints import MAX_COUNTS, MIN_COUNTS
from keyclone.library import Library, LibraryConfig, exchange
from keyclone.library import encoding as enc
from keyclone.library.dbfile import LibraryAccessError, db_error

KEYCLONE = [sys.executable, "-m", "keyclone.cli.main"]


def motion(kind: int, n: int = 60, seed: int = 0):
    """A synthetic arm motion at 30 Hz (kind selects the shape)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.033333
    ph = np.linspace(0, 1, n)[:, None]
    base = np.array([2048, 1500, 2300, 1800, 2600, 1700], dtype=float)
    amp = np.array([[300, 0, 500, 0, 0, 0], [0, 0, 0, -300, 600, -500], [200, -300, 300, 200, 300, -300]])[kind % 3]
    c = base + amp * np.sin(np.pi * ph * (1 + kind // 3)) + rng.normal(0, 5, (n, 6))
    return np.clip(np.rint(c), MIN_COUNTS, MAX_COUNTS), t


@pytest.fixture
def built(tmp_path):
    """A library of four stored motions; its path."""
    p = tmp_path / "lib.db"
    with Library.open(p) as lib:
        for k in range(4):
            assert (
                lib.memorize(
                    *motion(k, seed=k), name=f"m{k}", source=f"/data/a0{k}_s01_e01_skeleton3D.txt", force=True
                ).decision
                == "stored"
            )
    return p


# -- 1. read-only libraries ---------------------------------------------------------------------------
def test_read_only_open_reads_everything_and_refuses_every_write(built):
    before = built.read_bytes()
    with Library.open(built, read_only=True) as lib:
        assert [r["name"] for r in lib.list()] == ["m0", "m1", "m2", "m3"]
        assert lib.get(2).keyposes_counts.shape[1] == 6 and lib.stats()["actions"] == 4
        assert lib.export_json(1)["name"] == "m0"
        for write in (
            lambda: lib.rename(1, "x"),
            lambda: lib.delete(1),
            lambda: lib.memorize(*motion(5)),
            lambda: lib.add_keyposes(*motion(5)),
            lambda: lib.check_writable("add"),
        ):
            with pytest.raises(LibraryAccessError, match="read-only library"):
                write()
        lib.read_only = False  # past keyclone's own guard: SQLite's mode=ro refusal says the same
        with pytest.raises(LibraryAccessError, match="read-only library: cannot rename an action"):
            lib.rename(1, "x")
        with pytest.raises(LibraryAccessError, match="read-only library: cannot add"):
            lib.check_writable("add")
        assert lib.get(1).name == "m0"
    assert built.read_bytes() == before


def test_read_only_never_creates(tmp_path):
    with pytest.raises(InputError, match="no library here"):
        Library.open(tmp_path / "new.db", read_only=True)
    assert not (tmp_path / "new.db").exists()


def _unprivileged():
    """A command prefix running as a user file modes apply to (None: cannot here)."""
    if os.geteuid() != 0:
        return []
    if shutil.which("setpriv") is None:
        return None
    return ["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups"]


@pytest.fixture
def world_dir():
    """A folder outside pytest's (mode 700) tmp tree, so another user can reach it."""
    d = tempfile.mkdtemp(prefix="kc-h19-")
    os.chmod(d, 0o755)
    yield Path(d)
    shutil.rmtree(d, ignore_errors=True)


def test_read_only_file_and_unwritable_folder_as_a_plain_user(built, world_dir):
    pre = _unprivileged()
    if pre is None:
        pytest.skip("running as root without setpriv: file modes cannot be tested")
    if os.geteuid() == 0 and not os.access(sys.executable, os.X_OK):
        pytest.skip("python not executable by others")
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1] / "src")}
    w = world_dir / "w"
    w.mkdir()
    os.chmod(w, 0o777)  # writable folder, read-only file
    db = w / "ro.db"
    shutil.copy(built, db)
    os.chmod(db, 0o444)
    probe = subprocess.run(pre + [sys.executable, "-c", "import keyclone"], capture_output=True, env=env)
    if probe.returncode != 0:
        pytest.skip(f"keyclone not importable as the plain user: {probe.stderr.decode()[-200:]}")
    r = subprocess.run(pre + KEYCLONE + ["library", "--db", str(db), "list"], capture_output=True, text=True, env=env)
    assert r.returncode == 0 and "m3" in r.stdout, r.stderr
    for args, doing in (
        (["add", "demo:I"], "add actions"),
        (["rename", "1", "q"], "rename an action"),
        (["delete", "1"], "delete an action"),
    ):
        r = subprocess.run(
            pre + KEYCLONE + ["library", "--db", str(db), *args], capture_output=True, text=True, env=env
        )
        assert r.returncode == 2, r.stderr
        assert f"read-only library: cannot {doing}" in r.stderr and "Traceback" not in r.stderr
        assert "corrupt" not in r.stderr
    # the folder not writable (and no -shm yet): reading cannot work in WAL; said plainly
    db2 = world_dir / "ro2.db"
    shutil.copy(built, db2)
    r = subprocess.run(pre + KEYCLONE + ["library", "--db", str(db2), "list"], capture_output=True, text=True, env=env)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert f"the folder {world_dir} is not writable; SQLite's WAL needs to create ro2.db-shm" in r.stderr
    assert "corrupt" not in r.stderr
    with Library.open(db) as lib:  # (as root / the owner) untouched
        assert [x["name"] for x in lib.list()] == ["m0", "m1", "m2", "m3"]


# -- 2. missing folders; "truncated or corrupt" only when it is ----------------------------------------
def test_missing_folder_says_so(tmp_path, capsys):
    db = tmp_path / "nodir" / "x.db"
    with pytest.raises(LibraryAccessError, match=r"folder .*nodir does not exist: create it first"):
        Library.open(db)
    assert main(["library", "--db", str(db), "add", "demo:I"]) == 2
    err = capsys.readouterr().err
    assert f"folder {tmp_path / 'nodir'} does not exist: create it first" in err and "corrupt" not in err
    assert not (tmp_path / "nodir").exists()


@pytest.mark.parametrize(
    "code,name,words",
    [
        (5, "SQLITE_BUSY", "locked by another process"),
        (13, "SQLITE_FULL", "disk is full"),
        (10 | (3 << 8), "SQLITE_IOERR_WRITE", "I/O error"),
        (8, "SQLITE_READONLY", "read-only library"),
        (11, "SQLITE_CORRUPT", "truncated or corrupt"),
        (26, "SQLITE_NOTADB", "truncated or corrupt"),
    ],
)
def test_sqlite_errors_say_what_happened(tmp_path, code, name, words):
    e = sqlite3.OperationalError("message")
    e.sqlite_errorcode, e.sqlite_errorname = code, name
    msg = db_error(e, str(tmp_path / "x.db"), "add an action").one_line()
    assert words in msg
    assert ("corrupt" in msg) == (code in (11, 26))


def test_truncated_file_is_still_called_corrupt(built, tmp_path):
    cut = tmp_path / "cut.db"
    data = built.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="truncated or corrupt"):
        with Library.open(cut, create=False) as lib:
            lib.list()
            for r in lib.list():
                lib.get(r["id"])


# -- 3. two creators at once ---------------------------------------------------------------------------------
def test_threads_creating_one_library_together_all_succeed(tmp_path):
    for rep in range(8):
        p = tmp_path / f"race{rep}.db"
        bar = threading.Barrier(5)
        out, errs = [], []

        def go(k):
            bar.wait()
            try:
                with Library.open(p) as lib:
                    c, t = motion(k % 3, seed=rep * 10 + k)
                    out.append(lib.add_keyposes(c[::6], t[::6], force=True).decision)
            except Exception as e:  # noqa: BLE001 - the test reports any failure
                errs.append(repr(e))

        th = [threading.Thread(target=go, args=(k,)) for k in range(5)]
        for x in th:
            x.start()
        for x in th:
            x.join()
        assert not errs, errs
        assert out == ["stored"] * 5
        with Library.open(p) as lib:
            assert len(lib) == 5


def test_processes_adding_to_a_new_library_together_lose_nothing(tmp_path):
    for rep in range(2):
        db = tmp_path / f"p{rep}.db"
        start = time.time() + 3.0  # every process past its imports before any opens the library
        code = (
            "import sys, time; from keyclone.cli.main import main; s = float(sys.argv[1]);\n"
            "while time.time() < s: time.sleep(0.001)\n"
            "sys.exit(main(sys.argv[2:]))"
        )
        procs = [
            subprocess.Popen(
                [sys.executable, "-c", code, str(start), "library", "--db", str(db), "add", d, "--force", "--json"],
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            )
            for d in ("demo:I", "demo:II", "demo:IV")
        ]
        res = [p.communicate(timeout=120) for p in procs]
        assert [p.returncode for p in procs] == [0, 0, 0], [r[1][-300:] for r in res]
        assert sorted(json.loads(o)["decision"] for o, _ in res) == ["stored"] * 3
        with Library.open(db) as lib:
            assert len(lib) == 3


# -- 4. import / export --------------------------------------------------------------------------------------
def _doc(built, aid=1):
    with Library.open(built) as lib:
        return lib.export_json(aid)


def _import(doc, tmp_path, name="in.json", force=False):
    f = tmp_path / name
    f.write_text(json.dumps(doc))
    with Library.open(tmp_path / "target.db") as lib:
        return lib.import_json(json.loads(f.read_text()), where=str(f), force=force), f


@pytest.mark.parametrize(
    "edit,words",
    [
        (lambda d: d.update(keyposes=[]), "no key poses"),
        (lambda d: d["keyposes"][-1].update(t_s=1e9), "in seconds"),
        (lambda d: [k.update(t_s=k["t_s"] * 1000) for k in d["keyposes"]], "divide them by 1000"),
        (lambda d: d["keyposes"][3]["counts"].__setitem__(0, 99999), "count 99999 of l_elbow is outside Table 6"),
        (lambda d: d["keyposes"][4]["counts"].__setitem__(1, 0), "key pose 4: count 0 of l_shoulder_roll is outside"),
        (lambda d: d["keyposes"][2]["counts"].__setitem__(1, 2000.5), "counts are integers"),
        (lambda d: d["keyposes"][3].update(t_s=float("nan")), "key pose 3: t_s is nan"),
        (lambda d: d["keyposes"][3].update(t_s=0.0), "key pose 3: t_s 0.0 is not after key pose 2"),
        (lambda d: d["keyposes"][1].update(counts=[1, 2]), "key pose 1: 'counts' must be a list of 6"),
        (lambda d: d.update(record="%%%"), "not the base64"),
    ],
)
def test_bad_imports_are_rejected_naming_the_import_file_and_the_key_pose(built, tmp_path, edit, words):
    doc = _doc(built)
    edit(doc)
    res, f = _import(doc, tmp_path)
    assert res.decision == "rejected"
    assert res.reason.startswith(f"{f}: ") and words in res.reason, res.reason
    assert doc["source"] not in res.reason  # the import file is named, not the recording it came from
    with Library.open(tmp_path / "target.db") as lib:
        assert len(lib) == 0


def test_cli_import_rejects_csv_and_garbage_and_carries_on(built, tmp_path, capsys):
    db = str(built)
    assert main(["library", "--db", db, "export", "1", "--csv", "--out", str(tmp_path / "a.csv")]) == 0
    assert main(["library", "--db", db, "export", "1", "--out", str(tmp_path / "a.json")]) == 0
    (tmp_path / "junk.json").write_text("{not json")
    target = str(tmp_path / "t.db")
    rc = main(
        [
            "library",
            "--db",
            target,
            "import",
            str(tmp_path / "a.csv"),
            str(tmp_path / "junk.json"),
            str(tmp_path / "a.json"),
            "--json",
        ]
    )
    rows = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert rc == 2 and [r["decision"] for r in rows] == ["rejected", "rejected", "stored"]
    assert "CSV exports cannot be imported; export with --json" in rows[0]["reason"]
    assert "not a JSON export" in rows[1]["reason"] and str(tmp_path / "junk.json") in rows[1]["reason"]


def _round_trip(doc, tmp_path, name):
    res, _ = _import(doc, tmp_path, name, force=True)
    assert res.decision == "stored", res.reason
    with Library.open(tmp_path / "target.db") as lib:
        back = lib.export_json(res.action_id)
        row = lib._conn.execute("SELECT data FROM actions WHERE id=?", (res.action_id,)).fetchone()[0]
    return res, back, row


def test_export_import_round_trip_is_exact_with_the_same_record_bytes(built, tmp_path):
    for aid in range(1, 5):
        doc = _doc(built, aid)
        res, back, row = _round_trip(doc, tmp_path, f"{aid}.json")
        assert res.warning == ""
        assert [(k["t_s"], k["counts"]) for k in back["keyposes"]] == [(k["t_s"], k["counts"]) for k in doc["keyposes"]]
        assert row == base64.b64decode(doc["record"]) and back["record"] == doc["record"]
        assert back["frames"] == doc["frames"] and back["name"] == doc["name"]
    with Library.open(built) as a, Library.open(tmp_path / "target.db") as b:
        assert [r["bytes"] for r in a.list()] == [r["bytes"] for r in b.list()]
        assert b.stats()["bytes_per_frame"] == pytest.approx(a.stats()["bytes_per_frame"])


def test_without_its_record_an_import_gives_back_exactly_the_key_poses(built, tmp_path):
    for aid in range(1, 5):
        doc = _doc(built, aid)
        del doc["record"]
        res, back, row = _round_trip(doc, tmp_path, f"{aid}.json")
        assert res.warning == ""
        assert [(k["t_s"], k["counts"]) for k in back["keyposes"]] == [(k["t_s"], k["counts"]) for k in doc["keyposes"]]
        c = np.array([k["counts"] for k in doc["keyposes"]])
        t_us = np.array([round(k["t_s"] * 1e6) for k in doc["keyposes"]])
        lean, _ = exchange.exact_tracks(c, t_us, "x")
        assert lean.period_us == 33333  # the grid the times sit on, not 1 ms
        fr = np.rint(t_us / lean.period_us).astype(np.int64)
        every = enc.Tracks(
            lean.period_us, int(fr[-1]), 1, tuple(fr for _ in range(6)), tuple(c[:, j] for j in range(6))
        )
        assert len(row) == len(enc.encode_tracks(lean)) < len(enc.encode_tracks(every))  # only the breakpoints needed
    with Library.open(tmp_path / "target.db") as lib:
        st_ = lib.stats()
    assert st_["bytes_per_frame"] is None and st_["frames"] == 0


def test_an_edited_export_is_stored_from_its_key_poses_with_a_warning(built, tmp_path):
    doc = _doc(built, 2)
    doc["keyposes"][3]["counts"][2] += 7
    res, back, _ = _round_trip(doc, tmp_path, "e.json")
    assert "does not give these key poses" in res.warning
    assert [k["counts"] for k in back["keyposes"]] == [k["counts"] for k in doc["keyposes"]]


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 40), st.integers(0, 2**31), st.sampled_from([1, 1000, 33333, 66667, 12345]), st.booleans())
def test_exact_tracks_decode_to_the_given_key_poses(k, seed, period, limits):
    rng = np.random.default_rng(seed)
    steps = rng.integers(1, 30, k - 1) * period
    t_us = np.concatenate([[0], np.cumsum(steps)])
    walk = np.cumsum(rng.integers(-60, 61, (k, 6)), axis=0) + np.array([2048, 1500, 2300, 1800, 2600, 1700])
    if limits:  # resting at the Table 6 limits
        walk[rng.random((k, 6)) < 0.3] = 10**6
    c = np.clip(walk, MIN_COUNTS, MAX_COUNTS)
    tr, warning = exchange.exact_tracks(c, t_us, "x")
    kp, kt = tr.keyposes()
    assert warning == "" and np.array_equal(kp, c) and np.array_equal(np.rint(kt * 1e6), t_us)
    full = enc.Tracks(
        tr.period_us,
        tr.last_frame,
        1,
        tuple(np.rint(t_us / tr.period_us).astype(np.int64) for _ in range(6)),
        tuple(c[:, j] for j in range(6)),
    )
    assert np.array_equal(full.keyposes()[0], kp)  # the plain form (every breakpoint) agrees
    assert sum(map(len, tr.frames)) <= sum(map(len, full.frames))
    assert enc.decode_tracks(enc.encode_tracks(tr)).keyposes()[0].tolist() == kp.tolist()


def test_stats_after_imports_only_says_n_a(built, tmp_path, capsys):
    doc = _doc(built)
    del doc["record"]
    (tmp_path / "a.json").write_text(json.dumps(doc))
    db = str(tmp_path / "i.db")
    assert main(["library", "--db", db, "import", str(tmp_path / "a.json")]) == 0
    assert "stored id 1" in capsys.readouterr().out
    assert main(["library", "--db", db, "stats"]) == 0
    out = capsys.readouterr().out
    assert "per demonstration frame: n/a" in out and "0.000" not in out
    assert main(["library", "--db", db, "stats", "--json"]) == 0
    st_ = json.loads(capsys.readouterr().out)
    assert st_["bytes_per_frame"] is None and st_["db_bytes_per_frame"] is None


@pytest.mark.shared_data
def test_msr_round_trip(msr_files, tmp_path):
    from keyclone.kinematics import solve
    from keyclone.source import load

    src = tmp_path / "src.db"
    with Library.open(src) as lib:
        ids = [
            lib.memorize(*(lambda tr: (tr.counts, tr.times_s))(solve(load(p))), source=str(p), force=True).action_id
            for p in msr_files[:3]
        ]
        docs = [lib.export_json(i) for i in ids]
    for d in docs:
        res, back, row = _round_trip(json.loads(json.dumps(d)), tmp_path, "m.json")
        assert row == base64.b64decode(d["record"]) and back["frames"] == d["frames"]
        assert [(k["t_s"], k["counts"]) for k in back["keyposes"]] == [(k["t_s"], k["counts"]) for k in d["keyposes"]]


# -- 5. --paper on an existing library ------------------------------------------------------------------------
def test_paper_on_an_existing_library_is_an_error(built, tmp_path, capsys):
    assert main(["library", "--db", str(built), "add", "--paper", "demo:I"]) == 2
    err = capsys.readouterr().err
    assert "--paper applies when creating a library" in err and "'tracks' library (4 actions)" in err
    with Library.open(built) as lib:
        assert len(lib) == 4
    p = str(tmp_path / "paper.db")
    Library.open(p, LibraryConfig.paper()).close()
    assert main(["library", "--db", p, "add", "--paper", "demo:I", "--json"]) == 0  # the paper's form already
    assert json.loads(capsys.readouterr().out)["decision"] in ("stored", "rejected")


# -- 6. names ------------------------------------------------------------------------------------------------
def test_blank_names_are_refused(built, capsys):
    for name in ("", "   "):
        with Library.open(built) as lib:
            with pytest.raises(InputError, match="blank"):
                lib.rename(1, name)
        with pytest.raises(SystemExit) as e:
            main(["library", "--db", str(built), "rename", "1", name])
        assert e.value.code == 2 and "a name cannot be blank" in capsys.readouterr().err
        with pytest.raises(SystemExit):
            main(["library", "--db", str(built), "add", "demo:I", "--name", name])
    with Library.open(built) as lib:
        assert lib.get(1).name == "m0"


def test_one_name_for_several_inputs_is_numbered(tmp_path, capsys):
    db = str(tmp_path / "n.db")
    assert (
        main(["library", "--db", db, "add", "demo:I", "demo:II", "demo:III", "--name", "wave", "--force", "--json"])
        == 0
    )
    capsys.readouterr()
    with Library.open(db) as lib:
        assert [r["name"] for r in lib.list()] == ["wave", "wave-2", "wave-3"]


# -- 7, 8. --help --------------------------------------------------------------------------------------------
def _help(args, capsys) -> str:
    with pytest.raises(SystemExit):
        main(args + ["--help"])
    return " ".join(capsys.readouterr().out.split())


def test_help_says_what_each_command_takes_and_gives(capsys):
    from keyclone.bench.dedupe import DEFAULT_DATA
    from keyclone.cli.common import DEFAULT_MSR_DATA
    from keyclone.cli.library import SOURCE_FORMATS
    from keyclone.source import FORMATS

    assert SOURCE_FORMATS == FORMATS and DEFAULT_MSR_DATA == DEFAULT_DATA
    top = _help(["library", "--db", "x"], capsys)
    for word in ("add", "list", "show", "stats", "export", "import", "rename", "delete", "reindex"):
        assert word in top
    add = _help(["library", "--db", "x", "add"], capsys)
    assert "demo:I" in add and "skeleton3D.txt" in add and "msr, utkinect, csv or demo" in add
    assert "NAME-2" in add and "error when --db already holds" in add
    imp = _help(["library", "--db", "x", "import"], capsys)
    assert "export --json" in imp and "CSV exports" in imp
    exp = _help(["library", "--db", "x", "export"], capsys)
    assert "JSON (the default" in exp and "record" in exp and "1 us" in exp and "cannot be imported" in exp
    assert "null when no demonstration frames" in _help(["library", "--db", "x", "stats"], capsys)
    assert "one JSON line per action" in _help(["library", "--db", "x", "list"], capsys)
    dd = _help(["bench", "dedupe"], capsys)
    assert f"default: $KEYCLONE_MSR_DIR or {DEFAULT_DATA}" in dd and "not from the working directory" in dd


def test_imports_into_a_paper_library_and_overlong_key_poses(built, tmp_path):
    with Library.open(tmp_path / "paper.db", LibraryConfig.paper()) as lib:
        for aid in range(1, 5):
            res = lib.import_json(_doc(built, aid), where=f"{aid}.json")
            assert res.decision in ("stored", "duplicate"), res.reason
    c, t = motion(1)
    with Library.open(tmp_path / "tracks.db") as lib:  # 10^5 s: past the record format (was a ValueError)
        res = lib.add_keyposes(c[::5], t[::5] * 1e5, source="packets")
        assert res.decision == "rejected" and res.reason.startswith("packets: key poses cannot be stored")


def test_export_to_a_missing_folder_names_the_folder(tmp_path, capsys):
    from keyclone.cli.main import main

    db = tmp_path / "e.db"
    assert main(["library", "--db", str(db), "add", "demo:I"]) == 0
    capsys.readouterr()
    assert main(["library", "--db", str(db), "export", "1", "--out", str(tmp_path / "nope" / "x.json")]) == 2
    err = capsys.readouterr().err
    assert f"folder {tmp_path / 'nope'} does not exist: create it first" in err and len(err.strip().splitlines()) == 1
