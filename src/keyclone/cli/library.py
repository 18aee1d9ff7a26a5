"""``keyclone library ...``, ``keyclone bench library`` and ``keyclone bench dedupe``.

Thin: parse arguments, call :mod:`keyclone.library`, print JSON or text. Heavy imports
happen inside the handlers.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from .common import DEFAULT_MSR_DATA, int_in

# keyclone.source.FORMATS (not imported here: the CLI imports numpy only in handlers; a test keeps them equal)
SOURCE_FORMATS = ("auto", "msr", "utkinect", "csv", "demo")


def _parse_subjects(text: str) -> tuple[int, ...]:
    if text.strip().lower() in ("none", ""):
        return ()
    try:
        return tuple(int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected subject numbers like 1,2,3 or 'none', got {text!r}") from None


def _parse_frames(text):
    if text is None:
        return None
    from ..source import parse_frames

    return parse_frames(text)


def _name(text: str) -> str:
    if not text.strip():
        raise argparse.ArgumentTypeError("a name cannot be blank")
    return text


def register(subparsers, bench_subparsers) -> None:
    p = subparsers.add_parser(
        "library",
        help="the action library: add (with the duplicate check), list, show, stats, "
        "export, import, rename, delete, reindex",
    )
    p.add_argument(
        "--db",
        required=True,
        help="library file (SQLite, WAL: its folder must be writable for the -wal / "
        "-shm files); created by the first add or import, in a folder that exists",
    )
    sub = p.add_subparsers(dest="library_command", metavar="ACTION")
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])

    a = sub.add_parser("add", help="memorize recordings in the given order (each sees the ones before)")
    a.add_argument(
        "inputs",
        nargs="+",
        metavar="INPUT",
        help="skeleton recordings: MSR Action3D aNN_sNN_eNN_skeleton3D.txt, UTKinect joints_*.txt, a "
        "keyclone CSV (header time_s,...), or demo:I .. demo:IV (the built-in demonstrator)",
    )
    a.add_argument(
        "--format",
        default="auto",
        choices=SOURCE_FORMATS,
        help="input format: auto (by name, then content; the default), msr, utkinect, csv or demo",
    )
    a.add_argument("--frames", default=None, help="A:B, frame range of each input (inclusive)")
    a.add_argument(
        "--name",
        default=None,
        type=_name,
        help="name of the stored action (default action-ID); with several inputs they are numbered by "
        "position: the first NAME, the second NAME-2, the third NAME-3, ...",
    )
    a.add_argument("--tag", action="append", default=[], help="tag (repeatable)")
    a.add_argument("--force", action="store_true", help="store even when the library already knows the action")
    a.add_argument(
        "--json",
        action="store_true",
        help="one JSON line per input: input, decision (stored | duplicate | "
        "rejected), action_id, matched_id, similarity, keyposes, bytes, error_deg, inferred (fraction of "
        "frames with an elbow or wrist the sensor only inferred), reason / warning when there is one",
    )
    a.add_argument(
        "--paper",
        action="store_true",
        help="create a NEW library in the paper's form (detector key poses, group IDs, plain LCS); an "
        "error when --db already holds a library of another form",
    )
    a.set_defaults(func=cmd_add)

    s = sub.add_parser("stats", help="actions, groups, bytes per action and per frame, broken down")
    s.add_argument(
        "--json",
        action="store_true",
        help="one JSON object: actions, groups, frames, bytes_per_action, bytes_per_frame and "
        "db_bytes_per_frame (null when no demonstration frames are known, e.g. only key poses or "
        "imports), db_bytes, breakdown (bytes by part), codebook_store, config, ...",
    )
    s.set_defaults(func=cmd_stats)

    ls = sub.add_parser("list", help="the stored actions")
    ls.add_argument(
        "--json",
        action="store_true",
        help="one JSON line per action: id, name, tags, created (unix time), source, frames, bytes, keyposes",
    )
    ls.set_defaults(func=cmd_list)

    sh = sub.add_parser("show", help="one action's key poses")
    sh.add_argument("id", type=int, metavar="ID", help="the action's id (`list` shows them)")
    sh.add_argument(
        "--plot",
        default=None,
        metavar="PNG",
        help="also draw the six joints as a replay commands them (key poses, linear in time) to PNG",
    )
    sh.add_argument(
        "--input",
        default=None,
        metavar="FILE",
        help="with --plot: the recording the action came from, drawn beneath it, with the eq.-4 error "
        "(mean deg) in the title; --format and --frames as for add",
    )
    sh.add_argument("--format", default="auto", choices=SOURCE_FORMATS, help="--input's format (default auto)")
    sh.add_argument("--frames", default=None, help="A:B, --input's frame range (inclusive), as given to add")
    sh.set_defaults(func=cmd_show)

    e = sub.add_parser(
        "export",
        help="one action as JSON (the default) or CSV (--csv)",
        description="One action as JSON (the default: what `import` reads back exactly) or CSV (--csv).",
    )
    e.add_argument("id", type=int, metavar="ID", help="the action's id (`list` shows them)")
    g = e.add_mutually_exclusive_group()
    g.add_argument(
        "--json",
        action="store_true",
        default=True,
        help="(the default) one JSON object: id, name, tags, created, source, frames, keyposes (a list of "
        "{t_s: seconds from the start, exact to 1 us; counts: the six counts a replay commands; group}) "
        "and, for a track record, record (its bytes, base64): `import` stores exactly these bytes",
    )
    g.add_argument(
        "--csv",
        action="store_true",
        help="a table to read: t_s, interval_ms, group, the six joints' counts (cannot be imported)",
    )
    e.add_argument("--out", default=None, help="file to write (default: stdout)")
    e.set_defaults(func=cmd_export)

    im = sub.add_parser(
        "import",
        help="add exported actions (JSON files) with the duplicate check",
        description="Add actions written by `export --json`, in the given order, with the duplicate "
        "check. A file's record is stored as it is when it gives exactly its key poses "
        "(the same bytes); else the key poses are stored exactly. Refused, naming the file "
        "and the key pose: no key poses, counts outside Table 6 or not integers (nothing "
        "is clamped), NaN times, times that do not increase, an action longer than 3,600 s "
        "or key poses more than 60 s apart (t_s is in seconds), CSV exports.",
    )
    im.add_argument("inputs", nargs="+", metavar="FILE", help="JSON files from `export --json` (one action each)")
    im.add_argument("--force", action="store_true", help="store even when the library already knows the action")
    im.add_argument(
        "--json",
        action="store_true",
        help="one JSON line per file: input, decision, action_id, "
        "matched_id, similarity, keyposes, bytes, reason / warning",
    )
    im.set_defaults(func=cmd_import)

    r = sub.add_parser("rename", help="rename an action")
    r.add_argument("id", type=int, metavar="ID", help="the action's id (`list` shows them)")
    r.add_argument("name", type=_name, help="the new name (not blank)")
    r.set_defaults(func=cmd_rename)

    d = sub.add_parser("delete", help="delete an action")
    d.add_argument("id", type=int, metavar="ID", help="the action's id (`list` shows them)")
    d.set_defaults(func=cmd_delete)

    ri = sub.add_parser(
        "reindex",
        help="rebuild the derived tables (centroid index) from the records and check them",
        description="Rebuild the centroid index from the records and check every derived table. In a "
        "tracks library (schema 3) the codebook is replayed from the records and must equal "
        "the stored series and references; an inconsistent record is named and nothing is "
        "written. Use it when opening says the centroid index fails its check.",
    )
    ri.add_argument(
        "--check", action="store_true", help="only check: report, write nothing (exit 1 if the index is stale)"
    )
    ri.add_argument(
        "--json",
        action="store_true",
        help="one JSON object: groups, referenced, literal, index_was_valid, written, codebook_store, replay_checked",
    )
    ri.set_defaults(func=cmd_reindex)

    b = bench_subparsers.add_parser(
        "library",
        help="search speed and memory on a synthetic library",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="""\
