"""The demo video: the demonstrator's skeleton (left, front view, matplotlib) beside the simulated
robot replaying an action (right: MuJoCo frames from ``robot.render``), written as H.264 MP4 (yuv420p, plays in browsers) with imageio-ffmpeg's ffmpeg.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..source.skeleton import Skeleton

# Bones of the Kinect skeleton (names from source.skeleton.KINECT_JOINTS); missing joints are skipped.
_CHAIN = "hip_center spine shoulder_center head"
_LIMBS = ("shoulder_center shoulder elbow wrist hand", "hip_center hip knee ankle foot")
BONES: tuple[tuple[str, str], ...] = tuple(zip(_CHAIN.split()[:-1], _CHAIN.split()[1:])) + tuple(
    (a if a.endswith("center") else f"{a}_{side}", f"{b}_{side}")
    for limb in _LIMBS
    for side in ("left", "right")
    for a, b in zip(limb.split()[:-1], limb.split()[1:])
)
_ARM_JOINTS = {f"{j}_{side}" for j in ("shoulder", "elbow", "wrist", "hand") for side in ("left", "right")}


class _Canvas:
    """A reusable matplotlib figure rendered to RGB arrays of a fixed size."""

    def __init__(self, width_px: int, height_px: int, dpi: int = 80):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.fig = Figure(figsize=(width_px / dpi, height_px / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_axes([0.02, 0.02, 0.96, 0.88])
        self.size = (height_px, width_px)

    def rgb(self) -> np.ndarray:
        self.canvas.draw()
        a = np.asarray(self.canvas.buffer_rgba())[..., :3]
        h, w = self.size
        return np.ascontiguousarray(a[:h, :w])


class SkeletonPainter:
    """Draws skeleton frames (front view: camera x to the left of the image, y up)."""

    def __init__(self, skel: Skeleton, width_px: int = 480, height_px: int = 400):
        self.skel = skel
        self.cv = _Canvas(width_px, height_px)
        ax = self.cv.ax
        p = skel.positions_m
        ok = np.isfinite(p).all(axis=2)
        xs, ys = -p[..., 0][ok], p[..., 1][ok]  # mirror x: the camera looks at the person
        cx, cy = ((xs.min() + xs.max()) / 2, (ys.min() + ys.max()) / 2) if xs.size else (0.0, 0.0)
        half = max(0.6, 0.55 * max(np.ptp(xs) if xs.size else 1.0, np.ptp(ys) if ys.size else 1.0))
        half *= width_px / height_px if width_px < height_px else 1.0
        aspect = width_px / height_px
        ax.set_xlim(cx - half * aspect, cx + half * aspect)
        ax.set_ylim(cy - half, cy + half)
        ax.set_aspect("equal")
        ax.set_axis_off()
        self.title = ax.set_title("", fontsize=11)
        self.bones = []
        for a, b in BONES:
            if skel.has(a) and skel.has(b):
                arm = a in _ARM_JOINTS and b in _ARM_JOINTS or b in ("shoulder_left", "shoulder_right")
                (line,) = ax.plot(
                    [], [], "-", lw=4 if arm else 3, color="tab:orange" if arm else "0.35", solid_capstyle="round"
                )
                self.bones.append((skel.joint_names.index(a), skel.joint_names.index(b), line))
        (self.dots,) = ax.plot([], [], "o", color="k", ms=4)

    def frame(self, i: int, label: str = "") -> np.ndarray:
        p = self.skel.positions_m[i]
        for a, b, line in self.bones:
            line.set_data([-p[a, 0], -p[b, 0]], [p[a, 1], p[b, 1]])
        self.dots.set_data(-p[:, 0], p[:, 1])
        self.title.set_text(label)
        return self.cv.rgb()


def _fit(img: np.ndarray, h: int, w: int) -> np.ndarray:
    """Pad or crop an RGB image to exactly (h, w) (centred), no resampling."""
    out = np.full((h, w, 3), 255, dtype=np.uint8)
    ih, iw = img.shape[:2]
    sh, sw = min(h, ih), min(w, iw)
    oy, ox = (h - sh) // 2, (w - sw) // 2
    iy, ix = (ih - sh) // 2, (iw - sw) // 2
    out[oy : oy + sh, ox : ox + sw] = img[iy : iy + sh, ix : ix + sw, :3]
    return out


def _label_strip(text: str, width_px: int, height_px: int = 40) -> np.ndarray:
    """A white strip with a centred label (drawn once, stacked over rendered frames)."""
    cv = _Canvas(width_px, height_px)
    cv.ax.set_axis_off()
    cv.ax.set_position([0, 0, 1, 1])
    cv.ax.text(0.5, 0.45, text, ha="center", va="center", fontsize=11, transform=cv.ax.transAxes)
    return cv.rgb()


def write_mp4(frames, out_path: str | Path, fps: float) -> Path:
    """Encode an iterable of equal-size RGB uint8 frames as H.264 MP4 (yuv420p)."""
    import imageio.v2 as imageio

    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    opts = ["-an", "-crf", "26", "-preset", "veryfast", "-movflags", "+faststart"]
    kw = dict(codec="libx264", quality=None, macro_block_size=16, pixelformat="yuv420p", ffmpeg_log_level="error")
    with imageio.get_writer(str(out), fps=fps, output_params=opts, **kw) as w:
        for f in frames:
            w.append_data(np.ascontiguousarray(f, dtype=np.uint8))
    return out


def side_by_side_video(
    skel: Skeleton,
    robot_frames: list,
    out_path: str | Path,
    *,
    fps: float = 15.0,
    panel_w: int = 480,
    panel_h: int = 400,
) -> Path:
    """The side-by-side MP4 at ``fps``: the skeleton (left) and ``robot_frames`` (right, the robot's MuJoCo
    renders at ``fps``); as long as the longer of the two."""
    st = np.asarray(skel.times_s, dtype=np.float64)
    dur = max(float(st[-1]) if len(st) else 0.0, (len(robot_frames) - 1) / fps)
    n = max(1, int(np.floor(dur * fps)) + 1)
    painter = SkeletonPainter(skel, panel_w, panel_h)
    who = "demonstrator" if str(skel.source).startswith("demo") else "person (recording)"
    header = _label_strip("simulated robot (MuJoCo)", panel_w)

    def frames():
        for k in range(n):
            t = k / fps
            i = int(np.clip(np.searchsorted(st, t, side="right") - 1, 0, len(st) - 1))
            left = painter.frame(i, f"{who}  t = {t:5.2f} s")
            img = np.asarray(robot_frames[min(k, len(robot_frames) - 1)], dtype=np.uint8)
            right = _fit(np.concatenate([header, img], axis=0), panel_h, panel_w)
            yield np.concatenate([_fit(left, panel_h, panel_w), right], axis=1)

    return write_mp4(frames(), out_path, fps)
