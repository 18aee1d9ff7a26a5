"""MSR Action3D ``*_skeleton3D.txt`` reader: ``x y z c`` rows, 20 a frame, 15 Hz; frame ids are the 0-based
frame numbers. Bad input is an ``InputError`` naming the file and line."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from ..errors import InputError
from .reader import Parsed, refuse, table
from .skeleton import KINECT_JOINTS

MSR_RATE_HZ = 15.0
MSR_JOINT_ORDER: tuple[str, ...] = tuple(
    "shoulder_left shoulder_right shoulder_center spine hip_left hip_right hip_center elbow_left elbow_right "
    "wrist_left wrist_right hand_left hand_right knee_left knee_right ankle_left ankle_right foot_left foot_right "
    "head".split()
)
N_MSR_JOINTS = len(MSR_JOINT_ORDER)
# Row of each KINECT_JOINTS joint in an MSR frame (0-based).
_TO_KINECT = np.array([MSR_JOINT_ORDER.index(n) for n in KINECT_JOINTS])


def _rows(lines: Iterable[tuple[int, str]], path: str):
    for i, line in lines:
        if tok := line.split():
            if len(tok) != 4:
                msg = f"expected 4 numbers 'x y z confidence' on each row of an MSR skeleton file, found {len(tok)}"
                raise InputError(msg, path=path, line=i)
            yield i, tok


def read_msr(lines: Iterable[tuple[int, str]], path: str) -> Parsed:
    """Read one MSR Action3D skeleton file's ``(line number, text)`` lines (see the module docstring)."""
    arr, _, linenos = table(_rows(lines, path), path, N_MSR_JOINTS)
    n = arr.shape[0]
    if n % N_MSR_JOINTS:
        k = n % N_MSR_JOINTS
        raise InputError(
            f"file truncated: the last frame has {k} of {N_MSR_JOINTS} joint rows "
            f"({n} rows in all, not a multiple of {N_MSR_JOINTS})",
            path=path,
            line=int(linenos[n - k]),
        )
    off = ~((arr[:, 3] >= 0.0) & (arr[:, 3] <= 1.0))
    refuse(off, linenos, path, lambda k: f"confidence {arr[k, 3]:g} outside [0, 1]")
    nf = n // N_MSR_JOINTS
    a = arr.reshape(nf, N_MSR_JOINTS, 4)[:, _TO_KINECT, :]
    pos = a[:, :, :3]
    missing = np.all(pos == 0.0, axis=2)
    ids = np.arange(nf, dtype=np.int64)
    lines = linenos[::N_MSR_JOINTS]  # each frame's first line
    return Parsed(
        pos, KINECT_JOINTS, a[:, :, 3], missing, ids, ids / MSR_RATE_HZ, lines, MSR_RATE_HZ, {"format": "msr"}
    )