Search speed, open time and memory of a library of --actions synthetic actions (issue #3;
docs/benchmarks/library.md section 1).

The library is shaped like MSR Action3D under the default configuration: match series of
about 20 symbols (log-normal), 3,000 groups spread like the MSR codebook, real encoded
records. It is built in a child process (build_s), then opened (open_s: the index into
memory) and searched with --queries queries, half perturbed copies of stored actions,
half new (query_ms_median / query_ms_p95: stage 1, the exact LCS search). rss_mb is the
peak memory of the opening and searching process, db_bytes the file.

Checks and baselines in the same process: --check queries also go through the plain
dynamic programme on a 2,000-action slice (exactness_mismatches must be 0), and 300
stored records are decoded by the compiled coder and by the Python reference
(record_decode_ms_median, record_decode_ms_median_reference, record_decode_speedup,
record_decode_mismatches must be 0).""",
        epilog="""\
examples:
  keyclone bench library --actions 450000 --json     # the issue's figure: about 25 s, 2 cores
  keyclone bench library --actions 3000 --queries 20  # a quick look""",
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

    dd = bench_subparsers.add_parser(
        "dedupe",
        help="duplicate detection and storage figures on real recordings (MSR Action3D or a manifest)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="""\
Figures of the action library on real people (issue #3; docs/benchmarks/library.md).

  dedupe    per subject, their actions in a fixed random order (seeded by the subject
            number) go into an empty library; a skip is right when the library already
            holds that subject's same action. Precision / recall / F1 of the skips for
            keyclone's decision, two variants and the paper's LCS: at the threshold tuned
            on the training subjects (best F1 at precision >= 0.90), at the threshold each
            method ships with (at_shipped_threshold: what a user gets, untuned), and
            leave-one-subject-out. Last, a reference the library cannot use: the
            person's 3D elbows and wrists (which the robot's six joints do not hold),
            with stored_bytes_per_frame, what keeping them would cost.
  storage   every action stored (forced); bytes per demonstration frame and the eq.-4
            error of the decoded replay against the raw IK, for the storage options
            (the default: count chooser, 1.97 deg); split training / held out; and
            each subject's sensor jitter (jitter_deg_by_subject), which the bytes follow.
  codebook  the Table 5 analogue: per-joint error with and without the paper's codebook.

Training subjects (default 1,2,3: those keyclone was tuned on) are the ones the
thresholds are re-tuned on; every other subject is held out. With another dataset
pass --train-subjects none: nothing is tuned, the shipped thresholds are measured.""",
        epilog="""\
examples:
  keyclone bench dedupe --what dedupe --json          # MSR in the default --data (about 30 s)
  keyclone bench dedupe --what dedupe --plot pr.png   # and the precision-recall curves
  keyclone bench dedupe --data ~/MSRAction3D --what storage
  keyclone bench dedupe --manifest utk.csv --train-subjects none

manifest (CSV, header first; paths relative to the manifest):
  path,subject,action,execution,frames,format
  joints_s01_e01.txt,1,walk,1,252:390,utkinect
  execution, frames (A:B, inclusive) and format (auto|msr|utkinect|csv) are optional.""",
    )
    dd.add_argument(
        "--data",
        "--msr",
        "--msr-dir",
        dest="data",
        metavar="DIR",
        default=None,
        help="MSR Action3D folder of aNN_sNN_eNN_skeleton3D.txt files (default: $KEYCLONE_MSR_DIR or "
        f"{DEFAULT_MSR_DATA}, found from where keyclone is installed, not "
        "from the working directory)",
    )
    dd.add_argument(
        "--manifest", default=None, help="CSV naming each recording's subject and action (instead of --data)"
    )
    dd.add_argument(
        "--train-subjects",
        default="1,2,3",
        type=_parse_subjects,
        help="comma-separated subject numbers the thresholds are tuned on, or 'none' (default 1,2,3)",
    )
    dd.add_argument(
        "--what",
        default="all",
        choices=["all", "dedupe", "storage", "codebook"],
        help="which figures (default all; dedupe alone takes about 30 s on 2 cores)",
    )
    dd.add_argument("--json", action="store_true", help="one JSON object on stdout (progress goes to stderr)")
    dd.add_argument(
        "--plot",
        default=None,
        metavar="PNG",
        help="also write the methods' precision-recall curves (training and held-out people) to PNG",
    )
    dd.set_defaults(func=cmd_bench_dedupe)


def _open(args, create=False, write=""):
    from ..errors import InputError
    from ..library import Library, LibraryConfig

    paper = getattr(args, "paper", False)
    lib = Library.open(args.db, LibraryConfig.paper() if paper else None, create=create)
    try:
        if paper and lib.config != LibraryConfig.paper():
            cfg = lib.config
            what = (
                f"a {cfg.representation!r} library"
                if cfg.representation != "groups"
                else "a 'groups' library of another configuration"
            )
            raise InputError(
                f"--paper applies when creating a library; it already exists as {what} "
                f"({len(lib)} actions): drop --paper, or give a new --db",
                path=args.db,
            )
        if write:
            lib.check_writable(write)
    except BaseException:
        lib.close()
        raise
    return lib


def _names(name, n):
    """The name of each of ``n`` inputs: NAME, NAME-2, NAME-3, ... (None: the library's action-ID)."""
    return [None if name is None else (name if k == 0 else f"{name}-{k + 1}") for k in range(n)]


def _text(inp, res) -> str:
    if res.action_id:  # stored (forced: it matched one, which is said too)
        what = f"id {res.action_id}, {res.keyposes} key poses, {res.bytes} bytes"
        if res.matched_id:
            what += f" (forced; matches {res.matched_id}, similarity {res.similarity:.2f})"
    elif res.decision == "duplicate":
        what = f"of action {res.matched_id} (similarity {res.similarity:.2f}); not stored, --force stores it"
    else:
        what = res.reason
    return f"{inp}: {res.decision} {what}" + (f"; warning: {res.warning}" if res.warning else "")


def _row(inp, res) -> dict:
    row = dict(
        input=str(inp),
        decision=res.decision,
        action_id=res.action_id,
        matched_id=res.matched_id,
        similarity=round(res.similarity, 4),
        keyposes=res.keyposes,
        bytes=res.bytes,
    )
    if res.reason:
        row["reason"] = res.reason
    if res.warning:
        row["warning"] = res.warning
    return row


def cmd_add(args) -> int:
    from ..errors import InputError
    from ..kinematics import solve
    from ..library.store import LibraryAccessError
    from ..source import load
    from ..source.skeleton import inferred_warning

    frames = _parse_frames(args.frames)
    lib = _open(args, create=True, write="add actions")
    rc = 0
    try:
        for inp, name in zip(args.inputs, _names(args.name, len(args.inputs))):
            try:
                skel = None
                skel = load(inp, fmt=args.format, frames=frames)
                traj = solve(skel)
                res = lib.memorize(
                    traj.counts, traj.times_s, name=name, source=str(inp), tags=tuple(args.tag), force=args.force
                )
            except InputError as e:
                if isinstance(e, LibraryAccessError):  # the library, not this input: stop the batch
                    raise
                from ..library import AddResult

                res = AddResult("rejected", None, None, 0.0, 0, 0, reason=e.one_line())
            if res.decision == "rejected":
                rc = 2
            row = _row(inp, res)
            if res.error_deg == res.error_deg:
                row["error_deg"] = round(res.error_deg, 3)
            inferred = skel.inferred_fraction() if skel is not None else None
            warn = ""
            if inferred is not None:
                row["inferred"] = round(inferred, 3)
                if (msg := inferred_warning(inferred)) is not None:
                    row["warning"] = msg
                    warn = f"; warning: {msg}"
            if args.json:
                print(json.dumps(row), flush=True)
            else:
                print(_text(inp, res) + warn, flush=True)
    finally:
        lib.close()
    return rc


def cmd_stats(args) -> int:
    lib = _open(args)
    try:
        st = lib.stats()
    finally:
        lib.close()
    if args.json:
        print(json.dumps(st))
        return 0
    b = st["breakdown"]
    print(f"actions {st['actions']}  groups {st['groups']}  frames {st['frames']}  db {st['db_bytes']} bytes")
    print(
        f"per action: {st['bytes_per_action']:.1f} bytes (record + codebook share); whole file {st['db_bytes_per_action']:.0f} bytes"
    )
    if st["bytes_per_frame"] is None:
        print("per demonstration frame: n/a (no demonstration frames known: key poses or imports only; raw counts: 12)")
    else:
        print(
            f"per demonstration frame: {st['bytes_per_frame']:.3f} bytes (raw counts: 12); "
            f"whole file {st['db_bytes_per_frame']:.1f}"
        )
    print("breakdown: " + ", ".join(f"{k} {v}" for k, v in b.items()))
    if st["codebook_store"] == "replay":
        print(
            f"codebook: replayed from the records ({b['codebook_reference_bytes']} bytes of references kept as a "
            f"derived index, not counted); {b['codebook_literal_bytes']} bytes of literal centroids counted"
        )
    else:
        print(f"codebook: stored as references and literal centroids ({b['codebook_bytes']} bytes, counted)")
    print("paper Table 2: about 3,000 bytes an action (group IDs), 100,000 (motor counts)")
    return 0


def cmd_list(args) -> int:
    lib = _open(args)
    try:
        rows = lib.list()
    finally:
        lib.close()
    for r in rows:
        print(
            json.dumps(r)
            if args.json
            else f"{r['id']:>6}  {r['name']:<24} {r['keyposes']:>4} key poses {r['bytes']:>5} bytes  {r['source']}"
        )
    return 0


def cmd_show(args) -> int:
    from ..errors import InputError
    from .common import check_parent

    if (args.input or args.frames) and not args.plot:
        raise InputError("--input and --frames go with --plot PNG (they draw the recording beneath the action)")
    check_parent(args.plot, "--plot")
    ref = None
    if args.input:
        from ..kinematics import solve
        from ..source import load

        traj = solve(load(args.input, fmt=args.format, frames=_parse_frames(args.frames)))
        ref = (traj.times_s, traj.counts)
    lib = _open(args)
    try:
        a = lib.get(args.id)
    finally:
        lib.close()
    print(
        f"action {a.id} {a.name!r} tags {list(a.tags)} source {a.source!r} frames {a.frames} record {a.record_bytes} bytes"
    )
    for t, c, g in zip(a.keyposes_t_s, a.keyposes_counts, a.group_ids):
        print(f"  t {t:8.3f} s  group {int(g):>5}  counts {' '.join(f'{int(x):4d}' for x in c)}")
    if args.plot:
        from ..library.tracks import replay_error_deg
        from ..report.figures import plot_stored_action

        title = f"action {a.id} {a.name!r}: {len(a.keyposes_t_s)} key poses, {a.record_bytes} bytes"
        if ref is not None:
            err = replay_error_deg(a.keyposes_counts, a.keyposes_t_s, ref[1], ref[0])
            title += f"; {err:.2f} deg from {args.input}"
            print(f"eq.-4 error against {args.input}: {err:.3f} deg (mean over its frames and joints)")
        print(f"wrote {plot_stored_action(a.keyposes_t_s, a.keyposes_counts, args.plot, reference=ref, title=title)}")
    return 0


def cmd_export(args) -> int:
    from ..kinematics.joints import JOINT_NAMES
    from .common import check_parent

    check_parent(args.out, "--out")
    lib = _open(args)
    try:
        doc = lib.export_json(args.id)
    finally:
        lib.close()
    if args.csv:
        lines = ["t_s,interval_ms,group," + ",".join(JOINT_NAMES)]
        prev = None
        for k in doc["keyposes"]:
            iv = 0 if prev is None else round((k["t_s"] - prev) * 1000)
            lines.append(f"{k['t_s']},{iv},{k['group']}," + ",".join(str(x) for x in k["counts"]))
            prev = k["t_s"]
        text = "\n".join(lines) + "\n"
    else:
        text = json.dumps(doc) + "\n"
    if args.out:
        with open(args.out, "w") as f:
            f.write(text)
    else:
        sys.stdout.write(text)
    return 0


def _read_export(inp: str):
    """An export file's JSON document; InputError naming the file (a CSV export says so)."""
    from ..errors import InputError
    from ..library.exchange import looks_like_csv_export

    try:
        with open(inp, encoding="utf-8") as f:
            text = f.read()
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"cannot read an exported action ({getattr(e, 'strerror', None) or e})", path=inp) from e
    try:
        return json.loads(text)
    except ValueError as e:
        if looks_like_csv_export(text):
            raise InputError(
                "CSV exports cannot be imported; export with --json "
                "(`keyclone library --db DB export ID --json --out FILE`)",
                path=inp,
            ) from None
        raise InputError(
            f"not a JSON export ({e}); `keyclone library --db DB export ID --json` writes one", path=inp
        ) from None


def cmd_import(args) -> int:
    from ..errors import InputError
    from ..library import AddResult
    from ..library.store import LibraryAccessError

    lib = _open(args, create=True, write="import actions")
    rc = 0
    try:
        for inp in args.inputs:
            try:
                res = lib.import_json(_read_export(inp), force=args.force, where=str(inp))
            except InputError as e:
                if isinstance(e, LibraryAccessError):
                    raise
                res = AddResult("rejected", None, None, 0.0, 0, 0, reason=e.one_line())
            rc = 2 if res.decision == "rejected" else rc
            print(json.dumps(_row(inp, res)) if args.json else _text(inp, res), flush=True)
    finally:
        lib.close()
    return rc


def cmd_rename(args) -> int:
    lib = _open(args, write="rename an action")
    try:
        lib.rename(args.id, args.name)
    finally:
        lib.close()
    return 0


def cmd_delete(args) -> int:
    lib = _open(args, write="delete an action")
    try:
        lib.delete(args.id)
    finally:
        lib.close()
    return 0


def cmd_reindex(args) -> int:
    from ..library import Library

    rep = Library.reindex(args.db, write=not args.check)
    if args.json:
        print(json.dumps(rep))
    else:
        state = (
            "was valid"
            if rep["index_was_valid"]
            else (
                f"rebuilt ({rep['index_rows_differing']} rows differed)"
                if rep["written"]
                else f"is NOT valid ({rep['index_rows_differing']} rows differ; run without --check to rebuild)"
            )
        )
        how = (
            "replayed from the records and found equal to the stored series and references"
            if rep["replay_checked"]
            else "from the stored references"
        )
        print(
            f"{rep['actions']} actions, {rep['groups']} groups ({rep['referenced']} given back by records, "
            f"{rep['literal']} literal; codebook {how}): every record and series checks out; the centroid index {state}"
        )
    return 0 if rep["index_was_valid"] or rep["written"] else 1


def cmd_bench_library(args) -> int:
    from ..library.bench import bench_library

    res = bench_library(
        actions=args.actions,
        queries=args.queries,
        db=args.db,
        seed=args.seed,
        check=args.check,
        progress=lambda text: print(f"bench library: {text}", file=sys.stderr, flush=True),
    )
    if args.json:
        print(json.dumps(res))
    else:
        for k, v in res.items():
            print(f"{k}: {v}")
    return 0


def cmd_bench_dedupe(args) -> int:
    from ..errors import InputError
    from ..library.evaluate import run_figures
    from .common import check_parent

    log = (lambda *a: print(*a, file=sys.stderr, flush=True)) if args.json else (lambda *a: print(*a, flush=True))
    if args.data and args.manifest:
        raise InputError("give --data or --manifest, not both")
    if args.plot and args.what not in ("all", "dedupe"):
        raise InputError(f"--plot draws the duplicate figures; --what {args.what} computes none (use --what dedupe)")
    if args.plot:
        check_parent(args.plot, "--plot")
    data = args.data or (None if args.manifest else os.environ.get("KEYCLONE_MSR_DIR"))
    res = run_figures(data, what=args.what, log=log, manifest=args.manifest, train=args.train_subjects)
    if args.plot:
        from ..report.dedupe_plots import plot_dedupe_curves

        log(f"wrote {plot_dedupe_curves(res['dedupe'], args.plot)}")
    if args.json:
        print(json.dumps(res))
    elif res.get("dedupe"):
        print(dedupe_table(res["dedupe"]))
    return 0


def dedupe_table(methods: list[dict]) -> str:
    """The duplicate figures as a plain table (P / R / F1 of the skips), one row a method."""

    def prf(d):
        return f"{d['precision']:.2f} / {d['recall']:.2f} / {d['f1']:.2f}" if d else "-"

    head = ("method", "tuned at", "training", "held out", "leave-one-out", "shipped at", "everyone, shipped")
    from ..library.evaluate import short_name

    rows = [
        (
            short_name(m["method"])[:44],
            f"{m['threshold_tuned_on_s01_s03']:.2f}" if "threshold_tuned_on_s01_s03" in m else "-",
            prf(m.get("train_s01_s03")),
            prf(m.get("held_out_all")),
            prf(m.get("leave_one_subject_out")),
            f"{m['at_shipped_threshold']['threshold']:.2f}",
            prf(m["at_shipped_threshold"]["all"]),
        )
        for m in methods
    ]
    w = [max(len(r[k]) for r in [head, *rows]) for k in range(len(head))]
    line = lambda r: "  ".join(x.ljust(w[k]) for k, x in enumerate(r)).rstrip()  # noqa: E731
    return "\n".join(
        [
            "duplicate skips, precision / recall / F1 (goal: F1 >= 0.85 at precision >= 0.90):",
            line(head),
            line(tuple("-" * n for n in w)),
            *map(line, rows),
        ]
    )
