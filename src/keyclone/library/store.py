"""The action library: one SQLite file (WAL), one transaction per action.

Tables (docs/library-format.md): ``meta`` (schema version, configuration, the codebook's
digest), ``groups`` (the codebook: group ID -> 6- or 12-byte centroid, written as groups
are opened and never changed) and ``actions`` (name, tags, created, source, frame count,
the encoded action, its key-pose group IDs, its match series and a CRC-32 of the three
blobs).

Guarantees: a crash at any point leaves whole actions only (SQLite's atomic commit);
readers work while a writer adds (WAL; every call first picks up rows committed by
others); processes creating one library together all succeed (``dbfile.create_tables``);
a database of another schema, a corrupt row or a truncated file raises
:class:`InputError` naming the file and what to do -- never a wrong action; a read-only
file, an unwritable or missing folder, a lock: :class:`LibraryAccessError` saying so.
Import/export: ``exchange.py`` (checks; exact round trip).

Never decides similarity itself (``dedupe``/``similarity``) and never moves a robot.
"""

from __future__ import annotations

import base64
import contextlib
import json
import operator
import os
import sqlite3
import time
import zlib
from dataclasses import asdict, dataclass, field

import numpy as np

from ..codebook import Codebook, CodebookConfig
from ..errors import InputError
from ..kinematics.joints import N_JOINTS, clamp_counts
from . import dbfile, exchange
from . import encoding as enc
from .dbfile import LibraryAccessError, db_error
from .dedupe import PAPER_MATCH, MatchConfig, decision_motion, find_duplicate, label_action
from .similarity import SearchIndex
from .tracks import TrackConfig, choose_tracks, replay_error_deg, tracks_from_keyposes

SCHEMA_VERSION = 1
CODEBOOK_KEY = "codebook"  # meta key: "<groups> <CRC-32 of the centroid blobs in id order>"
REPRESENTATIONS = ("tracks", "groups")


@dataclass(frozen=True)
class LibraryConfig:
    representation: str = "tracks"  # "tracks" (per-joint error-bounded) or "groups" (the paper: centroid IDs only)
    codebook: CodebookConfig = field(
        default_factory=CodebookConfig
    )  # groups: tolerance, centroid grid (16 = 6-byte centroids)
    tracks: TrackConfig = field(default_factory=TrackConfig)  # what memorize() keeps of a demonstration
    match: MatchConfig = field(default_factory=MatchConfig)  # the duplicate decision
    keypose_algorithm: str = ""  # "groups" form: the keyclone.keypose detector memorize() uses ("" = "revised")

    def __post_init__(self):
        if self.representation not in REPRESENTATIONS:
            raise ValueError(f"representation must be one of {', '.join(REPRESENTATIONS)}, got {self.representation!r}")

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> LibraryConfig:
        d = json.loads(text)
        return cls(
            representation=d["representation"],
            codebook=CodebookConfig(**d["codebook"]),
            tracks=TrackConfig(**d["tracks"]),
            match=MatchConfig(**d["match"]),
            keypose_algorithm=d["keypose_algorithm"],
        )

    @classmethod
    def paper(cls) -> LibraryConfig:
        """The paper's library: detector key poses stored as group IDs, plain LCS (Algorithm 2)."""
        return cls(
            representation="groups",
            codebook=CodebookConfig(tolerance_deg=25.0),
            match=PAPER_MATCH,
            keypose_algorithm="revised",
        )


@dataclass(frozen=True)
class AddResult:
    decision: str  # "stored" | "duplicate" | "rejected"
    action_id: int | None  # id of the stored action (None unless stored)
    matched_id: int | None  # best stored action at or above the threshold (None when none)
    similarity: float  # its equation-3 similarity (0.0 when none)
    keyposes: int  # key poses of the new action (as it would be replayed)
    bytes: int  # bytes of its encoded record (0 unless stored)
    reason: str = ""  # why it was rejected or what it matched
    warning: str = ""  # stored, but something the user should know (e.g. an import's record was not used)
    error_deg: float = float("nan")  # eq.-4 error of the stored motion against the input (memorize only)
    groups_opened: int = 0  # codebook groups this action opened


