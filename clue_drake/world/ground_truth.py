"""Evaluation ground truth of a house, the way Habitat's ObjectNav measures an episode.

Everything the benchmark needs to judge an agent (docs/architecture.md, "Evaluation"):
which cells a disc robot of radius 0.18 m can stand on, geodesic distances over them,
the goal view points of each object category, and the distance to the goal (DTG) that
success (STOP within the success distance of a view point) and SPL are computed from.

Rules, each a documented choice:

* **Navigable**: a cell inside the house whose centre is at least ``agent_radius`` from
  every obstacle cell and from the outside of the house. The clearance of a cell is the
  Euclidean distance transform (``scipy.ndimage.distance_transform_edt``) to the nearest
  blocked cell centre minus half a cell, i.e. the distance to that cell's near edge
  (exact along the axes, slightly conservative on diagonals).
* **Geodesic distance**: the fast-marching method (``scikit-fmm``) on a masked array
  whose mask is the non-navigable cells, so distances follow the shortest continuous
  path, not an 8-connected one (MCP would overestimate diagonals by up to 8%).
  Sources and queries are taken at the centre of the cell they fall in, after
  snapping to the nearest navigable cell (as Habitat snaps to its navmesh); the
  result is accurate to about one cell. Unreachable cells are ``inf``.
* **Goal view points** of a category: navigable cell centres from which some instance
  is within ``view_distance`` and visible. "Visible" is a 2D line of sight at camera
  height: the straight segment from the cell centre to one of nine sample points of
  the instance's footprint (the nearest point, the four corners, the four edge
  midpoints; only those within ``view_distance``) crosses no blocking cell. Walls
  block; an object blocks when its vertical extent ``[z, z + height]`` contains
  ``camera_height`` (a bed, a chair back, a TV on its stand), except the instance
  itself and the objects it stands on (a plant's table, a TV's stand).
"""

# No `from __future__ import annotations`: yaml_load_typed needs real field types.

import math
from dataclasses import dataclass

import numpy as np
import skfmm
from scipy import ndimage

from clue_drake.world.house import House, HouseObject
from clue_drake.world.occupancy import (
    fill_polygons,
    house_footprint_mask,
    house_grid,
    rasterize_obstacles,
    rasterize_walls,
)


@dataclass
class GroundTruthConfig:
    resolution: float = 0.05  # cell size of the ground-truth grid (m), as the agent's map
    agent_radius: float = 0.18  # r: Habitat ObjectNav agent radius (m)
    view_distance: float = 1.0  # Habitat: goal view points lie within 1.0 m of the object
    camera_height: float = 0.88  # Habitat camera height (m); objects spanning it block sight


def supports_of(house: House, obj: HouseObject) -> list[HouseObject]:
    """Objects ``obj`` stands on: their top is at ``obj``'s bottom and their footprint
    holds ``obj``'s position (a TV's stand, a plant's table)."""
    out = []
    for s in house.objects:
        if s is obj or abs(s.position[2] + s.size[2] - obj.position[2]) > 1e-6:
            continue
        local = _to_local(s, np.asarray(obj.position[:2], float)[None])[0]
        if abs(local[0]) <= s.size[0] / 2 + 1e-9 and abs(local[1]) <= s.size[1] / 2 + 1e-9:
            out.append(s)
    return out


def _to_local(obj: HouseObject, xy: np.ndarray) -> np.ndarray:
    """World points (N, 2) in ``obj``'s footprint frame (x along its width)."""
    c, s = math.cos(obj.yaw), math.sin(obj.yaw)
    d = xy - np.asarray(obj.position[:2], float)
    return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)


def _to_world(obj: HouseObject, local: np.ndarray) -> np.ndarray:
    c, s = math.cos(obj.yaw), math.sin(obj.yaw)
    return np.stack([c * local[..., 0] - s * local[..., 1],
                     s * local[..., 0] + c * local[..., 1]], axis=-1) + np.asarray(obj.position[:2], float)


