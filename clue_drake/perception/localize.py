"""3D localisation of a detection (paper §III-E: "the center of the object point cloud
cluster"; §III-F uses the same point for target candidates).

As VLFM does it: erode the mask (depth at mask edges mixes object and background),
back-project its valid depth pixels to world points through the intrinsics and X_WC,
cluster them with Open3D's DBSCAN (eps 0.2 m), keep the largest cluster and report its
mean. A detection is rejected (no position) when too few pixels carry depth, or when
the centre is nearer than ``min_distance`` or farther than ``max_distance``.

Masks cut by the image border are localised like any other, unlike VLFM, which drops
masks near the left/right border: the centre of the visible part still lies on the
object, which is all that a top-down map, a verification viewpoint or an approach
needs, and the alternative loses big or near objects altogether. A camera 0.88 m up
with a 63 deg vertical FoV cuts every object standing closer than 1.46 m at the bottom
border, and a couch or bed seen from 2 m fills the 79 deg width; in closed-loop runs
nearly every sighting of a couch was such a cut mask. ``extras["points_xy"]`` gives the
cluster's points on the floor plan, so that consumers can tell two partial views of one
large object apart from two objects (their centres may lie the object's size apart,
their points overlap) and can check that a viewpoint's line of sight reaches the
object's seen surface.

``min_distance`` is 0.5 m, not VLFM's 1 m: 0.5 m is the depth sensor's minimum range
(Habitat's 0.5-5.0 m), so anything nearer has no depth anyway, and CLUE's verification
walks up to candidates, where a 1 m cut-off would discard the closest, best views.
Objects so near that most of their mask is under the sensor's range fail the
``min_valid_fraction`` test instead.
"""


import dataclasses
from dataclasses import dataclass

import cv2
import numpy as np
import open3d as o3d

from clue_drake.perception.types import CameraIntrinsics, Detection, Frame

_NO_POINTS = np.zeros((0, 2), np.float32)


@dataclass
class LocalizeParams:
    """Back-projection and clustering of one detection mask."""

    erode_px: int = 2
    """Erosion radius of the mask in pixels before back-projection (0: none)."""
    dbscan_eps: float = 0.2
    """DBSCAN neighbourhood radius in metres (VLFM: 0.2 m)."""
    min_points: int = 10
    """DBSCAN core-point count; a mask with fewer valid depth points is rejected."""
    max_points: int = 400
    """About this many points are kept for DBSCAN (every s-th pixel row and column of
    the mask, unless that would space them more than eps / 2 apart) to bound its
    cost: Open3D's DBSCAN takes ~5 ms on 1000 points of one object and ~1 ms on 400,
    which still space a 2 m couch's visible surface about 7 cm apart."""
    min_valid_fraction: float = 0.25
    """Reject a mask whose pixels carry valid depth less often than this."""
    min_distance: float = 0.5
    """Reject a centre nearer to the camera than this (m); see the module docstring."""
    max_distance: float = 5.0
    """Reject a centre farther than this (m): the depth sensor's maximum range."""

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raise ValueError naming the first bad field (YAML loading skips __post_init__)."""
        if self.erode_px < 0:
            raise ValueError(f"LocalizeParams.erode_px: must be >= 0, got {self.erode_px!r}")
        for name in ("dbscan_eps", "min_points", "max_points", "max_distance"):
            if getattr(self, name) <= 0:
                raise ValueError(f"LocalizeParams.{name}: must be > 0, got {getattr(self, name)!r}")
        if not 0 <= self.min_distance < self.max_distance:
            raise ValueError(f"LocalizeParams.min_distance: must be in [0, max_distance), got "
                             f"{self.min_distance!r}")
        if not 0 <= self.min_valid_fraction <= 1:
            raise ValueError(f"LocalizeParams.min_valid_fraction: must be in [0, 1], got "
                             f"{self.min_valid_fraction!r}")


def _valid_pixels(depth: np.ndarray, mask: np.ndarray | None, stride: int = 1, offset=(0, 0)):
    """(v, u, z, n) of the pixels in ``mask`` (all if None) with a finite, positive
    depth, on every ``stride``-th row and column of the full image (``depth`` and
    ``mask`` start at image pixel ``offset``); n counts the mask pixels looked at."""
    depth = np.asarray(depth).reshape(depth.shape[0], depth.shape[1])
    i0, j0 = (-offset[0]) % stride, (-offset[1]) % stride
    depth = depth[i0::stride, j0::stride]
    if mask is None:
        v, u = np.indices(depth.shape).reshape(2, -1)
        n = depth.size
    else:
        mask = mask[i0::stride, j0::stride]
        v, u = np.nonzero(mask)
        n = len(v)
    z = depth[v, u].astype(np.float64)
    ok = np.isfinite(z) & (z > 0)
    return (v[ok] * stride + i0 + offset[0], u[ok] * stride + j0 + offset[1], z[ok], n)


def _to_world(v, u, z, intrinsics: CameraIntrinsics, X_WC: np.ndarray) -> np.ndarray:
    p_C = np.stack([(u - intrinsics.cx) * z / intrinsics.fx,
                    (v - intrinsics.cy) * z / intrinsics.fy, z], axis=1)
    return p_C @ X_WC[:3, :3].T + X_WC[:3, 3]


def backproject(depth: np.ndarray, intrinsics: CameraIntrinsics, X_WC: np.ndarray,
                mask: np.ndarray | None = None) -> np.ndarray:
    """World points (N, 3) of the pixels in ``mask`` (all pixels if None) whose depth is
    finite and positive (0, NaN and inf mean no return). Depth is z along the optical
    axis, as Drake renders it."""
    v, u, z, _ = _valid_pixels(depth, mask)
    return _to_world(v, u, z, intrinsics, X_WC)


def localize_mask(mask: np.ndarray, depth: np.ndarray, intrinsics: CameraIntrinsics,
                  X_WC: np.ndarray, params: LocalizeParams | None = None
                  ) -> tuple[np.ndarray | None, str]:
    """Centre (3,) in the world of the largest DBSCAN cluster of ``mask``'s depth points,
    and "ok"; or None and why it was rejected ("no depth", "no cluster", "too close",
    "too far"). :func:`localize_cluster` also gives the cluster's points."""
    centre, _, why = localize_cluster(mask, depth, intrinsics, X_WC, params)
    return centre, why


