"""The library's SQLite file: opening it, creating its tables race-safe, and saying what went wrong.

For ``store.py``: :func:`connect` checks the path (folder exists, file readable, an SQLite
header) and opens it in WAL mode; :func:`create_tables` writes a new library's tables
under the write lock unless another process just did; :func:`db_error` turns an SQLite
error into one :class:`InputError` line that says what happened and what to do -- "truncated
or corrupt" only when SQLite says the file is (SQLITE_CORRUPT, SQLITE_NOTADB), a
read-only file, an unwritable or missing folder, a lock, a full disk each in its words.

Must never: decide what a library holds (meta, records: ``store.py``) or hide an error.
"""

from __future__ import annotations

import contextlib
import os
import sqlite3
import time
import urllib.request

from ..errors import InputError

SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS groups (id INTEGER PRIMARY KEY, centroid BLOB NOT NULL);
CREATE TABLE IF NOT EXISTS actions (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    name TEXT NOT NULL,
    tags TEXT NOT NULL DEFAULT '[]',
    created REAL NOT NULL,
    source TEXT NOT NULL DEFAULT '',
    frames INTEGER NOT NULL DEFAULT 0,
    data BLOB NOT NULL,
    groups BLOB NOT NULL,
    match BLOB NOT NULL,
    crc INTEGER NOT NULL
);
"""


class LibraryAccessError(InputError):
    """The library file itself cannot be used as asked (read-only, folder missing or not writable, locked).

    Not about one input: a batch stops at it instead of rejecting every input alike."""


_SQLITE_READONLY, _SQLITE_CANTOPEN, _SQLITE_CORRUPT, _SQLITE_NOTADB = 8, 14, 11, 26
DAMAGED = "the file is damaged: restore a backup, or `keyclone library export` the actions that still read"


def db_error(e: sqlite3.Error, path: str, doing: str = "read the library") -> InputError:
    """An SQLite error as the one-line InputError that says what happened and what to do.

    Says "truncated or corrupt" only when SQLite says so (SQLITE_CORRUPT, SQLITE_NOTADB)."""
    code = getattr(e, "sqlite_errorcode", None)
    name = getattr(e, "sqlite_errorname", "") or ""
    primary = code & 0xFF if isinstance(code, int) else None
    folder = os.path.dirname(os.path.abspath(path))
    base = os.path.basename(path)
    if name == "SQLITE_READONLY_DIRECTORY" or (
        primary == _SQLITE_READONLY and not os.access(folder, os.W_OK) and not os.path.exists(path + "-shm")
    ):
        return LibraryAccessError(
            f"the folder {folder} is not writable; SQLite's WAL needs to create {base}-shm: "
            "copy the library somewhere writable",
            path=path,
        )
    if primary == _SQLITE_READONLY:
        return LibraryAccessError(
            f"read-only library: cannot {doing} (the file, or its -wal / -shm, is not writable "
            "by this user); copy it somewhere writable or change its permissions",
            path=path,
        )
    if primary == _SQLITE_CANTOPEN:
        if not os.path.isdir(folder):
            return LibraryAccessError(f"folder {folder} does not exist: create it first", path=path)
        return LibraryAccessError(
            f"cannot open the library file ({e}): check that it and its folder {folder} are "
            "readable (and writable to add)",
            path=path,
        )
    if primary in (_SQLITE_CORRUPT, _SQLITE_NOTADB):
        return InputError(f"cannot {doing} ({e}); truncated or corrupt: {DAMAGED}", path=path)
    if primary in (5, 6):  # SQLITE_BUSY, SQLITE_LOCKED
        return LibraryAccessError(
            f"cannot {doing}: the library is locked by another process (waited 30 s); try again when it is done",
            path=path,
        )
    if primary == 13:  # SQLITE_FULL
        return LibraryAccessError(f"cannot {doing}: the disk is full; nothing of this change was kept", path=path)
    if primary == 10:  # SQLITE_IOERR
        return LibraryAccessError(f"cannot {doing}: I/O error ({name or e}); check the disk and the file", path=path)
    if primary in (3, 23):  # SQLITE_PERM, SQLITE_AUTH
        return LibraryAccessError(f"cannot {doing}: permission denied ({e})", path=path)
    return InputError(f"cannot {doing} ({name or type(e).__name__}: {e})", path=path)


def set_wal(conn: sqlite3.Connection, wait_s: float = 30.0) -> None:
    """``PRAGMA journal_mode=WAL``, retried while busy: on a new file, processes opening it together
    race for the switch and SQLite answers SQLITE_BUSY at once (no busy handler for it)."""
    t_end = time.monotonic() + wait_s
    while True:
        try:
            conn.execute("PRAGMA journal_mode=WAL")
            return
        except sqlite3.OperationalError as e:
            if (getattr(e, "sqlite_errorcode", 0) or 0) & 0xFF != 5 or time.monotonic() > t_end:
                raise
            time.sleep(0.02)


def connect(path: str, create: bool, read_only: bool = False) -> tuple[sqlite3.Connection, set]:
    """An open connection (WAL, autocommit) and the names of the tables the file has (empty: a new file)."""
    if os.path.isdir(path):
        raise InputError("is a directory; give the library's file, e.g. DIR/actions.sqlite", path=path)
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise LibraryAccessError(
            f"folder {folder} does not exist: create it first"
            + ("" if create else " (and the library in it with `add`)"),
            path=path,
        )
    exists = os.path.exists(path) and os.path.getsize(path) > 0
    if not exists and not create:
        raise InputError("no library here; create one with `keyclone library --db PATH add ...`", path=path)
    if not exists and not os.access(folder, os.W_OK):
        raise LibraryAccessError(
            f"the folder {folder} is not writable: cannot create the library there; choose a writable folder", path=path
        )
    if exists:
        try:
            with open(path, "rb") as f:
                head = f.read(16)
        except OSError as e:
            raise LibraryAccessError(
                f"cannot read the library file ({e.strerror}); check its permissions", path=path
            ) from e
        if head != b"SQLite format 3\x00":
            raise InputError("not a keyclone library (not an SQLite file, or its header is damaged)", path=path)
    try:
        if read_only:
            uri = "file:" + urllib.request.pathname2url(os.path.abspath(path)) + "?mode=ro"
            conn = sqlite3.connect(uri, uri=True, timeout=30.0, isolation_level=None, check_same_thread=False)
        else:
            conn = sqlite3.connect(path, timeout=30.0, isolation_level=None, check_same_thread=False)
    except sqlite3.Error as e:
        raise db_error(e, path, "open the library") from e
    try:
        set_wal(conn)
        conn.execute("PRAGMA synchronous=NORMAL")
        conn.execute("PRAGMA foreign_keys=ON")
        have = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    except sqlite3.Error as e:
        conn.close()
        raise db_error(e, path) from e
    return conn, have


def create_tables(
    conn: sqlite3.Connection, path: str, meta: list[tuple[str, str]], groups: list[tuple[int, bytes]]
) -> bool:
    """A new library's tables with these ``meta`` rows and centroids (``groups``).

    Race-safe: under the write lock (BEGIN IMMEDIATE) the tables are looked at again, and when
    another process created the library meanwhile nothing is written (returns False)."""
    with write_tx(conn, path, "create the library"):
        have = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if "meta" in have:  # another process created it between our first look and the lock: use theirs
            return False
        if have:
            raise InputError("an SQLite file but not a keyclone library (no meta table)", path=path)
        for stmt in SCHEMA.split(";"):
            if stmt.strip():
                conn.execute(stmt)
        conn.executemany("INSERT INTO meta VALUES (?, ?)", meta)
        conn.executemany("INSERT INTO groups VALUES (?, ?)", groups)
    return True


@contextlib.contextmanager
def write_tx(conn: sqlite3.Connection, path: str, doing: str):
    """One write transaction (BEGIN IMMEDIATE ... COMMIT, ROLLBACK on any error); SQLite errors become db_error's."""
    try:
        conn.execute("BEGIN IMMEDIATE")
        yield
        conn.execute("COMMIT")
    except BaseException as e:
        if conn.in_transaction:
            conn.execute("ROLLBACK")
        if isinstance(e, sqlite3.Error):
            raise db_error(e, path, doing) from e
        raise


def check_writable(conn: sqlite3.Connection, path: str, doing: str = "write to it") -> None:
    """Raise :class:`LibraryAccessError` ("read-only library", "folder ... not writable") unless a write would work.

    Probes with a write that is rolled back (SQLite refuses only at the first write, not at BEGIN)."""
    try:
        conn.execute("BEGIN IMMEDIATE")
        try:
            conn.execute("UPDATE meta SET value=value WHERE key='deletions'")
        finally:
            if conn.in_transaction:
                conn.execute("ROLLBACK")
    except sqlite3.Error as e:
        raise db_error(e, path, doing) from e