@dataclass(frozen=True)
class StoredAction:
    id: int
    name: str
    tags: tuple[str, ...]
    created: float  # unix time
    source: str
    frames: int  # demonstration frames it came from (0 when added as key poses)
    group_ids: np.ndarray  # (K,) codebook group of each key pose
    keyposes_counts: np.ndarray  # (K, 6) int64, exactly what a replay commands (inside Table 6)
    keyposes_t_s: np.ndarray  # (K,) seconds from the action's start
    record_bytes: int  # bytes of the encoded record

    @property
    def intervals_ms(self) -> np.ndarray:
        return np.rint(np.diff(self.keyposes_t_s) * 1000).astype(np.int64)


_ROW = "id, name, tags, created, source, frames, data, groups, match, crc"


def row_crc(data: bytes, groups: bytes, match: bytes) -> int:
    """CRC-32 of an action row: ``data``, ``groups``, then ``match`` (chained)."""
    return zlib.crc32(match, zlib.crc32(groups, zlib.crc32(data)))


def codebook_digest(n: int, crc: int) -> str:
    return f"{int(n)} {int(crc)}"


MAX_MEDIAN_FRAME_S = 1.0  # slowest plausible frame rate a demonstration is memorized at (1 Hz; sensors give 5-60)


def _check_seconds(t: np.ndarray, where: str) -> None:
    """Frame times (finite, >= 2) must increase and be plausible seconds: the limits of an import
    (``exchange.MAX_DURATION_S``, ``MAX_INTERVAL_S``), so milliseconds taken for seconds are refused."""
    step = np.diff(t)
    if not np.all(step > 0):
        k = int(np.flatnonzero(~(step > 0))[0]) + 1
        raise InputError(
            f"frame {k} at t={float(t[k])!r} s is not after frame {k - 1} at t={float(t[k - 1])!r} s: "
            "frame times must increase strictly",
            path=where,
        )
    exchange.check_plausible_seconds(
        t, action="demonstration", item="frame", unit_hint="times are seconds", where=where
    )
    med = float(np.median(step))
    if med > MAX_MEDIAN_FRAME_S:  # a skeleton stream runs at 5-60 Hz; 33 "s" a frame is 30 Hz in milliseconds
        raise InputError(
            f"implausible times: frames come {med:.6g} s apart (median), slower than one frame every "
            f"{MAX_MEDIAN_FRAME_S:g} s: times are seconds -- if these are milliseconds, divide them "
            "by 1000",
            path=where,
        )


def _action_id(action_id) -> int:
    """An action id as a Python int; anything that is not an integer (None, 2.5, "3") is a ValueError."""
    if isinstance(action_id, bool):
        raise ValueError(f"action id must be an integer, got {action_id!r}")
    try:
        return operator.index(action_id)
    except TypeError:
        raise ValueError(f"action id must be an integer, got {action_id!r}") from None


_MAX_ROWID = 2**63 - 1  # SQLite's largest id: a larger one is no action (not an OverflowError)


