"""Headless rendering of the simulated robot (MuJoCo offscreen, ``MUJOCO_GL=egl`` or ``osmesa``): PNG frames and
MP4 video, captured in simulated time, so a video plays at the replay's speed whatever the machine's."""

from __future__ import annotations

import contextlib
import math
import os
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..errors import HardwareError, InputError

os.environ.setdefault("MUJOCO_GL", "egl")


class RenderUnavailable(HardwareError):
    """No OpenGL context could be made (no EGL / OSMesa on this machine)."""


def _renderer(model, width: int, height: int):
    from . import sim

    mujoco = sim.import_mujoco()
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except Exception as e:  # EGL/OSMesa missing or no GPU device
        why = sim.GL_FAILURE or f"MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r}: {e}"
        raise RenderUnavailable(
            f"headless rendering failed ({why}). "
            "Install EGL (apt install libegl1) or OSMesa (apt install libosmesa6 and set MUJOCO_GL=osmesa); "
            "replay itself works without rendering."
        ) from e


class FrameRecorder:
    """Captures frames of a (model, data) at ``fps`` of simulated time into sinks: an MP4 file
    (``open_video``), a directory of PNGs (``open_frames``) and/or, with ``keep``, the list ``kept``.
    ``light``: no multisampling, shadows, reflections or skybox (about 10x faster on software EGL)."""

    PROGRESS_EVERY_S = 3.0  # default wall-clock seconds between two ``progress`` calls

    def __init__(
        self,
        model,
        data,
        width: int = 640,
        height: int = 480,
        camera: str = "oblique",
        fps: float = 30.0,
        *,
        keep: bool = False,
        light: bool = False,
    ) -> None:
        if not (math.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be finite and > 0, got {fps}")
        self.model, self.data = model, data
        self.width, self.height, self.camera, self.fps = int(width), int(height), camera, float(fps)
        if light:
            model.vis.quality.offsamples = 0
        self._r = _renderer(model, self.width, self.height)
        if light:
            from .sim import import_mujoco

            flags = import_mujoco().mjtRndFlag
            for flag in (flags.mjRND_SHADOW, flags.mjRND_REFLECTION, flags.mjRND_SKYBOX):
                self._r.scene.flags[flag] = 0
        self.kept: list[np.ndarray] | None = [] if keep else None
        self._writer = None
        self._frames_dir: Path | None = None
        self._next_t = 0.0
        self.n_frames = 0
        self.progress: Callable[[int, float], None] | None = None  # (frames, simulated s so far), now and then
        self._t_start: float | None = None  # simulated time of the first capture
        self._last_progress = time.monotonic()

    def open_video(self, path: str | Path) -> None:
        import imageio.v2 as imageio

        p = Path(path)
        if p.suffix.lower() != ".mp4":
            raise InputError("the video file must end in .mp4", path=str(p))
        if not p.parent.exists():
            raise InputError(f"folder {p.parent} does not exist: create it first", path=str(p))
        self._writer = imageio.get_writer(
            str(p), fps=self.fps, codec="libx264", quality=7, macro_block_size=16, ffmpeg_log_level="error"
        )

    def open_frames(self, folder: str | Path) -> None:
        d = Path(folder)
        d.mkdir(parents=True, exist_ok=True)
        self._frames_dir = d

    def maybe_capture(self, t_s: float) -> None:
        if self._writer is None and self._frames_dir is None and self.kept is None:
            return
        while t_s + 1e-9 >= self._next_t:
            self.capture()
            self._next_t += 1.0 / self.fps
        if self._t_start is None:
            self._t_start = t_s
        if self.progress is not None and time.monotonic() - self._last_progress >= self.PROGRESS_EVERY_S:
            self._last_progress = time.monotonic()
            self.progress(self.n_frames, t_s - self._t_start)

    def capture(self) -> np.ndarray:
        """One RGB frame (height, width, 3) uint8 of the current state, into the sinks."""
        self._r.update_scene(self.data, camera=self.camera)
        img = self._r.render()
        if self._writer is not None:
            self._writer.append_data(img)
        if self.kept is not None:
            self.kept.append(img.copy())
        if self._frames_dir is not None:
            import imageio.v2 as imageio

            imageio.imwrite(self._frames_dir / f"frame_{self.n_frames:05d}.png", img)
        self.n_frames += 1
        return img

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        self._frames_dir = None
        with contextlib.suppress(Exception):  # the renderer may be gone already
            self._r.close()


def attach_recorder(
    backend,
    *,
    video: str | Path | None = None,
    frames_dir: str | Path | None = None,
    fps: float = 30.0,
    width: int = 640,
    height: int = 480,
    camera: str = "oblique",
    progress: Callable[[int, float], None] | None = None,
) -> FrameRecorder:
    """Start recording a connected SimBackend (frames in simulated time); closed on disconnect.
    ``progress(frames, simulated_s)`` is called every few wall-clock seconds while it records."""
    if getattr(backend, "model", None) is None:
        raise HardwareError("rendering needs the sim backend, connected first (--backend sim)")
    rec = FrameRecorder(backend.model, backend.data, width=width, height=height, camera=camera, fps=fps)
    if video is not None:
        rec.open_video(video)
    if frames_dir is not None:
        rec.open_frames(frames_dir)
    rec._next_t, rec.progress = float(backend.time_s), progress  # the first frame: now
    backend.recorder = rec
    return rec
