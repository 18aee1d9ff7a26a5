"""The codebook stored as references, and the derived tables rebuilt from the records.

A codebook group opened by an action is stored as a *reference*: the index of the
point that opened it among that action's decoded points (its key poses, then -- with
the time-aware match series -- its match samples); its centroid is ``snap(point)``.
The references of one action are the ``actions.opened`` column (Elias gamma,
``encoding.pack_references``). A group that is not derivable this way (opened by a
group-ID record, given as an initial codebook, or whose opener was deleted) keeps its
centroid literally in ``literal_groups``.

Which IDs an action's references name is implicit: the IDs not in ``literal_groups``,
ascending, taken by the actions in ascending id order, each its count (groups are
opened in that order and an action's referenced groups form one run of them). The
action's own group series must name the same IDs at the referenced points (checked).

``groups`` (every centroid) is a derived index like the series: kept so that opening a
library never decodes a record, verified at open by its CRC-32 (``meta`` key
``centroid_index``), rebuilt and checked by :func:`rebuild` (``keyclone library
reindex``). :func:`migrate_1_to_2` turns a schema-1 library's groups into references
where derivable.

Never decides a duplicate and never writes a record: it only reads records and writes
the references, the literal groups and the centroid index.
"""

from __future__ import annotations

import zlib

import numpy as np

from ..codebook import Codebook
from ..errors import InputError
from ..kinematics.joints import DEG_PER_COUNT, N_JOINTS, clamp_counts
from . import encoding as enc
from .dedupe import label_action, resample_keyposes

LITERAL_SCHEMA = "CREATE TABLE IF NOT EXISTS literal_groups (id INTEGER PRIMARY KEY, centroid BLOB NOT NULL)"
INDEX_KEY = "centroid_index"  # meta key: "<groups> <CRC-32 of the centroid blobs in id order>"
STORE_KEY = "codebook_store"  # meta key: how the codebook is kept (one of STORES; absent = "references")
STORES = ("replay", "references")
# "replay": the codebook is a function of the records -- replaying the assignment rule over the
#   records in id order, literal groups entering at their IDs, gives back every group, series and
#   reference (:func:`replay`), so the references are a derived index like the series; the
#   library enforces it (group IDs are always its own). "tracks" libraries created since schema 3.
# "references": the references are the stored truth (schema-2 libraries, the paper's group form).


# -- blobs and checks ---------------------------------------------------------------------
def row_crc(data: bytes, groups: bytes, match: bytes, opened: bytes = b"") -> int:
    """CRC-32 of an action row: ``data``, ``groups``, ``match``, then ``opened`` (chained).

    An empty ``opened`` leaves the schema-1 CRC unchanged.
    """
    return zlib.crc32(opened, zlib.crc32(match, zlib.crc32(groups, zlib.crc32(data))))


