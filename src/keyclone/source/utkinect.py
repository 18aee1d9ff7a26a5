"""UTKinect-Action3D ``joints_sXX_eYY.txt`` reader: a frame id and 20 joints' ``x y z`` a row; times are
``(id - first_id) / 30``; rows out of id order are sorted and repeats dropped, with one warning line."""

from __future__ import annotations

import sys
from collections.abc import Iterable

import numpy as np

from ..errors import InputError
from .reader import Parsed, frame_ids, table
from .skeleton import KINECT_JOINTS

UTK_CAMERA_HZ = 30.0
N_FIELDS = 1 + 3 * len(KINECT_JOINTS)


def _rows(lines: Iterable[tuple[int, str]], path: str):
    for i, line in lines:
        if tok := line.replace(",", " ").split():
            if len(tok) != N_FIELDS:
                raise InputError(
                    f"expected {N_FIELDS} fields (frame id + 20 joints x y z) on each UTKinect row, found {len(tok)}"
                    + (" (truncated row?)" if len(tok) < N_FIELDS else ""),
                    path=path,
                    line=i,
                )
            yield i, tok


def read_utkinect(lines: Iterable[tuple[int, str]], path: str) -> Parsed:
    """Read one UTKinect skeleton file's ``(line number, text)`` lines (see the module docstring)."""
    arr, _, ln = table(_rows(lines, path), path)
    ids = frame_ids(arr[:, 0], ln, path, "frame id")
    uniq, first = np.unique(ids, return_index=True)  # first occurrences, in id order
    if (back := np.flatnonzero(np.diff(ids) <= 0)).size:  # say what was fixed, at the first such row
        k, n = back[0] + 1, len(ids) - len(uniq)
        msg = f"frame id {ids[k]} follows {ids[k - 1]}: rows sorted by id, repeated ids dropped ({n} rows)"
        print(f"keyclone: warning: {path}:{ln[k]}: {msg}", file=sys.stderr)
    pos = arr[first, 1:].reshape(len(uniq), len(KINECT_JOINTS), 3)
    missing = np.all(pos == 0.0, axis=2)
    conf, t = np.where(missing, 0.0, 1.0), (uniq - uniq[0]) / UTK_CAMERA_HZ
    return Parsed(pos, KINECT_JOINTS, conf, missing, uniq, t, ln[first], UTK_CAMERA_HZ, {"format": "utkinect"})
