"""``keyclone bench dedupe``: the library's duplicate decision and storage on real people.

The duplicate protocol simulates the very functions the library's add runs (codebook
assignment, match series, indexed search, roll-back of a duplicate's groups) without
SQLite, so a threshold sweep is quick; a test holds it equal to the library. Other
people: :func:`load_manifest`. The JSON keeps its field names whatever the training
subjects (``train_s01_s03``; ``train_subjects`` lists them). Reads the data it is given;
writes nothing but temporary files it removes (and --plot).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import tempfile
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from ..cli.common import DEFAULT_MSR_DATA, check_parent
from ..codebook import Codebook, CodebookConfig, build_codebook
from ..errors import InputError
from ..library.dedupe import PAPER_MATCH, MatchConfig, decision_motion, find_duplicate, label_action
from ..library.similarity import SearchIndex
from ..library.tracks import TrackConfig, choose_tracks, replay_error_deg
from . import arm_positions

TRAIN = (1, 2, 3)
DEFAULT_DATA = DEFAULT_MSR_DATA


def _parse_subjects(text: str) -> tuple[int, ...]:
    if text.strip().lower() in ("none", ""):
        return ()
    try:
        return tuple(int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected subject numbers like 1,2,3 or 'none', got {text!r}") from None


def register(bench_subparsers) -> None:
    dd = bench_subparsers.add_parser(
        "dedupe",
        help="duplicate detection and storage figures on real recordings (MSR Action3D or a manifest)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="""\
Figures of the action library on real people (docs/benchmarks/library.md).

  dedupe    per subject, their actions in a fixed random order go into an empty library;
            a skip is right when the library already holds that subject's same action.
            Precision / recall / F1 of the skips for keyclone's decision (on the IK counts
            and on the robot's filtered input), the paper's LCS and a reference on the
            person's 3D elbows and wrists (not stored by the library): at the threshold
            tuned on the training subjects (best F1 at precision >= 0.90), at the shipped
            threshold (at_shipped_threshold) and leave-one-subject-out.
  storage   every action stored (forced); bytes per demonstration frame and the eq.-4
            error of the decoded replay, at a few error bounds (the default 1.97 deg last).

With another dataset pass --train-subjects none: nothing is tuned, the shipped
thresholds are measured.""",
        epilog="""\
examples:
  keyclone bench dedupe --what dedupe --json --plot pr.png   # MSR in the default --data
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
    dd.add_argument("--manifest", help="CSV naming each recording's subject and action (instead of --data)")
    dd.add_argument("--train-subjects", default="1,2,3", type=_parse_subjects, help="tuned on these, or 'none'")
    dd.add_argument("--what", default="all", choices=["all", "dedupe", "storage"], help="which figures (default all)")
    dd.add_argument("--json", action="store_true", help="one JSON object on stdout (progress goes to stderr)")
    dd.add_argument("--plot", metavar="PNG", help="also write the methods' precision-recall curves to PNG")
    dd.set_defaults(func=cmd_bench_dedupe)


def cmd_bench_dedupe(args) -> int:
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
    title = "duplicate skips, precision / recall / F1 (goal: F1 >= 0.85 at precision >= 0.90):"
    return "\n".join([title, line(head), line(tuple("-" * n for n in w)), *map(line, rows)])


