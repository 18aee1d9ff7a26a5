"""keyclone.source: skeleton readers (MSR Action3D, UTKinect, CSV) and the built-in demonstrator, each yielding
a ``Skeleton``; a recording longer than ``MAX_FRAMES`` frames is refused."""

from .csvsrc import write_csv  # noqa: F401
from .loader import FORMATS, load, parse_frames  # noqa: F401
from .reader import MAX_FRAMES  # noqa: F401
from .skeleton import IK_JOINTS, KINECT_JOINTS, Skeleton  # noqa: F401


def __getattr__(name: str):
    # imported on first use: keyclone.source never pulls in keyclone.kinematics (no import cycle)
    if name in ("demo_action", "DEMO_ACTIONS"):
        from . import demonstrator

        return getattr(demonstrator, name)
    raise AttributeError(f"module 'keyclone.source' has no attribute {name!r}")
