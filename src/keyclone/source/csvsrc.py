"""Generic CSV skeleton reader and writer (the format anyone can record into; docs/csv-format.md):
``time_s,<joint>_x,<joint>_y,<joint>_z,...`` with optional ``<joint>_c`` confidence and ``frame_id``
columns, metres, the ``Skeleton`` axes, ``KINECT_JOINTS`` names. An unknown column, a short row, NaN/inf
text or time going backwards is an ``InputError`` naming the file and line.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..errors import InputError
from .reader import NEEDED_JOINTS, Parsed, parse_float, read_text
from .skeleton import KINECT_JOINTS, Skeleton

# Settings a CSV may carry as "# key = value" comment lines (kept in Skeleton.meta).
_META_KEYS = ("ik_roll_offset_deg",)


def _header(fields: list[str], path: Path, line: int):
    """Header -> (time column, frame_id column or None, {joint: (ix, iy, iz, ic or None)})."""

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
        joints[j] = (c["x"], c["y"], c["z"], c.get("c"))
    need = [j for j in NEEDED_JOINTS if j not in joints]
    if need:
        raise bad(f"CSV lacks the joints the inverse kinematics needs: {', '.join(need)}")
    if not (("hip_left" in joints and "hip_right" in joints) or "hip_center" in joints or "spine" in joints):
        raise bad("CSV needs hip_left+hip_right, hip_center or spine for the torso axis")
    return names.index("time_s"), names.index("frame_id") if "frame_id" in names else None, joints


def read_csv(path: Path) -> Parsed:
    """Read a generic skeleton CSV (see the module docstring)."""
    lines = read_text(path)
    meta: dict = {"format": "csv"}
    for i, l in enumerate(lines, 1):  # "# key = value" comments: the settings a recording may carry
        key, eq, val = l.lstrip().lstrip("#").partition("=")
        if l.lstrip().startswith("#") and eq and key.strip() in _META_KEYS:
            meta[key.strip()] = parse_float(val.strip(), path, i, key.strip())
    it = ((i, l) for i, l in enumerate(lines, 1) if l.strip() and not l.lstrip().startswith("#"))
    try:
        hline, htext = next(it)
    except StopIteration:
        raise InputError("empty file: no CSV header", path=str(path)) from None
    header = htext.split(",")
    ti, fi, joints = _header(header, path, hline)
    names = tuple(joints)
    nfield = len(header)
    times, ids, lnos, pos_rows, conf_rows, miss_rows = [], [], [], [], [], []
    for i, line in it:
        f = line.split(",")
        if len(f) != nfield:
            msg = f"expected {nfield} comma-separated fields as in the header, found {len(f)}"
            raise InputError(msg + (" (truncated row?)" if len(f) < nfield else ""), path=str(path), line=i)
        t = parse_float(f[ti], path, i, "time_s")
        if times and t <= times[-1]:
            raise InputError(f"time_s {t} does not increase (previous row {times[-1]})", path=str(path), line=i)
        times.append(t)
        if fi is not None:
            v = parse_float(f[fi], path, i, "frame_id")
            if v != int(v):
                raise InputError(f"frame_id {f[fi]!r} is not an integer", path=str(path), line=i)
            ids.append(int(v))
        p = np.zeros((len(names), 3))
        c = np.ones(len(names))
        m = np.zeros(len(names), dtype=bool)
        for k, j in enumerate(names):
            ix, iy, iz, ic = joints[j]
            cells = [f[ix].strip(), f[iy].strip(), f[iz].strip()]
            if not any(cells):  # an empty triple: joint not tracked in this row
                m[k] = True
                c[k] = 0.0
                continue
            if not all(cells):
                raise InputError(f"joint {j}: x, y and z must all be given or all be empty", path=str(path), line=i)
            p[k] = [parse_float(v, path, i, f"{j} coordinate") for v in cells]
            m[k] = not p[k].any()
            if ic is not None and f[ic].strip():
                cv = parse_float(f[ic], path, i, f"{j}_c")
                if not 0.0 <= cv <= 1.0:
                    raise InputError(f"{j}_c = {cv} outside [0, 1]", path=str(path), line=i)
                c[k] = cv
        pos_rows.append(p)
        conf_rows.append(c)
        miss_rows.append(m)
        lnos.append(i)
    if not times:
        raise InputError("no data rows after the CSV header", path=str(path), line=hline)
    t = np.asarray(times)
    if fi is not None and np.any(np.diff(ids) <= 0):
        k = int(np.flatnonzero(np.diff(ids) <= 0)[0]) + 1
        raise InputError("frame_id does not increase", path=str(path), line=lnos[k])
    rate = float(1.0 / np.median(np.diff(t))) if len(t) > 1 else 0.0
    fids = np.asarray(ids if fi is not None else range(len(t)), dtype=np.int64)
    return Parsed(np.asarray(pos_rows), names, np.asarray(conf_rows), np.asarray(miss_rows), fids, t, lnos, rate, meta)


def write_csv(skel: Skeleton, path: str | os.PathLike) -> None:
    """Write ``skel`` as a generic CSV: ``time_s``, ``frame_id`` (when known), then every joint's x, y, z, c.

    A skeleton without frames is an :class:`InputError` (nothing is written): ``load`` refuses such a file.
    """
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
        fh.write(",".join(head) + "\n")
        for k in range(skel.n_frames):
            row = [f"{skel.times_s[k]:.6f}"] + ([str(int(skel.frame_ids[k]))] if has_ids else [])
            for j in range(len(skel.joint_names)):
                x, y, z = skel.positions_m[k, j]
                row += [f"{x:.6f}", f"{y:.6f}", f"{z:.6f}", f"{skel.confidence[k, j]:.3f}"]
            fh.write(",".join(row) + "\n")
