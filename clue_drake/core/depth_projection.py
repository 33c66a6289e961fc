"""Depth image -> world points -> what one frame shows on the top-down grid (paper
§III-B, the input of M_geo and of the value maps of §III-C/D).

One depth frame gives, on a window of the map grid:

- obstacle cells: cells holding a depth point whose world height lies in the obstacle
  height band;
- visible cells: what the camera actually saw, i.e. inside the horizontal FoV, up to the
  first obstacle along each image column and never past the farthest valid return of
  that column (so never past ``max_depth``). Built as the 2D polygon camera -> end of
  each column's ray and filled with ``cv2.fillPoly``;
- each cell's angle theta from the optical axis in the ground plane, the theta of the
  confidence of eq. (1).

Depth values of 0 (too close), NaN, inf (too far) or outside [min_depth, max_depth]
are no returns: not obstacles and not seen. A column with no valid return sees nothing.

Heights are world z with the floor at z = 0. The columns-are-vertical-planes reading
assumes a camera with no roll (true for the Jackal's level camera and for Habitat's).

Only every n-th column is projected (the last one always, so the FoV keeps its
edge), n the largest stride that keeps neighbouring projected columns within
``max_point_spacing`` of each other at ``max_depth``: for Habitat's 640-wide 79 deg
camera columns lie 1.3 cm apart at 5 m, so n = 2 puts a point at least every 2.6 cm
across the view, about half a 5 cm cell, for half the work; on frames of a real
episode a frame loses 6 % of its obstacle cells (far walls seen at a grazing angle,
seen again from nearer), the map built from 9 frames 1 %, and < 1 % of the visible
cells change. Rows are all kept: a table
top seen from 0.88 m up lies at a grazing angle, its rows already ~20 cm apart at 3 m,
and skipping every other row lost 18 % of the obstacle cells.
"""

# No `from __future__ import annotations`: yaml_load_typed needs real field types.
from dataclasses import dataclass, field

import cv2
import numpy as np

from clue_drake.core.grid import GridSpec
from clue_drake.perception.types import CameraIntrinsics
from clue_drake.util.scratch import Scratch

_SHIFT = 4  # fillPoly sub-cell precision: vertices in 1/16 of a cell


