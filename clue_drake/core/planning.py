"""Shortest paths on the geometric map M_geo (paper §IV-B and §IV-C: driving to the
chosen frontier, to the verification viewpoints and to the accepted target).

The agent is a disc of radius r_a: occupied cells are grown by r_a plus a small safety
margin (a morphological dilation with OpenCV) and the agent's centre then moves on the remaining cells.
Unknown cells are blocked by default, so paths stay on seen floor as ApexNav's A* does;
``unknown_traversable`` makes them free (optimistic planning through unseen space).

Path lengths come from one fast-marching distance field (scikit-fmm) from the agent,
which gives the geodesic length to every cell at once (so one field prices every
frontier). A path is read off by descending that field from the goal to the agent,
then pruned to the waypoints that keep a straight line of sight over the free cells.
A goal that is itself blocked (a frontier in unknown space, an object's occupied
footprint) is replaced by the nearest reachable cell within a snap radius. An agent
standing inside its margin gets a short way back out of it (:func:`escape_path`).
A field given a ``speed`` map (:func:`clearance_speed`, for the plans that give up
part of the margin) gives the quickest paths under it instead, which keep to the
middle of a gap narrower than the margin wants rather than hugging one side.
"""

import dataclasses
from dataclasses import dataclass, field

import cv2
import numpy as np
import scipy.ndimage
import skfmm
import skimage.graph

from clue_drake.core.grid import OCCUPIED, UNKNOWN, GridLayer, GridSpec


@dataclass
class PlanningParams:
    """Planning on the inflated geometric map."""

    agent_radius: float = 0.18
    """r_a (m): occupied cells are grown by this (Habitat's agent radius; VLFM inflates
    by the same 0.18 m)."""
    safety_margin: float = 0.05
    """(m) extra clearance added to r_a: the base tracks its path only to a few
    centimetres when commands are held for a whole 0.4 s tick."""
    unknown_traversable: bool = False
    """Whether never-seen cells may be crossed (False: paths stay on seen floor)."""
    start_clearance: float = 0.25
    """Radius (m) around the agent where unknown cells count as seen floor: the agent
    stands there, though the camera's minimum range leaves that floor unseen. (Only
    unknown cells: clearing the inflated margin too would let every replanned path
    cut a little further into it.)"""
    goal_snap_radius: float = 1.0
    """A blocked goal is replaced by the nearest reachable cell within this (m)."""
    virtual_obstacle_radius: float = 0.1
    """Radius (m) of each point obstacle learnt from a stuck event (before inflation)."""
    escape_length: float = 1.0
    """(m) longest way out of the safety margin :func:`escape_path` plans: a robot inside
    its margin first drives back to full clearance, if it lies this near, before any
    plan that gives up the margin."""
    preferred_clearance: float = 0.0
    """(m) clearance from the mapped obstacles' cells a full-margin path keeps where it
    can: above r_a + margin the plan is the quickest path under
    :func:`clearance_speed` to this clearance, so it stands off obstacles instead of
    touching the inflated margin at every corner it turns round (the map's edges lie up
    to a cell short of the real ones, and the follower tracks to a few centimetres).
    Costs stay geodesic. 0 (the default), or not above r_a + margin: the shortest path.
    The closed loop's scenario sets 0.40 (``sim/scenario.py``; docs/verification.md,
    "The bumper's stop and standing off")."""

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raises ValueError on a bad field (also for values loaded from YAML, which
        bypass ``__post_init__``)."""
        for name in ("agent_radius", "safety_margin", "start_clearance", "goal_snap_radius",
                     "virtual_obstacle_radius", "escape_length", "preferred_clearance"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"PlanningParams.{name} must be finite and >= 0, got {value}")


def least_margin(spec: GridSpec) -> float:
    """The smallest safety margin (m) a plan keeps, half a cell: an OCCUPIED cell says
    something lies in it, maybe at its near edge, so the disc keeps r_a from that edge
    rather than from the cell's centre (the evaluation's navigable rule, docs/houses.md;
    with no margin at all a path at r_a from the centres is half a cell inside it)."""
    return 0.5 * spec.resolution


def cells_within(spec: GridSpec, xy, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) of the grid cells whose centres lie within ``radius`` of the world
    point ``xy``, clipped to the grid (empty when the disc misses it)."""
    x, y = float(xy[0]), float(xy[1])
    res = spec.resolution
    r0, c0 = spec.world_to_cell([x - radius, y - radius])
    r1, c1 = spec.world_to_cell([x + radius, y + radius])
    r0, c0 = max(int(r0), 0), max(int(c0), 0)
    r1, c1 = min(int(r1), spec.rows - 1), min(int(c1), spec.cols - 1)
    if r1 < r0 or c1 < c0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    rows, cols = np.mgrid[r0:r1 + 1, c0:c1 + 1]
    cx = spec.origin[0] + (cols + 0.5) * res
    cy = spec.origin[1] + (rows + 0.5) * res
    inside = (cx - x) ** 2 + (cy - y) ** 2 <= radius ** 2 + 1e-12
    return rows[inside], cols[inside]


