"""VLFM's frontier map on our M_geo (``MappingParams.frontier_rule = "vlfm"``), as
VLFM's ``ObstacleMap`` and its ``frontier_exploration`` dependency compute it
(docs/peers.md):

1. navigable: every cell not within the ``inflation_square_cells`` square (7 x 7) of
   an obstacle cell; unknown cells are navigable, as in VLFM;
2. explored: the seen cells grown by a 3 x 3 square, kept where navigable, and then
   only the outer contour that holds the agent (else the nearest one), filled;
3. that area grown by a 5 x 5 square and cut to navigable again; unexplored navigable
   pockets inside it smaller than ``min_unexplored_area`` become explored;
4. frontiers: the runs of that area's contour cells with an unexplored navigable cell
   in their 3 x 3 neighbourhood (frontier_exploration's 3 x 3 blur), each given by its
   arc-length midpoint.

VLFM keeps its explored area from frame to frame and reveals it by casting rays on its
navigable map; we derive it each tick from the cells the depth frames saw (the same
rays, stopped at obstacles), so an area once cut off the agent's contour comes back
when it joins it again.
"""

import cv2
import numpy as np

from clue_drake.core.depth_projection import MappingParams
from clue_drake.core.geometric_map import Frontiers, contour_frontiers, explored_window
from clue_drake.core.grid import OCCUPIED, UNKNOWN, GridSpec

_SQUARE3 = np.ones((3, 3), np.uint8)
_SQUARE5 = np.ones((5, 5), np.uint8)


def vlfm_navigable(codes: np.ndarray, kernel_cells: int) -> np.ndarray:
    """Cells outside the ``kernel_cells`` square dilation of the OCCUPIED cells."""
    occupied = (codes == OCCUPIED).astype(np.uint8)
    return cv2.dilate(occupied, np.ones((kernel_cells, kernel_cells), np.uint8)) == 0


def agent_component(mask: np.ndarray, agent_rc) -> np.ndarray:
    """The filled outer contour of ``mask`` that holds cell ``agent_rc`` (row, col), else
    the one nearest it; ``mask`` itself when it has at most one (VLFM's explored area)."""
    mask = mask.astype(np.uint8)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if len(contours) <= 1:
        return mask.astype(bool)
    point = (float(agent_rc[1]), float(agent_rc[0]))  # OpenCV: (x = col, y = row)
    signed = [cv2.pointPolygonTest(c, point, True) for c in contours]
    inside = [i for i, d in enumerate(signed) if d >= 0]
    best = inside[0] if inside else int(np.argmin(np.abs(signed)))
    out = np.zeros_like(mask)
    cv2.drawContours(out, contours, best, 1, -1)
    return out.astype(bool)


def fill_small_unexplored(navigable: np.ndarray, explored: np.ndarray, max_cells: float) -> np.ndarray:
    """``explored`` with every unexplored navigable pocket whose contour encloses less
    than ``max_cells`` cells and holds only unexplored navigable cells filled in
    (frontier_exploration's ``filter_out_small_unexplored``)."""
    unexplored = (navigable & ~explored).astype(np.uint8)
    contours, _ = cv2.findContours(unexplored, cv2.RETR_TREE, cv2.CHAIN_APPROX_SIMPLE)
    out = explored.astype(np.uint8)
    for contour in contours:
        if cv2.contourArea(contour) >= max_cells:
            continue
        region = cv2.drawContours(np.zeros_like(unexplored), [contour], 0, 1, -1).astype(bool)
        if unexplored[region].all():
            cv2.drawContours(out, [contour], 0, 1, -1)
    return out.astype(bool)


def vlfm_frontiers(codes: np.ndarray, spec: GridSpec, agent_xy, params: MappingParams) -> Frontiers:
    """Frontiers of M_geo ``codes`` on ``spec`` by VLFM's rule (module docstring), the
    agent at world ``agent_xy``."""
    if codes.shape != tuple(spec.shape):
        raise ValueError(f"vlfm_frontiers: codes shape {codes.shape} is not the grid's {spec.shape}")
    # Outside the explored box grown by the dilations every cell is unknown and navigable.
    window = explored_window(codes, pad=params.inflation_square_cells // 2 + 4)
    if window is None:
        return Frontiers(np.zeros((0, 2)), np.zeros(0))
    offset = np.array([window[0].start, window[1].start])
    codes = codes[window]
    navigable = vlfm_navigable(codes, params.inflation_square_cells)
    explored = (cv2.dilate((codes != UNKNOWN).astype(np.uint8), _SQUARE3) > 0) & navigable
    row, col = spec.world_to_cell(np.asarray(agent_xy, float)[:2])
    explored = agent_component(explored, (int(row) - offset[0], int(col) - offset[1]))
    explored = (cv2.dilate(explored.astype(np.uint8), _SQUARE5) > 0) & navigable
    explored = fill_small_unexplored(navigable, explored, params.min_unexplored_area / spec.resolution ** 2)
    unexplored = (navigable & ~explored).astype(np.uint8)
    on_frontier = cv2.dilate(unexplored, _SQUARE3) > 0
    contours, _ = cv2.findContours(explored.astype(np.uint8), cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
    return contour_frontiers(contours, on_frontier, spec, offset, min_size=0.0)
