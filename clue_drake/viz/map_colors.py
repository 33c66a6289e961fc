"""Map layers as coloured floor meshes for Meshcat (what the paper's Fig. 2 shows: the
value maps of §III-C to §III-F and the geometric map of §III-B, seen from above).

Pure numpy (plus a matplotlib colormap): a :class:`~clue_drake.core.grid.GridLayer` is
downsampled to a coarse cell (0.2 m by default), coloured, and turned into a triangle
mesh with per-vertex colours in the layout ``Meshcat.SetTriangleColorMesh`` takes
(vertices 3xN, faces 3xM, colours 3xN). Only observed cells are drawn.

Which cells are observed: a value map starts at 0 and a cell holds 0 until a view
updates it (``core/value_map.py``), so a value map's observed cells are its finite ones
of magnitude at least ``min_visible`` (which also drops v_object's far Gaussian tails,
eq. 4, evaluated out to 4 sigma); the geometric map's are those not ``UNKNOWN``.

Colours are sRGB, as matplotlib gives them; :func:`srgb_to_linear` converts them for
renderers that treat vertex colours as linear (three.js, so Meshcat).

To keep meshes (and recordings) small, colours are quantised to ``levels`` steps and
each row's runs of cells with the same colour become one quad; a quad has its own four
vertices so every cell shows its colour flat, not blended with its neighbours.
"""

# No `from __future__ import annotations`: yaml_load_typed needs real field types.
import zlib
from dataclasses import dataclass, field

import matplotlib
import numpy as np

from clue_drake.core.grid import FREE, OCCUPIED, UNKNOWN, GridLayer, GridSpec

VALUE_RANGE = (0.0, 0.5)
"""The value maps' fixed colour scale in episode views (recordings, videos): 0 dark, 0.5
bright, above it saturated (scores are ~0.1-0.4), the same in every frame."""


@dataclass
class MapColoring:
    """How a layer is coloured and drawn."""

    cell_size: float = 0.2
    """(m) coarse overlay cell; the map's cells are averaged in blocks of about this size."""
    z: float = 0.02
    """(m) height of the overlay above the floor, so it does not z-fight with it."""
    colormap: str = "viridis"
    """matplotlib colormap of the value maps."""
    levels: int = 32
    """colour steps; equal neighbours along a row merge into one quad."""
    vmin: float | None = None
    """value shown at the colormap's low end; None: the lowest observed value."""
    vmax: float | None = None
    """value shown at the colormap's high end; None: the highest observed value."""
    min_visible: float = 1e-3
    """value-map cells of smaller magnitude count as unobserved (scores are ~0.1-0.4)."""
    free_rgb: list[float] = field(default_factory=lambda: [0.80, 0.86, 0.80])
    """colour of FREE cells of the geometric map."""
    occupied_rgb: list[float] = field(default_factory=lambda: [0.20, 0.20, 0.28])
    """colour of OCCUPIED cells of the geometric map."""

    def validate(self) -> None:
        """Raises ValueError naming a bad field."""
        if not self.cell_size > 0:
            raise ValueError(f"MapColoring.cell_size must be > 0, got {self.cell_size}")
        if not self.min_visible >= 0:
            raise ValueError(f"MapColoring.min_visible must be >= 0, got {self.min_visible}")
        if not np.isfinite(self.z):
            raise ValueError(f"MapColoring.z must be finite, got {self.z}")
        if int(self.levels) != self.levels or self.levels < 2:
            raise ValueError(f"MapColoring.levels must be an integer >= 2, got {self.levels}")
        if self.colormap not in matplotlib.colormaps:
            raise ValueError(f"MapColoring.colormap: unknown matplotlib colormap {self.colormap!r}")
        if self.vmin is not None and self.vmax is not None and not self.vmax > self.vmin:
            raise ValueError(f"MapColoring: vmax ({self.vmax}) must be > vmin ({self.vmin})")
        for name in ("free_rgb", "occupied_rgb"):
            rgb = np.asarray(getattr(self, name), dtype=float)
            if rgb.shape != (3,) or np.any(rgb < 0) or np.any(rgb > 1):
                raise ValueError(f"MapColoring.{name} must be 3 values in [0, 1], got {getattr(self, name)}")