def _disc_kernel(radius_cells: float) -> np.ndarray:
    r = int(np.floor(radius_cells + 1e-9))
    yy, xx = np.mgrid[-r:r + 1, -r:r + 1]
    return (xx ** 2 + yy ** 2 <= radius_cells ** 2 + 1e-9).astype(np.uint8)


def _check_geometric_map(geo: GridLayer) -> np.ndarray:
    codes = np.asarray(geo.data)
    if codes.ndim != 2:
        raise ValueError(f"geometric map: expected a 2-D code grid, got shape {codes.shape}")
    if codes.size and (codes.min() < UNKNOWN or codes.max() > OCCUPIED):
        bad = (codes < UNKNOWN) | (codes > OCCUPIED)
        raise ValueError(
            f"geometric map: cell codes must be UNKNOWN=0, FREE=1 or OCCUPIED=2; found "
            f"{np.unique(codes[bad])[:5].tolist()}")
    return codes


def traversable_mask(geo: GridLayer, params: PlanningParams, *, agent_xy=None,
                     virtual_obstacles_xy=None) -> np.ndarray:
    """Cells where the agent's centre may be: not within r_a + margin of an occupied cell (or of
    a learnt ``virtual_obstacles_xy`` point), and not unknown unless allowed or within
    ``start_clearance`` of ``agent_xy``. Returns bool (rows, cols). (An agent whose own
    cell is blocked, pressed against a wall, starts its paths from the nearest
    traversable cell: see :func:`compute_distance_field`.)

    With unknown cells blocked, only the box around the seen cells, the agent's
    clearance disc and the learnt points can be traversable, so the work is done on
    that box (grown by the inflation) and the rest of the grid is False."""
    codes = _check_geometric_map(geo)
    spec = geo.spec
    virtual = (np.zeros((0, 2)) if virtual_obstacles_xy is None
               else np.asarray(virtual_obstacles_xy, dtype=float).reshape(-1, 2))
    inflation = (params.agent_radius + params.safety_margin) / spec.resolution
    window = (slice(0, spec.rows), slice(0, spec.cols))
    if not params.unknown_traversable:
        # Only the bounding box is needed: the rows and columns holding a seen cell
        # (cheaper than listing every seen cell on a large map).
        seen = codes != UNKNOWN
        rows, cols = np.flatnonzero(seen.any(axis=1)), np.flatnonzero(seen.any(axis=0))
        points = virtual if agent_xy is None else np.vstack([virtual, np.asarray(agent_xy, float)[:2]])
        if len(points):
            er, ec = spec.world_to_cell(points)
            rows, cols = np.concatenate([rows, er]), np.concatenate([cols, ec])
        if rows.size == 0:
            return np.zeros(spec.shape, dtype=bool)
        pad = int(np.ceil(inflation + (params.virtual_obstacle_radius + params.start_clearance)
                          / spec.resolution)) + 2
        window = (slice(max(int(rows.min()) - pad, 0), min(int(rows.max()) + pad + 1, spec.rows)),
                  slice(max(int(cols.min()) - pad, 0), min(int(cols.max()) + pad + 1, spec.cols)))
    sub = spec.window(*window)
    sub_codes = codes[window]
    obstacles = (sub_codes == OCCUPIED).astype(np.uint8)
    for p in virtual:
        obstacles[cells_within(sub, p, params.virtual_obstacle_radius)] = 1
    near_obstacle = cv2.dilate(obstacles, _disc_kernel(inflation)) > 0
    traversable = ~near_obstacle
    if not params.unknown_traversable:
        unknown = sub_codes == UNKNOWN
        if agent_xy is not None:
            unknown[cells_within(sub, agent_xy, params.start_clearance)] = False
        traversable &= ~unknown
    out = np.zeros(spec.shape, dtype=bool)
    out[window] = traversable
    return out


