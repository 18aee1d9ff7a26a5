"""MSR Action3D ``*_skeleton3D.txt`` reader (real-world coordinates version): 4 numbers a row (``x y z
c``, metres, Kinect camera frame, ``c`` = tracking confidence), 20 rows a frame in ``MSR_JOINT_ORDER`` (the
dataset README's), 15 Hz; ``frame_ids`` are the 0-based frame numbers. A non-numeric, NaN, short or
truncated row is an ``InputError`` naming the file and the line.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError
from .reader import Parsed, read_text, rows_to_array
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


def parse_msr_lines(lines: list[str], path: Path | str) -> tuple[np.ndarray, np.ndarray]:
    """Lines -> ``(rows (n, 4) float64, line number of each row)``; blank lines are skipped."""
    rows: list[list[str]] = []
    linenos: list[int] = []
    for i, line in enumerate(lines, 1):
        tok = line.split()
        if not tok:
            continue
        if len(tok) != 4:
            raise InputError(
                f"expected 4 numbers 'x y z confidence' on each row of an MSR skeleton file, found {len(tok)}",
                path=str(path),
                line=i,
            )
        rows.append(tok)
        linenos.append(i)
    arr = rows_to_array(rows, linenos, path)
    return arr, np.asarray(linenos, dtype=np.int64)


def read_msr(path: Path) -> Parsed:
    """Read one MSR Action3D skeleton file (see the module docstring)."""
    path = Path(path)
    arr, linenos = parse_msr_lines(read_text(path), path)
    n = arr.shape[0]
    if n % N_MSR_JOINTS:
        k = n % N_MSR_JOINTS
        raise InputError(
            f"file truncated: the last frame has {k} of {N_MSR_JOINTS} joint rows "
            f"({n} rows in all, not a multiple of {N_MSR_JOINTS})",
            path=str(path),
            line=int(linenos[n - k]),
        )
    nf = n // N_MSR_JOINTS
    a = arr.reshape(nf, N_MSR_JOINTS, 4)[:, _TO_KINECT, :]
    pos = a[:, :, :3]
    missing = np.all(pos == 0.0, axis=2)
    ids = np.arange(nf, dtype=np.int64)
    lines = linenos[::N_MSR_JOINTS]  # each frame's first line
    return Parsed(
        pos, KINECT_JOINTS, a[:, :, 3], missing, ids, ids / MSR_RATE_HZ, lines, MSR_RATE_HZ, {"format": "msr"}
    )
