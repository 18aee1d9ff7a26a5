"""keyclone.source: skeleton readers (MSR Action3D, UTKinect, CSV), the built-in demonstrator.

Every source yields a ``Skeleton``; ``load(path, fmt="auto", frames=None, max_gap_frames=3)``
picks the reader; a recording longer than ``MAX_FRAMES`` frames is refused.
"""

from .csvsrc import write_csv
from .loader import FORMATS, detect_format, load, parse_frames
from .reader import MAX_FRAMES
from .skeleton import IK_JOINTS, KINECT_JOINTS, Skeleton

__all__ = [
    "DEMO_ACTIONS",
    "FORMATS",
    "IK_JOINTS",
    "KINECT_JOINTS",
    "MAX_FRAMES",
    "Skeleton",
    "demo_action",
    "detect_format",
    "load",
    "parse_frames",
    "write_csv",
]


def __getattr__(name: str):
    # The demonstrator uses the kinematics' forward model; imported on first use so that
    # importing keyclone.source never pulls in keyclone.kinematics (no import cycle).
    if name in ("demo_action", "DEMO_ACTIONS"):
        from . import demonstrator

        return getattr(demonstrator, name)
    raise AttributeError(f"module 'keyclone.source' has no attribute {name!r}")