def centroid_blob(c: np.ndarray) -> bytes:
    """12 bytes (six uint16 counts), or 6 bytes (counts / 16 as uint8) when all are multiples of 16."""
    c = np.asarray(c, dtype=np.int64)
    if np.all(c % 16 == 0):
        return (c // 16).astype(np.uint8).tobytes()
    return c.astype("<u2").tobytes()


def centroid_from_blob(b: bytes, where: str, table: str = "codebook table") -> np.ndarray:
    if not isinstance(b, bytes):
        raise InputError(f"{table} is corrupt (a centroid that is not a blob)", path=where)
    if len(b) == 2 * N_JOINTS:
        c = np.frombuffer(b, dtype="<u2").astype(np.int64)
    elif len(b) == N_JOINTS:
        c = np.frombuffer(b, dtype=np.uint8).astype(np.int64) * 16
    else:
        raise InputError(f"{table} is corrupt (a centroid of {len(b)} bytes)", path=where)
    if not np.array_equal(clamp_counts(c)[0], c):
        raise InputError(f"{table} is corrupt (a centroid outside the Table 6 limits)", path=where)
    return c


def index_digest(n: int, crc: int) -> str:
    return f"{int(n)} {int(crc)}"


# -- the pure part: which points a group may reference --------------------------------------
def points_and_times(kp: np.ndarray, kt: np.ndarray, match) -> np.ndarray:
    """An action's referenceable points: key poses, then (``series="resampled"``) its match samples."""
    kp = np.asarray(kp, dtype=np.int64).reshape(-1, N_JOINTS)
    if match.series != "resampled" or len(kp) == 0:
        return kp
    return np.concatenate([kp, resample_keyposes(kp, kt, match.sample_s)])


def record_points(data: bytes, match, where: str) -> np.ndarray | None:
    """Points of a stored record (decoded exactly as ``Library.get`` does); None for a group-ID record."""
    if enc.blob_kind(data, where) not in enc.TRACK_KINDS:
        return None
    kp, kt = enc.decode_tracks(data, where).keyposes()
    return points_and_times(clamp_counts(kp)[0], np.asarray(kt, dtype=np.float64), match)


def labels_of(gids: np.ndarray, series: np.ndarray, match) -> np.ndarray:
    """The group of each point of :func:`points_and_times` (key-pose groups, then the match series)."""
    gids = np.asarray(gids, dtype=np.int64)
    if match.series != "resampled":
        return gids
    return np.concatenate([gids, np.asarray(series, dtype=np.int64)])


def derive_references(points: np.ndarray, labels: np.ndarray, candidates, centroids: np.ndarray, snap):
    """(referenced group IDs, their point indices) among ``candidates`` (ascending).

    A candidate group is referenced at the first point labelled with it when ``snap`` of
    that point is exactly its centroid and the index is past the previous reference's;
    otherwise it stays literal (not returned).
    """
    labels = np.asarray(labels, dtype=np.int64)
    ids, idx = [], []
    prev = -1
    for g in sorted(int(x) for x in candidates):
        w = np.flatnonzero(labels == g)
        if not len(w):
            continue
        i = int(w[0])
        if i <= prev or i >= len(points):
            continue
        if np.array_equal(snap(points[i]), centroids[g]):
            ids.append(g)
            idx.append(i)
            prev = i
    return ids, idx


def assign_ids(n_groups: int, literal_ids, counts: list[tuple[int, int]], where: str) -> dict[int, np.ndarray]:
    """{action id: the group IDs its references name}: the non-literal IDs in order, run by run."""
    lit = np.zeros(n_groups, dtype=bool)
    lit[np.asarray(list(literal_ids), dtype=np.int64)] = True
    free = np.flatnonzero(~lit)
    if len(free) != sum(n for _, n in counts):
        raise InputError(
            f"codebook references are corrupt ({sum(n for _, n in counts)} references for "
            f"{len(free)} non-literal groups)",
            path=where,
        )
    out, pos = {}, 0
    for aid, n in counts:
        out[aid] = free[pos : pos + n]
        pos += n
    return out


def replay_stream(records, literals: dict, cfg, where: str, on_record) -> np.ndarray:
    """:func:`replay` record by record: ``on_record(record, gids, series, idx)`` for each record.

    ``records``: any iterable (a cursor) of tuples ``(action id, data, *anything)`` in
    ascending id order; ``on_record`` gets the tuple as given (so the caller can compare
    its stored columns) with the record's key-pose group IDs, match series and reference
    point indices, then the record is dropped. Returns the centroids (groups, 6). Same
    rule, same checks and errors as :func:`replay`, which is this with a dict as callback.
    """
    cb = Codebook(None, cfg.codebook.tolerance_deg, cfg.codebook.centroid_step)
    lit = sorted((int(g), np.asarray(c, dtype=np.int64)) for g, c in literals.items())
    k = 0

    def enter_literals():
        nonlocal k
        while k < len(lit) and lit[k][0] == len(cb):
            cb.append(lit[k][1])
            k += 1

    for rec in records:
        aid, data = rec[0], rec[1]
        w = f"{where} action {aid}"
        enter_literals()
        if k < len(lit) and lit[k][0] < len(cb):
            raise InputError(f"literal group {lit[k][0]} lies inside an action's run of groups: corrupt", path=w)
        if enc.blob_kind(data, w) not in enc.TRACK_KINDS:
            raise InputError(
                "a group-ID record in a library whose codebook is replayed from its records: corrupt", path=w
            )
        kp, kt = enc.decode_tracks(data, w).keyposes()
        kp, kt = clamp_counts(kp)[0], np.asarray(kt, dtype=np.float64)  # as record_points decodes, decoded once
        n0 = len(cb)
        gids, series = label_action(kp, kt, None, cb, "tracks", cfg.match)
        if k < len(lit) and lit[k][0] < len(cb):
            raise InputError(f"literal group {lit[k][0]} lies inside action {aid}'s run of groups: corrupt", path=w)
        pts = points_and_times(kp, kt, cfg.match)
        ids, idx = derive_references(pts, labels_of(gids, series, cfg.match), range(n0, len(cb)), cb.centroids, cb.snap)
        if ids != list(range(n0, len(cb))):
            raise InputError("a group opened by the record is not given back by its points: corrupt", path=w)
        on_record(rec, gids, series, np.asarray(idx, dtype=np.int64))
    enter_literals()
    if k < len(lit):
        raise InputError(f"literal group {lit[k][0]} is past the codebook's {len(cb)} groups: corrupt", path=where)
    return cb.centroids.copy()


def replay(records, literals: dict, cfg, where: str):
    """The codebook, series and references recomputed from the track records alone.

    ``records``: ``(action id, data)`` in ascending id order; ``literals``: {group ID:
    centroid} (groups no record gives back: an initial codebook, deleted openers). Each
    record's key poses, then its match samples, are assigned by the library's rule
    (:func:`dedupe.label_action`, the same call a new action goes through), literal groups
    entering when the codebook reaches their ID. Returns ``(centroids (groups, 6), {id:
    (key-pose group IDs, match series, reference point indices)})``. Raises
    :class:`InputError` when the records and literals cannot be the library they claim
    (a group-ID record, a literal group inside an action's run or past the end).
    Holds every record's result: :func:`replay_stream` is the bounded-memory form.
    """
    out = {}

    def keep(rec, gids, series, idx):
        out[rec[0]] = (gids, series, idx)

    return replay_stream(records, literals, cfg, where, keep), out


# -- SQL: rebuild, verify, migrate ------------------------------------------------------------
FETCH_ROWS = 512  # action rows a query of the streaming rebuild reads (keyset pages by id; tests patch it)


def _pages(conn, cols: str, cond: str = ""):
    """``SELECT id, <cols> FROM actions [WHERE cond]`` in ascending id order, :data:`FETCH_ROWS` rows a query.

    Each page is its own query from the last id seen (keyset paging), so only one page is
    ever held; inside the caller's transaction every pass sees the same rows.
    """
    batch = int(FETCH_ROWS)
    extra = f" AND ({cond})" if cond else ""
    page = conn.execute(f"SELECT id, {cols} FROM actions WHERE 1{extra} ORDER BY id LIMIT ?", (batch,)).fetchall()
    while page:
        yield from page
        if len(page) < batch:
            return
        page = conn.execute(
            f"SELECT id, {cols} FROM actions WHERE id > ?{extra} ORDER BY id LIMIT ?", (page[-1][0], batch)
        ).fetchall()


def _decode_kp(data, gids, cents, where):
    """Key poses and times of a record (group-ID records through ``cents``)."""
    kind = enc.blob_kind(data, where)
    if kind in enc.TRACK_KINDS:
        kp, kt = enc.decode_tracks(data, where).keyposes()
        return clamp_counts(kp)[0], np.asarray(kt, dtype=np.float64)
    g, iv = enc.decode_groups(data, where)
    if not np.array_equal(g, gids) or (len(g) and g.max() >= len(cents)):
        raise InputError("record's group series disagrees with its encoding: corrupt", path=where)
    kt = np.concatenate([[0.0], np.cumsum(iv) / 1000.0]) if len(g) else np.zeros(0)
    return (cents[g] if len(g) else np.zeros((0, N_JOINTS), np.int64)), kt


def _check_samples(data, gids, ser, cents, cfg, tol: float, where: str) -> None:
    """A time-aware match series is the record's key poses resampled, each sample within ``tol`` of its group."""
    kp, kt = _decode_kp(data, gids, cents, where)
    if len(kp) != len(gids):
        raise InputError(f"record has {len(kp)} key poses but {len(gids)} group IDs: corrupt", path=where)
    smp = resample_keyposes(kp, kt, cfg.match.sample_s) if len(kp) else np.zeros((0, N_JOINTS), np.int64)
    if len(smp) != len(ser) or (len(ser) and np.abs(smp - cents[ser]).max() > tol):
        raise InputError("match series disagrees with the record and the codebook: corrupt", path=where)


def rebuild(conn, cfg, path: str, snap, *, write: bool = True) -> dict:
    """Rebuild the centroid index from records, references and literal groups; check every series.

    Runs inside the caller's write transaction. Raises :class:`InputError` (naming the
    action) when the stored truth itself is inconsistent: a row failing its CRC, corrupt
    references, a reference past its record's points or naming another group than the
    row's series, a series naming a group that does not exist or (time-aware series) a
    sample farther than the tolerance from its group. Then nothing is written. In a replay
    library (``codebook_store`` "replay") each record is decoded once, by :func:`replay_stream`,
    whose exact comparison with the stored series and references implies the per-record
    checks a references library runs.

    Streams the rows (:func:`_pages`, a pass re-reads what it needs instead of holding it):
    its memory is the codebook and a few values a group, not a row's. Same checks, errors
    (the first in the same order) and report as :func:`_rebuild_reference`, which holds them all.
    """
    lit = conn.execute("SELECT id, centroid FROM literal_groups ORDER BY id").fetchall()
    n_rows = n_refs = 0
    highs, top = [], -1  # (action id, largest group ID its series name) where above every earlier action's
    for aid, data, gb, mb, ob, crc in _pages(conn, "data, groups, match, opened, crc"):
        where = f"{path} action {aid}"
        if not all(isinstance(b, bytes) for b in (data, gb, mb, ob)) or row_crc(data, gb, mb, ob) != crc:
            raise InputError(
                "record fails its CRC check: the row is corrupt; delete it "
                f"(`keyclone library --db {path} delete {aid}`) or restore a backup",
                path=where,
            )
        n_refs += len(enc.unpack_references(ob, where))
        gids, ser = enc.unpack_series(gb, where), enc.unpack_series(mb, where)
        m = max(int(gids.max()) if len(gids) else -1, int(ser.max()) if len(ser) else -1)
        if m > top:
            highs.append((aid, m))
            top = m
        n_rows += 1
    n = len(lit) + n_refs
    lit_ids = [int(r[0]) for r in lit]
    if any(not 0 <= g < n for g in lit_ids):
        raise InputError(f"literal group table is corrupt (an ID outside 0..{n - 1})", path=path)
    free = assign_ids(n, lit_ids, [(0, n_refs)], path)[0]  # every run in id order: action by action below
    cents = np.zeros((n, N_JOINTS), dtype=np.int64)
    for g, blob in lit:
        cents[g] = centroid_from_blob(blob, path, "literal group table")
    store = codebook_store(conn, path)
    replayed = store == "replay"  # the records alone must give back every group, series and reference
    if not replayed:  # (a replay library: the replay below checks the references exactly)
        pos = 0
        for aid, data, gb, mb, ob in _pages(conn, "data, groups, match, opened", "length(opened) > 0"):
            where = f"{path} action {aid}"
            r = enc.unpack_references(ob, where)
            own, pos = free[pos : pos + len(r)], pos + len(r)
            pts = record_points(data, cfg.match, where)
            if pts is None:
                raise InputError("codebook references on a group-ID record: corrupt", path=where)
            lab = labels_of(enc.unpack_series(gb, where), enc.unpack_series(mb, where), cfg.match)
            if (
                r[-1] >= len(pts)
                or len(lab) != len(pts)
                or not np.array_equal(lab[r], own)
                or any(np.any(lab[:i] == g) for i, g in zip(r, own))
            ):  # a group is opened at its first point
                raise InputError("codebook references disagree with the record's points or series: corrupt", path=where)
            cents[own] = snap(pts[r])
    tol = cfg.codebook.tolerance_deg / DEG_PER_COUNT + 1e-6
    beyond = "record refers to a group the codebook does not have: corrupt"
    if not replayed and cfg.match.series == "resampled" and cfg.match.sample_s > 0:
        for aid, data, gb, mb in _pages(conn, "data, groups, match"):
            where = f"{path} action {aid}"
            gids, ser = enc.unpack_series(gb, where), enc.unpack_series(mb, where)
            if (len(gids) and gids.max() >= n) or (len(ser) and ser.max() >= n):
                raise InputError(beyond, path=where)
            _check_samples(data, gids, ser, cents, cfg, tol, where)
    else:  # only the range check: the first action past n is one of the running maxima
        # (a replay library: the replay gives back the series exactly, which implies the sample check)
        over = next((aid for aid, m in highs if m >= n), None)
        if over is not None:
            raise InputError(beyond, path=f"{path} action {over}")
    if replayed:  # each record decoded once, here: the codebook, both series and the references it gives back
        bad = []

        def compare(rec, gids, ser, idx):
            aid, _, gb, mb, ob = rec
            if not bad and not (
                np.array_equal(gids, enc.unpack_series(gb))
                and np.array_equal(ser, enc.unpack_series(mb))
                and np.array_equal(idx, enc.unpack_references(ob))
            ):
                bad.append(aid)

        c2 = replay_stream(
            _pages(conn, "data, groups, match, opened"), {g: cents[g] for g in lit_ids}, cfg, path, compare
        )
        if bad or len(c2) != n or not np.array_equal(c2[lit_ids], cents[lit_ids]):
            raise InputError(
                "the codebook replayed from the records disagrees with the stored series or references "
                f"(first at action {bad[0] if bad else '-'}): the derived columns are corrupt",
                path=path,
            )
        cents = c2
    return _write_index(conn, cents, n, len(lit), n_rows, store, write)


def _write_index(conn, cents, n: int, n_lit: int, n_rows: int, store: str, write: bool) -> dict:
    """Compare the rebuilt centroids with the stored index; rewrite it (``write``) when it differs. The report."""
    old = conn.execute("SELECT id, centroid FROM groups ORDER BY id").fetchall()
    blobs = [centroid_blob(c) for c in cents]
    crc = 0
    for b in blobs:
        crc = zlib.crc32(b, crc)
    meta = conn.execute("SELECT value FROM meta WHERE key=?", (INDEX_KEY,)).fetchone()
    old_map = {int(i): b for i, b in old}
    differ = sum(old_map.get(g) != b for g, b in enumerate(blobs)) + sum(1 for i in old_map if not 0 <= i < n)
    valid = differ == 0 and meta is not None and meta[0] == index_digest(n, crc)
    if write and not valid:
        conn.execute("DELETE FROM groups")
        conn.executemany("INSERT INTO groups VALUES (?, ?)", list(enumerate(blobs)))
        conn.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (INDEX_KEY, index_digest(n, crc)))
    return dict(
        groups=n,
        referenced=n - n_lit,
        literal=n_lit,
        actions=n_rows,
        index_was_valid=bool(valid),
        index_rows_differing=differ,
        written=bool(write and not valid),
        codebook_store=store,
        replay_checked=store == "replay",
    )


