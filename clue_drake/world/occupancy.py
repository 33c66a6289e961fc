"""Top-down occupancy of a house: walls and object footprints rasterised on a grid.

This is the ground-truth geometry the evaluation (``ground_truth.py``) and the house
generator's reachability checks stand on. It follows the grid convention of
``clue_drake.core.grid`` and fills polygons with OpenCV (``cv2.fillPoly``): a cell
belongs to a polygon when the polygon overlaps it (to 1/128 of a cell), so a wall
0.1 m thick on round coordinates covers exactly two 0.05 m cells and a picture 2 cm
thick still marks the cells it touches.

Walls are full-height slabs with their door openings cut out at every height (a lintel
above a door never blocks the floor); objects count where their vertical extent
``[z, z + height]`` overlaps the height band asked for.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from clue_drake.core.grid import GridSpec
from clue_drake.world.house import Door, House, Wall

_SHIFT = 8  # fixed-point bits for cv2.fillPoly: 1/256 cell accuracy


@dataclass(frozen=True)
class WallPiece:
    """A solid stretch of a wall between door openings (full wall height)."""

    wall_id: str
    start: tuple[float, float]
    end: tuple[float, float]
    thickness: float
    height: float

    def polygon(self) -> np.ndarray:
        """The (4, 2) top-down rectangle of the piece, counter-clockwise."""
        return segment_rectangle(self.start, self.end, self.thickness)


def segment_rectangle(start, end, thickness: float) -> np.ndarray:
    """(4, 2) corners of the rectangle of width ``thickness`` centred on a segment."""
    a, b = np.asarray(start, float), np.asarray(end, float)
    d = b - a
    n = np.array([-d[1], d[0]]) / np.linalg.norm(d) * (thickness / 2)
    return np.array([a - n, b - n, b + n, a + n])


def wall_frame(wall: Wall) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(start, unit direction start->end, unit left normal) of a wall."""
    a = np.asarray(wall.start, float)
    d = np.asarray(wall.end, float) - a
    u = d / np.linalg.norm(d)
    return a, u, np.array([-u[1], u[0]])


def door_center(house: House, door: Door) -> np.ndarray:
    """World (x, y) of the middle of a door opening, on its wall's centre line."""
    a, u, _ = wall_frame(house.wall(door.wall))
    return a + door.offset * u


def wall_pieces(house: House) -> list[WallPiece]:
    """Every wall split at its door openings, openings removed."""
    cuts: dict[str, list[tuple[float, float]]] = {w.id: [] for w in house.walls}
    for d in house.doors:
        cuts[d.wall].append((d.offset - d.width / 2, d.offset + d.width / 2))
    pieces = []
    for w in house.walls:
        a, u, _ = wall_frame(w)
        s = 0.0
        for lo, hi in sorted(cuts[w.id]) + [(w.length, w.length)]:
            if lo - s > 1e-9:
                pieces.append(WallPiece(w.id, tuple(a + s * u), tuple(a + lo * u),
                                        w.thickness, w.height))
            s = max(s, hi)
    return pieces


def fill_polygons(mask: np.ndarray, spec: GridSpec, polygons, value=1) -> np.ndarray:
    """Fill world-frame polygons (each (N, 2) of x, y) into ``mask`` (uint8, shape
    ``spec.shape``) in place; returns ``mask``."""
    if not len(polygons):
        return mask
    scale = (1 << _SHIFT) / spec.resolution
    for p in polygons:
        p = np.asarray(p, float)
        # Pixel (col, row) centres sit at integer coordinates: world x -> (x - x0)/res - 0.5.
        uv = np.stack([(p[:, 0] - spec.origin[0]) * scale - (1 << (_SHIFT - 1)),
                       (p[:, 1] - spec.origin[1]) * scale - (1 << (_SHIFT - 1))], axis=1)
        q = np.round(uv).astype(np.int32)
        # Shrink by 2/256 cell towards the centroid: cv2.fillPoly also fills the cells
        # the outline touches, and an edge lying exactly on a cell boundary must not
        # claim the cell beyond it.
        q -= 2 * np.sign(q - q.mean(axis=0)).astype(np.int32)
        # One call per polygon: fillPoly given several treats overlaps as holes.
        cv2.fillPoly(mask, [q.reshape(-1, 1, 2)], int(value), lineType=cv2.LINE_8, shift=_SHIFT)
    return mask


def rasterize_walls(house: House, spec: GridSpec) -> np.ndarray:
    """bool mask of wall cells (door openings free)."""
    mask = np.zeros(spec.shape, np.uint8)
    return fill_polygons(mask, spec, [p.polygon() for p in wall_pieces(house)]).astype(bool)


def rasterize_obstacles(house: House, spec: GridSpec, z_band=(0.0, 2.5)) -> np.ndarray:
    """bool mask of cells blocked by walls or by objects whose vertical extent
    ``[z, z + height]`` overlaps ``z_band`` (open intervals: an object resting on top of
    the band, or hanging just above it, does not count)."""
    lo, hi = float(z_band[0]), float(z_band[1])
    if not hi > lo:
        raise ValueError(f"rasterize_obstacles: z_band must be (low, high) with high > low, got {z_band}")
    mask = np.zeros(spec.shape, np.uint8)
    fill_polygons(mask, spec, [p.polygon() for p in wall_pieces(house)])
    polys = [o.footprint() for o in house.objects
             if o.position[2] < hi and o.position[2] + o.size[2] > lo]
    return fill_polygons(mask, spec, polys).astype(bool)


def house_footprint_mask(house: House, spec: GridSpec) -> np.ndarray:
    """bool mask of cells inside some room polygon (rooms reach the wall centre lines)."""
    mask = np.zeros(spec.shape, np.uint8)
    return fill_polygons(mask, spec, [r.polygon for r in house.rooms]).astype(bool)


def house_grid(house: House, resolution: float = 0.05, margin: float = 0.25) -> GridSpec:
    """A grid over the house grown by ``margin``, its origin on a multiple of
    ``resolution`` so walls on round coordinates fall on cell boundaries."""
    xmin, ymin, xmax, ymax = house.bounds
    x0 = math.floor((xmin - margin) / resolution + 1e-9) * resolution
    y0 = math.floor((ymin - margin) / resolution + 1e-9) * resolution
    return GridSpec.from_bounds(x0, y0, xmax + margin, ymax + margin, resolution)