class Library:
    """An open action library. Use :meth:`open`; close with :meth:`close` or ``with``."""

    def __init__(self, path: str, conn: sqlite3.Connection, config: LibraryConfig):
        self.path = str(path)
        self._db: sqlite3.Connection | None = conn  # None once closed (``_conn`` then raises)
        self.config = config
        self.codebook = Codebook(None, config.codebook.tolerance_deg, config.codebook.centroid_step)
        self.index = SearchIndex()
        self._max_id = 0
        self._deletions = -1
        self._codebook_crc = 0  # CRC-32 of the centroid blobs loaded so far (the codebook digest's)
        self.read_only = False  # opened with read_only=True (SQLite mode=ro): every write is a LibraryAccessError
        self._refresh()

    # -- opening -------------------------------------------------------------------------
    @classmethod
    def open(
        cls,
        path,
        config: LibraryConfig | None = None,
        *,
        create: bool = True,
        initial_codebook: Codebook | None = None,
        read_only: bool = False,
    ) -> Library:
        """Open (or create) a library. ``config`` applies to a new library only.

        ``read_only``: open an existing library without writing (SQLite ``mode=ro``; never
        creates it); a write raises :class:`LibraryAccessError` "read-only library".
        """
        conn, cfg = cls._connect(path, config, create and not read_only, initial_codebook, read_only)
        try:
            lib = cls(str(path), conn, cfg)
        except BaseException:
            conn.close()
            raise
        lib.read_only = read_only
        return lib

    @classmethod
    def reindex(cls, path) -> dict:
        """Check the file (SQLite's integrity_check), then every row: CRC, record, series against the codebook.
        Writes nothing; :class:`InputError` naming what fails first. Returns ``{"actions": n, "groups": n}``."""
        with cls.open(path, create=False, read_only=True) as lib:
            try:
                why = lib._conn.execute("PRAGMA integrity_check").fetchone()[0]  # (raises when it is malformed)
                if why != "ok":
                    raise InputError(f"SQLite's integrity check fails ({why}); {dbfile.DAMAGED}", path=lib.path)
                for row in lib._conn.execute(f"SELECT {_ROW} FROM actions ORDER BY id"):
                    lib._decode_row(row)
            except sqlite3.DatabaseError as e:
                raise db_error(e, lib.path, "check the library") from e
            return dict(actions=len(lib), groups=len(lib.codebook))

    @staticmethod
    def _connect(path, config, create, initial_codebook, read_only=False):
        path = str(path)
        conn, have = dbfile.connect(path, create, read_only)
        try:
            if "meta" not in have:
                if have:
                    raise InputError("an SQLite file but not a keyclone library (no meta table)", path=path)
                Library._create(conn, config or LibraryConfig(), initial_codebook, path)
            meta = dict(conn.execute("SELECT key, value FROM meta"))
            ver = meta.get("schema_version")
            if ver != str(SCHEMA_VERSION):
                raise InputError(
                    f"library schema {ver} is not the one this keyclone reads ({SCHEMA_VERSION}); carry its actions "
                    "across with `keyclone library export` (by the keyclone that wrote it) and `import`",
                    path=path,
                )
            cfg = LibraryConfig.from_json(meta["config"])
        except InputError:
            conn.close()
            raise
        except sqlite3.Error as e:
            conn.close()
            raise db_error(e, path) from e
        except (KeyError, ValueError, TypeError) as e:
            conn.close()
            raise InputError(
                f"cannot read the library's meta table ({type(e).__name__}: {e}); {dbfile.DAMAGED}",
                path=path,
            ) from e
        return conn, cfg

    @staticmethod
    def _create(conn, cfg: LibraryConfig, initial_codebook, path: str) -> None:
        cents = initial_codebook.centroids if initial_codebook is not None else np.zeros((0, N_JOINTS))
        blobs = [(i, enc.centroid_blob(c)) for i, c in enumerate(cents)]
        crc = 0
        for _, b in blobs:
            crc = zlib.crc32(b, crc)
        meta = [
            ("schema_version", str(SCHEMA_VERSION)),
            ("config", cfg.to_json()),
            ("deletions", "0"),
            ("created", str(time.time())),
            (CODEBOOK_KEY, codebook_digest(len(blobs), crc)),
        ]
        dbfile.create_tables(conn, path, meta, blobs)

    @property
    def _conn(self) -> sqlite3.Connection:
        """The open connection; a :class:`LibraryAccessError` "the library is closed" after :meth:`close`."""
        if self._db is None:
            raise LibraryAccessError("the library is closed; open it again with Library.open(path)", path=self.path)
        return self._db

    def close(self) -> None:
        if self._db is not None:
            self._db.close()
            self._db = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- keeping up with other writers --------------------------------------------------------
    def _refresh(self) -> None:
        """Load groups and actions committed since the last look (by us or another process)."""
        c = self._conn
        own = not c.in_transaction  # one read snapshot for the index, its digest and the rows
        try:
            if own:
                c.execute("BEGIN")
            dels = int(c.execute("SELECT value FROM meta WHERE key='deletions'").fetchone()[0])
            if dels != self._deletions:
                self.index = SearchIndex()
                self._max_id = 0
                self._deletions = dels
            digest = c.execute("SELECT value FROM meta WHERE key=?", (CODEBOOK_KEY,)).fetchone()
            rows = c.execute(
                "SELECT id, centroid FROM groups WHERE id >= ? ORDER BY id", (len(self.codebook),)
            ).fetchall()
            fix = f": {dbfile.DAMAGED}"
            crc = self._codebook_crc
            if rows:
                if rows[0][0] != len(self.codebook) or rows[-1][0] != len(self.codebook) + len(rows) - 1:
                    raise InputError("codebook is corrupt (missing group IDs)" + fix, path=self.path)
                for r in rows:
                    crc = zlib.crc32(r[1] if isinstance(r[1], bytes) else b"", crc)
            if digest is None or digest[0] != codebook_digest(len(self.codebook) + len(rows), crc):
                raise InputError(
                    "codebook fails its check (groups table missing rows or altered)" + fix, path=self.path
                )
            if rows:
                cents = np.stack([enc.centroid_from_blob(r[1], self.path) for r in rows])
                self.codebook = Codebook(
                    np.concatenate([self.codebook.centroids, cents]),
                    self.codebook.tolerance_deg,
                    self.codebook.centroid_step,
                )
                self._codebook_crc = crc
            rows = c.execute("SELECT id, match FROM actions WHERE id > ? ORDER BY id", (self._max_id,)).fetchall()
        except sqlite3.DatabaseError as e:
            raise db_error(e, self.path) from e
        finally:
            if own and c.in_transaction:
                with contextlib.suppress(sqlite3.Error):  # a read snapshot: nothing to commit, nothing to mask
                    c.execute("ROLLBACK")
        if rows:
            ids = np.fromiter((r[0] for r in rows), dtype=np.int64, count=len(rows))
            lens = np.fromiter((len(r[1]) for r in rows), dtype=np.int64, count=len(rows))
            if np.any(lens % 2):
                raise InputError("an action's match series is corrupt (odd length)", path=self.path)
            flat = np.frombuffer(b"".join(r[1] for r in rows), dtype="<u2").astype(np.int32)
            if len(flat) and flat.max() >= len(self.codebook):
                raise InputError(
                    "an action refers to a group the codebook does not have: the library is corrupt", path=self.path
                )
            if len(self.index) == 0:
                self.index = SearchIndex.from_packed(ids, lens // 2, flat)
            else:
                offs = np.concatenate([[0], np.cumsum(lens // 2)])
                for k, aid in enumerate(ids):
                    self.index.add(int(aid), flat[offs[k] : offs[k + 1]])
            self._max_id = int(ids[-1])
            self.index.prepare()

    # -- adding ----------------------------------------------------------------------------
    def memorize(
        self, counts, times_s, *, name: str | None = None, source: str = "", tags=(), force: bool = False
    ) -> AddResult:
        """Store a whole demonstration (every frame) unless the library already knows it."""
        where = source or "demonstration"
        try:
            exchange.check_size(len(counts), exchange.MAX_FRAMES, "frames", where)
            c = np.asarray(counts, dtype=np.float64)
            t = np.asarray(times_s, dtype=np.float64)
            if c.ndim != 2 or c.shape[1] != N_JOINTS or t.shape != (len(c),):
                raise InputError(
                    f"expected counts (frames >= 2, 6) and times (frames,), got {c.shape} and {t.shape}", path=where
                )
            if len(c) < 2:
                raise InputError(
                    f"only {len(c)} frame{'' if len(c) == 1 else 's'}; an action needs at least 2", path=where
                )
            if not (np.all(np.isfinite(c)) and np.all(np.isfinite(t))):
                raise InputError("counts or times contain NaN or inf", path=where)
            _check_seconds(t, where)
            c = clamp_counts(c)[0].astype(np.float64)
            if self.config.representation == "tracks":
                tr, grid_err = choose_tracks(c, t, self.config.tracks, where)
                data = enc.encode_tracks(tr)
                kp, kt = tr.keyposes()
            else:
                from ..keypose import detect

                idx = detect(c, t, algorithm=self.config.keypose_algorithm or "revised").indices
                kp, kt = c[idx].astype(np.int64), t[idx] - t[0]
                data, grid_err = None, 0.0
        except InputError as e:
            return AddResult("rejected", None, None, 0.0, 0, 0, reason=e.one_line())
        err = replay_error_deg(kp, kt, c, t)
        if not grid_err <= self.config.tracks.max_error_deg + 1e-9:  # (the values' grid alone misses the bound)
            why = f"{where}: the stored motion would be {grid_err:.2f} deg from it, past the bound"
            return AddResult("rejected", None, None, 0.0, 0, 0, reason=why, error_deg=err)
        about = dict(name=name, source=source, tags=tags, force=force)
        return self._add(kp, kt, None, data, frames=len(c), error_deg=err, original=(c, t), **about)

    def add_keyposes(
        self,
        kp_counts,
        kp_times_s,
        *,
        group_ids=None,
        name: str | None = None,
        source: str = "",
        tags=(),
        force: bool = False,
    ) -> AddResult:
        """Store key poses already chosen (e.g. from packets): the paper's path."""
        where = source or "key poses"
        try:
            kc = np.asarray(kp_counts, dtype=np.float64)
            kt = np.asarray(kp_times_s, dtype=np.float64)
            if kc.ndim != 2 or kc.shape[1] != N_JOINTS or kt.shape != (len(kc),) or len(kc) == 0:
                raise InputError(
                    f"expected key poses (K>=1, {N_JOINTS}) and times (K,), got {kc.shape} and {kt.shape}", path=where
                )
            if self.config.representation == "tracks":
                tr = tracks_from_keyposes(clamp_counts(kc)[0] if np.all(np.isfinite(kc)) else kc, kt, 1, where)
                try:
                    data = enc.encode_tracks(tr)
                except ValueError as e:  # e.g. a span past the record format's 10,000,000 ms
                    raise InputError(
                        f"key poses cannot be stored ({e}); times are seconds from the action's start", path=where
                    ) from e
                kp, kt2 = tr.keyposes()
            else:
                tr = tracks_from_keyposes(kc, kt, 1, where)
                kp, kt2 = tr.keyposes()
                data = None
            if group_ids is not None:
                group_ids = np.asarray(group_ids, dtype=np.int64)
                if group_ids.shape != (len(kp),) or np.any(group_ids < 0):
                    raise InputError(f"group_ids must be {len(kp)} non-negative IDs", path=where)
                if np.any(group_ids >= len(self.codebook)):
                    raise InputError(
                        f"group ID {int(group_ids.max())} is not in this library's codebook "
                        f"({len(self.codebook)} groups); send the key poses without IDs",
                        path=where,
                    )
        except InputError as e:
            return AddResult("rejected", None, None, 0.0, 0, 0, reason=e.one_line())
        return self._add(kp, kt2, group_ids, data, name=name, source=source, tags=tags, force=force, frames=0)

    def _add(self, *args, **kw) -> AddResult:
        self._refuse_if_read_only("add an action")
        try:
            return self._add_tx(*args, **kw)
        except sqlite3.Error as e:
            raise db_error(e, self.path, "add an action") from e

    def _add_tx(
        self,
        kp,
        kt,
        group_ids,
        data,
        *,
        name,
        source,
        tags,
        force,
        frames,
        error_deg=float("nan"),
        original=None,
        warning="",
    ) -> AddResult:
        conn = self._conn
        n_groups0 = None
        try:
            conn.execute("BEGIN IMMEDIATE")
            self._refresh()
            n_groups0 = len(self.codebook)
            group_ids, series = label_action(
                kp, kt, group_ids, self.codebook, self.config.representation, self.config.match
            )
            if self.config.representation == "groups":
                kp = self.codebook.centroids[group_ids]
                data = enc.encode_groups(group_ids, np.rint(np.diff(kt) * 1000).astype(np.int64))
                _, kt = self._decode_groups_times(data)
                if original is not None:
                    error_deg = replay_error_deg(kp, kt, *original)
            motion = decision_motion(kp, kt, self.config.match)
            args = (series, self.index, self.codebook, self.config.match)
            res = find_duplicate(*args, motion=motion, stored_motion=self._stored_motion)
            opened = len(self.codebook) - n_groups0
            if res.action_id is not None and not force:
                conn.execute("ROLLBACK")
                self.codebook.truncate(n_groups0)
                why = f"matches action {res.action_id} (similarity {res.similarity:.3f})"
                return AddResult("duplicate", None, res.action_id, res.similarity, len(kp), 0, why, error_deg=error_deg)
            codebook_crc = self._codebook_crc
            if opened:
                new = list(range(n_groups0, len(self.codebook)))
                blobs = [enc.centroid_blob(self.codebook.centroids[g]) for g in new]
                conn.executemany("INSERT INTO groups VALUES (?, ?)", list(zip(new, blobs)))
                for b in blobs:
                    codebook_crc = zlib.crc32(b, codebook_crc)
                conn.execute(
                    "UPDATE meta SET value=? WHERE key=?",
                    (codebook_digest(len(self.codebook), codebook_crc), CODEBOOK_KEY),
                )
            gblob = enc.pack_series(group_ids)
            mblob = enc.pack_series(series)
            tags_json = json.dumps([str(x) for x in tags])
            named = bool(name and name.strip())  # no name, or a blank one: the default "action-ID" below
            row = (name if named else "", tags_json, time.time(), source, frames, data, gblob, mblob)
            cur = conn.execute(
                "INSERT INTO actions (name, tags, created, source, frames, data, groups, match, crc) "
                "VALUES (?,?,?,?,?,?,?,?,?)",
                (*row, row_crc(data, gblob, mblob)),
            )
            aid = int(cur.lastrowid)
            if not named:
                conn.execute("UPDATE actions SET name=? WHERE id=?", (f"action-{aid}", aid))
            conn.execute("COMMIT")
            self._codebook_crc = codebook_crc
        except BaseException:
            if conn.in_transaction:
                conn.execute("ROLLBACK")
            if n_groups0 is not None:
                self.codebook.truncate(n_groups0)
            raise
        self.index.add(aid, series)
        self._max_id = aid
        forced = "forced" if res.action_id is not None else ""
        return AddResult(
            "stored",
            *(aid, res.action_id, res.similarity, len(kp), len(data)),
            reason=forced,
            error_deg=error_deg,
            groups_opened=opened,
            warning=warning,
        )

    # -- reading ---------------------------------------------------------------------------
    def _decode_groups_times(self, data: bytes, where="action"):
        g, iv = enc.decode_groups(data, where)
        t = np.concatenate([[0.0], np.cumsum(iv) / 1000.0]) if len(g) else np.zeros(0)
        return g, t

    def get(self, action_id: int) -> StoredAction:
        """The stored action ``action_id`` (an integer: else ValueError); no such action: :class:`InputError`."""
        action_id = _action_id(action_id)
        self._refresh()
        row = None  # an id beyond SQLite's range is no row (and would not bind)
        try:
            if 0 <= action_id <= _MAX_ROWID:
                row = self._conn.execute(f"SELECT {_ROW} FROM actions WHERE id=?", (action_id,)).fetchone()
        except sqlite3.DatabaseError as e:
            raise db_error(e, self.path, f"read action {action_id}") from e
        if row is None:
            raise InputError(
                f"no action {action_id}; `keyclone library --db {self.path} list` shows the ids", path=self.path
            )
        return self._decode_row(row)

    def _decode_row(self, row) -> StoredAction:
        aid, name, tags, created, source, frames, data, groups, match, crc = row
        where = f"{self.path} action {aid}"
        if not all(isinstance(b, bytes) for b in (data, groups, match)) or row_crc(data, groups, match) != crc:
            raise InputError(
                "record fails its CRC check: the row is corrupt; delete it or restore a backup", path=where
            )
        gids = enc.unpack_series(groups, where)
        if len(gids) and gids.max() >= len(self.codebook):
            raise InputError("record refers to a group the codebook does not have: corrupt", path=where)
        if enc.blob_kind(data, where) == enc.KIND_TRACKS:
            kp, kt = enc.decode_tracks(data, where).keyposes()
        else:
            g2, kt = self._decode_groups_times(data, where)
            if not np.array_equal(g2, gids):
                raise InputError("record's group series disagrees with its encoding: corrupt", path=where)
            kp = self.codebook.centroids[gids] if len(gids) else np.zeros((0, N_JOINTS), np.int64)
        if len(gids) != len(kp):
            raise InputError(f"record has {len(kp)} key poses but {len(gids)} group IDs: corrupt", path=where)
        kp = clamp_counts(kp)[0]
        try:
            tag_t = tuple(json.loads(tags))
        except ValueError as e:
            raise InputError("record's tags are not JSON: corrupt", path=where) from e
        return StoredAction(
            int(aid),
            name,
            tag_t,
            float(created),
            source,
            int(frames),
            gids,
            kp,
            np.asarray(kt, dtype=np.float64),
            len(data),
        )

    def list(self) -> list[dict]:
        self._refresh()
        try:
            rows = self._conn.execute(
                "SELECT id, name, tags, created, source, frames, length(data), length(groups)/2 "
                "FROM actions ORDER BY id"
            ).fetchall()
        except sqlite3.DatabaseError as e:
            raise db_error(e, self.path, "list the actions") from e
        out = []
        for r in rows:
            try:
                tags = json.loads(r[2]) if r[2] else []
            except ValueError as e:
                raise InputError("record's tags are not JSON: corrupt", path=f"{self.path} action {r[0]}") from e
            out.append(
                dict(id=r[0], name=r[1], tags=tags, created=r[3], source=r[4], frames=r[5], bytes=r[6], keyposes=r[7])
            )
        return out

    def __len__(self) -> int:
        try:
            return int(self._conn.execute("SELECT count(*) FROM actions").fetchone()[0])
        except sqlite3.DatabaseError as e:
            raise db_error(e, self.path) from e

    def check_writable(self, doing: str = "write to it") -> None:
        """Raise :class:`LibraryAccessError` ("read-only library", ...) unless this process can write the library."""
        self._refuse_if_read_only(doing)
        dbfile.check_writable(self._conn, self.path, doing)

    def _refuse_if_read_only(self, doing: str) -> None:
        if self.read_only:
            raise LibraryAccessError(f"read-only library: cannot {doing} (opened with read_only=True)", path=self.path)

    def rename(self, action_id: int, name: str) -> None:
        """Rename an action; a blank name (empty or only spaces) is an :class:`InputError`."""
        action_id = _action_id(action_id)
        if not isinstance(name, str) or not name.strip():
            raise InputError(f"the new name of action {action_id} is blank; give a name", path=self.path)
        if not 0 <= action_id <= _MAX_ROWID:
            raise InputError(f"no action {action_id}", path=self.path)
        with self._tx("rename an action"):
            cur = self._conn.execute("UPDATE actions SET name=? WHERE id=?", (name, action_id))
            if cur.rowcount == 0:
                raise InputError(f"no action {action_id}", path=self.path)

    def delete(self, action_id: int) -> None:
        """Delete an action (the codebook keeps every group: other actions' series may name them)."""
        action_id = _action_id(action_id)
        if not 0 <= action_id <= _MAX_ROWID:
            raise InputError(f"no action {action_id}", path=self.path)
        with self._tx("delete an action"):
            if self._conn.execute("DELETE FROM actions WHERE id=?", (action_id,)).rowcount == 0:
                raise InputError(f"no action {action_id}", path=self.path)
            self._conn.execute("UPDATE meta SET value = CAST(value AS INTEGER) + 1 WHERE key='deletions'")
        self._refresh()

    def _tx(self, doing: str = "write to the library"):
        self._refuse_if_read_only(doing)
        return dbfile.write_tx(self._conn, self.path, doing)

    def _stored_motion(self, action_id: int) -> np.ndarray:
        """A stored action's decoded motion for the duplicate decision's stage 2 (no refresh: inside _add)."""
        row = self._conn.execute(f"SELECT {_ROW} FROM actions WHERE id=?", (int(action_id),)).fetchone()
        a = self._decode_row(row)
        return decision_motion(a.keyposes_counts, a.keyposes_t_s, self.config.match)

    def search(self, series) -> object:
        """Stage 1 of the duplicate decision (the exact indexed search) for a match series (read-only).

        ``series``: a 1-D sequence of this library's codebook group IDs (integers 0..groups-1); anything
        else is a ValueError saying so.
        """
        s = np.asarray(series)
        if s.ndim != 1 or (s.size and s.dtype.kind not in "iu"):
            raise ValueError(
                f"search: expected a 1-D series of codebook group IDs (integers), got an array of "
                f"shape {s.shape} and dtype {s.dtype}"
            )
        self._refresh()
        if s.size and (s.min() < 0 or s.max() >= len(self.codebook)):
            bad = int(s.min()) if s.min() < 0 else int(s.max())
            raise ValueError(
                f"search: group ID {bad} is not in this library's codebook (IDs 0..{len(self.codebook) - 1})"
            )
        return find_duplicate(s, self.index, self.codebook, self.config.match)

    # -- figures -------------------------------------------------------------------------------
    def stats(self) -> dict:
        try:
            return self._stats()
        except sqlite3.DatabaseError as e:
            raise db_error(e, self.path, "read the library's figures") from e

    def _stats(self) -> dict:
        self._refresh()
        r = self._conn.execute(
            "SELECT count(*), coalesce(sum(frames),0), coalesce(sum(length(data)),0), coalesce(sum(length(groups)),0), "
            "coalesce(sum(length(match)),0), coalesce(sum(length(name)+length(tags)+length(source)+16),0), "
            "coalesce(sum(CASE WHEN frames>0 THEN length(data) ELSE 0 END),0) FROM actions"
        ).fetchone()
        n, frames, data_b, groups_b, match_b, meta_b, data_framed = r
        cb_b = int(self._conn.execute("SELECT coalesce(sum(length(centroid)), 0) FROM groups").fetchone()[0])
        try:
            self._conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")  # fold the WAL in so db_bytes is the data
        except sqlite3.OperationalError:
            pass  # read-only or busy: db_bytes below counts the WAL file as it is
        db_b = os.path.getsize(self.path) + (
            os.path.getsize(self.path + "-wal") if os.path.exists(self.path + "-wal") else 0
        )
        kinds = dict(self._conn.execute("SELECT substr(data,1,1), count(*) FROM actions GROUP BY 1").fetchall())
        return dict(
            actions=n,
            groups=len(self.codebook),
            frames=frames,
            bytes_per_action=(data_b + cb_b) / n if n else 0.0,
            bytes_per_frame=(data_framed + cb_b) / frames if frames else None,  # None: no demonstration frames known
            db_bytes=db_b,
            breakdown=dict(
                record_bytes=data_b,
                keypose_group_series_bytes=groups_b,
                match_series_bytes=match_b,
                metadata_bytes=meta_b,
                codebook_bytes=cb_b,
                sqlite_overhead_bytes=max(0, db_b - data_b - groups_b - match_b - meta_b - cb_b),
            ),
            db_bytes_per_action=db_b / n if n else 0.0,
            db_bytes_per_frame=db_b / frames if frames else None,
            raw_bytes_per_frame=12.0,
            paper_table2_bytes_per_action=dict(group_id=3000, motor_counts=100000),
            representations={
                "tracks" if bytes(k)[:1] == bytes([enc.KIND_TRACKS]) else "groups": v for k, v in kinds.items()
            },
            config=json.loads(self.config.to_json()),
        )

    # -- exchange --------------------------------------------------------------------------------
    def export_json(self, action_id: int) -> dict:
        """An action as an export document: its key poses (``t_s`` exact to the microsecond), and, for a
        track record, the record itself (``record``, base64) so that an import stores exactly these bytes."""
        a = self.get(action_id)
        doc = dict(
            id=a.id,
            name=a.name,
            tags=list(a.tags),
            created=a.created,
            source=a.source,
            frames=a.frames,
            keyposes=[
                dict(t_s=round(float(t), 6), counts=[int(x) for x in c], group=int(g))
                for t, c, g in zip(a.keyposes_t_s, a.keyposes_counts, a.group_ids)
            ],
        )
        data = self._conn.execute("SELECT data FROM actions WHERE id=?", (a.id,)).fetchone()[0]
        if enc.blob_kind(data, self.path) == enc.KIND_TRACKS:  # (a group record names this library's codebook)
            doc["record"] = base64.b64encode(data).decode("ascii")
        return doc

    def import_json(self, doc: dict, *, force: bool = False, where: str = "import") -> AddResult:
        """Add an exported action (group IDs are re-assigned in this codebook), with the duplicate check.

        Everything wrong with the document is a "rejected" result naming ``where`` (the import
        file) and the key pose (``exchange.parse_export``). A tracks library stores the export's
        ``record`` as it is when it decodes to exactly the document's key poses (the same bytes,
        and its ``frames``); otherwise it stores the key poses themselves, exactly (their times on
        the microsecond grid they sit on), with ``frames`` 0 and a warning when a record was not used.
        """
        try:
            ex = exchange.parse_export(doc, where)
            about = dict(name=ex.name, source=ex.source, tags=ex.tags, force=force)
            warning = ""
            if ex.record is not None and self.config.representation == "tracks":
                decoded, why = exchange.record_keyposes(ex.record, ex.counts, ex.t_us, where)
                if decoded is not None:  # (the key poses as the stored record will replay them, to the bit)
                    return self._add(*decoded, None, ex.record, frames=ex.frames, **about)
                warning = f"{why}: stored from the key poses"
            if self.config.representation == "tracks":
                tr, w = exchange.exact_tracks(ex.counts, ex.t_us, where)
                data = enc.encode_tracks(tr)
                kp, kt = tr.keyposes()
                warning = "; ".join(x for x in (warning, w) if x)
                return self._add(kp, kt, None, data, frames=0, warning=warning, **about)
        except InputError as e:
            if isinstance(e, LibraryAccessError):
                raise
            return AddResult("rejected", None, None, 0.0, 0, 0, reason=e.one_line())
        res = self.add_keyposes(ex.counts, ex.times_s, **about)
        return res if not warning or res.decision != "stored" else AddResult(**{**asdict(res), "warning": warning})