def _rebuild_reference(conn, cfg, path: str, snap, *, write: bool = True) -> dict:
    """The plain reference of :func:`rebuild`: the same checks and report, holding every row at once.

    Kept beside the streaming rebuild (tests compare them); never called by the library.
    """
    lit = conn.execute("SELECT id, centroid FROM literal_groups ORDER BY id").fetchall()
    rows = conn.execute("SELECT id, data, groups, match, opened, crc FROM actions ORDER BY id").fetchall()
    refs, series = {}, {}
    for aid, data, gb, mb, ob, crc in rows:
        where = f"{path} action {aid}"
        if not all(isinstance(b, bytes) for b in (data, gb, mb, ob)) or row_crc(data, gb, mb, ob) != crc:
            raise InputError(
                "record fails its CRC check: the row is corrupt; delete it "
                f"(`keyclone library --db {path} delete {aid}`) or restore a backup",
                path=where,
            )
        refs[aid] = enc.unpack_references(ob, where)
        series[aid] = (enc.unpack_series(gb, where), enc.unpack_series(mb, where))
    n = len(lit) + sum(len(r) for r in refs.values())
    lit_ids = [int(r[0]) for r in lit]
    if any(not 0 <= g < n for g in lit_ids):
        raise InputError(f"literal group table is corrupt (an ID outside 0..{n - 1})", path=path)
    ids = assign_ids(n, lit_ids, [(aid, len(r)) for aid, r in refs.items() if len(r)], path)
    cents = np.zeros((n, N_JOINTS), dtype=np.int64)
    for g, blob in lit:
        cents[g] = centroid_from_blob(blob, path, "literal group table")
    store = codebook_store(conn, path)
    replayed = store == "replay"  # the records alone must give back every group, series and reference
    for aid, data, *_ in rows:
        r = refs[aid]
        if replayed or not len(r):  # a replay library: the replay below checks the references exactly
            continue
        where = f"{path} action {aid}"
        pts = record_points(data, cfg.match, where)
        if pts is None:
            raise InputError("codebook references on a group-ID record: corrupt", path=where)
        lab = labels_of(*series[aid], cfg.match)
        if (
            r[-1] >= len(pts)
            or len(lab) != len(pts)
            or not np.array_equal(lab[r], ids[aid])
            or any(np.any(lab[:i] == g) for i, g in zip(r, ids[aid]))
        ):  # a group is opened at its first point
            raise InputError("codebook references disagree with the record's points or series: corrupt", path=where)
        cents[ids[aid]] = snap(pts[r])
    tol = cfg.codebook.tolerance_deg / DEG_PER_COUNT + 1e-6
    for aid, data, *_ in rows:
        where = f"{path} action {aid}"
        gids, ser = series[aid]
        if (len(gids) and gids.max() >= n) or (len(ser) and ser.max() >= n):
            raise InputError("record refers to a group the codebook does not have: corrupt", path=where)
        # (a replay library: the replay gives back the series exactly, which implies this check)
        if not replayed and cfg.match.series == "resampled" and cfg.match.sample_s > 0:
            _check_samples(data, gids, ser, cents, cfg, tol, where)
    if replayed:  # each record decoded once, here: the codebook, both series and the references it gives back
        c2, lab = replay([(aid, data) for aid, data, *_ in rows], {int(g): cents[int(g)] for g in lit_ids}, cfg, path)
        bad = [
            aid
            for aid in refs
            if not (
                np.array_equal(lab[aid][0], series[aid][0])
                and np.array_equal(lab[aid][1], series[aid][1])
                and np.array_equal(lab[aid][2], refs[aid])
            )
        ]
        if bad or len(c2) != n or not np.array_equal(c2[lit_ids], cents[lit_ids]):
            raise InputError(
                "the codebook replayed from the records disagrees with the stored series or references "
                f"(first at action {bad[0] if bad else '-'}): the derived columns are corrupt",
                path=path,
            )
        cents = c2
    return _write_index(conn, cents, n, len(lit), len(rows), store, write)