def plot_dedupe_curves(methods: list[dict], out_png) -> Path:
    """One PNG of precision against recall per method, by threshold: a panel for the people the thresholds
    were tuned on, one for those held out (or one for everybody), tuned and shipped thresholds marked."""
    if not methods:
        raise ValueError("no methods to plot")
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    groups = [g for g in ("train", "held_out") if any(g in c for m in methods for c in m["pr_curve"])] or ["all"]
    labels = {"train": "training people (thresholds tuned here)", "held_out": "held-out people", "all": "every person"}
    fig, axes = plt.subplots(1, len(groups), figsize=(6.4 * len(groups), 5.4), squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    r = np.linspace(0.43, 1.0, 200)  # the goal, F1 >= 0.85 at precision >= 0.90: P >= 0.85 R / (2R - 0.85)
    p_min = np.maximum(0.85 * r / (2 * r - 0.85), 0.90)
    for ax, g in zip(axes[0], groups):
        ax.fill_between(r, np.minimum(p_min, 1.0), 1.0, color="tab:green", alpha=0.12, lw=0, label="goal")
        for k, m in enumerate(methods):
            pts = [(c["threshold"], c[g]["recall"], c[g]["precision"]) for c in m["pr_curve"] if g in c]
            if not pts:
                continue
            th, rec, prec = map(np.asarray, zip(*pts))
            col = colours[k % len(colours)]
            ax.plot(rec, prec, "-", color=col, lw=1.4, label=short_name(m["method"])[:50])
            for t, marker, what in (
                (m.get("threshold_tuned_on_s01_s03"), "o", "tuned"),
                (m["at_shipped_threshold"]["threshold"], "s", "shipped"),
            ):
                if t is None:
                    continue
                i = int(np.argmin(np.abs(th - t)))
                if abs(th[i] - t) < 1e-9:
                    ax.plot(rec[i], prec[i], marker, color=col, ms=7, mfc="none" if what == "shipped" else col)
        ax.set_xlim(0, 1)
        ax.set_ylim(0.3, 1.01)
        ax.set_xlabel("recall of the skips (repetitions found)")
        ax.set_ylabel("precision of the skips (a false skip loses an action)")
        ax.set_title(labels[g], fontsize=10)
        ax.grid(alpha=0.3)
    axes[0][-1].plot([], [], "ko", label="tuned threshold")
    axes[0][-1].plot([], [], "ks", mfc="none", label="shipped threshold (filled when it is the tuned one)")
    axes[0][-1].legend(fontsize=7, loc="lower left")
    fig.suptitle("Duplicate decisions: precision against recall as the threshold moves", fontsize=11)
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return out


@dataclass(frozen=True)
class Item:
    action: int | str  # MSR action class 1..20 (a manifest's label otherwise)
    subject: int
    execution: int
    path: str
    counts: np.ndarray  # (frames, 6) int64
    times_s: np.ndarray  # (frames,) from 0
    skeleton: object = field(default=None, repr=False, compare=False)  # the source's Skeleton (arm-position reference)


def load_msr(data_dir=None, log=print) -> list[Item]:
    from ..kinematics import solve
    from ..source import load

    d = Path(data_dir) if data_dir else DEFAULT_DATA
    files = sorted(d.glob("*_skeleton3D.txt"))
    if not files:
        raise InputError("no MSR Action3D recordings (*_skeleton3D.txt) here; pass --data DIR", path=str(d))
    items = []
    for p in files:
        m = re.search(r"a(\d+)_s(\d+)_e(\d+)", p.name)
        try:
            skel = load(p)
            tr = solve(skel)
        except InputError as e:
            log(f"  skipped {p.name}: {e.message[:90]}")
            continue
        items.append(Item(int(m[1]), int(m[2]), int(m[3]), str(p), tr.counts, tr.times_s - tr.times_s[0], skel))
    return items


def load_manifest(manifest, log=print) -> list[Item]:
    """Recordings named by a CSV with a header: ``path,subject,action[,execution][,frames][,format]``.

    ``path`` is relative to the manifest's folder unless absolute (``demo:NAME``: the built-in
    demonstrator); ``subject`` an integer (it also seeds the subject's order); ``action`` any label
    (rows with the same subject and label are executions of one action); ``frames`` ``A:B`` cuts one
    action out of a longer recording; ``format`` as ``--format``. A malformed row is an
    ``InputError`` naming its line; a recording that cannot be read is skipped and logged.
    """
    import csv

    from ..kinematics import solve
    from ..source import FORMATS, load, parse_frames

    mp = Path(manifest)
    where = str(mp)
    expected = "expected a header path,subject,action[,execution][,frames][,format]"
    try:
        rows = list(csv.reader(mp.read_text(encoding="utf-8").splitlines()))
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"cannot read the manifest: {e}", path=where) from None
    if not rows:
        raise InputError(f"empty manifest; {expected}", path=where)
    head = [h.strip().lower() for h in rows[0]]
    missing = [c for c in ("path", "subject", "action") if c not in head]
    if missing:
        raise InputError(f"manifest header lacks {', '.join(missing)}; {expected}", path=where, line=1)
    items: list[Item] = []
    seen: dict[tuple, int] = {}
    for line, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue

        def bad(what):
            return InputError(what, path=where, line=line)  # noqa: B023 (called at once)

        if len(row) != len(head):
            raise bad(f"row has {len(row)} fields, the header {len(head)}")
        f = {h: row[i].strip() for i, h in enumerate(head)}
        if not f["subject"].lstrip("-").isdigit():
            raise bad(f"subject must be an integer, got {f['subject']!r}")
        if not f["action"]:
            raise bad("empty action label")
        if f.get("execution") and not f["execution"].isdigit():
            raise bad(f"execution must be an integer, got {f['execution']!r}")
        if f.get("format") and f["format"] not in FORMATS:
            raise bad(f"unknown format {f['format']!r}; expected one of {', '.join(FORMATS)}")
        if not f["path"]:
            raise bad("empty path")
        try:
            frames = parse_frames(f["frames"]) if f.get("frames") else None
        except InputError as e:
            raise bad(e.message.replace("--frames", "frames")) from None
        subject, action = int(f["subject"]), int(f["action"]) if f["action"].isdigit() else f["action"]
        execution = int(f["execution"]) if f.get("execution") else seen.get((subject, action), 0) + 1
        seen[(subject, action)] = execution
        src = f["path"]
        if not src.startswith("demo:") and not Path(src).is_absolute():
            src = str(mp.parent / src)
        try:
            skel = load(src, fmt=f.get("format") or "auto", frames=frames)
            tr = solve(skel)
        except InputError as e:
            log(f"  skipped line {line} ({Path(src).name}): {e.message[:90]}")
            continue
        path = f"{src}#{f.get('frames') or ''}"
        items.append(Item(action, subject, execution, path, tr.counts, tr.times_s - tr.times_s[0], skel))
    if not items:
        raise InputError("no recording of the manifest could be read", path=where)
    return items


