"""``keyclone bench library``: search speed, open time and memory of a synthetic library shaped like MSR
Action3D (what is measured: the command's ``--help``). Writes only the database it is given (or a temporary one
it deletes)."""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

from ..cli.common import int_in
from ..library.similarity import normaliser_length, required_lcs
from .codebook import synthetic_centroids

N_GROUPS = 3000
MEAN_LEN = 19


def register(bench_subparsers) -> None:
    b = bench_subparsers.add_parser(
        "library",
        help="search speed and memory on a synthetic library",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="""\
Search speed, open time and memory of a library of --actions synthetic actions shaped like
MSR Action3D under the default configuration (docs/benchmarks/library.md). Built in a
child process (build_s), opened (open_s), searched with --queries queries, half perturbed
copies of stored actions, half new (query_ms_median / p95: stage 1, the exact LCS
search); rss_mb is the peak memory of opening and searching, db_bytes the file,
record_decode_ms_median one record's decoding (stage 2 decodes its few candidates).
--check queries also go through the plain programme on 2,000 actions
(exactness_mismatches must be 0).""",
        epilog="""\
examples:
  keyclone bench library --actions 450000 --json
  keyclone bench library --actions 3000 --queries 20""",
    )
    b.add_argument(
        "--actions", type=int_in(1), default=450_000, help="actions in the synthetic library (default 450000)"
    )
    b.add_argument("--queries", type=int_in(1), default=200, help="timed queries (default 200)")
    b.add_argument("--db", default=None, help="keep the synthetic library here (default: a temporary file)")
    b.add_argument("--seed", type=int, default=0, help="seed of the synthetic library and queries (default 0)")
    b.add_argument(
        "--check",
        type=int_in(0),
        default=20,
        help="queries also run through the reference search to check exactness (default 20; 0 = none)",
    )
    b.add_argument("--json", action="store_true", help="one JSON object on stdout")
    b.set_defaults(func=cmd_bench_library)


def cmd_bench_library(args) -> int:
    res = bench_library(args, lambda text: print(f"bench library: {text}", file=sys.stderr, flush=True))
    print(json.dumps(res) if args.json else "\n".join(f"{k}: {v}" for k, v in res.items()))
    return 0


def lcs_reference(a, b, match: np.ndarray | None = None) -> int:
    """Length of the longest common subsequence of ``a`` and ``b`` (plain DP, O(m n)).

    ``match[x, y]`` True means group x matches group y; ``None`` means equality.
    """
    a = [int(x) for x in a]
    b = [int(y) for y in b]
    prev = [0] * (len(b) + 1)
    for x in a:
        cur = [0] * (len(b) + 1)
        for j, y in enumerate(b):
            hit = (x == y) if match is None else bool(match[x, y])
            cur[j + 1] = prev[j] + 1 if hit else max(prev[j + 1], cur[j])
        prev = cur
    return prev[-1]


def search_reference(
    query, stored: list[tuple[int, np.ndarray]], *, match=None, threshold: float = 0.8, normaliser: str = "longer"
) -> tuple[int | None, float]:
    """Best stored action (id, similarity) with similarity >= threshold, ties to the lowest id.

    Returns ``(None, 0.0)`` when none reaches the threshold.
    """
    m = len(query)
    best_id, best_l, best_nn = None, 0, 1
    for aid, seq in sorted(stored, key=lambda t: t[0]):
        n = len(seq)
        nn = normaliser_length(m, n, normaliser)
        if nn == 0:
            continue
        lcs = lcs_reference(query, seq, match)
        if lcs < required_lcs(nn, threshold):
            continue
        if best_id is None or lcs * best_nn > best_l * nn:
            best_id, best_l, best_nn = aid, lcs, nn
    return (best_id, best_l / best_nn) if best_id is not None else (None, 0.0)