@dataclass
class MappingParams:
    """Geometry of the maps and of the depth projection (paper §III-B).

    ``obstacle_height_band`` [m, world z]: 0.10-1.5 m for the Jackal with its camera at
    0.88 m, as VLFM's real robot. The lower bound sits under the lowest obstacle
    ProcTHOR puts on the floor (a dog bed 0.11 m high, which the ground truth and the
    base's collisions count; at 0.15 the map took it for floor and the robot drove into
    it, docs/verification.md, "The map's lowest obstacles") and above depth noise on the
    floor (under 1 cm of height at 5 m for the Kinect-like noise, whose error lies along
    the shallow ray); the upper bound is well above the camera mast so a table top or
    shelf the mast would hit is an obstacle, and ceiling lamps are not. (VLFM's Habitat
    run: 0.61-0.88 m.)
    """

    resolution: float = 0.05  # map cell size [m] (VLFM, ApexNav)
    size_m: float = 30.0  # side of the square map [m]
    obstacle_height_band: list[float] = field(default_factory=lambda: [0.10, 1.5])
    agent_radius: float = 0.18  # robot radius [m] for obstacle inflation (VLFM, Habitat)
    min_depth: float = 0.5  # valid depth range [m] (Habitat ObjectNav: 0.5-5.0)
    max_depth: float = 5.0
    # Shortest frontier segment kept, as arc length [m]: drops the few-cell slivers a
    # cone edge leaves, keeps the ~0.44 m of a 0.8 m door less two agent radii.
    min_frontier_size: float = 0.3
    # Spacing [m] at max_depth of the depth columns projected (module docstring); 0: all.
    max_point_spacing: float = 0.03
    frontier_rule: str = "clue"
    """"clue" (M_geo's navigable boundary, clue_drake.core.geometric_map) or "vlfm"
    (VLFM's obstacle map and frontier_exploration's detection, clue_drake.core.peer_maps)."""
    inflation_square_cells: int = 7
    """"vlfm" rule: obstacles grow by this odd square (VLFM: 2 x 0.18 m x 20 px/m -> 7)."""
    min_unexplored_area: float = 1.5
    """"vlfm" rule: unexplored navigable pockets smaller than this [m^2] count as explored."""
    value_cone: str = "first_obstacle"
    """Where each column's value-map ray ends: "first_obstacle" (the seen floor, as for
    M_geo) or "max_depth" (VLFM: the column's farthest return, through obstacles)."""
    column_angles: str = "pinhole"
    """Value-map column bearings: "pinhole" (atan((u - cx)/fx)) or "linspace" (VLFM:
    evenly spaced over the FoV)."""

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raises ValueError naming a bad field. Run on construction and again by each
        consumer, since ``yaml_load_typed`` sets fields after construction."""
        if len(self.obstacle_height_band) != 2 or not (
                self.obstacle_height_band[0] < self.obstacle_height_band[1]):
            raise ValueError(
                f"MappingParams.obstacle_height_band must be [low, high] with low < high, "
                f"got {self.obstacle_height_band}")
        if not 0 <= self.min_depth < self.max_depth:
            raise ValueError(f"MappingParams: need 0 <= min_depth < max_depth, got "
                             f"{self.min_depth}, {self.max_depth}")
        for name in ("resolution", "size_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"MappingParams.{name} must be > 0, got {getattr(self, name)}")
        for name in ("agent_radius", "min_frontier_size"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"MappingParams.{name} must be >= 0, got {getattr(self, name)}")
        if not self.max_point_spacing >= 0:
            raise ValueError(f"MappingParams.max_point_spacing must be >= 0, got {self.max_point_spacing}")
        for name, allowed in (("frontier_rule", ("clue", "vlfm")), ("value_cone", ("first_obstacle", "max_depth")),
                              ("column_angles", ("pinhole", "linspace"))):
            if getattr(self, name) not in allowed:
                raise ValueError(f"MappingParams.{name} must be one of {allowed}, got {getattr(self, name)!r}")
        if self.inflation_square_cells < 1 or self.inflation_square_cells % 2 == 0:
            raise ValueError(f"MappingParams.inflation_square_cells must be odd and >= 1, "
                             f"got {self.inflation_square_cells}")
        if not self.min_unexplored_area >= 0:
            raise ValueError(f"MappingParams.min_unexplored_area must be >= 0, got {self.min_unexplored_area}")

    def grid_spec(self, center_xy=(0.0, 0.0)) -> GridSpec:
        """The map's grid, centred on ``center_xy`` (a build-time value: the episode's
        start)."""
        self.validate()
        return GridSpec.centered(center_xy, self.size_m, self.resolution)


@dataclass(frozen=True)
class FrameProjection:
    """What one depth frame shows, on the window ``rows x cols`` of ``spec`` whose
    lower-left cell is ``(row0, col0)``; every array below has the window's shape.

    ``visible``: cells seen this frame; ``theta``: each cell's angle [rad] between its
    ray from the camera and the optical axis, in the ground plane; ``obstacles``: cells
    holding a depth point in the height band; ``hfov``: the camera's horizontal FoV;
    ``value_visible``: the cells the value maps take this frame's scores into where
    they differ from ``visible`` (``MappingParams.value_cone``/``column_angles``), else
    None.
    """

    spec: GridSpec
    row0: int
    col0: int
    visible: np.ndarray
    theta: np.ndarray
    obstacles: np.ndarray
    camera_xy: np.ndarray
    yaw: float
    hfov: float
    value_visible: np.ndarray | None = None

    @property
    def window(self) -> tuple[slice, slice]:
        """Slices of the full grid covered by the arrays."""
        rows, cols = self.visible.shape
        return (slice(self.row0, self.row0 + rows), slice(self.col0, self.col0 + cols))

    def full(self, window_array: np.ndarray, fill=0) -> np.ndarray:
        """``window_array`` pasted into a full-grid array (for tests and drawing)."""
        out = np.full(self.spec.shape, fill, dtype=window_array.dtype)
        out[self.window] = window_array
        return out


def valid_depth(depth: np.ndarray, min_depth: float, max_depth: float) -> np.ndarray:
    """True where ``depth`` is a real return: finite and in [min_depth, max_depth].
    (NaN and inf compare False, so 0, NaN and +-inf all come out invalid.)"""
    return (depth >= min_depth) & (depth <= max_depth)


def depth_to_world(depth: np.ndarray, X_WC: np.ndarray,
                   intrinsics: CameraIntrinsics) -> np.ndarray:
    """World points (H, W, 3) float32 of a depth image (metres along the optical axis,
    Drake's depth convention) seen from camera pose ``X_WC`` (4x4, optical frame x right,
    y down, z forward). Pixels without a valid depth give non-finite or meaningless
    points: mask them with :func:`valid_depth`."""
    depth = _check_depth(depth, intrinsics)
    X_WC = _check_pose(X_WC)
    comps = _world_components(np.nan_to_num(depth, nan=0.0, posinf=0.0, neginf=0.0),
                              X_WC, intrinsics, np.arange(intrinsics.width), np.arange(intrinsics.height))
    return np.stack(comps, axis=-1)


def project_depth(depth: np.ndarray, X_WC: np.ndarray, intrinsics: CameraIntrinsics,
                  spec: GridSpec, params: MappingParams, scratch: Scratch | None = None) -> FrameProjection:
    """Obstacle cells, visible cells and theta of one depth frame on ``spec``.

    The window is the bounding box of the camera, the visible polygon and the obstacle
    cells, clipped to the grid, so later stages update only those cells. ``scratch``:
    the image-size work arrays to reuse from frame to frame (the projection holds none).
    """
    depth = _check_depth(depth, intrinsics)
    X_WC = _check_pose(X_WC)
    work = scratch or Scratch()
    R, cam = X_WC[:3, :3], X_WC[:3, 3]
    axis_xy = R[:2, 2]
    if np.hypot(*axis_xy) < 1e-6:
        raise ValueError("project_depth: the optical axis is vertical; a top-down map "
                         "needs a camera that looks sideways")
    yaw = float(np.arctan2(axis_xy[1], axis_xy[0]))

    s = pixel_stride(intrinsics, params)
    u = np.unique(np.r_[np.arange(0, intrinsics.width, s), intrinsics.width - 1])
    v = np.arange(intrinsics.height)
    shape = (len(v), len(u))
    # The work arrays are written whole, in place, with the operations (and float32
    # rounding) of the plain expressions in the comments: the same bits.
    depth = np.take(depth, u, axis=1, out=work.get("depth", shape, np.float32), mode="clip")  # depth[:, u]
    valid = np.greater_equal(depth, params.min_depth, out=work.get("valid", shape, bool))
    valid &= np.less_equal(depth, params.max_depth, out=work.get("band", shape, bool))  # valid_depth()
    z = work.get("z", shape, np.float32)  # np.where(valid, depth, 0)
    np.copyto(z, depth)
    np.copyto(z, np.float32(0), where=np.logical_not(valid, out=work.get("band", shape, bool)))
    X, Y, Z = _world_components(z, X_WC, intrinsics, u, v, work)
    dx = np.subtract(X, np.float32(cam[0]), out=work.get("dx", shape, np.float32))
    dy = np.subtract(Y, np.float32(cam[1]), out=work.get("dy", shape, np.float32))
    # d2 = dx * dx + dy * dy: squared horizontal range; sqrt only per column below
    d2 = np.add(np.square(dx, out=dx), np.square(dy, out=dy), out=dx)
    lo, hi = params.obstacle_height_band
    band = np.greater_equal(Z, lo, out=work.get("band", shape, bool))
    band &= valid
    band &= np.less_equal(Z, hi, out=work.get("below", shape, bool))  # valid & (Z >= lo) & (Z <= hi)

    # Each column's ray ends at its nearest obstacle point, else at its farthest return:
    # the extremes of np.where(band, d2, inf) and np.where(valid, d2, 0) (d2 >= 0).
    d_obs = np.min(d2, axis=0, where=band, initial=np.float32(np.inf))
    d_far = np.max(d2, axis=0, where=valid, initial=np.float32(0))
    reach = np.sqrt(np.minimum(d_obs, d_far).astype(float))
    xn = (u - intrinsics.cx) / intrinsics.fx
    ray_W = R @ np.stack([xn, np.zeros_like(xn), np.ones_like(xn)])  # (3, W) column rays
    bearing = np.arctan2(ray_W[1], ray_W[0])
    ends = cam[:2] + reach[:, None] * np.stack([np.cos(bearing), np.sin(bearing)], axis=1)
    polygon = np.vstack([cam[:2], ends])  # world xy, camera first
    value_polygon = None
    if params.value_cone != "first_obstacle" or params.column_angles != "pinhole":
        value_polygon = _value_cone(depth, u, R, cam, intrinsics, params, reach, bearing)

    inv_res = np.float32(1 / spec.resolution)
    ob_c = np.floor((X[band] - np.float32(spec.origin[0])) * inv_res).astype(np.int32)
    ob_r = np.floor((Y[band] - np.float32(spec.origin[1])) * inv_res).astype(np.int32)
    inside = spec.contains(ob_r, ob_c)
    ob_r, ob_c = ob_r[inside], ob_c[inside]

    # Window: bounding box of the polygon and obstacle cells, clipped to the grid.
    pr, pc = spec.world_to_cell(polygon if value_polygon is None else np.vstack([polygon, value_polygon]))
    all_r = np.concatenate([pr, ob_r])
    all_c = np.concatenate([pc, ob_c])
    r0, r1 = max(int(all_r.min()), 0), min(int(all_r.max()) + 1, spec.rows)
    c0, c1 = max(int(all_c.min()), 0), min(int(all_c.max()) + 1, spec.cols)
    h, w = max(r1 - r0, 0), max(c1 - c0, 0)

    visible = _fill(polygon, spec, r0, c0, h, w) if np.any(reach > 0) else np.zeros((h, w), bool)
    value_visible = None if value_polygon is None else _fill(value_polygon, spec, r0, c0, h, w)
    obstacles = np.zeros(h * w, dtype=bool)
    obstacles[(ob_r - r0) * w + (ob_c - c0)] = True  # flat scatter: ~2x faster than 2D
    obstacles = obstacles.reshape(h, w)

    xs = spec.origin[0] + (np.arange(c0, c1) + 0.5) * spec.resolution - cam[0]
    ys = spec.origin[1] + (np.arange(r0, r1) + 0.5) * spec.resolution - cam[1]
    ang = np.arctan2(ys[:, None], xs[None, :]) - yaw
    theta = np.abs((ang + np.pi) % (2 * np.pi) - np.pi).astype(np.float32)

    return FrameProjection(spec=spec, row0=r0, col0=c0, visible=visible,
                           theta=theta, obstacles=obstacles,
                           camera_xy=np.array(cam[:2], dtype=float), yaw=yaw,
                           hfov=intrinsics.hfov, value_visible=value_visible)


def _fill(polygon: np.ndarray, spec: GridSpec, r0: int, c0: int, h: int, w: int) -> np.ndarray:
    """(h, w) bool: the cells of the window at (r0, c0) inside the world polygon."""
    out = np.zeros((h, w), dtype=np.uint8)
    if h and w:
        # Cell (r, c) has its centre at pixel (c, r) of the window image.
        px = (polygon - spec.origin) / spec.resolution - 0.5 - (c0, r0)
        pts = np.round(px * (1 << _SHIFT)).astype(np.int32)
        cv2.fillPoly(out, [pts], 1, lineType=cv2.LINE_8, shift=_SHIFT)
    return out.astype(bool)


def _value_cone(depth, u, R, cam, intrinsics: CameraIntrinsics, params: MappingParams, reach, bearing):
    """The value maps' polygon (world xy, camera first) by VLFM's rule where the
    parameters ask for it: each column's ray ends at its farthest return (a return
    beyond ``max_depth`` counts as ``max_depth``, as Habitat clips depth), measured
    along the optical axis with the column offset z tan(angle) sideways, and/or the
    column angles spread evenly over the FoV."""
    yaw = np.arctan2(R[1, 2], R[0, 2])
    if params.column_angles == "linspace":
        angle = -intrinsics.hfov / 2 + intrinsics.hfov * u / (intrinsics.width - 1)
        bearing = yaw - angle  # image x (u) points right, i.e. clockwise from above
    if params.value_cone == "max_depth":
        far = np.isposinf(depth) | (depth > params.max_depth)
        z = np.where(far, params.max_depth, np.where(valid_depth(depth, params.min_depth, params.max_depth),
                                                     depth, 0)).max(axis=0)
        reach = z / np.cos(bearing - yaw)  # forward depth z -> range along the column's ray
    ends = cam[:2] + reach[:, None] * np.stack([np.cos(bearing), np.sin(bearing)], axis=1)
    return np.vstack([cam[:2], ends])


def pixel_stride(intrinsics: CameraIntrinsics, params: MappingParams) -> int:
    """The largest n such that n columns span at most ``max_point_spacing`` at
    ``max_depth`` (at least 1)."""
    pixel = params.max_depth / intrinsics.fx
    return max(1, int(params.max_point_spacing / pixel + 1e-9))


def _world_components(z: np.ndarray, X_WC: np.ndarray, intrinsics: CameraIntrinsics,
                      u: np.ndarray, v: np.ndarray, scratch: Scratch | None = None):
    """World X, Y, Z (each (len(v), len(u)) float32) of depth ``z`` (already cleaned of
    NaN/inf) at pixel columns ``u`` and rows ``v``: p_W = R (xn z, yn z, z) + t =
    z (R0 xn + R1 yn + R2) + t, done per component so no (H, W, 3) temporaries are built
    (with ``scratch``, into its arrays)."""
    work = scratch or Scratch()
    xn = ((u - intrinsics.cx) / intrinsics.fx).astype(np.float32)
    yn = ((v - intrinsics.cy) / intrinsics.fy).astype(np.float32)
    R = X_WC[:3, :3].astype(np.float32)
    t = X_WC[:3, 3].astype(np.float32)
    shape = (len(v), len(u))
    ray = work.get("ray", shape, np.float32)
    out = []
    for k, name in enumerate("XYZ"):
        np.add((R[k, 0] * xn)[None, :], (R[k, 1] * yn + R[k, 2])[:, None], out=ray)
        p = np.multiply(z, ray, out=work.get(name, shape, np.float32))
        p += t[k]  # z * ray + t[k]
        out.append(p)
    return out


def _check_depth(depth, intrinsics: CameraIntrinsics) -> np.ndarray:
    depth = np.asarray(depth)
    if depth.ndim == 3 and depth.shape[2] == 1:
        depth = depth[..., 0]
    if depth.shape != (intrinsics.height, intrinsics.width):
        raise ValueError(f"depth image has shape {depth.shape}, the camera intrinsics say "
                         f"{(intrinsics.height, intrinsics.width)}")
    return depth.astype(np.float32, copy=False)


def _check_pose(X_WC) -> np.ndarray:
    X_WC = np.asarray(X_WC, dtype=float)
    if X_WC.shape != (4, 4) or not np.all(np.isfinite(X_WC)):
        raise ValueError(f"X_WC must be a finite 4x4 pose matrix, got shape {X_WC.shape}")
    return X_WC