def short_name(method_name: str) -> str:
    """A method's name without its parenthesised details (for tables and plot legends)."""
    return method_name.split(" (")[0].split(", which")[0]


def shipped_threshold(method: Method) -> float:
    """The decision threshold the method ships with (stage 2's when it verifies)."""
    if method.positions is not None:
        return float(method.positions.threshold)
    m = method.match
    return float(m.verify_threshold if m.verifies else m.threshold)


def subject_order(items: list[Item], subject: int) -> list[Item]:
    mine = [it for it in items if it.subject == subject]
    rng = np.random.default_rng(subject)
    return [mine[i] for i in rng.permutation(len(mine))]


# -- the duplicate protocol -----------------------------------------------------------------
@dataclass(frozen=True)
class Method:
    name: str
    match: MatchConfig  # the decision (threshold is swept)
    keyposes: str = "tracks"  # "tracks" (the library's storage key poses) or a keypose detector name
    representation: str = "tracks"  # "groups": key poses replaced by centroids (the paper)
    codebook_tolerance_deg: float = 16.0  # tolerance of new groups (the library default)
    initial_codebook: str = "empty"  # "empty" or "train": built by agglomerative clustering on s01-s03
    positions: arm_positions.PositionMatch | None = None  # set: the arm-position reference decides instead
    counts: str = "ik"  # what is memorized: "ik" (the IK counts, `library add FILE`) or "stream" (what the robot
    # memorizes: the counts `keyclone stream` sends, One Euro-filtered, rounded, within Table 6; `stream_items`)


KEYCLONE = Method(
    "keyclone, default (two stages: fuzzy LCS prefilter, LCSS on the decoded motion per arm: "
    "the arm moving more within 18 deg, the other within 30 deg)",
    MatchConfig(),
)
PAPER = Method("paper (LCS on key-pose group IDs)", PAPER_MATCH, "revised", "groups", 25.0, "train")
ROBOT = Method(
    "keyclone on the robot's input (the default decision on what the robot memorizes: the stream's "
    "jitter-filtered counts, times in whole ms)",
    MatchConfig(),
    counts="stream",
)
ARM_POSITIONS = Method(
    "reference: the person's 3D arm positions, which the robot's joints do not hold (elbows "
    "and wrists, LCSS per arm against every stored action; not stored by the library)",
    MatchConfig(),
    positions=arm_positions.PositionMatch(),
)


def stream_items(items: list[Item], cache: dict) -> list[Item]:
    """The items as the robot memorizes them, cached by path: each one's counts through the stream's default
    jitter filter (``link.stream.StreamConfig()``: One Euro, then rounded and clipped to Table 6, frame by
    frame), its times as the packets carry them (whole ms since the action's first frame, Figure 2). Tests hold
    it equal to ``keyclone stream``'s pipeline and to a robot's decisions over UDP."""
    from ..kinematics.filters import OneEuroConfig, filter_counts
    from ..kinematics.joints import MAX_COUNTS, MIN_COUNTS

    out = []
    for it in items:
        key = ("stream", it.path)
        if key not in cache:
            f = filter_counts(it.counts, it.times_s, "one-euro", OneEuroConfig())
            counts = np.clip(np.rint(f), MIN_COUNTS, MAX_COUNTS).astype(np.int64)
            cache[key] = (counts, np.round((it.times_s - it.times_s[0]) * 1000.0) / 1000.0)
        counts, times_s = cache[key]
        out.append(replace(it, counts=counts, times_s=times_s))
    return out