def codebook_store(conn, path: str = "library") -> str:
    """The library's :data:`STORES` mode (``meta`` key ``codebook_store``; absent = "references")."""
    r = conn.execute("SELECT value FROM meta WHERE key=?", (STORE_KEY,)).fetchone()
    if r is None:
        return "references"
    if r[0] not in STORES:
        raise InputError(
            f"meta {STORE_KEY} is {r[0]!r}, not one of {', '.join(STORES)}: the library is corrupt", path=path
        )
    return r[0]


def migrate_2_to_3(conn, cfg, path: str, snap) -> None:
    """Schema 2 -> 3: the ``codebook_store`` key. A schema-2 library keeps its references as the truth."""
    conn.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (STORE_KEY, "references"))


def migrate_1_to_2(conn, cfg, path: str, snap) -> None:
    """Schema 1 -> 2: the ``opened`` column, ``literal_groups``, the index digest.

    Groups become references where their opener is found and derivable: walking the
    actions in id order, a group an action's labels name first (above every group named
    before) is referenced at its first point when ``snap`` of that point is its centroid.
    Everything else (initial codebooks, group-ID records, groups of deleted actions,
    rows that fail their CRC) stays literal. Runs inside the caller's transaction.
    """
    conn.execute("ALTER TABLE actions ADD COLUMN opened BLOB NOT NULL DEFAULT x''")
    conn.execute(LITERAL_SCHEMA)
    old = conn.execute("SELECT id, centroid FROM groups ORDER BY id").fetchall()
    if old and (old[0][0] != 0 or old[-1][0] != len(old) - 1):
        raise InputError("codebook table is corrupt (missing group IDs)", path=path)
    n = len(old)
    cents = np.stack([centroid_from_blob(b, path) for _, b in old]) if n else np.zeros((0, N_JOINTS), np.int64)
    referenced: set[int] = set()
    hi = 0
    for aid, data, gb, mb, crc in conn.execute(
        "SELECT id, data, groups, match, crc FROM actions ORDER BY id"
    ).fetchall():
        where = f"{path} action {aid}"
        if not all(isinstance(b, bytes) for b in (data, gb, mb)) or row_crc(data, gb, mb) != crc:
            continue
        try:
            lab = labels_of(enc.unpack_series(gb, where), enc.unpack_series(mb, where), cfg.match)
            if not len(lab):
                continue
            new = np.unique(lab[(lab >= hi) & (lab < n)])
            hi = max(hi, int(lab.max()) + 1)
            if not len(new):
                continue
            pts = record_points(data, cfg.match, where)
        except InputError:
            continue
        if pts is None or len(pts) != len(lab):
            continue
        rg, ri = derive_references(pts, lab, new, cents, snap)
        if rg:
            ob = enc.pack_references(ri)
            conn.execute("UPDATE actions SET opened=?, crc=? WHERE id=?", (ob, row_crc(data, gb, mb, ob), aid))
            referenced.update(rg)
    conn.executemany(
        "INSERT INTO literal_groups VALUES (?, ?)", [(g, old[g][1]) for g in range(n) if g not in referenced]
    )
    crc = 0
    for _, b in old:
        crc = zlib.crc32(b, crc)
    conn.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (INDEX_KEY, index_digest(n, crc)))


