"""MSR Action3D ``*_skeleton3D.txt`` reader (real-world coordinates version).

For: parsing the 4-numbers-a-row, 20-rows-a-frame format (``x y z c``, metres, Kinect
camera frame, ``c`` = tracking confidence) into a ``Skeleton`` at 15 Hz, joints renamed
to the Kinect SDK names and reordered into ``KINECT_JOINTS`` order.
Must never: accept a non-numeric, NaN, short or truncated row silently; every such
row is an ``InputError`` naming the file and the line.

Joint rows within a frame (1-based), per the dataset README:
1 shoulder_left, 2 shoulder_right, 3 shoulder_center, 4 spine, 5 hip_left,
6 hip_right, 7 hip_center, 8 elbow_left, 9 elbow_right, 10 wrist_left,
11 wrist_right, 12 hand_left, 13 hand_right, 14 knee_left, 15 knee_right,
16 ankle_left, 17 ankle_right, 18 foot_left, 19 foot_right, 20 head.
``frame_ids`` are the 0-based frame numbers in the file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError
from .reader import finish, read_text, rows_to_array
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
    path = Path(path)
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


def read_msr(path: Path | str, frames: tuple[int, int] | None = None, max_gap_frames: int = 3):
    """Read one MSR Action3D skeleton file (see the module docstring and ``loader.finish``)."""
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
    return finish(
        path=path,
        positions_m=pos,
        joint_names=KINECT_JOINTS,
        confidence=a[:, :, 3],
        missing=missing,
        frame_ids=ids,
        times_s=ids / MSR_RATE_HZ,
        lines=linenos[::N_MSR_JOINTS],
        rate_hz=MSR_RATE_HZ,
        frames=frames,
        max_gap_frames=max_gap_frames,
        meta={"format": "msr"},
    )