def storage_keyposes(item: Item, method: Method, cache: dict) -> tuple[np.ndarray, np.ndarray]:
    key = (item.path, method.keyposes)
    if key not in cache:
        if method.keyposes == "tracks":
            tr, _ = choose_tracks(item.counts, item.times_s, TrackConfig())
            cache[key] = tr.keyposes()
        else:
            from ..keypose import detect

            idx = detect(item.counts, item.times_s, algorithm=method.keyposes).indices
            cache[key] = (item.counts[idx].astype(np.int64), item.times_s[idx])
    return cache[key]


def train_codebook(items: list[Item], method: Method, cache: dict, train=TRAIN) -> Codebook | None:
    """The paper's codebook, clustered from the training subjects' key poses (None without any)."""
    kps = [storage_keyposes(it, method, cache)[0] for it in items if it.subject in train]
    if not kps:
        return None
    poses = np.concatenate(kps)
    return build_codebook(poses, CodebookConfig(tolerance_deg=method.codebook_tolerance_deg))


def item_arm_points(item: Item, config: arm_positions.PositionMatch, cache: dict) -> np.ndarray:
    """The item's quantised arm points (``arm_positions.arm_points`` of its skeleton), cached."""
    key = ("arm", item.path, config.quantum_torso, config.sample_s)
    if key not in cache:
        sk = item.skeleton
        if sk is None:
            raise InputError(
                "no skeleton kept for this recording: the arm-position reference needs one", path=item.path
            )
        cache[key] = arm_positions.arm_points(sk.positions_m, sk.joint_names, sk.times_s, config, item.path)
    return cache[key]


def simulate_positions(order: list[Item], config: arm_positions.PositionMatch, cache: dict):
    """The arm-position reference: an action is a duplicate when its best similarity to a stored one reaches
    ``config.threshold`` (compared with every stored action; ties to the earliest)."""
    pts = [item_arm_points(it, config, cache) for it in order]
    sim_cfg = replace(config, threshold=0.0)  # the similarity does not depend on the threshold: cache it once
    stored: list[int] = []
    out = []
    for i, it in enumerate(order):
        best, best_j = -1.0, None
        for j in stored:
            key = ("armsim", order[j].path, it.path, sim_cfg)
            if key not in cache:
                cache[key] = arm_positions.similarity(pts[i], pts[j], sim_cfg)
            if cache[key] > best:
                best, best_j = cache[key], j
        if best_j is not None and best >= config.threshold - 1e-12:
            out.append((it, True, order[best_j]))
        else:
            stored.append(i)
            out.append((it, False, None))
    return out


def simulate(order: list[Item], method: Method, threshold: float, cache: dict, codebook0: Codebook | None = None):
    """Feed ``order`` into an empty library; returns [(item, skipped, matched item or None)]."""
    if method.positions is not None:
        return simulate_positions(order, replace(method.positions, threshold=threshold), cache)
    # the swept threshold is the decision's: stage 2's when the method verifies, else stage 1's
    if method.match.verifies:
        cfg = replace(method.match, verify_threshold=threshold)
    else:
        cfg = replace(method.match, threshold=threshold)
    cb = codebook0.copy() if codebook0 is not None else Codebook(None, method.codebook_tolerance_deg)
    index = SearchIndex()
    motions: dict[int, np.ndarray] = {}
    out = []
    for i, it in enumerate(order):
        kp, kt = storage_keyposes(it, method, cache)
        n0 = len(cb)
        gids, series = label_action(kp, kt, None, cb, method.representation, cfg)
        motion = decision_motion(cb.centroids[gids] if method.representation == "groups" else kp, kt, cfg)
        res = find_duplicate(series, index, cb, cfg, motion=motion, stored_motion=motions.__getitem__)
        if res.action_id is not None:
            cb.truncate(n0)
            out.append((it, True, order[res.action_id]))
        else:
            index.add(i, series)
            motions[i] = motion
            out.append((it, False, None))
    return out


