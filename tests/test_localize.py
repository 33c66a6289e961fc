"""Mask + depth -> world centre and points of the largest DBSCAN cluster, and the
rejections."""

import math

import numpy as np
import pytest

from clue_drake.perception.localize import (
    LocalizeParams,
    backproject,
    localize_cluster,
    localize_detections,
    localize_mask,
)
from clue_drake.perception.types import CameraIntrinsics, Detection, Frame

H, W = 120, 160
K = CameraIntrinsics.from_hfov(W, H, math.radians(79))  # principal point (79.5, 59.5)

# Camera at (1, 2, 0.88) looking along world +x: optical z = +x, x = -y, y = -z.
X_WC = np.array([[0, 0, 1, 1.0],
                 [-1, 0, 0, 2.0],
                 [0, -1, 0, 0.88],
                 [0, 0, 0, 1]], dtype=float)


def scene():
    """A box face 2 m ahead filling rows 40..80, cols 60..100 (centred on the optical
    axis), in front of a wall 4.5 m away."""
    depth = np.full((H, W), 4.5, np.float32)
    depth[40:80, 60:100] = 2.0
    return depth


def test_backproject_hand_computed():
    depth = np.zeros((H, W), np.float32)
    depth[59, 79] = 2.0  # half a pixel off the principal point in u and v
    (p,) = backproject(depth, K, X_WC)
    off = 0.5 * 2.0 / K.fx
    np.testing.assert_allclose(p, [1 + 2.0, 2 + off, 0.88 + off], atol=1e-12)


def test_box_face_centre_within_a_cell_despite_a_leaky_mask():
    mask = np.zeros((H, W), bool)
    mask[40:80, 60:112] = True  # 12 columns leak onto the wall 2.5 m behind the face
    centre, why = localize_mask(mask, scene(), K, X_WC)
    assert why == "ok"
    np.testing.assert_allclose(centre, [3.0, 2.0, 0.88], atol=0.05)
    # The leak would drag a plain mean of the points well off the face.
    assert np.linalg.norm(backproject(scene(), K, X_WC, mask).mean(axis=0) - [3, 2, 0.88]) > 0.2


def test_nan_zero_and_inf_depth_ignored():
    depth = scene()
    rng = np.random.default_rng(0)
    rows, cols = rng.integers(40, 80, 300), rng.integers(60, 100, 300)
    depth[rows[:100], cols[:100]] = np.nan
    depth[rows[100:200], cols[100:200]] = 0.0
    depth[rows[200:], cols[200:]] = np.inf
    mask = np.zeros((H, W), bool)
    mask[40:80, 60:100] = True
    centre, why = localize_mask(mask, depth, K, X_WC)
    assert why == "ok" and np.all(np.isfinite(centre))
    np.testing.assert_allclose(centre, [3.0, 2.0, 0.88], atol=0.05)


def test_mask_cut_by_the_border_is_localised_on_its_visible_part():
    # A face 2 m ahead in rows 40..69, columns 0..29, cut by the left border. Eroding
    # by 2 px keeps the border side (OpenCV pads erosion with the maximum): rows 42..67
    # and columns 0..27 remain, 728 pixels; every 2nd row and column is kept (2 =
    # ceil(sqrt(728 / max_points = 400))): rows 42..66, columns 0..26, 13 x 14 = 182.
    # The mean column is 13, 66.5 px left of the principal point (left is world +y,
    # optical x = -y), the mean row 54.
    depth = scene()
    depth[40:70, 0:30] = 2.0
    mask = np.zeros((H, W), bool)
    mask[40:70, 0:30] = True
    centre, points, why = localize_cluster(mask, depth, K, X_WC)
    assert why == "ok"
    np.testing.assert_allclose(centre, [3.0, 2.0 + 66.5 / K.fx * 2.0, 0.88 + (K.cy - 54) / K.fy * 2.0],
                               atol=1e-6)
    # The kept points of the face: x = 3, y from column 26 (79.5 - 26 = 53.5 px left
    # of the principal point) to column 0 (79.5 px).
    assert points.shape == (182, 2) and points.dtype == np.float32
    np.testing.assert_allclose(points[:, 0], 3.0, atol=1e-6)
    np.testing.assert_allclose([points[:, 1].min(), points[:, 1].max()],
                               [2.0 + 53.5 / K.fx * 2.0, 2.0 + 79.5 / K.fx * 2.0], atol=1e-5)


def test_rejections():
    mask = np.zeros((H, W), bool)
    mask[40:80, 60:100] = True
    assert localize_mask(mask, np.full((H, W), 0.3, np.float32), K, X_WC) == (None, "too close")
    assert localize_mask(mask, np.full((H, W), 6.0, np.float32), K, X_WC) == (None, "too far")
    mostly_too_close = scene()
    mostly_too_close[40:80, 60:96] = 0.0  # Drake's "too close" value: no return
    assert localize_mask(mask, mostly_too_close, K, X_WC) == (None, "no depth")
    # 0.8 m away: kept by our 0.5 m minimum, rejected by VLFM's 1 m.
    near = np.full((H, W), 0.8, np.float32)
    assert localize_mask(mask, near, K, X_WC)[1] == "ok"
    assert localize_mask(mask, near, K, X_WC, LocalizeParams(min_distance=1.0))[1] == "too close"
    assert localize_mask(mask, scene(), K, X_WC, LocalizeParams(max_distance=1.5))[1] == "too far"


def test_localize_detections_fills_position_and_reason():
    depth = scene()
    frame = Frame(rgb=np.zeros((H, W, 3), np.uint8), depth=depth, X_WC=X_WC, intrinsics=K)
    good = np.zeros((H, W), bool)
    good[40:80, 60:100] = True
    far = np.zeros((H, W), bool)
    far[0:20, 60:100] = True  # the wall 4.5 m away, beyond max_distance = 4 m
    dets = [Detection("chair", 0.6, (60, 40, 100, 80), good),
            Detection("tv", 0.5, (60, 0, 100, 20), far),
            Detection("bed", 0.4, (60.0, 40.0, 100.0, 80.0))]  # no mask: its box is used
    out = localize_detections(dets, frame, LocalizeParams(max_distance=4.0))
    assert [d.extras["localize"] for d in out] == ["ok", "too far", "ok"]
    np.testing.assert_allclose(out[0].position_W, [3.0, 2.0, 0.88], atol=0.05)
    np.testing.assert_allclose(out[2].position_W, out[0].position_W, atol=1e-9)
    assert out[1].position_W is None and out[1].extras["points_xy"].shape == (0, 2)
    # 36 x 36 px after erosion, 1296 points: every 2nd row and column is kept, the even
    # columns 62..96 of the even rows 42..76, 18 x 18 = 324 points spanning 34 px.
    pts = out[0].extras["points_xy"]
    assert pts.shape == (324, 2)
    assert pts[:, 1].max() - pts[:, 1].min() == pytest.approx(34 * 2.0 / K.fx, abs=1e-5)
    assert dets[0].position_W is None  # inputs are not modified


def test_shape_mismatch_and_bad_params_raise():
    with pytest.raises(ValueError, match="mask shape"):
        localize_mask(np.zeros((10, 10), bool), scene(), K, X_WC)
    with pytest.raises(ValueError, match="dbscan_eps"):
        LocalizeParams(dbscan_eps=0.0)
