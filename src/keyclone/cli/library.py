"""``keyclone library ...`` (the benches of the library live in ``keyclone.bench``).

Thin: parse arguments, call :mod:`keyclone.library`, print JSON or text. Heavy imports
happen inside the handlers.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile

# keyclone.source.FORMATS (not imported here: the CLI imports numpy only in handlers; a test keeps them equal)
SOURCE_FORMATS = ("auto", "msr", "utkinect", "csv", "demo")


def _parse_frames(text):
    if text is None:
        return None
    from ..source import parse_frames

    return parse_frames(text)


def _safe(text) -> str:
    """``text`` with control characters escaped (``\\x1b``): a stored name never drives the terminal."""
    return "".join(ch if ch.isprintable() else ascii(ch)[1:-1] for ch in str(text))


def _name(text: str) -> str:
    if not text.strip():
        raise argparse.ArgumentTypeError("a name cannot be blank")
    return text


def register(subparsers) -> None:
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
        "imports), db_bytes, breakdown (bytes by part), config, ...",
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
        "or key poses more than 60 s apart (t_s is in seconds), more than 100,000 key poses or a file over "
        "64 MB, CSV exports.",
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
        help="check every record and series against the codebook (writes nothing)",
        description="Check every action of the library: its CRC, its record, its key-pose and match series "
        "against the codebook. Writes nothing; the first action that fails is named (exit 2).",
    )
    ri.add_argument("--check", action="store_true", help="(accepted: reindex only ever checks)")
    ri.add_argument("--json", action="store_true", help="one JSON object: actions, groups")
    ri.set_defaults(func=cmd_reindex)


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
                inferred = None
                skel = load(inp, fmt=args.format, frames=frames)
                inferred = skel.inferred_fraction()
                traj, skel = solve(skel), None  # (the skeleton is not needed while the action is memorized)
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
            else f"{r['id']:>6}  {_safe(r['name']):<24} {r['keyposes']:>4} key poses {r['bytes']:>5} bytes  "
            + _safe(r["source"])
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
        with tempfile.TemporaryDirectory() as d:  # drawn aside, then written here: a failed write is an OSError
            png = plot_stored_action(a.keyposes_t_s, a.keyposes_counts, f"{d}/a.png", reference=ref, title=title)
            with open(args.plot, "wb") as f:
                f.write(png.read_bytes())
        print(f"wrote {args.plot}")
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


def cmd_import(args) -> int:
    from ..errors import InputError
    from ..library import AddResult
    from ..library.exchange import read_export
    from ..library.store import LibraryAccessError

    lib = _open(args, create=True, write="import actions")
    rc = 0
    try:
        for inp in args.inputs:
            try:
                res = lib.import_json(read_export(inp), force=args.force, where=str(inp))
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

    rep = Library.reindex(args.db)
    print(
        json.dumps(rep) if args.json else f"{rep['actions']} actions, {rep['groups']} groups: every record checks out"
    )
    return 0
