"""Depth lifting on synthetic depth images with known geometry (no camera, no SDK)."""

from __future__ import annotations

import numpy as np
import pytest

from keyclone.source.lifting import (
    Intrinsics,
    LiftConfig,
    deproject_optical,
    lift_landmarks,
    optical_to_keyclone,
    robust_depth_m,
)

INTR = Intrinsics(width=640, height=480, fx=600.0, fy=590.0, cx=320.5, cy=239.0)


def project_optical(points: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """Points (..., 3) in optical axes -> pixels (..., 2): the inverse of ``lifting.deproject_optical``."""
    p = np.asarray(points, dtype=np.float64)
    return np.stack([p[..., 0] / p[..., 2] * intr.fx + intr.cx, p[..., 1] / p[..., 2] * intr.fy + intr.cy], axis=-1)


def plane_depth(z_m: float, scale: float = 0.001) -> np.ndarray:
    return np.full((INTR.height, INTR.width), round(z_m / scale), dtype=np.uint16)


def render_spheres(centres_opt: np.ndarray, radius_m: float, background_m: float = 4.0) -> np.ndarray:
    """z16 depth (mm) of spheres in front of a wall, ray-cast per pixel."""
    v, u = np.mgrid[0 : INTR.height, 0 : INTR.width].astype(np.float64)
    d = np.stack([(u - INTR.cx) / INTR.fx, (v - INTR.cy) / INTR.fy, np.ones_like(u)], axis=-1)  # ray with z = 1
    depth = np.full(u.shape, background_m)
    for c in centres_opt:
        a = (d * d).sum(-1)
        b = -2 * (d @ c)
        cc = c @ c - radius_m**2
        disc = b * b - 4 * a * cc
        hit = disc >= 0
        t = np.where(hit, (-b - np.sqrt(np.where(hit, disc, 0))) / (2 * a), np.inf)
        depth = np.where(hit & (t < depth), t, depth)  # t is the z of the hit since the ray has z = 1
    return np.round(depth * 1000).astype(np.uint16)


def test_axes_turn_optical_into_keyclone_frame():
    # a point to the image's right and above the centre, 2 m away
    p = optical_to_keyclone(np.array([0.3, -0.2, 2.0]))
    assert p[0] < 0  # image right = the sensor's right = keyclone -x (x points to the sensor's left)
    assert p[1] > 0  # above the centre = keyclone +y (y up)
    assert p[2] == pytest.approx(2.0)  # still in front of the sensor
    # a rotation, not a mirror: handedness is kept
    m = optical_to_keyclone(np.eye(3))
    assert np.linalg.det(m) == pytest.approx(1.0)


def test_deproject_inverts_project():
    rng = np.random.default_rng(3)
    pts = np.column_stack([rng.uniform(-1, 1, 50), rng.uniform(-1, 1, 50), rng.uniform(0.5, 5, 50)])
    uv = project_optical(pts, INTR)
    back = deproject_optical(uv[:, 0], uv[:, 1], pts[:, 2], INTR)
    np.testing.assert_allclose(back, pts, atol=1e-12)


def test_flat_wall_lifts_to_known_points():
    depth = plane_depth(2.5)
    uv = np.array([[INTR.cx, INTR.cy], [INTR.cx + 120, INTR.cy], [INTR.cx, INTR.cy - 59]])
    pts, conf = lift_landmarks(uv, np.ones(3), depth, INTR)
    np.testing.assert_allclose(pts[0], [0, 0, 2.5], atol=1e-9)
    np.testing.assert_allclose(pts[1], [-120 / 600 * 2.5, 0, 2.5], atol=1e-9)  # right of centre -> -x
    np.testing.assert_allclose(pts[2], [0, 59 / 590 * 2.5, 2.5], atol=1e-9)  # above centre -> +y
    np.testing.assert_allclose(conf, 1.0)


def test_spheres_recovered_from_rendered_depth():
    centres = np.array([[-0.3, -0.2, 2.0], [0.25, 0.1, 2.4], [0.0, 0.35, 1.6]])  # optical axes
    r = 0.06
    depth = render_spheres(centres, r)
    uv = project_optical(centres, INTR)
    pts, conf = lift_landmarks(uv, np.full(3, 0.9), depth, INTR, LiftConfig(depth_offset_m=r))
    expected = optical_to_keyclone(centres)
    np.testing.assert_allclose(pts, expected, atol=0.005)  # mm rounding + curvature over a 5 px window
    np.testing.assert_allclose(conf, 0.9)


def test_zero_holes_are_ignored():
    depth = plane_depth(2.0)
    depth[238:241, 319:322] = 0  # a 3x3 hole of "no reading" at the landmark
    z, frac = robust_depth_m(depth, INTR.cx, INTR.cy)
    assert z == pytest.approx(2.0)
    assert frac == pytest.approx(16 / 25)


def test_edge_outliers_do_not_pull_the_depth():
    depth = plane_depth(2.0)
    depth[:, 322:] = 4000  # the wall behind the arm's edge covers part of the window
    z, _ = robust_depth_m(depth, 320, 240)  # window cols 318..322 -> one of five columns is wall
    assert z == pytest.approx(2.0)
    depth2 = plane_depth(2.0)
    depth2[240, 320] = 1200  # one spike
    assert robust_depth_m(depth2, 320, 240)[0] == pytest.approx(2.0)


def test_no_depth_gives_zero_confidence_and_an_inferred_point():
    depth = plane_depth(3.0)
    depth[100:120, 100:120] = 0  # no reading around the second landmark
    uv = np.array([[320.0, 240.0], [110.0, 110.0]])
    pts, conf = lift_landmarks(uv, np.ones(2), depth, INTR)
    assert conf[0] == pytest.approx(1.0)
    assert conf[1] == 0.0
    assert pts[1, 2] == pytest.approx(3.0)  # kept on its ray at the others' depth
    assert np.isfinite(pts).all()


def test_out_of_range_and_outside_image():
    depth = plane_depth(9.0)  # beyond max_depth_m
    pts, conf = lift_landmarks(np.array([[320.0, 240.0]]), np.ones(1), depth, INTR)
    assert conf[0] == 0 and np.isnan(pts).all()
    depth = plane_depth(2.0)
    uv = np.array([[320.0, 240.0], [-50.0, 240.0], [np.nan, 3.0]])
    pts, conf = lift_landmarks(uv, np.ones(3), depth, INTR)
    assert conf.tolist() == [1.0, 0.0, 0.0]
    assert np.isnan(pts[2]).all()
    # a landmark just past the border still reads the pixels inside its window
    z, frac = robust_depth_m(depth, -1.0, 240.0)
    assert z == pytest.approx(2.0) and frac == pytest.approx(10 / 25)


def test_sparse_support_is_rejected():
    depth = np.zeros((INTR.height, INTR.width), dtype=np.uint16)
    depth[240, 320] = 2000  # one valid pixel of 25
    assert np.isnan(robust_depth_m(depth, 320, 240)[0])
    assert robust_depth_m(depth, 320, 240, LiftConfig(min_valid_fraction=0.04))[0] == pytest.approx(2.0)


def test_depth_scale_and_float_depth():
    depth = np.full((INTR.height, INTR.width), 2.0, dtype=np.float32)  # already metres
    z, _ = robust_depth_m(depth, 10, 10, LiftConfig(depth_scale_m=1.0))
    assert z == pytest.approx(2.0)


@pytest.mark.parametrize(
    "kw",
    [
        dict(window_px=4),
        dict(window_px=0),
        dict(depth_scale_m=0),
        dict(min_depth_m=3, max_depth_m=2),
        dict(outlier_m=0),
        dict(min_valid_fraction=0),
    ],
)
def test_config_validation(kw):
    with pytest.raises(ValueError):
        LiftConfig(**kw)


def test_bad_shapes_are_refused():
    with pytest.raises(ValueError, match="intrinsics"):
        lift_landmarks(np.zeros((1, 2)), np.ones(1), np.zeros((10, 10)), INTR)
    with pytest.raises(ValueError):
        Intrinsics(640, 480, fx=0, fy=1, cx=1, cy=1)
