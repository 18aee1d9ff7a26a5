"""UTKinect-Action3D ``joints_sXX_eYY.txt`` reader: one row a frame, ``frame_id`` then 20 joints ``x y
z`` in ``KINECT_JOINTS`` order, metres, the ``Skeleton`` axes. Ids count 30 Hz camera frames but rows arrive
2-8 ids apart: times are ``(id - first_id) / 30``. A repeated id keeps its first row; rows are put in id
order. No confidence column: tracked joints get 1, untracked (all-zero) ones 0.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError
from .reader import Parsed, parse_float, read_text, rows_to_array
from .skeleton import KINECT_JOINTS

UTK_CAMERA_HZ = 30.0
N_FIELDS = 1 + 3 * len(KINECT_JOINTS)


def read_utkinect(path: Path) -> Parsed:
    """Read one UTKinect skeleton file (see the module docstring)."""
    ids: list[int] = []
    rows: list[list[str]] = []
    linenos: list[int] = []
    for i, line in enumerate(read_text(path), 1):
        tok = line.replace(",", " ").split()
        if not tok:
            continue
        if len(tok) != N_FIELDS:
            raise InputError(
                f"expected {N_FIELDS} fields (frame id + 20 joints x y z) on each UTKinect row, found {len(tok)}"
                + (" (truncated row?)" if len(tok) < N_FIELDS else ""),
                path=str(path),
                line=i,
            )
        fid = parse_float(tok[0], path, i, "frame id")
        if fid != int(fid) or fid < 0:
            raise InputError(f"frame id {tok[0]!r} is not a non-negative integer", path=str(path), line=i)
        ids.append(int(fid))
        rows.append(tok[1:])
        linenos.append(i)
    arr = rows_to_array(rows, linenos, path, "coordinate")
    id_arr = np.asarray(ids, dtype=np.int64)
    ln = np.asarray(linenos, dtype=np.int64)
    # keep the first row of each id, in id order (np.unique returns first occurrences)
    uniq, first = np.unique(id_arr, return_index=True)
    n_dupes = len(id_arr) - len(uniq)
    reordered = bool(np.any(np.diff(id_arr) < 0))
    pos = arr[first].reshape(len(uniq), len(KINECT_JOINTS), 3)
    missing = np.all(pos == 0.0, axis=2)
    meta = {"format": "utkinect", "duplicate_ids_dropped": int(n_dupes), "reordered": reordered}
    conf, t = np.where(missing, 0.0, 1.0), (uniq - uniq[0]) / UTK_CAMERA_HZ
    return Parsed(pos, KINECT_JOINTS, conf, missing, uniq, t, ln[first], UTK_CAMERA_HZ, meta)
