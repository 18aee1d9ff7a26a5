"""Figures of the library on MSR Action3D: duplicates, storage, clustering (``keyclone bench dedupe``).

- Duplicates: per subject, that subject's actions in a fixed random order (seeded by the
  subject number) go into an empty library; a skip is right when the library already
  holds that subject's same action. Thresholds are chosen on s01-s03 (best F1 with
  precision >= 0.90) and reported on s04 and s05, and leave-one-subject-out. The
  simulation runs the very functions ``Library._add`` runs (codebook assignment, match
  series, indexed search, roll-back of a duplicate's groups) without SQLite, so a
  threshold sweep is quick; a test holds it equal to the library.
- Storage: every action stored (force) in one library; bytes per demonstration frame
  (records + codebook) and the eq.-4 error of the decoded replay, and the curve of
  bytes against error.
- Clustering (Table 5 analogue): per-joint error of key poses with and without
  replacing them by codebook centroids (codebook built on s01-s03, measured on s04-s05),
  and the added error against the tolerance.

Other people or another dataset: :func:`load_manifest` reads a CSV that names each
recording's subject and action (``keyclone bench dedupe --manifest F``), and the
training subjects can be chosen (``train``; none: nothing is tuned and the figures are
those of the shipped thresholds). The JSON keeps its field names (``train_s01_s03`` is
the training subjects' figure whatever they are; ``train_subjects`` lists them).

Reads the data folder it is given; writes nothing but temporary files it removes.
"""

from __future__ import annotations

import os
import re
import tempfile
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from ..codebook import Codebook, CodebookConfig, build_codebook
from ..kinematics.joints import DEG_PER_COUNT, JOINT_NAMES, N_JOINTS
from . import arm_positions
from .dedupe import (
    ALL_JOINTS_MATCH,
    ONE_STAGE_MATCH,
    PAPER_MATCH,
    MatchConfig,
    decision_motion,
    find_duplicate,
    label_action,
)
from .similarity import SearchIndex
from .tracks import TrackConfig, choose_tracks, replay_error_deg

TRAIN = (1, 2, 3)
DEFAULT_DATA = Path(__file__).resolve().parents[3].parent / "shared" / "data" / "msr-action3d"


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
    from ..errors import InputError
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


MANIFEST_COLUMNS = ("path", "subject", "action")  # required; optional: execution, frames (A:B), format


