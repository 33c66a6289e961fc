"""3D localisation of a detection (paper §III-E: "the center of the object point cloud
cluster"; §III-F uses the same point for target candidates).

As VLFM does it: erode the mask (depth at mask edges mixes object and background),
back-project its valid depth pixels to world points through the intrinsics and X_WC,
cluster them with Open3D's DBSCAN (eps 0.2 m), keep the largest cluster and report its
mean. A detection is rejected (no position) when its mask touches the image edge (the
object is cut, its centre unknown), when too few pixels carry depth, or when the centre
is nearer than ``min_distance`` or farther than ``max_distance``.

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


@dataclass
class LocalizeParams:
    """Back-projection and clustering of one detection mask."""

    erode_px: int = 2
    """Erosion radius of the mask in pixels before back-projection (0: none)."""
    dbscan_eps: float = 0.2
    """DBSCAN neighbourhood radius in metres (VLFM: 0.2 m)."""
    min_points: int = 10
    """DBSCAN core-point count; a mask with fewer valid depth points is rejected."""
    max_points: int = 1000
    """Points kept for DBSCAN (an even stride over the mask) to bound its cost."""
    min_valid_fraction: float = 0.25
    """Reject a mask whose pixels carry valid depth less often than this."""
    min_distance: float = 0.5
    """Reject a centre nearer to the camera than this (m); see the module docstring."""
    max_distance: float = 5.0
    """Reject a centre farther than this (m): the depth sensor's maximum range."""
    edge_margin_px: int = 1
    """A mask with a pixel within this many pixels of the image border is edge-cut."""

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raise ValueError naming the first bad field (YAML loading skips __post_init__)."""
        for name in ("erode_px", "edge_margin_px"):
            if getattr(self, name) < 0:
                raise ValueError(f"LocalizeParams.{name}: must be >= 0, got {getattr(self, name)!r}")
        for name in ("dbscan_eps", "min_points", "max_points", "max_distance"):
            if getattr(self, name) <= 0:
                raise ValueError(f"LocalizeParams.{name}: must be > 0, got {getattr(self, name)!r}")
        if not 0 <= self.min_distance < self.max_distance:
            raise ValueError(f"LocalizeParams.min_distance: must be in [0, max_distance), got "
                             f"{self.min_distance!r}")
        if not 0 <= self.min_valid_fraction <= 1:
            raise ValueError(f"LocalizeParams.min_valid_fraction: must be in [0, 1], got "
                             f"{self.min_valid_fraction!r}")


def backproject(depth: np.ndarray, intrinsics: CameraIntrinsics, X_WC: np.ndarray,
                mask: np.ndarray | None = None) -> np.ndarray:
    """World points (N, 3) of the pixels in ``mask`` (all pixels if None) whose depth is
    finite and positive (0, NaN and inf mean no return). Depth is z along the optical
    axis, as Drake renders it."""
    depth = np.asarray(depth, dtype=np.float64).reshape(depth.shape[0], depth.shape[1])
    valid = np.isfinite(depth) & (depth > 0)
    if mask is not None:
        valid &= mask
    v, u = np.nonzero(valid)
    z = depth[v, u]
    p_C = np.stack([(u - intrinsics.cx) * z / intrinsics.fx,
                    (v - intrinsics.cy) * z / intrinsics.fy, z], axis=1)
    return p_C @ X_WC[:3, :3].T + X_WC[:3, 3]


def touches_edge(mask: np.ndarray, margin_px: int) -> bool:
    """Whether ``mask`` has a pixel within ``margin_px`` of the image border."""
    m = max(margin_px, 0)
    if m == 0:
        return False
    return bool(mask[:m].any() or mask[-m:].any() or mask[:, :m].any() or mask[:, -m:].any())


def localize_mask(mask: np.ndarray, depth: np.ndarray, intrinsics: CameraIntrinsics,
                  X_WC: np.ndarray, params: LocalizeParams | None = None
                  ) -> tuple[np.ndarray | None, str]:
    """Centre (3,) in the world of the largest DBSCAN cluster of ``mask``'s depth points,
    and "ok"; or None and why it was rejected ("edge", "no depth", "no cluster",
    "too close", "too far")."""
    p = params or LocalizeParams()
    p.validate()
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != depth.shape[:2]:
        raise ValueError(f"localize_mask: mask shape {mask.shape} != depth shape {depth.shape[:2]}")
    if touches_edge(mask, p.edge_margin_px):
        return None, "edge"
    if p.erode_px > 0:
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * p.erode_px + 1,) * 2)
        eroded = cv2.erode(mask.astype(np.uint8), kernel).astype(bool)
        if eroded.sum() >= p.min_points:  # small masks keep their edges rather than vanish
            mask = eroded
    points = backproject(depth, intrinsics, X_WC, mask)
    if len(points) < p.min_points or len(points) < p.min_valid_fraction * mask.sum():
        return None, "no depth"
    if len(points) > p.max_points:
        points = points[:: -(-len(points) // p.max_points)]
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    labels = np.asarray(cloud.cluster_dbscan(eps=p.dbscan_eps, min_points=p.min_points))
    if not (labels >= 0).any():
        return None, "no cluster"
    largest = np.bincount(labels[labels >= 0]).argmax()
    centre = points[labels == largest].mean(axis=0)
    distance = float(np.linalg.norm(centre - X_WC[:3, 3]))
    if distance < p.min_distance:
        return None, "too close"
    if distance > p.max_distance:
        return None, "too far"
    return centre, "ok"


def localize_detections(detections: list[Detection], frame: Frame,
                        params: LocalizeParams | None = None) -> list[Detection]:
    """Copies of ``detections`` with ``position_W`` set (None where rejected) and
    ``extras["localize"]`` saying "ok" or why not. A detection without a mask uses its
    box as the mask."""
    out = []
    h, w = frame.depth.shape[:2]
    for det in detections:
        mask = det.mask
        if mask is None:
            mask = np.zeros((h, w), bool)
            x0, y0, x1, y1 = det.box
            rows = slice(max(int(y0), 0), min(int(np.ceil(y1)), h))
            mask[rows, max(int(x0), 0):min(int(np.ceil(x1)), w)] = True
        position, why = localize_mask(mask, frame.depth, frame.intrinsics, frame.X_WC, params)
        out.append(dataclasses.replace(det, position_W=position,
                                       extras={**det.extras, "localize": why}))
    return out
