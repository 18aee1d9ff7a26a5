"""Lift 2D landmarks to 3D with an aligned depth image and pinhole intrinsics, into keyclone's camera
frame. Pure numpy."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# optical (x right, y down, z forward) -> keyclone (x left, y up, z forward); det = +1
R_KEYCLONE_OPTICAL = np.diag([-1.0, -1.0, 1.0])


def optical_to_keyclone(points: np.ndarray) -> np.ndarray:
    """Points (..., 3) in optical camera axes -> keyclone camera axes (a rotation, not a mirror)."""
    p = np.asarray(points, dtype=np.float64)
    return p @ R_KEYCLONE_OPTICAL.T


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of the image the landmarks and the aligned depth live on."""

    width: int  # image width in pixels
    height: int  # image height in pixels
    fx: float  # focal length along u, pixels
    fy: float  # focal length along v, pixels
    cx: float  # principal point u, pixels (pixel centres at integer coordinates)
    cy: float  # principal point v, pixels

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"image size must be positive, got {self.width}x{self.height}")
        if not (self.fx > 0 and self.fy > 0 and np.isfinite([self.fx, self.fy, self.cx, self.cy]).all()):
            raise ValueError(f"fx, fy must be positive focal lengths in pixels and cx, cy finite, got {self}")


@dataclass(frozen=True)
class LiftConfig:
    """How depth is read around each landmark."""

    window_px: int = 5  # side of the square window sampled around a landmark (odd)
    depth_scale_m: float = 0.001  # metres per depth unit (RealSense z16 default: 1 mm)
    min_depth_m: float = 0.2  # nearer readings are rejected (sensor minimum range)
    max_depth_m: float = 6.0  # farther readings are rejected (background / noise)
    outlier_m: float = 0.10  # samples farther than this from the window median are dropped
    min_valid_fraction: float = 0.2  # below this share of valid samples the joint has no depth
    depth_offset_m: float = 0.0  # added to the surface depth (a joint centre lies behind the skin)

    def __post_init__(self) -> None:
        if self.window_px < 1 or self.window_px % 2 == 0:
            raise ValueError(f"window_px must be an odd number >= 1, got {self.window_px}")
        if not self.depth_scale_m > 0:
            raise ValueError(f"depth_scale_m must be > 0, got {self.depth_scale_m}")
        if not 0 <= self.min_depth_m < self.max_depth_m:
            raise ValueError(f"need 0 <= min_depth_m < max_depth_m, got {self.min_depth_m}, {self.max_depth_m}")
        if not self.outlier_m > 0:
            raise ValueError(f"outlier_m must be > 0, got {self.outlier_m}")
        if not 0 < self.min_valid_fraction <= 1:
            raise ValueError(f"min_valid_fraction must be in (0, 1], got {self.min_valid_fraction}")
        if not np.isfinite(self.depth_offset_m):
            raise ValueError(f"depth_offset_m must be finite, got {self.depth_offset_m}")


def robust_depth_m(depth: np.ndarray, u: float, v: float, cfg: LiftConfig = LiftConfig()) -> tuple[float, float]:
    """Depth in metres at pixel (u, v) and the share of the window that supported it, (nan, 0.0) when none:
    the median of the window (clipped to the image) once zeros, readings outside [min_depth_m, max_depth_m]
    and samples farther than ``outlier_m`` from the median (an edge straddling person and wall) are gone."""
    h, w = depth.shape
    if not (np.isfinite(u) and np.isfinite(v)):
        return float("nan"), 0.0
    iu, iv = int(round(u)), int(round(v))
    r = cfg.window_px // 2
    u0, u1 = max(iu - r, 0), min(iu + r + 1, w)
    v0, v1 = max(iv - r, 0), min(iv + r + 1, h)
    if u0 >= u1 or v0 >= v1:  # the landmark lies outside the image
        return float("nan"), 0.0
    patch = depth[v0:v1, u0:u1].astype(np.float64).ravel() * cfg.depth_scale_m
    n_window = cfg.window_px * cfg.window_px
    ok = np.isfinite(patch) & (patch >= cfg.min_depth_m) & (patch <= cfg.max_depth_m) & (patch > 0)
    vals = patch[ok]
    if vals.size == 0:
        return float("nan"), 0.0
    med = float(np.median(vals))
    vals = vals[np.abs(vals - med) <= cfg.outlier_m]
    frac = vals.size / n_window
    if frac < cfg.min_valid_fraction:
        return float("nan"), 0.0
    return float(np.median(vals)), float(frac)


def deproject_optical(u: np.ndarray, v: np.ndarray, z_m: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """Pixels and depths -> points (..., 3) in optical axes (x right, y down, z forward), metres; lens
    distortion is not modelled (a few mm at body scale for RealSense colour streams)."""
    u = np.asarray(u, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    z = np.asarray(z_m, dtype=np.float64)
    x = (u - intr.cx) / intr.fx * z
    y = (v - intr.cy) / intr.fy * z
    return np.stack([x, y, z], axis=-1)


def lift_landmarks(
    uv_px: np.ndarray,
    confidence: np.ndarray,
    depth: np.ndarray,
    intr: Intrinsics,
    cfg: LiftConfig = LiftConfig(),
) -> tuple[np.ndarray, np.ndarray]:
    """2D landmarks (N, 2) pixels + confidence (N,) on the image ``depth`` (``cfg.depth_scale_m`` units) is
    aligned to -> keyclone points (N, 3) and confidence (N,); a landmark without depth sits on its pixel ray
    at the others' median depth with confidence 0 (docs/camera.md); none with depth: all NaN."""
    uv = np.asarray(uv_px, dtype=np.float64)
    conf = np.asarray(confidence, dtype=np.float64)
    if uv.ndim != 2 or uv.shape[1] != 2:
        raise ValueError(f"uv_px must be (N, 2), got {uv.shape}")
    if conf.shape != (uv.shape[0],):
        raise ValueError(f"confidence must be ({uv.shape[0]},), got {conf.shape}")
    depth = np.asarray(depth)
    if depth.shape != (intr.height, intr.width):
        raise ValueError(f"depth image is {depth.shape} but the intrinsics say {(intr.height, intr.width)}")
    n = uv.shape[0]
    z = np.full(n, np.nan)
    support = np.zeros(n)
    for k in range(n):
        z[k], support[k] = robust_depth_m(depth, uv[k, 0], uv[k, 1], cfg)
    have = np.isfinite(z)
    out_conf = np.where(
        have, np.clip(conf, 0.0, 1.0) * np.minimum(1.0, support / max(cfg.min_valid_fraction, 0.5)), 0.0
    )
    if not have.any():
        return np.full((n, 3), np.nan), np.zeros(n)
    z = np.where(have, z + cfg.depth_offset_m, float(np.median(z[have])) + cfg.depth_offset_m)
    pts = deproject_optical(uv[:, 0], uv[:, 1], z, intr)
    bad_uv = ~np.isfinite(uv).all(axis=1)
    pts[bad_uv] = np.nan
    out_conf[bad_uv] = 0.0
    return optical_to_keyclone(pts), out_conf