def load_manifest(manifest, log=print) -> list[Item]:
    """Recordings named by a CSV with a header: ``path,subject,action[,execution][,frames][,format]``.

    ``path`` is relative to the manifest's folder unless absolute; ``subject`` an integer
    (it also seeds the subject's order); ``action`` any label (two rows with the same
    subject and label are executions of one action); ``frames`` ``A:B`` cuts one action out
    of a longer recording (UTKinect's labels); ``format`` as ``--format`` (default auto).
    A malformed row is an ``InputError`` naming its line; a recording that cannot be read
    is skipped and logged, as in :func:`load_msr`.
    """
    import csv

    from ..errors import InputError
    from ..kinematics import solve
    from ..source import FORMATS, load, parse_frames

    mp = Path(manifest)
    try:
        text = mp.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"cannot read the manifest: {e}", path=str(mp)) from None
    rows = list(csv.reader(text.splitlines()))
    if not rows:
        raise InputError(
            "empty manifest; expected a header path,subject,action[,execution][,frames][,format]", path=str(mp)
        )
    head = [h.strip().lower() for h in rows[0]]
    missing = [c for c in MANIFEST_COLUMNS if c not in head]
    if missing:
        raise InputError(
            f"manifest header lacks {', '.join(missing)}; expected path,subject,action[,execution][,frames][,format]",
            path=str(mp),
            line=1,
        )
    col = {h: i for i, h in enumerate(head)}
    items: list[Item] = []
    seen: dict[tuple, int] = {}
    for lineno, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) != len(head):
            raise InputError(f"row has {len(row)} fields, the header {len(head)}", path=str(mp), line=lineno)
        f = {h: row[i].strip() for h, i in col.items()}
        try:
            subject = int(f["subject"])
        except ValueError:
            raise InputError(f"subject must be an integer, got {f['subject']!r}", path=str(mp), line=lineno) from None
        if not f["action"]:
            raise InputError("empty action label", path=str(mp), line=lineno)
        action: int | str = int(f["action"]) if f["action"].isdigit() else f["action"]
        try:
            frames = parse_frames(f["frames"]) if f.get("frames") else None
        except InputError as e:
            raise InputError(e.message.replace("--frames", "frames"), path=str(mp), line=lineno) from None
        if f.get("format") and f["format"] not in FORMATS:
            raise InputError(
                f"unknown format {f['format']!r}; expected one of {', '.join(FORMATS)}", path=str(mp), line=lineno
            )
        if f.get("execution"):
            try:
                execution = int(f["execution"])
            except ValueError:
                raise InputError(
                    f"execution must be an integer, got {f['execution']!r}", path=str(mp), line=lineno
                ) from None
        else:
            execution = seen.get((subject, action), 0) + 1
        seen[(subject, action)] = execution
        if not f["path"]:
            raise InputError("empty path", path=str(mp), line=lineno)
        src = f["path"]  # demo:NAME is the built-in demonstrator; a file is relative to the manifest
        if not src.startswith("demo:") and not Path(src).is_absolute():
            src = str(mp.parent / src)
        try:
            skel = load(src, fmt=f.get("format") or "auto", frames=frames)
            tr = solve(skel)
        except InputError as e:
            log(f"  skipped line {lineno} ({Path(src).name}): {e.message[:90]}")
            continue
        items.append(
            Item(
                action,
                subject,
                execution,
                f"{src}#{f.get('frames') or ''}",
                tr.counts,
                tr.times_s - tr.times_s[0],
                skel,
            )
        )
    if not items:
        raise InputError("no recording of the manifest could be read", path=str(mp))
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
    centroid_step: int = 1  # centroid grid in counts, as the library stores it (16 = one byte a joint)
    positions: arm_positions.PositionMatch | None = None  # set: the arm-position reference decides instead
    counts: str = "ik"  # what is memorized: "ik" (the IK counts, `library add FILE`) or "stream" (what the robot
    # memorizes: the counts `keyclone stream` sends, One Euro-filtered, rounded, within Table 6; `stream_items`)


KEYCLONE = Method(
    "keyclone, default (two stages: fuzzy LCS prefilter, LCSS on the decoded motion per arm: "
    "the arm moving more within 18 deg, the other within 30 deg)",
    MatchConfig(),
)
ONE_STAGE = Method("keyclone one stage (time-aware fuzzy LCS)", ONE_STAGE_MATCH)
ALL_JOINTS = Method(
    "keyclone two stages, every joint within 25 deg in stage 2 (the previous default)", ALL_JOINTS_MATCH
)
PER_ARM = KEYCLONE  # the per-arm decision is the default now (name kept for scripts)
PAPER = Method(
    "paper (LCS on key-pose group IDs)",
    PAPER_MATCH,
    keyposes="revised",
    representation="groups",
    codebook_tolerance_deg=25.0,
    initial_codebook="train",
    centroid_step=1,
)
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
            cache[key] = (
                np.clip(np.rint(f), MIN_COUNTS, MAX_COUNTS).astype(np.int64),
                np.round((it.times_s - it.times_s[0]) * 1000.0) / 1000.0,
            )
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
    return build_codebook(
        poses, CodebookConfig(tolerance_deg=method.codebook_tolerance_deg, centroid_step=method.centroid_step)
    )