def localize_cluster(mask: np.ndarray, depth: np.ndarray, intrinsics: CameraIntrinsics,
                     X_WC: np.ndarray, params: LocalizeParams | None = None
                     ) -> tuple[np.ndarray | None, float, str]:
    """(centre, points, why): :func:`localize_mask`'s centre and reason, and the xy of
    the cluster's points, (M, 2) float32 (M <= ``max_points``; (0, 2) when rejected)."""
    p = params or LocalizeParams()
    p.validate()
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != depth.shape[:2]:
        raise ValueError(f"localize_mask: mask shape {mask.shape} != depth shape {depth.shape[:2]}")
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if rows.size == 0:
        return None, _NO_POINTS, "no depth"
    # Work on the mask's box, grown so that erosion sees the same neighbours as on the
    # whole image (at the image border the box ends where the image does).
    g = p.erode_px + 1
    r0, c0 = max(rows[0] - g, 0), max(cols[0] - g, 0)
    box = (slice(r0, rows[-1] + g + 1), slice(c0, cols[-1] + g + 1))
    mask = mask[box]
    if p.erode_px > 0:
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * p.erode_px + 1,) * 2)
        eroded = cv2.erode(mask.astype(np.uint8), kernel).astype(bool)
        if eroded.sum() >= p.min_points:  # small masks keep their edges rather than vanish
            mask = eroded
    # Every s-th image row and column only: an even grid (a stride in row-major order
    # would skip whole columns), no coarser than eps / 2 at the mask's depth so that
    # each point keeps its DBSCAN neighbours.
    stride = int(np.ceil(np.sqrt(mask.sum() / p.max_points)))
    v, u, z, n = _valid_pixels(depth[box], mask, stride, (r0, c0))
    if stride > 1 and len(z):
        finest = max(1, int(0.5 * p.dbscan_eps * intrinsics.fx / float(np.median(z))))
        if finest < stride:
            v, u, z, n = _valid_pixels(depth[box], mask, finest, (r0, c0))
    if len(z) < p.min_points or len(z) < p.min_valid_fraction * n:
        return None, _NO_POINTS, "no depth"
    points = _to_world(v, u, z, intrinsics, X_WC)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    labels = np.asarray(cloud.cluster_dbscan(eps=p.dbscan_eps, min_points=p.min_points))
    if not (labels >= 0).any():
        return None, _NO_POINTS, "no cluster"
    cluster = points[labels == np.bincount(labels[labels >= 0]).argmax()]
    centre = cluster.mean(axis=0)
    distance = float(np.linalg.norm(centre - X_WC[:3, 3]))
    if distance < p.min_distance:
        return None, _NO_POINTS, "too close"
    if distance > p.max_distance:
        return None, _NO_POINTS, "too far"
    return centre, cluster[:, :2].astype(np.float32), "ok"


def localize_detections(detections: list[Detection], frame: Frame,
                        params: LocalizeParams | None = None) -> list[Detection]:
    """Copies of ``detections`` with ``position_W`` set (None where rejected),
    ``extras["localize"]`` saying "ok" or why not and ``extras["points_xy"]`` the xy of
    the cluster's points ((M, 2) float32, empty where rejected). A detection without a
    mask uses its box as the mask."""
    out = []
    h, w = frame.depth.shape[:2]
    for det in detections:
        mask = det.mask
        if mask is None:
            mask = np.zeros((h, w), bool)
            x0, y0, x1, y1 = det.box
            rows = slice(max(int(y0), 0), min(int(np.ceil(y1)), h))
            mask[rows, max(int(x0), 0):min(int(np.ceil(x1)), w)] = True
        position, points, why = localize_cluster(mask, frame.depth, frame.intrinsics,
                                                 frame.X_WC, params)
        out.append(dataclasses.replace(det, position_W=position,
                                       extras={**det.extras, "localize": why, "points_xy": points}))
    return out
