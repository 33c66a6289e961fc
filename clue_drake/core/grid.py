"""Top-down 2D grids shared by every map (paper §III-B).

Convention, stated once for the whole package: a grid covers the world rectangle
``[x0, x0 + cols*res) x [y0, y0 + rows*res)`` in the world frame (z up, metres).
Cell ``(row, col)`` covers ``x in [x0 + col*res, x0 + (col+1)*res)`` and
``y in [y0 + row*res, y0 + (row+1)*res)``; rows grow with +y and columns with +x.
So ``array[row, col]`` shown with ``origin="lower"`` is the map seen from above.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class GridSpec:
    """Geometry of a 2D grid: lower-left world corner ``origin`` (x0, y0), cell size
    ``resolution`` in metres (0.05 m by default, as VLFM and ApexNav), and ``shape``
    (rows, cols)."""

    origin: tuple[float, float]
    resolution: float
    shape: tuple[int, int]

    def __post_init__(self):
        if not (np.isfinite(self.resolution) and self.resolution > 0):
            raise ValueError(f"GridSpec.resolution must be > 0, got {self.resolution}")
        if len(self.shape) != 2 or min(self.shape) <= 0:
            raise ValueError(f"GridSpec.shape must be two positive ints, got {self.shape}")

    @staticmethod
    def from_bounds(xmin: float, ymin: float, xmax: float, ymax: float,
                    resolution: float = 0.05, margin: float = 0.0) -> GridSpec:
        """The smallest grid covering the rectangle grown by ``margin``."""
        x0, y0 = xmin - margin, ymin - margin
        cols = int(np.ceil((xmax + margin - x0) / resolution - 1e-9))
        rows = int(np.ceil((ymax + margin - y0) / resolution - 1e-9))
        return GridSpec((float(x0), float(y0)), float(resolution), (max(rows, 1), max(cols, 1)))

    @staticmethod
    def centered(center_xy, size_m: float, resolution: float = 0.05) -> GridSpec:
        """A square grid of side ``size_m`` centred on ``center_xy``."""
        n = int(round(size_m / resolution))
        half = n * resolution / 2
        return GridSpec((float(center_xy[0]) - half, float(center_xy[1]) - half),
                        float(resolution), (n, n))

    @property
    def rows(self) -> int:
        return self.shape[0]

    @property
    def cols(self) -> int:
        return self.shape[1]

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax), the order matplotlib's ``imshow`` expects."""
        x0, y0 = self.origin
        return (x0, x0 + self.cols * self.resolution, y0, y0 + self.rows * self.resolution)

    def world_to_cell(self, xy) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols) integer indices of world points ``xy`` (..., 2); may fall
        outside the grid: check with :meth:`contains`."""
        xy = np.asarray(xy, dtype=float)
        col = np.floor((xy[..., 0] - self.origin[0]) / self.resolution).astype(np.int64)
        row = np.floor((xy[..., 1] - self.origin[1]) / self.resolution).astype(np.int64)
        return row, col

    def cell_to_world(self, row, col) -> np.ndarray:
        """World (x, y) of cell centres, shape (..., 2)."""
        row = np.asarray(row, dtype=float)
        col = np.asarray(col, dtype=float)
        x = self.origin[0] + (col + 0.5) * self.resolution
        y = self.origin[1] + (row + 0.5) * self.resolution
        return np.stack([x, y], axis=-1)

    def window(self, rows: slice, cols: slice) -> GridSpec:
        """The cells ``rows`` x ``cols`` (index slices, start < stop) as a grid of their own."""
        return GridSpec((float(self.origin[0] + cols.start * self.resolution),
                         float(self.origin[1] + rows.start * self.resolution)),
                        self.resolution, (rows.stop - rows.start, cols.stop - cols.start))

    def offset_in(self, parent: GridSpec) -> tuple[int, int]:
        """(row, col) of this grid's first cell in ``parent``, a grid of the same
        resolution it was cut from (windows are cut on cell boundaries)."""
        if not np.isclose(self.resolution, parent.resolution):
            raise ValueError(f"grid resolution {self.resolution} != {parent.resolution}")
        return tuple(int(round((self.origin[i] - parent.origin[i]) / parent.resolution)) for i in (1, 0))

    def contains(self, row, col) -> np.ndarray:
        row = np.asarray(row)
        col = np.asarray(col)
        return (row >= 0) & (row < self.rows) & (col >= 0) & (col < self.cols)

    def clamp(self, row, col) -> tuple[np.ndarray, np.ndarray]:
        """The cells on the grid nearest to (row, col) indices that may fall outside it."""
        return np.clip(row, 0, self.rows - 1), np.clip(col, 0, self.cols - 1)

    def cell_centers(self) -> tuple[np.ndarray, np.ndarray]:
        """World x and y of every cell centre, each of shape ``shape``."""
        x = self.origin[0] + (np.arange(self.cols) + 0.5) * self.resolution
        y = self.origin[1] + (np.arange(self.rows) + 0.5) * self.resolution
        return np.meshgrid(x, y)

    def zeros(self, dtype=np.float32) -> np.ndarray:
        return np.zeros(self.shape, dtype=dtype)


@dataclass
class GridLayer:
    """One map read-out: values on a grid. ``data`` has shape ``spec.shape``; maps are
    float32 and masks bool/uint8. This is what map output ports carry. ``support``
    (rows slice, cols slice), when known, is a window outside which every cell is 0, so
    consumers may work on it alone."""

    spec: GridSpec
    data: np.ndarray
    support: tuple[slice, slice] | None = None

    def __post_init__(self):
        if tuple(self.data.shape[:2]) != tuple(self.spec.shape):
            raise ValueError(
                f"GridLayer.data shape {self.data.shape} does not match grid {self.spec.shape}")

    def value_at(self, xy) -> np.ndarray:
        """Values at world points (nearest cell); NaN outside the grid."""
        row, col = self.spec.world_to_cell(xy)
        inside = self.spec.contains(row, col)
        out = np.full(np.shape(row), np.nan, dtype=np.float64)
        out[inside] = self.data[row[inside], col[inside]]
        return out


def union_window(windows) -> tuple[slice, slice]:
    """The smallest window (rows slice, cols slice) holding every one of ``windows``
    (empty ones, start >= stop, hold nothing); empty when all are."""
    boxes = [(w[0].start, w[0].stop, w[1].start, w[1].stop) for w in windows
             if w[0].start < w[0].stop and w[1].start < w[1].stop]
    if not boxes:
        return slice(0, 0), slice(0, 0)
    r0, r1, c0, c1 = zip(*boxes)
    return slice(min(r0), max(r1)), slice(min(c0), max(c1))


# Cell codes of the geometric map M_geo (paper §III-B), shared by mapping and planning.
UNKNOWN: int = 0  # never seen
FREE: int = 1  # seen, traversable floor ("explored")
OCCUPIED: int = 2  # seen obstacle