@dataclass
class PlannedPath:
    """A path from the agent to a goal: ``waypoints`` (K, 2) world xy, first the agent's
    cell, last ``goal`` (the goal actually reached: the requested one or its snapped
    stand-in); ``length`` in metres, the geodesic one, or the waypoints' polyline for a
    quickest path (:attr:`DistanceField.speed`). ``label`` says what the goal
    is (e.g. "frontier", "viewpoint", "approach"). K = 0 means no path."""

    waypoints: np.ndarray
    goal: np.ndarray | None
    length: float
    label: str = ""

    @staticmethod
    def empty(label: str = "") -> "PlannedPath":
        return PlannedPath(np.zeros((0, 2)), None, float("inf"), label)

    @property
    def is_empty(self) -> bool:
        return len(self.waypoints) == 0


@dataclass
class DistanceField:
    """Geodesic distance (m) from a source over a window of the map's grid.

    ``spec`` is the window (a crop of the map's grid covering every traversable cell,
    so fields stay cheap on a large, mostly unexplored map); ``distance`` is float64
    with ``inf`` where the cell is blocked or cut off from the source; ``source`` is
    the (row, col) of the source in the window.
    """

    spec: GridSpec
    traversable: np.ndarray
    distance: np.ndarray
    source: tuple[int, int]
    speed: np.ndarray | None = None
    """Speed map over the window (1 where full clearance holds): when set, paths
    are the quickest under it rather than the shortest (``distance`` and every
    cost stay geodesic metres)."""
    _nearest: np.ndarray | None = field(default=None, repr=False, compare=False)

    @property
    def reachable(self) -> np.ndarray:
        return np.isfinite(self.distance)

    def is_reachable(self, xy) -> np.ndarray:
        """Whether the cell under each world point (N, 2) is reachable from the source."""
        rows, cols = self.spec.world_to_cell(np.asarray(xy, dtype=float).reshape(-1, 2))
        inside = self.spec.contains(rows, cols)
        out = np.zeros(len(rows), dtype=bool)
        out[inside] = self.reachable[rows[inside], cols[inside]]
        return out

    def snap(self, xy, max_distance: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For world points ``xy`` (N, 2): (rows, cols, ok) of the nearest reachable cell
        to each; ``ok`` is False where none lies within ``max_distance`` (m)."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        rows, cols = self.spec.clamp(*self.spec.world_to_cell(xy))
        if self._nearest is None and self.reachable[rows, cols].all():
            # A reachable cell is its own nearest (the transform's index there): no transform.
            nr, nc = rows, cols
        else:
            if self._nearest is None:
                # One Euclidean distance transform gives every cell's nearest reachable cell.
                self._nearest = scipy.ndimage.distance_transform_edt(
                    ~self.reachable, return_distances=False, return_indices=True)
            nr = self._nearest[0][rows, cols]
            nc = self._nearest[1][rows, cols]
        gap = np.linalg.norm(self.spec.cell_to_world(nr, nc) - xy, axis=-1)
        ok = self.reachable[nr, nc] & (gap <= max_distance + 1e-9)
        return nr, nc, ok

    def cost_to(self, xy, max_snap: float) -> np.ndarray:
        """Path length (m) from the source to each point's snapped cell; inf where no
        reachable cell lies within ``max_snap``."""
        rows, cols, ok = self.snap(xy, max_snap)
        cost = self.distance[rows, cols].astype(float)
        cost[~ok] = np.inf
        return cost

    def path_to(self, xy, max_snap: float, label: str = "") -> PlannedPath:
        """Shortest path from the source to ``xy`` (or its snapped stand-in), pruned to
        line-of-sight waypoints; empty when unreachable."""
        rows, cols, ok = self.snap(xy, max_snap)
        if not ok[0]:
            return PlannedPath.empty(label)
        goal = (int(rows[0]), int(cols[0]))
        if self.speed is None:
            cells = _descend(self.distance, goal)
            keep = prune_path(cells, self.traversable)
            waypoints = self.spec.cell_to_world(cells[keep, 0], cells[keep, 1])
            return PlannedPath(waypoints, waypoints[-1].copy(), float(self.distance[goal]), label)
        # Dijkstra over 8-neighbours, each step costing its length over the speed
        # (skimage's MCP), stopped once the goal is settled: steepest descent of a
        # fast-marching travel time over 8-neighbours drifts across a gap rather than
        # to its middle (the contrast across it is small), an exact graph search does not.
        quickest = skimage.graph.MCP_Geometric(np.where(self.traversable, 1.0 / self.speed, np.inf))
        quickest.find_costs([self.source], [goal])
        cells = np.asarray(quickest.traceback(goal), dtype=np.int64)
        keep = _prune_by_clearance(cells, self.traversable, self.speed)
        waypoints = self.spec.cell_to_world(cells[keep, 0], cells[keep, 1])
        length = float(np.linalg.norm(np.diff(waypoints, axis=0), axis=1).sum())
        return PlannedPath(waypoints, waypoints[-1].copy(), length, label)

    def quickest_under(self, speed: np.ndarray, grid: GridSpec | None = None) -> "DistanceField":
        """This field, its paths the quickest under ``speed`` (a map over the whole grid
        ``grid`` this field's window was cut from, or over the window itself when
        ``grid`` is None); reachability and costs unchanged."""
        r0, c0 = (0, 0) if grid is None else self.spec.offset_in(grid)
        window = np.asarray(speed, dtype=float)[r0:r0 + self.spec.rows, c0:c0 + self.spec.cols]
        if window.shape != tuple(self.spec.shape):
            raise ValueError(f"quickest_under: speed map {np.shape(speed)} does not cover the field's window")
        return dataclasses.replace(self, speed=window)


def _prune_by_clearance(cells: np.ndarray, traversable: np.ndarray, speed: np.ndarray) -> np.ndarray:
    """Line-of-sight pruning of a quickest path that keeps the clearance it found:
    over every traversable cell it would pull the path back to a gap's side and round
    corners at the margin, so the path is cut into stretches at full speed and
    stretches below it, each straightened only over the cells at least as clear as
    its least clear cell. A stretch runs to the first cell of the next (which counts
    in that least), so where two meet is one waypoint, not two adjacent ones (a short
    step to or from it can remain)."""
    along = speed[cells[:, 0], cells[:, 1]]
    full = along >= 1.0
    starts = np.flatnonzero(np.r_[True, full[1:] != full[:-1]])
    ends = np.r_[starts[1:] + 1, len(cells)]
    keep = [0]
    for a, b in zip(starts, ends):
        mask = traversable & (speed >= along[a:b].min())
        keep.extend(a + prune_path(cells[a:b], mask)[1:])
    return np.asarray(keep, dtype=np.int64)


def clearance_speed(geo: GridLayer, params: PlanningParams, floor: float = 0.1,
                    clearance: float | None = None, window: GridSpec | None = None) -> np.ndarray:
    """Speed map (rows, cols) for :func:`compute_distance_field`: clearance to the
    nearest occupied cell over ``clearance`` (default r_a + margin), clipped to
    [``floor``, 1]. Speed 1 where that clearance holds leaves those stretches to the
    geodesic path; below it the time a stretch costs grows as its clearance falls, so
    across a gap narrower than twice ``clearance`` the quickest way runs along its
    middle, the cells of greatest clearance. (The floor only keeps the speed positive:
    cells closer than r_a are blocked anyway.)

    ``window`` (a sub-grid of ``geo.spec``, e.g. a :class:`DistanceField`'s): the map over
    that window only, the same values. Only occupied cells within ``clearance`` of a
    cell can lower its speed, so the clearance is computed over the window grown by
    that much, not over the whole map (equal to the whole map's crop up to float32
    rounding: the transform is exact)."""
    codes = _check_geometric_map(geo)
    if not 0 < floor <= 1:
        raise ValueError(f"clearance_speed: floor must lie in (0, 1], got {floor}")
    reference = params.agent_radius + params.safety_margin if clearance is None else clearance
    if not reference > 0:
        raise ValueError(f"clearance_speed: clearance must be > 0, got {reference}")
    rows, cols = slice(0, codes.shape[0]), slice(0, codes.shape[1])
    if window is not None:
        r0, c0 = window.offset_in(geo.spec)
        if r0 < 0 or c0 < 0 or r0 + window.rows > codes.shape[0] or c0 + window.cols > codes.shape[1]:
            raise ValueError(f"clearance_speed: window {window} is not inside the map {geo.spec}")
        pad = int(np.ceil(reference / geo.spec.resolution)) + 1
        g0, h0 = max(r0 - pad, 0), max(c0 - pad, 0)
        codes = codes[g0:r0 + window.rows + pad, h0:c0 + window.cols + pad]
        rows, cols = slice(r0 - g0, r0 - g0 + window.rows), slice(c0 - h0, c0 - h0 + window.cols)
    free = (codes != OCCUPIED).astype(np.uint8)
    distance = cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)[rows, cols] * geo.spec.resolution
    return np.clip(distance / reference, floor, 1.0)