def score(runs) -> dict:
    tp = fp = fn = 0
    for run in runs:
        held = set()
        for it, skipped, _ in run:
            has = it.action in held
            if skipped:
                tp += has
                fp += not has
            else:
                fn += has
                held.add(it.action)
    p = tp / (tp + fp) if tp + fp else 1.0
    r = tp / (tp + fn) if tp + fn else 0.0
    f = 2 * p * r / (p + r) if p + r else 0.0
    return dict(precision=round(p, 3), recall=round(r, 3), f1=round(f, 3), tp=tp, fp=fp, fn=fn)


THRESHOLDS = tuple(np.round(np.arange(0.10, 0.96, 0.02), 2))


def _run(items, method, sub, th, cache, codebook0):
    key = ("run", method, sub, float(th), id(codebook0))
    if codebook0 is not None:
        cache[("codebook", id(codebook0))] = codebook0  # held while the cache lives: its id is never reused
    if key not in cache:
        cache[key] = simulate(subject_order(items, sub), method, th, cache, codebook0)
    return cache[key]


def tune(items, method, subjects, cache, codebook0) -> float:
    """Threshold with the best F1 among those with precision >= 0.90 (else the best precision)."""
    best = None
    for th in THRESHOLDS:
        s = score([_run(items, method, sub, th, cache, codebook0) for sub in subjects])
        key = (s["precision"] >= 0.90, s["f1"] if s["precision"] >= 0.90 else s["precision"], -th)
        if best is None or key > best[0]:
            best = (key, th)
    return float(best[1])


def dedupe_figures(items, method: Method, cache: dict, log=print, train=TRAIN) -> dict:
    """P / R / F1 of the skips: at the threshold tuned on ``train``, at the shipped one, LOSO.

    ``at_shipped_threshold`` is what a library with the method's own configuration does
    on these people, untuned (the figure to compare on new people); without training
    subjects here only it and leave-one-subject-out are reported.
    """
    if method.counts == "stream":  # the robot's input: other counts, so their own cache (keys are by path)
        items = stream_items(items, cache)
        cache = cache.setdefault(("counts", "stream"), {})
    elif method.counts != "ik":
        raise ValueError(f"Method.counts must be 'ik' or 'stream', got {method.counts!r}")
    subjects = sorted({it.subject for it in items})
    train_here = [s for s in subjects if s in train]
    held = [s for s in subjects if s not in train]
    cb0 = train_codebook(items, method, cache, train) if method.initial_codebook == "train" else None
    run = lambda subs, t: score([_run(items, method, s, t, cache, cb0) for s in subs])  # noqa: E731
    shipped = shipped_threshold(method)
    res = dict(
        method=method.name,
        match=method.match.to_dict(),
        train_subjects=train_here,
        codebook_groups_initial=len(cb0) if cb0 is not None else 0,
    )
    if method.positions is not None:
        res["positions"] = asdict(method.positions)
        pts = [item_arm_points(it, method.positions, cache) for it in items]
        frames = sum(len(it.counts) for it in items)
        res["stored_bytes_per_frame"] = round(sum(arm_positions.stored_bytes(p) for p in pts) / frames, 3)
    res["at_shipped_threshold"] = dict(
        threshold=shipped,
        all=run(subjects, shipped),
        **({"held_out": run(held, shipped)} if held else {}),
        **{f"s{s:02d}": run([s], shipped) for s in subjects},
    )
    if train_here:
        th = tune(items, method, train_here, cache, cb0)
        res["threshold_tuned_on_s01_s03"] = th
        res["train_s01_s03"] = run(train_here, th)
        for s in held:
            res[f"held_out_s{s:02d}"] = run([s], th)
        if held:
            res["held_out_all"] = run(held, th)
    if len(subjects) >= 2:  # leave one subject out: tune on the others (a codebook from the training subjects stays)
        loso = []
        for s in subjects:
            t = tune(items, method, [x for x in subjects if x != s], cache, cb0)
            loso.append(_run(items, method, s, t, cache, cb0))
        res["leave_one_subject_out"] = score(loso)
    # every threshold of the sweep (runs the tuning made already), for precision-recall plots
    res["pr_curve"] = [
        dict(
            threshold=float(t),
            all=run(subjects, t),
            **({"train": run(train_here, t)} if train_here else {}),
            **({"held_out": run(held, t)} if held else {}),
        )
        for t in THRESHOLDS
    ]
    if train_here:
        log(
            f"  {method.name}: threshold {res['threshold_tuned_on_s01_s03']}; train {res['train_s01_s03']}; "
            f"held out {res.get('held_out_all')}; LOSO {res.get('leave_one_subject_out')}"
        )
    log(f"  {method.name}: at its shipped threshold {shipped}: all {res['at_shipped_threshold']['all']}")
    return res