def _neighbours(cents, k=8):
    out = np.empty((len(cents), k), dtype=np.int64)
    for s0 in range(0, len(cents), 256):
        d = np.abs(cents[s0 : s0 + 256, None, :] - cents[None, :, :]).max(axis=2)
        part = np.argpartition(d, k, axis=1)[:, :k]
        order = np.take_along_axis(d, part, axis=1).argsort(axis=1)
        out[s0 : s0 + 256] = np.take_along_axis(part, order, axis=1)
    return out


def synthetic_series(rng, n_actions, cents, neigh):
    lens = np.clip(np.rint(rng.lognormal(np.log(MEAN_LEN), 0.4, n_actions)), 2, 120).astype(np.int64)
    total = int(lens.sum())
    starts = np.concatenate([[0], np.cumsum(lens)[:-1]])
    flat = np.empty(total, dtype=np.int64)
    cur = rng.integers(0, len(cents), n_actions)
    pos = starts.copy()
    alive = np.ones(n_actions, dtype=bool)
    step = 0
    while alive.any():
        idx = np.nonzero(alive)[0]
        flat[pos[idx]] = cur[idx]
        pos[idx] += 1
        move = rng.random(len(idx)) < 0.7
        nxt = neigh[cur[idx], rng.integers(0, neigh.shape[1], len(idx))]
        cur[idx] = np.where(move, nxt, cur[idx])
        alive &= pos < starts + lens
        step += 1
    return lens, flat


def build(db: str, actions: int, seed: int = 0) -> dict:
    """Create a synthetic library of ``actions`` actions in one transaction."""
    import sqlite3

    from ..codebook import Codebook
    from ..library import encoding as enc
    from ..library.store import Library, row_crc
    from ..library.tracks import TrackConfig, choose_tracks

    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    cents = synthetic_centroids(rng, N_GROUPS)
    neigh = _neighbours(cents)
    lib = Library.open(db, initial_codebook=Codebook(cents, 12.0))
    lib.close()
    # a few real records (random smooth motions through the codebook) reused as payloads
    templates = []
    for _k in range(64):
        n = int(rng.integers(15, 80))
        path = cents[rng.integers(0, len(cents), 4)].astype(np.float64)
        tt = np.linspace(0, 1, 4)
        x = np.stack([np.interp(np.linspace(0, 1, n), tt, path[:, j]) for j in range(6)], axis=1)
        x += rng.normal(0, 10, x.shape)
        tr, _ = choose_tracks(x, np.arange(n) / 15.0, TrackConfig())
        kp, _ = tr.keyposes()
        g = np.abs(kp[:, None, :] - cents[None]).max(axis=2).argmin(axis=1)
        data = enc.encode_tracks(tr)
        templates.append((data, enc.pack_series(g), n))
    lens, flat = synthetic_series(rng, actions, cents, neigh)
    offs = np.concatenate([[0], np.cumsum(lens)])
    flat16 = flat.astype("<u2")
    conn = sqlite3.connect(db, isolation_level=None)
    conn.execute("PRAGMA journal_mode=WAL")
    conn.execute("BEGIN IMMEDIATE")
    now = time.time()
    tsel = rng.integers(0, len(templates), actions)

    def rows():
        for i in range(actions):
            data, gblob, n = templates[tsel[i]]
            m = flat16[offs[i] : offs[i + 1]].tobytes()
            yield (f"synthetic-{i + 1}", "[]", now, "bench", n, data, gblob, m, row_crc(data, gblob, m))

    conn.executemany(
        "INSERT INTO actions (name, tags, created, source, frames, data, groups, match, crc) "
        "VALUES (?,?,?,?,?,?,?,?,?)",
        rows(),
    )
    conn.execute("COMMIT")
    conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    conn.close()
    return dict(build_s=round(time.perf_counter() - t0, 2))


