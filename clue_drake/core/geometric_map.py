"""The geometric map M_geo and its frontiers (paper §III-B).

M_geo holds one code per cell (``UNKNOWN``/``FREE``/``OCCUPIED`` from
:mod:`clue_drake.core.grid`): a cell any frame saw becomes FREE, a cell holding an
obstacle point becomes OCCUPIED and stays so (obstacles are sticky, as in VLFM: a later
view that misses a thin obstacle does not erase it).

Frontiers are "centre points along boundaries between explored and unexplored regions".
As in VLFM they live on the navigable explored space (FREE cells farther than the agent
radius from any obstacle): the boundary of that region is traced with
``cv2.findContours``, the runs of boundary cells that touch UNKNOWN are the frontier
segments, and each segment's centre is its arc-length midpoint. Segments shorter than
``min_frontier_size`` (arc length, metres) are dropped.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from clue_drake.core.depth_projection import FrameProjection, MappingParams
from clue_drake.core.grid import FREE, OCCUPIED, UNKNOWN, GridLayer, GridSpec


@dataclass(frozen=True)
class Frontiers:
    """Frontier centres ``points`` (N, 2) world xy and each segment's arc length
    ``sizes`` (N,) in metres, longest first."""

    points: np.ndarray
    sizes: np.ndarray

    def __len__(self):
        return len(self.sizes)


class GeometricMap:
    """M_geo on ``spec``: ``reset()``, ``update(projection)``, read-outs ``codes``,
    :meth:`explored`, :meth:`navigable`, :meth:`frontiers`."""

    def __init__(self, spec: GridSpec, params: MappingParams):
        self.spec = spec
        params.validate()
        self.params = params
        self.codes = np.full(spec.shape, UNKNOWN, dtype=np.uint8)
        self.camera_xy: np.ndarray | None = None  # the last frame's, for VLFM's frontier rule

    def reset(self) -> None:
        self.codes[:] = UNKNOWN
        self.camera_xy = None

    def update(self, projection: FrameProjection) -> None:
        """Fold in one frame: its visible cells become FREE unless already OCCUPIED,
        its obstacle cells OCCUPIED."""
        if projection.spec != self.spec:
            raise ValueError(f"GeometricMap.update: projection grid {projection.spec} is "
                             f"not the map grid {self.spec}")
        win = self.codes[projection.window]
        win[projection.visible & (win == UNKNOWN)] = FREE
        win[projection.obstacles] = OCCUPIED
        self.camera_xy = np.asarray(projection.camera_xy, dtype=float)

    def explored(self) -> np.ndarray:
        """Cells any frame saw (FREE or OCCUPIED)."""
        return self.codes != UNKNOWN

    def layer(self) -> GridLayer:
        return GridLayer(self.spec, self.codes)

    def navigable(self) -> np.ndarray:
        return navigable_mask(self.codes, self.spec.resolution, self.params.agent_radius)

    def frontiers(self) -> Frontiers:
        if self.params.frontier_rule == "vlfm" and self.camera_xy is not None:
            from clue_drake.core.peer_maps import vlfm_frontiers  # peer_maps builds on this module
            return vlfm_frontiers(self.codes, self.spec, self.camera_xy, self.params)
        return extract_frontiers(self.codes, self.spec, agent_radius=self.params.agent_radius,
                                 min_size=self.params.min_frontier_size)


def navigable_mask(codes: np.ndarray, resolution: float, agent_radius: float) -> np.ndarray:
    """FREE cells whose centre is more than ``agent_radius`` from the centre of every
    OCCUPIED cell (exact Euclidean distance transform, so the radius need not be a
    whole number of cells)."""
    free = codes == FREE
    occupied = codes == OCCUPIED
    if agent_radius <= 0 or not occupied.any():
        return free
    dist = cv2.distanceTransform((~occupied).astype(np.uint8), cv2.DIST_L2,
                                 cv2.DIST_MASK_PRECISE)
    return free & (dist * resolution > agent_radius)


def explored_window(codes: np.ndarray, pad: int) -> tuple[slice, slice] | None:
    """Slices of the bounding box of the explored (not UNKNOWN) cells grown by ``pad``
    cells and clipped to the grid; None when nothing is explored. Outside it every
    cell is UNKNOWN, so map read-outs computed on the window are exact and cost the
    explored area, not the whole (mostly unseen) map."""
    rows = np.flatnonzero((codes != UNKNOWN).any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero((codes != UNKNOWN).any(axis=0))
    return (slice(max(rows[0] - pad, 0), min(rows[-1] + pad + 1, codes.shape[0])),
            slice(max(cols[0] - pad, 0), min(cols[-1] + pad + 1, codes.shape[1])))


def extract_frontiers(codes: np.ndarray, spec: GridSpec, *, agent_radius: float,
                      min_size: float) -> Frontiers:
    """Frontier centres of the code map ``codes`` on ``spec`` (see module docstring)."""
    if codes.shape != tuple(spec.shape):
        raise ValueError(f"extract_frontiers: codes shape {codes.shape} is not the grid's "
                         f"{spec.shape}")
    # Two unknown cells around the explored box keep its contours and unknown
    # neighbours exactly as on the whole grid.
    window = explored_window(codes, pad=2)
    if window is None:
        return Frontiers(np.zeros((0, 2)), np.zeros(0))
    offset = np.array([window[0].start, window[1].start])
    codes = codes[window]
    nav = navigable_mask(codes, spec.resolution, agent_radius).astype(np.uint8)
    touches_unknown = cv2.dilate((codes == UNKNOWN).astype(np.uint8), np.ones((3, 3), np.uint8))
    contours, _ = cv2.findContours(nav, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
    return contour_frontiers(contours, touches_unknown.astype(bool), spec, offset, min_size)


def contour_frontiers(contours, on_frontier: np.ndarray, spec: GridSpec, offset, min_size: float) -> Frontiers:
    """The runs of contour cells (``cv2.findContours`` output with CHAIN_APPROX_NONE, on
    a window whose cell (0, 0) is ``offset`` of ``spec``) where ``on_frontier`` is set,
    as frontiers: each run's arc-length midpoint and length, runs of two cells or more
    and at least ``min_size`` long."""
    points, sizes = [], []
    for contour in contours:
        cells = contour[:, 0, ::-1]  # (row, col) in boundary order, in the window
        for run in _circular_runs(on_frontier[cells[:, 0], cells[:, 1]]):
            path = cells[run].astype(float)
            steps = np.hypot(*np.diff(path, axis=0).T)
            arc = np.concatenate([[0.0], np.cumsum(steps)])
            length = arc[-1] * spec.resolution
            if length < min_size or len(path) < 2:
                continue
            row = np.interp(arc[-1] / 2, arc, path[:, 0]) + offset[0]
            col = np.interp(arc[-1] / 2, arc, path[:, 1]) + offset[1]
            points.append(spec.cell_to_world(row, col))
            sizes.append(length)
    if not sizes:
        return Frontiers(np.zeros((0, 2)), np.zeros(0))
    order = np.argsort(sizes, kind="stable")[::-1]
    return Frontiers(np.asarray(points)[order], np.asarray(sizes)[order])


def _circular_runs(flags: np.ndarray) -> list[np.ndarray]:
    """Index arrays of the maximal runs of True in the circular sequence ``flags``
    (a closed contour), each in sequence order; an all-True loop comes back closed
    (its first index repeated at the end) so its arc length is the whole perimeter."""
    n = len(flags)
    if n == 0 or not flags.any():
        return []
    if flags.all():
        return [np.arange(n + 1) % n]
    start = int(np.argmin(flags))  # a False element: no run wraps past it
    idx = (np.arange(n) + start) % n
    f = flags[idx].astype(np.int8)
    edges = np.diff(np.concatenate([[0], f, [0]]))
    return [idx[s:e] for s, e in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1))]