class GroundTruth:
    """Navigable grid, geodesic distances and goal view points of one house.

    Attributes: ``spec`` (GridSpec of the grid), ``obstacles`` (bool: walls and every
    object), ``clearance`` (float: metres from each cell centre to the nearest blocked
    cell or the outside), ``navigable`` (bool), ``components`` (int labels of the
    4-connected navigable components, 0 = not navigable) and ``main_component``
    (bool: the largest one, where episodes start)."""

    def __init__(self, house: House, config: GroundTruthConfig = GroundTruthConfig()):
        if not (config.resolution > 0 and config.agent_radius >= 0 and config.view_distance > 0):
            raise ValueError(f"GroundTruthConfig: resolution and view_distance must be > 0 "
                             f"and agent_radius >= 0, got {config}")
        self.house = house
        self.config = config
        res = config.resolution
        self.spec = house_grid(house, res, margin=max(0.25, 2 * res))
        self.footprint = house_footprint_mask(house, self.spec)
        # Every object counts, however high: the band reaches above the tallest thing.
        top = max([0.0] + [w.height for w in house.walls]
                  + [o.position[2] + o.size[2] for o in house.objects])
        self.obstacles = rasterize_obstacles(house, self.spec, (0.0, top + 1.0))
        blocked = self.obstacles | ~self.footprint
        self.clearance = (ndimage.distance_transform_edt(~blocked) * res - res / 2).astype(np.float32)
        self.navigable = ~blocked & (self.clearance >= config.agent_radius - 1e-6)
        self.components, n = ndimage.label(self.navigable)
        sizes = np.bincount(self.components.ravel(), minlength=n + 1)
        sizes[0] = 0
        self.main_component = ((self.components == int(np.argmax(sizes))) if n
                               else np.zeros_like(self.navigable))
        self._walls = None
        self._nearest_navigable = None
        self._view_points: dict[str, np.ndarray] = {}
        self._goal_fields: dict[str, np.ndarray] = {}

    # ------------------------------------------------------------------ cells

    @property
    def navigable_area(self) -> float:
        """Navigable floor area in m^2."""
        return float(self.navigable.sum()) * self.config.resolution ** 2

    def _cells(self, xy) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        xy = np.asarray(xy, float).reshape(-1, 2)
        r, c = self.spec.world_to_cell(xy)
        return r, c, self.spec.contains(r, c)

    def is_navigable(self, xy):
        """Whether world point(s) ``xy`` ((2,) or (N, 2)) fall in navigable cells."""
        r, c, inside = self._cells(xy)
        out = np.zeros(r.shape, bool)
        out[inside] = self.navigable[r[inside], c[inside]]
        return bool(out[0]) if np.ndim(xy) == 1 else out

    def _snap_cells(self, xy) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols) of the navigable cells nearest to each point."""
        if not self.navigable.any():
            raise ValueError("GroundTruth: the house has no navigable cell")
        r, c, _ = self._cells(xy)
        r, c = self.spec.clamp(r, c)
        if self._nearest_navigable is None:
            self._nearest_navigable = ndimage.distance_transform_edt(
                ~self.navigable, return_distances=False, return_indices=True)
        ir, ic = self._nearest_navigable
        return ir[r, c], ic[r, c]

    def snap_to_navigable(self, xy) -> np.ndarray:
        """``xy`` ((2,) or (N, 2)) unchanged where navigable, else the centre of the
        nearest navigable cell."""
        pts = np.asarray(xy, float).reshape(-1, 2)
        ok = np.atleast_1d(self.is_navigable(pts))
        r, c = self._snap_cells(pts)
        out = np.where(ok[:, None], pts, self.spec.cell_to_world(r, c))
        return out[0] if np.ndim(xy) == 1 else out

    # ------------------------------------------------------------- geodesics

    def _field_from_cells(self, source: np.ndarray) -> np.ndarray:
        res = self.config.resolution
        # Signed distance whose zero level is half a cell around each source centre, so
        # the marched distance plus half a cell is the distance to the source centres.
        phi = ndimage.distance_transform_edt(~source) * res - res / 2
        d = skfmm.distance(np.ma.MaskedArray(phi, ~self.navigable), dx=res)
        out = np.full(self.spec.shape, np.inf)
        reached = ~np.ma.getmaskarray(d)
        out[reached] = np.ma.getdata(d)[reached] + res / 2
        out[source] = 0.0
        return out

    def geodesic_from(self, xy_points) -> np.ndarray:
        """Geodesic distance (m) from the nearest of ``xy_points`` ((2,) or (N, 2)) to
        every cell, over navigable cells; ``inf`` where unreachable or not navigable."""
        r, c = self._snap_cells(xy_points)
        source = np.zeros(self.spec.shape, bool)
        source[r, c] = True
        return self._field_from_cells(source)

    def geodesic_distance(self, a_xy, b_xy) -> float:
        """Geodesic distance (m) between two points, ``inf`` if not connected."""
        r, c = self._snap_cells(b_xy)
        return float(self.geodesic_from(a_xy)[r[0], c[0]])

    # ------------------------------------------------------------ view points

    def _sight_blockers(self, target: HouseObject) -> np.ndarray:
        if self._walls is None:
            self._walls = rasterize_walls(self.house, self.spec)
        h = self.config.camera_height
        skip = {id(target)} | {id(s) for s in supports_of(self.house, target)}
        polys = [o.footprint() for o in self.house.objects
                 if id(o) not in skip and o.position[2] <= h <= o.position[2] + o.size[2]]
        mask = self._walls.astype(np.uint8)
        fill_polygons(mask, self.spec, polys)
        return mask.astype(bool)

    def _clear(self, cells: np.ndarray, targets: np.ndarray, blockers: np.ndarray,
               max_length: float | None = None) -> np.ndarray:
        """(M, K) whether the segments from ``cells`` (M, 2) to ``targets`` (M, K, 2)
        are within ``max_length`` (default: the view distance) and cross no blocking cell."""
        res = self.config.resolution
        vd = self.config.view_distance if max_length is None else max_length
        seg = targets - cells[:, None]
        length = np.linalg.norm(seg, axis=-1)
        # Sample every half cell, stopping a quarter cell short of the target point so
        # the cell holding the point itself never counts.
        t = np.arange(max(int(math.ceil(vd / (res / 2))) + 1, 2)) * (res / 2)
        frac = t / np.maximum(length, 1e-9)[..., None]  # (M, K, T)
        pts = cells[:, None, None] + seg[:, :, None] * frac[..., None]
        col = np.floor((pts[..., 0] - self.spec.origin[0]) / res).astype(np.int64)
        row = np.floor((pts[..., 1] - self.spec.origin[1]) / res).astype(np.int64)
        inside = (row >= 0) & (row < self.spec.rows) & (col >= 0) & (col < self.spec.cols)
        hit = ~inside
        hit[inside] = blockers[row[inside], col[inside]]
        hit &= t < (length[..., None] - res / 4)
        return ~hit.any(axis=-1) & (length <= vd + 1e-9)

    def instance_view_mask(self, obj: HouseObject) -> np.ndarray:
        """bool grid of the view points of one object (see the module docstring)."""
        vd = self.config.view_distance
        w, d = obj.size[0] / 2, obj.size[1] / 2
        mask = np.zeros(self.spec.shape, bool)
        # Candidate cells: navigable, within view_distance of the footprint rectangle.
        fp = obj.footprint()
        r0, c0 = self.spec.world_to_cell(fp.min(axis=0) - vd)
        r1, c1 = self.spec.world_to_cell(fp.max(axis=0) + vd)
        r0, c0 = max(int(r0), 0), max(int(c0), 0)
        r1, c1 = min(int(r1), self.spec.rows - 1), min(int(c1), self.spec.cols - 1)
        if r1 < r0 or c1 < c0:
            return mask
        rr, cc = np.nonzero(self.navigable[r0:r1 + 1, c0:c1 + 1])
        rr, cc = rr + r0, cc + c0
        cells = self.spec.cell_to_world(rr, cc)
        local = _to_local(obj, cells)
        nearest = np.clip(local, [-w, -d], [w, d])
        near = np.hypot(*(local - nearest).T) <= vd
        rr, cc, cells, nearest = rr[near], cc[near], cells[near], nearest[near]
        if not len(rr):
            return mask
        blockers = self._sight_blockers(obj)
        # The nearest point first; the corners and edge midpoints only where it is hidden.
        seen = self._clear(cells, _to_world(obj, nearest)[:, None], blockers)[:, 0]
        hidden = ~seen
        if hidden.any():
            fixed = np.array([[sx * w, sy * d] for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1),
                                                               (0, -1), (1, 0), (0, 1), (-1, 0))])
            targets = np.broadcast_to(_to_world(obj, fixed), (int(hidden.sum()), 8, 2))
            seen[hidden] = self._clear(cells[hidden], targets, blockers).any(axis=1)
        mask[rr[seen], cc[seen]] = True
        return mask

    def in_camera_view(self, poses: np.ndarray, category: str, *, hfov: float, vfov: float,
                       depth_range: tuple[float, float], focal: float, min_pixels: float) -> np.ndarray:
        """bool (N,): whether an instance of ``category`` is in the camera's view at
        each of the ``poses`` (N, 3) [x, y, yaw], for "missed target" (docs/houses.md,
        "Sightings"). Judged from the house, not from a render: an instance is in view
        when some of its nine footprint sample points (centre, corners, edge midpoints)
        lies within the horizontal field of view ``hfov`` (rad) at a distance within
        ``depth_range`` with a clear line of sight at camera height (the goal view
        points' rule), its top is above the lowest ray of ``vfov`` there, and it would
        span at least ``min_pixels`` pixels both ways at that distance (``focal`` in
        pixels: its smaller footprint side and its height over the distance)."""
        poses = np.asarray(poses, float).reshape(-1, 3)
        seen = np.zeros(len(poses), bool)
        near, far = depth_range
        h = self.config.camera_height
        for obj in self.house.objects_of(category):
            w, d = obj.size[0] / 2, obj.size[1] / 2
            local = np.array([[0, 0], [-w, -d], [w, -d], [w, d], [-w, d], [0, -d], [w, 0], [0, d], [-w, 0]])
            points = _to_world(obj, local)  # (9, 2)
            rel = points[None] - poses[:, None, :2]  # (N, 9, 2)
            dist = np.linalg.norm(rel, axis=-1)
            bearing = np.arctan2(rel[..., 1], rel[..., 0]) - poses[:, 2:3]
            bearing = (bearing + np.pi) % (2 * np.pi) - np.pi
            top = obj.position[2] + obj.size[2]
            big = (focal * min(obj.size[0], obj.size[1], obj.size[2]) / np.maximum(dist, 1e-9)) >= min_pixels
            candidate = ((np.abs(bearing) <= hfov / 2) & (dist >= near) & (dist <= far) & big
                         & (top >= h - dist * math.tan(vfov / 2)))
            rows = np.nonzero(candidate.any(axis=1) & ~seen)[0]
            if not len(rows):
                continue
            clear = self._clear(poses[rows, :2], np.broadcast_to(points, (len(rows), 9, 2)),
                                self._sight_blockers(obj), max_length=far)
            seen[rows] |= (clear & candidate[rows]).any(axis=1)
        return seen

    def goal_view_mask(self, category: str) -> np.ndarray:
        """bool grid of the goal view points of ``category`` (all False if the house has
        no instance of it)."""
        if category not in self._view_points:
            mask = np.zeros(self.spec.shape, bool)
            for obj in self.house.objects_of(category):
                mask |= self.instance_view_mask(obj)
            self._view_points[category] = mask
        return self._view_points[category]

    def goal_view_points(self, category: str) -> np.ndarray:
        """(N, 2) world centres of the goal view point cells of ``category``."""
        r, c = np.nonzero(self.goal_view_mask(category))
        return self.spec.cell_to_world(r, c).reshape(-1, 2)

    def goal_distance_field(self, category: str) -> np.ndarray:
        """Geodesic distance (m) from every cell to the nearest view point of
        ``category`` (cached; all ``inf`` if it has none)."""
        if category not in self._goal_fields:
            mask = self.goal_view_mask(category)
            self._goal_fields[category] = (self._field_from_cells(mask) if mask.any()
                                           else np.full(self.spec.shape, np.inf))
        return self._goal_fields[category]

    def distance_to_goal(self, xy, category: str) -> float:
        """Geodesic distance (m) from ``xy`` to the nearest view point of ``category``
        (DTG); ``inf`` if none is reachable."""
        r, c = self._snap_cells(xy)
        return float(self.goal_distance_field(category)[r[0], c[0]])

    # ----------------------------------------------------------- episodes

    def sample_start(self, rng: np.random.Generator, category: str | None = None,
                     min_distance: float = 1.0, min_clearance: float = 0.3):
        """A start position (x, y): the centre of a cell drawn uniformly among the main
        component's cells with at least ``min_clearance`` (m) to obstacles, so the Jackal
        (about 0.3 m from its centre to a wheel corner) can spin in place; with
        ``category``, only cells whose distance to its goal is finite and at least
        ``min_distance`` (m). The caller draws the heading."""
        ok = self.main_component & (self.clearance >= min_clearance)
        if category is not None:
            field = self.goal_distance_field(category)
            ok &= np.isfinite(field) & (field >= min_distance)
        r, c = np.nonzero(ok)
        if not len(r):
            raise ValueError(f"sample_start: no start cell with clearance >= {min_clearance} m"
                             + (f" at least {min_distance} m from a reachable {category!r}"
                                if category is not None else ""))
        i = int(rng.integers(len(r)))
        return self.spec.cell_to_world(r[i], c[i])

    def room_reachability(self) -> dict[str, bool]:
        """room id -> whether some cell of the room is in the main navigable component."""
        out = {}
        for room in self.house.rooms:
            mask = fill_polygons(np.zeros(self.spec.shape, np.uint8), self.spec, [room.polygon])
            out[room.id] = bool((mask.astype(bool) & self.main_component).any())
        return out