def bench_library(args, say) -> dict:
    """The figures of ``keyclone bench library`` (``args``: the parsed arguments); ``say(text)`` hears each stage."""
    from ..library import Library
    from ..library.similarity import SearchIndex

    tmpdir = None if args.db else tempfile.mkdtemp(prefix="keyclone-bench-")
    db = args.db or os.path.join(tmpdir, "bench.db")
    files = [db + suffix for suffix in ("", "-wal", "-shm")]
    for f in files:
        if os.path.exists(f):
            os.remove(f)
    say(f"building a synthetic library of {args.actions:,} actions (a child process)")
    cmd = [sys.executable, "-m", "keyclone.bench.library", db, str(args.actions), str(args.seed)]
    built = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout.splitlines()[-1])
    say(f"built in {built['build_s']} s; opening it")
    t0 = time.perf_counter()
    lib = Library.open(db)
    open_s = time.perf_counter() - t0
    rng = np.random.default_rng(args.seed + 1)
    cents, m = lib.codebook.centroids, lib.config.match
    neigh = _neighbours(cents)
    rel = lib.codebook.match_relation(m.match_tolerance_deg)
    ids = np.array([i for i, _ in lib.index.items()])
    qs = []
    for k in range(args.queries):
        if k % 2 == 0:  # a known action, a fifth of its symbols moved to a neighbour group
            s = lib.index.series(int(rng.choice(ids[:: max(1, args.actions // 5000)]))).astype(np.int64).copy()
            flip = rng.random(len(s)) < 0.2
            s[flip] = neigh[s[flip], 1]
        else:
            _, s = synthetic_series(rng, 1, cents, neigh)
        qs.append(s)
    say(f"opened in {open_s:.2f} s; {args.queries} queries")
    lib.search(qs[0])  # compile / warm up
    times, results = [], []
    for s in qs:
        t1 = time.perf_counter()
        results.append(lib.search(s))
        times.append((time.perf_counter() - t1) * 1000)
    checked = min(args.check, args.queries)
    stored = [(int(i), lib.index.series(int(i))) for i in ids[:2000]]
    sub = SearchIndex()  # the same search over a 2,000-action slice, against the plain programme
    for i, series in stored:
        sub.add(i, series)
    say(f"exactness: {checked} queries against the plain programme on {len(stored):,} actions")
    kw = dict(match=rel, threshold=m.threshold, normaliser=m.normaliser)
    mismatches = 0
    for s in qs[:checked]:
        got = sub.search(s, n_symbols=len(cents), **kw)
        mismatches += search_reference(s, stored, **kw) != (got.action_id, got.similarity)
    decode = _decode_ms(db)
    lib.close()
    res = dict(
        actions=args.actions,
        build_s=built["build_s"],
        open_s=round(open_s, 3),
        query_ms_median=round(float(np.median(times)), 3),
        query_ms_p95=round(float(np.percentile(times, 95)), 3),
        rss_mb=round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1),
        db_bytes=sum(os.path.getsize(f) for f in files[:2] if os.path.exists(f)),
        queries=args.queries,
        found=sum(r.action_id is not None for r in results),
        candidates_median=int(np.median([r.candidates for r in results])),
        lcs_computed_median=int(np.median([r.computed for r in results])),
        groups=len(cents),
        neighbours_per_group=round(float(np.mean([rel.row(g).sum() - 1 for g in range(0, len(cents), 10)])), 1),
        exactness_checked=checked,
        exactness_mismatches=mismatches,
        record_decode_ms_median=decode,
        cpus=os.cpu_count(),
    )
    if tmpdir:
        for f in files:
            if os.path.exists(f):
                os.remove(f)
        os.rmdir(tmpdir)
    return res


def _decode_ms(db: str, n: int = 300) -> float:
    """Median ms to decode one stored record (``n`` of them, drawn at random)."""
    import sqlite3

    from ..library.encoding import decode_tracks

    con = sqlite3.connect(db)
    blobs = [r[0] for r in con.execute("SELECT data FROM actions ORDER BY random() LIMIT ?", (n,))]
    con.close()
    times = []
    for b in blobs:
        t0 = time.perf_counter()
        decode_tracks(b)
        times.append((time.perf_counter() - t0) * 1000)
    return round(float(np.median(times)), 4)


if __name__ == "__main__":  # the build child process
    print(json.dumps(build(sys.argv[1], int(sys.argv[2]), int(sys.argv[3]))))