def compute_distance_field(traversable: np.ndarray, spec: GridSpec, source_xy,
                           speed: np.ndarray | None = None) -> DistanceField:
    """Fast-marching distance field from ``source_xy`` over the ``traversable`` cells
    of the grid ``spec``. A blocked source starts from its nearest traversable cell,
    and a source off the grid from its nearest cell on the grid's edge (and from there
    the nearest traversable one).
    ``speed`` (the grid's shape, e.g. :func:`clearance_speed`): paths are the
    quickest under it (see :class:`DistanceField`)."""
    traversable = np.asarray(traversable, dtype=bool)
    if traversable.shape != tuple(spec.shape):
        raise ValueError(f"traversable mask shape {traversable.shape} != grid {spec.shape}")
    if speed is not None and np.shape(speed) != tuple(spec.shape):
        raise ValueError(f"speed map shape {np.shape(speed)} != grid {spec.shape}")
    # The robot's map is a fixed square around its start (MappingParams.size_m); in a
    # house larger than that it can drive or slide past the edge. Off the map is unknown
    # to it, so it plans as from a blocked cell: back onto the map.
    src_r, src_c = (int(v) for v in spec.clamp(*spec.world_to_cell(np.asarray(source_xy, float)[:2])))
    rows = np.flatnonzero(traversable.any(axis=1))
    cols = np.flatnonzero(traversable.any(axis=0))
    if rows.size == 0:
        raise ValueError("distance field: the map has no traversable cell")
    r0, r1 = min(rows[0], src_r), max(rows[-1], src_r) + 1
    c0, c1 = min(cols[0], src_c), max(cols[-1], src_c) + 1
    r0, r1, c0, c1 = int(r0), int(r1), int(c0), int(c1)
    window = spec.window(slice(r0, r1), slice(c0, c1))
    trav = traversable[r0:r1, c0:c1].copy()
    src = (src_r - r0, src_c - c0)
    if not trav[src]:
        _, (ir, ic) = scipy.ndimage.distance_transform_edt(~trav, return_indices=True)
        src = (int(ir[src]), int(ic[src]))
    phi = np.ones(trav.shape)
    phi[src] = 0.0  # an exact zero is a point source: distances are measured from it
    distance = np.full(trav.shape, np.inf)
    try:
        d = skfmm.distance(np.ma.MaskedArray(phi, ~trav), dx=spec.resolution)
        reached = ~np.ma.getmaskarray(d)
        distance[reached] = np.asarray(d)[reached]
    except ValueError:
        pass  # the source is walled in on every side: only it is reachable
    distance[src] = 0.0
    window_speed = None if speed is None else np.asarray(speed, dtype=float)[r0:r1, c0:c1]
    return DistanceField(window, trav, distance, src, window_speed)


