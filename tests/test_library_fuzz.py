"""A damaged library file through every `keyclone library ...` command: pages overwritten, the file truncated,
bytes flipped (seeded). Every command exits 0 or 2 with at most one line on stderr, never a traceback, and
`reindex` fails whenever SQLite's `pragma integrity_check` does (and passes only on a file it calls sound)."""

import random
import sqlite3

import numpy as np
import pytest

from keyclone.cli.main import main
from keyclone.kinematics.joints import MAX_COUNTS, MIN_COUNTS
from keyclone.library import Library
from keyclone.source import write_csv
from keyclone.source.demonstrator import demo_action

PAGE = 4096
COMMANDS = (
    ["list"],
    ["show", "2"],
    ["export", "3"],
    ["stats"],
    ["add", "{csv}"],
    ["import", "{export}"],
    ["rename", "1", "renamed"],
    ["delete", "2"],
    ["reindex"],
)
CASES = 115  # damaged files; each goes through every command: 1,035 runs


def motion(k: int, n: int = 90):
    rng = np.random.default_rng(k)
    t = np.arange(n) / 30.0
    c = 2048 + 500 * np.sin(2 * np.pi * rng.uniform(0.2, 1.0, 6) * t[:, None] + rng.uniform(0, 6, 6))
    return np.clip(np.rint(c), MIN_COUNTS, MAX_COUNTS), t


@pytest.fixture(scope="module")
def sound(tmp_path_factory):
    """(bytes of a sound library of 12 actions in 6+ pages, a small CSV recording, an export file)."""
    d = tmp_path_factory.mktemp("fuzz")
    path = d / "sound.sqlite"
    with Library.open(path) as lib:
        for k in range(12):
            lib.memorize(*motion(k), name=f"action {k}", source="x" * 600, tags=("t",), force=True)
        lib._conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    csv = d / "small.csv"
    skel = demo_action("I")
    write_csv(type(skel)(skel.positions_m[:40], skel.joint_names, skel.times_s[:40], skel.confidence[:40]), csv)
    export = d / "one.json"
    assert main(["library", "--db", str(path), "export", "1", "--out", str(export)]) == 0
    data = path.read_bytes()
    assert len(data) >= 6 * PAGE
    return data, str(csv), str(export)


def damage(data: bytes, rng: random.Random) -> bytes:
    b = bytearray(data)
    kind = rng.randrange(3)
    if kind == 0:  # a whole page overwritten (never page 0: its header is checked before SQLite opens it)
        p = rng.randrange(1, len(b) // PAGE)
        fill = bytes(rng.getrandbits(8) for _ in range(PAGE)) if rng.random() < 0.7 else bytes(PAGE)
        b[p * PAGE : (p + 1) * PAGE] = fill
    elif kind == 1:  # truncated
        return bytes(b[: rng.randrange(PAGE, len(b))])
    else:  # a few bytes flipped anywhere past the 16-byte magic
        for _ in range(rng.randint(1, 8)):
            i = rng.randrange(16, len(b))
            b[i] ^= 1 << rng.randrange(8)
    return bytes(b)


def integrity_ok(path) -> bool:
    try:
        with sqlite3.connect(path) as c:
            return c.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    except sqlite3.DatabaseError:
        return False


def test_every_command_on_a_damaged_library_exits_0_or_2_in_one_line(sound, tmp_path, capsys):
    data, csv, export = sound
    rng = random.Random(18)
    runs = damaged = 0
    for case in range(CASES):
        bad = damage(data, rng)
        for k, cmd in enumerate(COMMANDS):
            db = tmp_path / f"c{case}-{k}.sqlite"
            db.write_bytes(bad)
            ok = integrity_ok(db) if cmd == ["reindex"] else None
            argv = ["library", "--db", str(db)] + [a.format(csv=csv, export=export) for a in cmd]
            rc = main(argv)
            err = capsys.readouterr().err
            where = f"case {case} {' '.join(cmd)}: rc {rc}, stderr {err!r}"
            assert rc in (0, 2), where
            assert len(err.splitlines()) <= 1 and "Traceback" not in err, where
            if ok is not None:
                damaged += not ok
                assert rc == 2 if not ok else True, where
                if rc == 0:
                    assert ok, where
                if not ok:
                    assert "damaged" in err, where
            runs += 1
            for p in db.parent.glob(db.name + "*"):
                p.unlink()
    assert runs >= 1000 and damaged >= CASES // 4, (runs, damaged)