# -- storage ------------------------------------------------------------------------------
def storage_figures(items, configs=None, log=print, train=TRAIN) -> dict:
    """Every action stored (force) in one library per track configuration; bytes and error.

    ``train``: the subjects reported as training (MSR s01-s03); every other subject counts as held out.
    """
    from ..library import Library, LibraryConfig

    rows = []
    for tc in configs or [TrackConfig(e) for e in (1.0, 1.4, 1.97)]:  # the default 1.97 last
        with tempfile.TemporaryDirectory() as td:
            lib = Library.open(os.path.join(td, "s.db"), LibraryConfig(tracks=tc))
            errs, per_subject = [], {}
            split = {k: [0, 0, 0.0] for k in ("train_s01_s03", "held_out")}  # record bytes, frames, error * frames
            for it in items:
                r = lib.memorize(it.counts, it.times_s, force=True)
                a = lib.get(r.action_id)
                e = replay_error_deg(a.keyposes_counts, a.keyposes_t_s, it.counts, it.times_s)
                errs.append((e, len(it.counts)))
                per_subject.setdefault(it.subject, []).append(e)
                x = split["train_s01_s03" if it.subject in train else "held_out"]
                x[0], x[1], x[2] = x[0] + r.bytes, x[1] + len(it.counts), x[2] + e * len(it.counts)
            st = lib.stats()
            lib.close()
        b, frames = st["breakdown"], st["frames"]
        row = dict(
            max_error_deg=tc.max_error_deg,
            quantum_deg=tc.quantum_deg,
            actions=st["actions"],
            frames=frames,
            bytes_per_frame=round(st["bytes_per_frame"], 3),
            record_bytes_per_frame=round(b["record_bytes"] / frames, 3),
            codebook_bytes_per_frame=round(b["codebook_bytes"] / frames, 3),
            index_bytes_per_frame=round((b["keypose_group_series_bytes"] + b["match_series_bytes"]) / frames, 3),
            db_bytes_per_frame=round(st["db_bytes_per_frame"], 2),
            bytes_per_action=round(st["bytes_per_action"], 1),
            groups=st["groups"],
            error_deg=round(sum(e * n for e, n in errs) / frames, 3),
            worst_action_error_deg=round(max(e for e, _ in errs), 3),
            error_deg_by_subject={f"s{s:02d}": round(float(np.mean(v)), 3) for s, v in sorted(per_subject.items())},
            **{f"{k}_record_bytes_per_frame": round(x[0] / x[1], 3) for k, x in split.items() if x[1]},
            **{f"{k}_error_deg": round(x[2] / x[1], 3) for k, x in split.items() if x[1]},
        )
        log(
            f"  max_error {tc.max_error_deg} deg: records {row['record_bytes_per_frame']} B/frame (codebook "
            f"{row['codebook_bytes_per_frame']}), error {row['error_deg']} deg (worst action {row['worst_action_error_deg']})"
        )
        rows.append(row)
    return dict(curve=rows)


def run_figures(data_dir=None, what="all", log=print, manifest=None, train=TRAIN) -> dict:
    """Every figure of ``keyclone bench dedupe``: MSR from ``data_dir``, or the recordings a ``manifest`` names."""
    items = load_manifest(manifest, log=log) if manifest else load_msr(data_dir, log=log)
    train = tuple(train)
    subjects = sorted({it.subject for it in items})
    log(
        f"{len(items)} recordings, subjects {subjects}; training subjects {[s for s in subjects if s in train] or 'none'}"
    )
    cache: dict = {}
    out: dict = dict(recordings=len(items), subjects=subjects, train_subjects=[s for s in subjects if s in train])
    if what in ("all", "dedupe"):
        log("duplicates:")
        out["dedupe"] = [dedupe_figures(items, m, cache, log, train) for m in (KEYCLONE, PAPER, ROBOT)]
        try:
            out["dedupe"].append(dedupe_figures(items, ARM_POSITIONS, cache, log, train))
        except InputError as e:  # a dataset without elbows and wrists: the reference cannot run
            log(f"  {ARM_POSITIONS.name}: not measured ({e.one_line()})")
    if what in ("all", "storage"):
        log("storage:")
        out["storage"] = storage_figures(items, log=log, train=train)
    return out