def escape_path(geo: GridLayer, params: PlanningParams, agent_xy, targets_xy, *,
                virtual_obstacles_xy=None, label: str = "escape") -> tuple[PlannedPath, np.ndarray]:
    """The way out of the safety margin for an agent standing inside it, from where
    nothing of ``targets_xy`` (N, 2) is reachable with the margin kept.

    Returns (path, reachable): ``path`` the shortest path keeping r_a and only the
    :func:`least_margin` (learnt points blocked as usual) to the nearest cell with the full r_a + margin
    from which a target is reachable with the margin (snapped within
    ``goal_snap_radius``, as the normal plan does), at most ``escape_length`` long;
    ``reachable`` (N,) bool, the targets reachable from that cell. The path is empty
    (and ``reachable`` all False) when the agent stands outside the margin (its cell is
    traversable), or no such cell lies within ``escape_length``.

    The nearest cell with full clearance alone could lie in a pocket of the margin
    that leads nowhere (the normal plan starts from it already), so the cells are
    those of the margin's connected pieces that hold a target."""
    targets = np.asarray(targets_xy, dtype=float).reshape(-1, 2)
    none = PlannedPath.empty(label), np.zeros(len(targets), dtype=bool)
    spec = geo.spec
    full = traversable_mask(geo, params, agent_xy=agent_xy, virtual_obstacles_xy=virtual_obstacles_xy)
    r, c = (int(v) for v in spec.world_to_cell(np.asarray(agent_xy, float)[:2]))
    if not len(targets) or not spec.contains(r, c) or full[r, c]:
        return none
    pieces, _ = scipy.ndimage.label(full)
    of_target = [np.unique(pieces[cells_within(spec, t, params.goal_snap_radius)]) for t in targets]
    useful = np.setdiff1d(np.concatenate(of_target), [0])
    if not useful.size:
        return none
    loose = traversable_mask(geo, dataclasses.replace(params, safety_margin=least_margin(spec)), agent_xy=agent_xy,
                             virtual_obstacles_xy=virtual_obstacles_xy)
    field_ = compute_distance_field(loose, spec, agent_xy)
    r0, c0 = (int(v) for v in spec.world_to_cell(np.asarray(field_.spec.origin) + 0.5 * spec.resolution))
    window = (slice(r0, r0 + field_.spec.rows), slice(c0, c0 + field_.spec.cols))
    cost = np.where(np.isin(pieces[window], useful), field_.distance, np.inf)
    goal = np.unravel_index(int(np.argmin(cost)), cost.shape)
    if not cost[goal] <= params.escape_length:
        return none
    reached = pieces[window][goal]
    reachable = np.array([reached in t for t in of_target], dtype=bool)
    goal_xy = field_.spec.cell_to_world(np.array([goal[0]]), np.array([goal[1]]))
    return field_.path_to(goal_xy, 0.0, label), reachable