@dataclass
class ColorMesh:
    """A triangle mesh with per-vertex colours, in ``Meshcat.SetTriangleColorMesh``'s
    layout: ``vertices`` (3, N) float64 world points, ``faces`` (3, M) int32 vertex
    indices (counter-clockwise seen from above), ``colors`` (3, N) float64 RGB in [0, 1]."""

    vertices: np.ndarray
    faces: np.ndarray
    colors: np.ndarray

    @staticmethod
    def empty() -> "ColorMesh":
        return ColorMesh(np.zeros((3, 0)), np.zeros((3, 0), dtype=np.int32), np.zeros((3, 0)))

    @property
    def is_empty(self) -> bool:
        return self.faces.shape[1] == 0

    @staticmethod
    def concatenate(meshes) -> "ColorMesh":
        meshes = [m for m in meshes if not m.is_empty]
        if not meshes:
            return ColorMesh.empty()
        offsets = np.cumsum([0] + [m.vertices.shape[1] for m in meshes[:-1]])
        return ColorMesh(np.hstack([m.vertices for m in meshes]),
                         np.hstack([m.faces + o for m, o in zip(meshes, offsets)]).astype(np.int32),
                         np.hstack([m.colors for m in meshes]))


def _factor(spec: GridSpec, cell_size: float) -> int:
    return max(1, int(round(cell_size / spec.resolution)))


