"""Generic CSV skeleton reader and writer (docs/csv-format.md); bad input is an ``InputError`` naming the
file and line."""

from __future__ import annotations

import os
from collections.abc import Iterable

import numpy as np

from ..errors import InputError
from .reader import NEEDED_JOINTS, Parsed, frame_ids, parse_float, refuse, table
from .skeleton import KINECT_JOINTS, Skeleton

# Settings a CSV may carry as "# key = value" comment lines (kept in Skeleton.meta).
_META_KEYS = ("ik_roll_offset_deg",)


def _header(fields: list[str], path: str, line: int):
    """Header -> (time column, frame_id column or None, {joint: (ix, iy, iz, ic or -1)})."""

    def bad(msg: str) -> InputError:
        return InputError(msg, path=str(path), line=line)

    names = [f.strip() for f in fields]
    if "time_s" not in names:
        raise bad("CSV header needs a time_s column (format: time_s,<joint>_x,<joint>_y,<joint>_z,...)")
    if len(set(names)) != len(names):
        raise bad(f"duplicate CSV columns: {', '.join(sorted({n for n in names if names.count(n) > 1}))}")
    cols: dict[str, dict[str, int]] = {}
    for k, n in enumerate(names):
        if n in ("time_s", "frame_id"):
            continue
        joint, _, axis = n.rpartition("_")
        if joint not in KINECT_JOINTS or axis not in ("x", "y", "z", "c"):
            raise bad(
                f"unknown CSV column {n!r}: expected time_s, frame_id or <joint>_x/_y/_z/_c "
                f"with a joint in {', '.join(KINECT_JOINTS)}"
            )
        cols.setdefault(joint, {})[axis] = k
    joints = {}
    for j in (j for j in KINECT_JOINTS if j in cols):
        c = cols[j]
        lack = [a for a in ("x", "y", "z") if a not in c]
        if lack:
            raise bad(f"joint {j} lacks column(s) {', '.join(j + '_' + a for a in lack)}")
        joints[j] = (c["x"], c["y"], c["z"], c.get("c", -1))
    need = [j for j in NEEDED_JOINTS if j not in joints]
    if need:
        raise bad(f"CSV lacks the joints the inverse kinematics needs: {', '.join(need)}")
    if not (("hip_left" in joints and "hip_right" in joints) or "hip_center" in joints or "spine" in joints):
        raise bad("CSV needs hip_left+hip_right, hip_center or spine for the torso axis")
    return names.index("time_s"), names.index("frame_id") if "frame_id" in names else None, joints


def read_csv(lines: Iterable[tuple[int, str]], path: str) -> Parsed:
    """Read a generic skeleton CSV's ``(line number, text)`` lines (see the module docstring)."""
    meta: dict = {"format": "csv"}

    def data():  # "# key = value" comments carry settings; other comments and blank lines are skipped
        for i, line in lines:
            if line.lstrip().startswith("#"):
                key, eq, val = line.lstrip().lstrip("#").partition("=")
                if eq and key.strip() in _META_KEYS:
                    meta[key.strip()] = parse_float(val.strip(), path, i, key.strip())
            elif line.strip():
                yield i, line.rstrip("\r\n").split(",")

    it = data()
    hline, header = next(it, (None, None))
    if header is None:
        raise InputError("empty file: no CSV header", path=path)
    ti, fi, joints = _header(header, path, hline)
    names, nj = tuple(joints), len(joints)
    cols = [ti, ti if fi is None else fi] + [k for j in names for k in joints[j][:3]] + [joints[j][3] for j in names]

    def rows():
        for i, f in it:
            if len(f) != len(header):
                msg = f"expected {len(header)} comma-separated fields as in the header, found {len(f)}"
                raise InputError(msg + (" (truncated row?)" if len(f) < len(header) else ""), path=path, line=i)
            f.append("")
            yield i, [f[k].strip() for k in cols]

    v, e, ln = table(rows(), path)

    refuse(e[:, :2], ln, path, lambda k, c: f"{'time_s' if c == 0 else 'frame_id'} is empty")
    ids = frame_ids(v[:, 1], ln, path, "frame_id") if fi is not None else np.arange(len(v), dtype=np.int64)
    refuse(np.r_[False, np.diff(ids) <= 0], ln, path, lambda k: "frame_id does not increase")
    pos, ep = v[:, 2 : 2 + 3 * nj].reshape(-1, nj, 3), e[:, 2 : 2 + 3 * nj].reshape(-1, nj, 3)
    msg = "x, y and z must all be given or all be empty"
    refuse(ep.any(2) & ~ep.all(2), ln, path, lambda k, c: f"joint {names[c]}: {msg}")
    conf, ec = v[:, 2 + 3 * nj :], e[:, 2 + 3 * nj :]
    refuse(~ec & ~((conf >= 0) & (conf <= 1)), ln, path, lambda k, c: f"{names[c]}_c = {conf[k, c]:g} outside [0, 1]")
    missing = ep.all(2) | ~pos.any(2)
    conf = np.where(missing, 0.0, np.where(ec, 1.0, conf))
    return Parsed(pos, names, conf, missing, ids, v[:, 0], ln, 0.0, meta)


def write_csv(skel: Skeleton, path: str | os.PathLike) -> None:
    """Write ``skel`` as a generic CSV (one without frames is an ``InputError``: ``load`` could not read it)."""
    if skel.n_frames == 0:
        raise InputError(
            "the skeleton has no frames: a CSV without frames cannot be loaded back; nothing written", path=str(path)
        )
    has_ids = skel.frame_ids is not None
    head = ["time_s"] + (["frame_id"] if has_ids else [])  # time_s first, as the format's header reads
    for j in skel.joint_names:
        head += [f"{j}_x", f"{j}_y", f"{j}_z", f"{j}_c"]
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        for key in _META_KEYS:
            if key in skel.meta:
                fh.write(f"# {key} = {float(skel.meta[key])}\n")
        xyzc = np.concatenate([skel.positions_m, skel.confidence[..., None]], axis=2).reshape(skel.n_frames, -1)
        cols = [skel.times_s] + ([skel.frame_ids] if has_ids else []) + [xyzc]
        fmt = ["%.6f"] + ["%d"] * has_ids + ["%.6f", "%.6f", "%.6f", "%.3f"] * len(skel.joint_names)
        np.savetxt(fh, np.column_stack(cols), fmt=fmt, delimiter=",", header=",".join(head), comments="")