def opened_ids(conn, row, cfg, codebook, path: str) -> np.ndarray:
    """Group IDs an action row (``store._ROW`` columns) is the reference of, checked against ``codebook``.

    A healthy row names them through its own series at the referenced points; a row
    failing its CRC gets those no other action names (the runs are in id order).
    """
    aid, data, groups, match, crc, opened = row[0], row[6], row[7], row[8], row[9], row[10]
    where = f"{path} action {aid}"
    healthy = (
        all(isinstance(b, bytes) for b in (data, groups, match, opened)) and row_crc(data, groups, match, opened) == crc
    )
    if healthy:
        idx = enc.unpack_references(opened, where)
        if not len(idx):
            return idx
        lab = labels_of(enc.unpack_series(groups, where), enc.unpack_series(match, where), cfg.match)
        pts = record_points(data, cfg.match, where)
        if pts is None or len(pts) != len(lab) or idx[-1] >= len(lab):
            raise InputError("codebook references disagree with the record: corrupt", path=where)
        ids = lab[idx]
        if ids.max() >= len(codebook) or not np.array_equal(codebook.snap(pts[idx]), codebook.centroids[ids]):
            raise InputError(
                f"centroid index disagrees with action {aid}'s references; run `keyclone library --db {path} reindex`",
                path=where,
            )
        return ids
    before = after = 0
    for oid, ob in conn.execute(
        "SELECT id, opened FROM actions WHERE id != ? AND length(opened) > 0", (int(aid),)
    ).fetchall():
        n = len(enc.unpack_references(ob, f"{path} action {oid}"))
        before, after = (before + n, after) if oid < aid else (before, after + n)
    lit = {int(r[0]) for r in conn.execute("SELECT id FROM literal_groups").fetchall()}
    free = np.array([g for g in range(len(codebook)) if g not in lit], dtype=np.int64)
    if before + after > len(free):
        raise InputError(
            "codebook references are corrupt (more references than groups); run "
            f"`keyclone library --db {path} reindex`",
            path=where,
        )
    return free[before : len(free) - after]


MIGRATIONS = {1: migrate_1_to_2, 2: migrate_2_to_3}  # MIGRATIONS[v](conn, cfg, path, snap) upgrades schema v to v+1