def _descend(distance: np.ndarray, goal: tuple[int, int]) -> np.ndarray:
    """Cells (K, 2) from the source to ``goal`` by steepest descent of the field over
    8-neighbours; fast marching computes every cell from smaller upwind neighbours, so
    a strictly smaller neighbour always exists until the source (distance 0)."""
    rows, cols = distance.shape
    r, c = goal
    cells = [(r, c)]
    while distance[r, c] > 0:
        ra, rb, ca, cb = max(r - 1, 0), min(r + 2, rows), max(c - 1, 0), min(c + 2, cols)
        window = distance[ra:rb, ca:cb]
        k = int(np.argmin(window))
        nr, nc = ra + k // window.shape[1], ca + k % window.shape[1]
        if not window[nr - ra, nc - ca] < distance[r, c]:
            raise RuntimeError(f"distance field descent stalled at cell {(r, c)}")
        r, c = nr, nc
        cells.append((r, c))
    return np.asarray(cells[::-1], dtype=np.int64)


def _lines_free(traversable: np.ndarray, a, ends: np.ndarray) -> np.ndarray:
    """For each cell of ``ends`` (M, 2): whether the straight segment between the centres
    of cell ``a`` and that cell only crosses traversable cells, sampled every quarter
    cell (a Bresenham line can skip a corner that the driven segment clips). The samples
    of each segment are those of ``np.linspace(0, 1, n)`` (s * (1 / (n - 1)), the last
    exactly 1), n = 4 x its longest axis + 1; shorter segments repeat their end cell up
    to the longest one's count, which changes no answer."""
    a = np.asarray(a, float)
    delta = np.asarray(ends, float) - a
    n = np.ceil(4 * np.abs(delta).max(axis=1)).astype(np.int64) + 1
    s = np.arange(int(n.max()), dtype=float)
    step = 1.0 / np.maximum(n - 1, 1).astype(float)  # n = 1 (a = end): every sample is a
    t = s[None, :] * step[:, None]
    t[s[None, :] >= (n - 1)[:, None]] = 1.0
    cells = np.floor(a + t[:, :, None] * delta[:, None, :] + 0.5).astype(np.int64)
    return traversable[cells[..., 0], cells[..., 1]].all(axis=1)