def item_arm_points(item: Item, config: arm_positions.PositionMatch, cache: dict) -> np.ndarray:
    """The item's quantised arm points (``arm_positions.arm_points`` of its skeleton), cached."""
    key = ("arm", item.path, config.quantum_torso, config.sample_s)
    if key not in cache:
        sk = item.skeleton
        if sk is None:
            from ..errors import InputError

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
    cb = (
        codebook0.copy()
        if codebook0 is not None
        else Codebook(None, method.codebook_tolerance_deg, method.centroid_step)
    )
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
    # the threshold curve the docs tabulate (every 0.04 from 0.40 to 0.90): the same rows without "all"
    res["curve"] = [
        {k: v for k, v in row.items() if k != "all"}
        for row in res["pr_curve"]
        if 0.4 <= row["threshold"] <= 0.9 and round(row["threshold"] * 50) % 2 == 0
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
    """Every action stored (force) in one library per configuration; bytes and error.

    ``train``: the subjects the entropy priors were trained on (MSR s01-s03); every other
    subject counts as held out.
    """
    from .store import Library, LibraryConfig

    configs = configs or (
        [TrackConfig(e, 4.0) for e in (1.0, 1.4, 1.9, 1.97)]  # the count chooser; the default 1.97
        + [TrackConfig(e, q, chooser="rate") for q in (4.0, 6.0) for e in (1.0, 1.4, 1.9, 1.97)]
        + [TrackConfig(e, 5.0, chooser="rate", rate_kind=0x06) for e in (1.4, 1.97)]
    )
    rows = []
    for tc in configs:
        with tempfile.TemporaryDirectory() as td:
            lib = Library.open(os.path.join(td, "s.db"), LibraryConfig(tracks=tc))
            err_w = 0.0
            frames = 0
            worst = 0.0
            per_subject: dict[int, list[float]] = {}
            split = {
                k: [0, 0, 0.0] for k in ("train_s01_s03", "held_out")
            }  # record bytes, frames, frame-weighted error
            for it in items:
                r = lib.memorize(it.counts, it.times_s, force=True)
                a = lib.get(r.action_id)
                e = replay_error_deg(a.keyposes_counts, a.keyposes_t_s, it.counts, it.times_s)
                err_w += e * len(it.counts)
                frames += len(it.counts)
                worst = max(worst, e)
                per_subject.setdefault(it.subject, []).append(e)
                x = split["train_s01_s03" if it.subject in train else "held_out"]
                x[0] += r.bytes
                x[1] += len(it.counts)
                x[2] += e * len(it.counts)
            st = lib.stats()
            lib.close()
        b = st["breakdown"]
        row = dict(
            max_error_deg=tc.max_error_deg,
            quantum_deg=tc.quantum_deg,
            chooser=tc.chooser,
            rate_kind=tc.rate_kind,
            actions=st["actions"],
            frames=frames,
            bytes_per_frame=round(st["bytes_per_frame"], 3),
            record_bytes_per_frame=round(b["record_bytes"] / frames, 3),
            codebook_bytes_per_frame=round(b["codebook_bytes"] / frames, 3),
            index_bytes_per_frame=round((b["keypose_group_series_bytes"] + b["match_series_bytes"]) / frames, 3),
            db_bytes_per_frame=round(st["db_bytes_per_frame"], 2),
            bytes_per_action=round(st["bytes_per_action"], 1),
            groups=st["groups"],
            error_deg=round(err_w / frames, 3),
            worst_action_error_deg=round(worst, 3),
            error_deg_by_subject={f"s{s:02d}": round(float(np.mean(v)), 3) for s, v in sorted(per_subject.items())},
            **{f"{k}_record_bytes_per_frame": round(x[0] / x[1], 3) for k, x in split.items() if x[1]},
            **{f"{k}_error_deg": round(x[2] / x[1], 3) for k, x in split.items() if x[1]},
        )
        log(
            f"  {tc.chooser} chooser, max_error {tc.max_error_deg} deg, quantum {tc.quantum_deg} deg: {row['bytes_per_frame']} "
            f"B/frame (records {row['record_bytes_per_frame']}, codebook {row['codebook_bytes_per_frame']}; held-out records "
            f"{row.get('held_out_record_bytes_per_frame')}), error {row['error_deg']} deg (worst action {row['worst_action_error_deg']})"
        )
        rows.append(row)
    jitter = {}
    for it in items:
        j = jitter_deg(it.counts)
        if j == j:
            x = jitter.setdefault(it.subject, [0.0, 0])
            x[0] += j * len(it.counts)
            x[1] += len(it.counts)
    jit = {f"s{s:02d}": round(x[0] / x[1], 3) for s, x in sorted(jitter.items())}
    log(f"  sensor jitter (mean |raw IK - 5-frame quadratic fit|, deg; the bytes follow it): {jit}")
    return dict(curve=rows, jitter_deg_by_subject=jit)


def jitter_deg(counts: np.ndarray, window: int = 5) -> float:
    """Mean |counts - their local quadratic fit over ``window`` frames| in degrees (Savitzky-Golay): the sensor's
    frame-to-frame jitter in the units of the storage bound (NaN for fewer than ``window`` frames)."""
    from scipy.signal import savgol_filter

    c = np.asarray(counts, dtype=np.float64)
    if c.ndim != 2 or len(c) < window:
        return float("nan")
    return float(np.abs(c - savgol_filter(c, window, 2, axis=0)).mean() * DEG_PER_COUNT)


def paper_storage(items, cache, tolerances=(8.0, 16.0, 25.0), log=print, train=TRAIN) -> list[dict]:
    """The paper's form: detector key poses -> group IDs of a codebook built on s01-s03 (closed/open)."""
    out = []
    test = [it for it in items if it.subject not in train]
    if not test or not any(it.subject in train for it in items):
        log("  paper form: needs training and held-out subjects; skipped")
        return out
    for tol in tolerances:
        m = replace(PAPER, codebook_tolerance_deg=tol)
        cb = train_codebook(items, m, cache, train)
        n0 = len(cb)
        err_closed = err_open = 0.0
        frames = 0
        nbytes = 0
        from . import encoding as enc

        for it in test:
            kp, kt = storage_keyposes(it, m, cache)
            gi, _ = cb.nearest_many(kp)
            err_closed += replay_error_deg(cb.centroids[gi], kt, it.counts, it.times_s) * len(it.counts)
            go = cb.assign_many(kp)
            err_open += replay_error_deg(cb.centroids[go], kt, it.counts, it.times_s) * len(it.counts)
            frames += len(it.counts)
            nbytes += len(enc.encode_groups(go, np.rint(np.diff(kt) * 1000).astype(np.int64)))
        kp_err = sum(
            replay_error_deg(*storage_keyposes(it, m, cache), it.counts, it.times_s) * len(it.counts) for it in test
        )
        row = dict(
            tolerance_deg=tol,
            groups_from_train=n0,
            groups_opened_on_s04_s05=len(cb) - n0,
            keypose_error_deg=round(kp_err / frames, 3),
            closed_error_deg=round(err_closed / frames, 3),
            open_error_deg=round(err_open / frames, 3),
            bytes_per_frame_open=round((nbytes + 12 * (len(cb) - n0)) / frames, 3),
        )
        log(f"  paper form, tolerance {tol}: {row}")
        out.append(row)
    return out


def table5(items, cache, tolerances=(2.0, 4.0, 8.0, 12.0, 16.0, 24.0), log=print, train=TRAIN) -> dict:
    """Per-joint error of key poses without and with clustering (closed codebook from s01-s03)."""
    test = [it for it in items if it.subject not in train]
    if not test or not any(it.subject in train for it in items):
        log("  Table 5 analogue: needs training and held-out subjects; skipped")
        return {}
    m = PAPER

    def per_joint(use_cb):
        tot = np.zeros(N_JOINTS)
        frames = 0
        for it in test:
            kp, kt = storage_keyposes(it, m, cache)
            if use_cb is not None:
                kp = use_cb.centroids[use_cb.nearest_many(kp)[0]]
            rec = np.stack([np.interp(it.times_s, kt, kp[:, j]) for j in range(N_JOINTS)], axis=1)
            tot += np.abs(rec - it.counts).sum(axis=0) * DEG_PER_COUNT
            frames += len(it.counts)
        return tot / frames

    without = per_joint(None)
    rows = []
    for tol in tolerances:
        cb = train_codebook(items, replace(m, codebook_tolerance_deg=tol), cache, train)  # 12-byte centroids (paper)
        w = per_joint(cb)
        rows.append(
            dict(
                tolerance_deg=tol,
                groups=len(cb),
                per_joint_deg=dict(zip(JOINT_NAMES, np.round(w, 3).tolist())),
                mean_deg=round(float(w.mean()), 3),
                added_deg=round(float(w.mean() - without.mean()), 3),
            )
        )
        log(
            f"  clustering tolerance {tol} deg ({len(cb)} groups): mean {w.mean():.3f} deg (+{w.mean() - without.mean():.3f})"
        )
    return dict(
        keyposes=m.keyposes,
        without=dict(zip(JOINT_NAMES, np.round(without, 3).tolist())),
        without_mean_deg=round(float(without.mean()), 3),
        with_closed_codebook=rows,
    )


def run_figures(data_dir=None, what="all", log=print, manifest=None, train=TRAIN) -> dict:
    """Every figure of ``keyclone bench dedupe``: MSR from ``data_dir``, or the recordings a ``manifest`` names."""
    from ..errors import InputError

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
        out["dedupe"] = [
            dedupe_figures(items, m, cache, log, train) for m in (KEYCLONE, ALL_JOINTS, ONE_STAGE, PAPER, ROBOT)
        ]
        try:
            out["dedupe"].append(dedupe_figures(items, ARM_POSITIONS, cache, log, train))
        except InputError as e:  # a dataset without elbows and wrists: the reference cannot run
            log(f"  {ARM_POSITIONS.name}: not measured ({e.one_line()})")
    if what in ("all", "storage"):
        log("storage:")
        out["storage"] = storage_figures(items, log=log, train=train)
        out["paper_storage"] = paper_storage(items, cache, log=log, train=train)
    if what in ("all", "codebook"):
        log("clustering (Table 5 analogue):")
        out["table5"] = table5(items, cache, log=log, train=train)
    return out


# -- cost of the two-stage decision on a large synthetic library ------------------------------
def two_stage_timing(
    actions: int = 100_000, queries: int = 100, seed: int = 0, match: MatchConfig | None = None
) -> dict:
    """Median ms of the whole duplicate decision (stage 1 + decoding and LCSS of the candidates).

    ``match``: the decision to time (same ``sample_s`` as the library's); default the library's.

    The synthetic library of ``keyclone bench library`` (same builder); each query is a
    stored action's series with a fifth of its symbols moved to a neighbour group (or a
    random series, every other query) and the decoded motion of a stored action.
    """
    import time

    from .bench import _neighbours, build, synthetic_series
    from .store import Library

    with tempfile.TemporaryDirectory() as td:
        db = os.path.join(td, "t.db")
        build(db, actions, seed)
        lib = Library.open(db)
        cfg = match if match is not None else lib.config.match
        rel = lib._relation()
        rng = np.random.default_rng(seed + 1)
        neigh = _neighbours(lib.codebook.centroids)
        ids = np.array([i for i, _ in lib.index.items()][:: max(1, actions // 5000)])
        t_all, t_one, n_cand = [], [], []
        for k in range(queries + 1):
            src = int(rng.choice(ids))
            if k % 2 == 0:
                s = lib.index.series(src).astype(np.int64).copy()
                flip = rng.random(len(s)) < 0.2
                s[flip] = neigh[s[flip], 1]
            else:
                _, s = synthetic_series(rng, 1, lib.codebook.centroids, neigh)
            motion = lib._stored_motion(src)
            t0 = time.perf_counter()
            find_duplicate(s, lib.index, lib.codebook, cfg, rel, motion=motion, stored_motion=lib._stored_motion)
            t1 = time.perf_counter()
            lib.search(s)
            t2 = time.perf_counter()
            if k:  # the first one compiles
                t_all.append((t1 - t0) * 1000)
                t_one.append((t2 - t1) * 1000)
                n_cand.append(
                    len(
                        lib.index.candidates(
                            s,
                            match=rel,
                            n_symbols=len(lib.codebook),
                            threshold=cfg.threshold,
                            normaliser=cfg.normaliser,
                        )
                    )
                )
        lib.close()
    return dict(
        actions=actions,
        queries=queries,
        decision_ms_median=round(float(np.median(t_all)), 3),
        decision_ms_p95=round(float(np.percentile(t_all, 95)), 3),
        stage1_ms_median=round(float(np.median(t_one)), 3),
        candidates_median=int(np.median(n_cand)),
        candidates_max=int(np.max(n_cand)),
        config=cfg.to_dict(),
    )