def _blocks(a: np.ndarray, f: int, fill) -> np.ndarray:
    """``a`` (R, C) padded with ``fill`` to whole f x f blocks, as (R/f, f, C/f, f)."""
    rows, cols = -(-a.shape[0] // f), -(-a.shape[1] // f)
    if (rows * f, cols * f) != a.shape:
        padded = np.full((rows * f, cols * f), fill, dtype=a.dtype)
        padded[:a.shape[0], :a.shape[1]] = a
        a = padded
    return a.reshape(rows, f, cols, f)


def _coarse_spec(spec: GridSpec, f: int) -> GridSpec:
    return GridSpec(spec.origin, spec.resolution * f, (-(-spec.rows // f), -(-spec.cols // f)))


def downsample_values(layer: GridLayer, cell_size: float, min_visible: float = 0.0) -> GridLayer:
    """Block means of a value map's observed cells (finite, non-zero and of magnitude at
    least ``min_visible``) over blocks of ``round(cell_size / resolution)`` cells; NaN
    where a block saw nothing. The coarse grid keeps the lower-left origin (the last
    row/column may overhang the map)."""
    data = np.asarray(layer.data, dtype=np.float32)
    if data.ndim != 2:
        raise ValueError(f"downsample_values: a value map must be 2D, got shape {data.shape}")
    f = _factor(layer.spec, cell_size)
    observed = np.isfinite(data) & (data != 0) & (np.abs(data) >= min_visible)
    sums = _blocks(np.where(observed, data, np.float32(0)), f, np.float32(0)).sum(axis=(1, 3))
    counts = np.count_nonzero(_blocks(observed, f, False), axis=(1, 3))
    with np.errstate(invalid="ignore", divide="ignore"):
        means = np.where(counts > 0, sums / counts, np.nan)
    return GridLayer(_coarse_spec(layer.spec, f), means.astype(np.float32))


def downsample_codes(layer: GridLayer, cell_size: float) -> GridLayer:
    """Coarse geometric map: a block is OCCUPIED if any of its cells is (an obstacle must
    not vanish when zoomed out), else FREE if any is FREE, else UNKNOWN."""
    codes = np.asarray(layer.data)
    if codes.ndim != 2:
        raise ValueError(f"downsample_codes: the geometric map must be 2D, got shape {codes.shape}")
    f = _factor(layer.spec, cell_size)
    blocks = _blocks(codes.astype(np.uint8), f, UNKNOWN)
    out = np.full(blocks.shape[::2], UNKNOWN, dtype=np.uint8)
    out[(blocks == FREE).any(axis=(1, 3))] = FREE
    out[(blocks == OCCUPIED).any(axis=(1, 3))] = OCCUPIED
    return GridLayer(_coarse_spec(layer.spec, f), out)


def grid_runs_mesh(spec: GridSpec, keys: np.ndarray, palette: np.ndarray, z: float) -> ColorMesh:
    """One flat quad per run of equal ``keys`` along each row, coloured ``palette[key]``.

    ``keys`` (rows, cols) int: the colour index of each cell, negative = not drawn;
    ``palette`` (K, 3) RGB. Quads lie at height ``z``."""
    keys = np.asarray(keys)
    rows, cols = keys.shape
    starts = np.ones_like(keys, dtype=bool)
    starts[:, 1:] = keys[:, 1:] != keys[:, :-1]
    begin = np.flatnonzero(starts.ravel())
    end = np.append(begin[1:], keys.size)  # runs never cross rows: col 0 always starts one
    row = begin // cols
    key = keys.ravel()[begin]
    drawn = key >= 0
    begin, end, row, key = begin[drawn], end[drawn], row[drawn], key[drawn]
    if len(key) == 0:
        return ColorMesh.empty()
    x0 = spec.origin[0] + (begin - row * cols) * spec.resolution
    x1 = spec.origin[0] + (end - row * cols) * spec.resolution
    y0 = spec.origin[1] + row * spec.resolution
    y1 = y0 + spec.resolution
    n = len(key)
    xs = np.stack([x0, x1, x1, x0], axis=1).ravel()
    ys = np.stack([y0, y0, y1, y1], axis=1).ravel()
    vertices = np.stack([xs, ys, np.full(4 * n, float(z))])
    base = 4 * np.arange(n)
    faces = np.stack([np.stack([base, base + 1, base + 2], axis=1),
                      np.stack([base, base + 2, base + 3], axis=1)], axis=1).reshape(-1, 3).T
    colors = np.repeat(np.asarray(palette, dtype=float)[key], 4, axis=0).T
    return ColorMesh(vertices, faces.astype(np.int32), colors)


@dataclass
class CellColors:
    """A coarse layer ready to draw: ``keys`` (rows, cols) colour index per cell on
    ``spec`` (negative = not drawn) into ``palette`` (K, 3) RGB. Two layers with equal
    spec and keys look the same, which is how the visualizer skips re-sending them."""

    spec: GridSpec
    keys: np.ndarray
    palette: np.ndarray

    def mesh(self, z: float) -> ColorMesh:
        return grid_runs_mesh(self.spec, self.keys, self.palette, z)


def value_map_colors(layer: GridLayer, coloring: MapColoring | None = None) -> CellColors:
    """A value map (v_target, v_room, v_object, v_sem) downsampled and coloured: block
    means are scaled to [vmin, vmax] (the observed range where None), quantised to
    ``levels`` steps, and each step takes the colormap at its middle; a constant map
    shows the colormap's middle; blocks that saw nothing are not drawn."""
    coloring = coloring or MapColoring()
    coloring.validate()
    coarse = downsample_values(layer, coloring.cell_size, coloring.min_visible)
    values = coarse.data
    levels = int(coloring.levels)
    palette = matplotlib.colormaps[coloring.colormap]((np.arange(levels) + 0.5) / levels)[:, :3]
    keys = np.full(values.shape, -1, dtype=np.int64)
    finite = np.isfinite(values)
    if finite.any():
        seen = values[finite]
        lo = coloring.vmin if coloring.vmin is not None else float(seen.min())
        hi = coloring.vmax if coloring.vmax is not None else float(seen.max())
        t = np.clip((seen - lo) / (hi - lo), 0.0, 1.0) if hi > lo else np.full(len(seen), 0.5)
        keys[finite] = np.minimum((t * levels).astype(np.int64), levels - 1)
    return CellColors(coarse.spec, keys, palette)


def geometric_map_colors(layer: GridLayer, coloring: MapColoring | None = None) -> CellColors:
    """The geometric map M_geo downsampled (:func:`downsample_codes`): FREE and OCCUPIED
    cells in their colours, UNKNOWN cells not drawn."""
    coloring = coloring or MapColoring()
    coloring.validate()
    coarse = downsample_codes(layer, coloring.cell_size)
    palette = np.zeros((3, 3))
    palette[FREE] = coloring.free_rgb
    palette[OCCUPIED] = coloring.occupied_rgb
    keys = np.where(coarse.data == UNKNOWN, -1, coarse.data.astype(np.int64))
    return CellColors(coarse.spec, keys, palette)


def value_map_mesh(layer: GridLayer, coloring: MapColoring | None = None) -> ColorMesh:
    """A value map as a coloured floor mesh of its observed cells at ``coloring.z``."""
    coloring = coloring or MapColoring()
    return value_map_colors(layer, coloring).mesh(coloring.z)


def geometric_map_mesh(layer: GridLayer, coloring: MapColoring | None = None) -> ColorMesh:
    """The geometric map as a free/obstacle floor mesh at ``coloring.z``."""
    coloring = coloring or MapColoring()
    return geometric_map_colors(layer, coloring).mesh(coloring.z)


_OCTAHEDRON_DIRS = np.array([[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
_OCTAHEDRON_FACES = np.array([[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4],
                              [1, 0, 5], [2, 1, 5], [3, 2, 5], [0, 3, 5]])


def markers_mesh(points: np.ndarray, radius: float, rgb) -> ColorMesh:
    """Small octahedra (one mesh for all) centred on ``points`` (N, 3); ``rgb`` is one
    colour (3,) or one per point (N, 3). Markers of many points cost one Meshcat object."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    n = len(points)
    if n == 0:
        return ColorMesh.empty()
    rgb = np.broadcast_to(np.asarray(rgb, dtype=float), (n, 3))
    vertices = (points[:, None, :] + radius * _OCTAHEDRON_DIRS[None]).reshape(-1, 3).T
    faces = (_OCTAHEDRON_FACES[None] + 6 * np.arange(n)[:, None, None]).reshape(-1, 3).T
    colors = np.repeat(rgb, 6, axis=0).T
    return ColorMesh(vertices, faces.astype(np.int32), colors)


def ribbon_mesh(points: np.ndarray, width: float, z: float, rgb) -> ColorMesh:
    """A polyline (M, 2) as a flat ribbon of ``width`` at height ``z``, one quad per
    segment (WebGL draws lines one pixel wide whatever width is asked, so a path drawn
    as a line is hard to see)."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    p, q = points[:-1], points[1:]
    d = q - p
    length = np.linalg.norm(d, axis=1)
    keep = length > 1e-9
    p, q, d, length = p[keep], q[keep], d[keep], length[keep]
    n = len(p)
    if n == 0:
        return ColorMesh.empty()
    left = np.column_stack([-d[:, 1], d[:, 0]]) / length[:, None] * (width / 2)
    corners = np.stack([p - left, q - left, q + left, p + left], axis=1).reshape(-1, 2)
    vertices = np.vstack([corners.T, np.full(4 * n, float(z))])
    base = 4 * np.arange(n)
    faces = np.stack([np.stack([base, base + 1, base + 2], axis=1),
                      np.stack([base, base + 2, base + 3], axis=1)], axis=1).reshape(-1, 3).T
    colors = np.tile(np.asarray(rgb, dtype=float).reshape(3, 1), 4 * n)
    return ColorMesh(vertices, faces.astype(np.int32), colors)


def srgb_to_linear(rgb: np.ndarray) -> np.ndarray:
    """sRGB colour components in [0, 1] to linear light (IEC 61966-2-1), what three.js
    expects of vertex colours; sent unconverted, colours look washed out and dark
    viridis purple turns magenta."""
    rgb = np.asarray(rgb, dtype=float)
    return np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)


def category_rgb(category: str, colormap: str = "tab20") -> np.ndarray:
    """A stable colour per category name (CRC-32 of the name into a qualitative
    colormap; Python's ``hash`` of a str changes from run to run)."""
    cmap = matplotlib.colormaps[colormap]
    return np.asarray(cmap(zlib.crc32(category.encode()) % cmap.N)[:3])