def prune_path(cells: np.ndarray, traversable: np.ndarray) -> np.ndarray:
    """Indices of the cells to keep as waypoints: from each kept cell, skip ahead while
    the next later cell is still in straight line of sight over ``traversable`` cells
    (stopping at the first that is not). The first and last cells are always kept.
    The later cells are tested in batches (8, 16, ... at once) instead of one by one."""
    n = len(cells)
    keep = [0]
    i = 0
    while i < n - 1:
        j = i + 1  # a neighbour cell: always kept in sight
        batch = 8
        while j + 1 < n:
            ahead = cells[j + 1:min(j + 1 + batch, n)]
            free = _lines_free(traversable, cells[i], ahead)
            if not free.all():
                j += int(np.argmin(free))  # the last free cell before the first blocked one
                break
            j += len(ahead)
            batch *= 2
        keep.append(j)
        i = j
    return np.asarray(keep, dtype=np.int64)


def coarsen(traversable: np.ndarray, spec: GridSpec, factor: int) -> tuple[np.ndarray, GridSpec]:
    """The mask on a grid ``factor`` times coarser (same origin): a coarse cell is
    traversable when any of its fine cells is. Inflated obstacles are many cells thick,
    so walls stay closed and doors stay open at small factors."""
    if factor == 1:
        return traversable, spec
    rows = -(-spec.rows // factor) * factor
    cols = -(-spec.cols // factor) * factor
    padded = np.zeros((rows, cols), dtype=bool)
    padded[:spec.rows, :spec.cols] = traversable
    coarse = padded.reshape(rows // factor, factor, cols // factor, factor).any(axis=(1, 3))
    return coarse, GridSpec(spec.origin, spec.resolution * factor, coarse.shape)


def path_length_matrix(traversable: np.ndarray, spec: GridSpec, points_xy,
                       max_snap: float, downsample: int = 1) -> np.ndarray:
    """Symmetric (N, N) geodesic path lengths between world points (one field per
    point, averaged with its transpose since fast marching is not exactly symmetric);
    inf where two points are not connected. ``downsample`` > 1 computes them on a grid
    that many times coarser (see :func:`coarsen`): N fields cost N/downsample^2 as
    much, for lengths good to about a coarse cell."""
    if downsample < 1:
        raise ValueError(f"path_length_matrix: downsample must be >= 1, got {downsample}")
    traversable, spec = coarsen(np.asarray(traversable, dtype=bool), spec, int(downsample))
    max_snap = max(max_snap, spec.resolution)
    points = np.asarray(points_xy, dtype=float).reshape(-1, 2)
    n = len(points)
    cost = np.zeros((n, n))
    for i in range(n):
        cost[i] = compute_distance_field(traversable, spec, points[i]).cost_to(points, max_snap)
    cost = 0.5 * (cost + cost.T)
    np.fill_diagonal(cost, 0.0)
    return cost
