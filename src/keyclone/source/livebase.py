"""The types every live source shares, and :func:`require`, the one way they import their optional packages."""

from __future__ import annotations

import importlib
from collections.abc import Iterator
from dataclasses import dataclass
from types import ModuleType

import numpy as np

from ..errors import KeycloneError

_EXTRA_HINT = {
    "camera": "pip install keyclone[camera] / make camera",
    "realsense": "pip install keyclone[realsense] (and the camera extra: make camera)",
}


class MissingExtraError(KeycloneError):
    """An optional dependency of a live source is not installed (names the extra)."""


def require(module: str, extra: str) -> ModuleType:
    """Import an optional dependency, or raise an error naming the extra that provides it."""
    try:
        return importlib.import_module(module)
    except ImportError as e:
        raise MissingExtraError(
            f"the live {extra} source needs the Python package '{module}', which is not installed here "
            f"({type(e).__name__}: {e}); install the extra: {_EXTRA_HINT[extra]}"
        ) from e


@dataclass(frozen=True)
class LiveFrame:
    """One live skeleton frame."""

    t_s: float  # seconds from the source's first captured frame
    positions_m: np.ndarray  # (J, 3) metres, keyclone camera frame, J = len(source.joint_names)
    confidence: np.ndarray  # (J,) in [0, 1]; 0 = no measurement (position inferred or NaN)
    image_rgb: np.ndarray | None = None  # (H, W, 3) uint8 colour image, only when asked for (preview)
    pixels: np.ndarray | None = None  # (J, 2) joint pixels on image_rgb (u right, v down), with the image


class LiveSource:
    """A context manager whose ``frames()`` yields :class:`LiveFrame` in capture order; idempotent open/close."""

    spec: str = ""
    joint_names: tuple[str, ...] = ()
    rate_hz: float = 0.0

    def __enter__(self) -> LiveSource:
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def open(self) -> None:
        pass

    def close(self) -> None:
        pass

    def frames(self) -> Iterator[LiveFrame]:
        raise NotImplementedError


@dataclass(frozen=True)
class SourceSpec:
    """A parsed ``--source`` value."""

    kind: str  # "camera" | "video" | "realsense" | "file" | "demo"
    arg: str  # device index, path or serial ("" when absent)
