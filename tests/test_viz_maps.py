"""Map layers -> coloured floor meshes (clue_drake/viz/map_colors.py), hand-computed."""

import numpy as np
import pytest
from pydrake.common.yaml import yaml_load_typed

from clue_drake.core.grid import FREE, OCCUPIED, UNKNOWN, GridLayer, GridSpec
from clue_drake.viz.map_colors import (
    ColorMesh,
    MapColoring,
    category_rgb,
    downsample_codes,
    downsample_values,
    geometric_map_colors,
    geometric_map_mesh,
    grid_runs_mesh,
    markers_mesh,
    ribbon_mesh,
    srgb_to_linear,
    value_map_colors,
    value_map_mesh,
)

# viridis at the middles of 4 levels: (k + 0.5) / 4
VIRIDIS_4 = np.array([[0.278826, 0.175490, 0.483397],
                      [0.172719, 0.448791, 0.557885],
                      [0.157851, 0.683765, 0.501686],
                      [0.678489, 0.863742, 0.189503]])


def test_downsample_values_averages_observed_cells_per_block():
    spec = GridSpec((1.0, 2.0), 0.05, (4, 4))
    data = np.array([[0.1, 0.3, 0.0, 0.0],
                     [0.0, 0.0, 0.0, 0.0],
                     [0.4, np.nan, 1.0, 2.0],
                     [0.4, 0.4, 3.0, 4.0]], dtype=np.float32)
    coarse = downsample_values(GridLayer(spec, data), 0.1)
    assert coarse.spec == GridSpec((1.0, 2.0), 0.1, (2, 2))
    # block (0,0): mean of 0.1 and 0.3 (zeros are unseen); (0,1) saw nothing;
    # (1,0): NaN is unseen; (1,1): mean of 1..4
    np.testing.assert_allclose(coarse.data, [[0.2, np.nan], [0.4, 2.5]], rtol=1e-6)


def test_downsample_pads_a_ragged_edge_with_unseen_cells():
    spec = GridSpec((0.0, 0.0), 0.05, (3, 5))
    data = np.zeros((3, 5), dtype=np.float32)
    data[2, 4] = 0.7
    coarse = downsample_values(GridLayer(spec, data), 0.1)
    assert coarse.spec.shape == (2, 3)
    np.testing.assert_allclose(coarse.data, [[np.nan] * 3, [np.nan, np.nan, 0.7]], rtol=1e-6)


def test_far_gaussian_tails_count_as_unobserved():
    spec = GridSpec((0.0, 0.0), 0.2, (1, 3))
    layer = GridLayer(spec, np.array([[0.3, 5e-4, 0.0]], dtype=np.float32))
    # by default 5e-4 is a tail: one value left, a constant map, the middle colour
    np.testing.assert_array_equal(value_map_colors(layer, MapColoring(levels=4)).keys, [[2, -1, -1]])
    np.testing.assert_array_equal(value_map_colors(layer, MapColoring(levels=4, min_visible=0)).keys,
                                  [[3, 0, -1]])


def test_downsample_codes_keeps_obstacles():
    spec = GridSpec((0.0, 0.0), 0.05, (2, 6))
    codes = np.array([[FREE, FREE, UNKNOWN, FREE, UNKNOWN, UNKNOWN],
                      [FREE, OCCUPIED, UNKNOWN, UNKNOWN, UNKNOWN, UNKNOWN]], dtype=np.uint8)
    coarse = downsample_codes(GridLayer(spec, codes), 0.1)
    np.testing.assert_array_equal(coarse.data, [[OCCUPIED, FREE, UNKNOWN]])


def test_runs_merge_into_quads_with_their_corners_and_colours():
    spec = GridSpec((1.0, 2.0), 0.5, (2, 3))
    keys = np.array([[0, 0, 1],
                     [-1, 1, 1]])
    palette = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    mesh = grid_runs_mesh(spec, keys, palette, z=0.02)
    assert mesh.vertices.shape == (3, 12) and mesh.faces.shape == (3, 6) and mesh.colors.shape == (3, 12)
    assert mesh.faces.dtype == np.int32
    quads = mesh.vertices.T.reshape(3, 4, 3)
    # row 0, cols 0-1 (red); row 0, col 2 (blue); row 1, cols 1-2 (blue)
    np.testing.assert_allclose(quads[0, :, :2], [[1.0, 2.0], [2.0, 2.0], [2.0, 2.5], [1.0, 2.5]])
    np.testing.assert_allclose(quads[1, :, :2], [[2.0, 2.0], [2.5, 2.0], [2.5, 2.5], [2.0, 2.5]])
    np.testing.assert_allclose(quads[2, :, :2], [[1.5, 2.5], [2.5, 2.5], [2.5, 3.0], [1.5, 3.0]])
    np.testing.assert_allclose(quads[..., 2], 0.02)
    np.testing.assert_allclose(mesh.colors.T.reshape(3, 4, 3)[:, 0], palette[[0, 1, 1]])
    # counter-clockwise seen from above: every face's normal points up
    v = mesh.vertices.T
    a, b, c = (v[mesh.faces[i]] for i in range(3))
    assert np.all(np.cross(b - a, c - a)[:, 2] > 0)


def test_nothing_observed_gives_an_empty_mesh():
    spec = GridSpec((0.0, 0.0), 0.05, (8, 8))
    mesh = value_map_mesh(GridLayer(spec, np.zeros((8, 8), np.float32)))
    assert mesh.is_empty and mesh.vertices.shape == (3, 0)


def test_value_colours_span_the_observed_range_or_a_fixed_one():
    spec = GridSpec((0.0, 0.0), 0.2, (1, 3))
    layer = GridLayer(spec, np.array([[0.05, 0.22, 0.35]], dtype=np.float32))
    auto = value_map_colors(layer, MapColoring(levels=4))
    # t = 0, 0.567, 1 -> levels 0, 2, 3 (the top clamps into the last level)
    np.testing.assert_array_equal(auto.keys, [[0, 2, 3]])
    np.testing.assert_allclose(auto.palette, VIRIDIS_4, atol=1e-6)
    fixed = value_map_colors(layer, MapColoring(levels=4, vmin=0.0, vmax=0.2))
    np.testing.assert_array_equal(fixed.keys, [[1, 3, 3]])  # t = 0.25, 1 (clipped), 1
    mesh = value_map_mesh(layer, MapColoring(levels=4, vmin=0.0, vmax=0.2, z=0.03))
    assert mesh.faces.shape == (3, 4)  # the two equal neighbours merge: two quads
    np.testing.assert_allclose(mesh.colors[:, ::4].T, VIRIDIS_4[[1, 3]], atol=1e-6)
    np.testing.assert_allclose(mesh.vertices[2], 0.03)


def test_constant_map_takes_the_middle_colour():
    spec = GridSpec((0.0, 0.0), 0.2, (1, 2))
    cells = value_map_colors(GridLayer(spec, np.full((1, 2), 0.25, np.float32)), MapColoring(levels=4))
    np.testing.assert_array_equal(cells.keys, [[2, 2]])


def test_geometric_map_draws_free_and_obstacles_in_their_colours():
    spec = GridSpec((0.0, 0.0), 0.05, (4, 4))
    codes = np.zeros((4, 4), dtype=np.uint8)
    codes[:2, :2] = FREE
    codes[2:, 2:] = OCCUPIED
    coloring = MapColoring(cell_size=0.1)
    cells = geometric_map_colors(GridLayer(spec, codes), coloring)
    np.testing.assert_array_equal(cells.keys, [[FREE, -1], [-1, OCCUPIED]])
    mesh = geometric_map_mesh(GridLayer(spec, codes), coloring)
    quads = mesh.vertices.T.reshape(2, 4, 3)
    np.testing.assert_allclose(quads[0, [0, 2], :2], [[0.0, 0.0], [0.1, 0.1]])
    np.testing.assert_allclose(quads[1, [0, 2], :2], [[0.1, 0.1], [0.2, 0.2]])
    np.testing.assert_allclose(mesh.colors[:, [0, 4]].T, [coloring.free_rgb, coloring.occupied_rgb])


def test_a_large_map_stays_a_small_mesh():
    # A 50 m map at 0.05 m (the default 1000 x 1000) with a 10 x 8 m observed house:
    # 50 x 40 coarse cells at most, fewer quads after merging runs.
    spec = GridSpec((0.0, 0.0), 0.05, (1000, 1000))
    data = np.zeros((1000, 1000), np.float32)
    yy, xx = np.mgrid[0:160, 0:200]
    data[400:560, 300:500] = 0.2 + 0.1 * np.sin(xx / 40.0) * np.cos(yy / 30.0)
    mesh = value_map_mesh(GridLayer(spec, data))
    quads = mesh.faces.shape[1] // 2
    assert 40 <= quads <= 50 * 40
    xs, ys = mesh.vertices[0], mesh.vertices[1]
    np.testing.assert_allclose([xs.min(), xs.max(), ys.min(), ys.max()], [15.0, 25.0, 20.0, 28.0])


def test_markers_are_octahedra_around_each_point():
    mesh = markers_mesh(np.array([[1.0, 2.0, 0.1], [3.0, 4.0, 0.5]]), 0.2, [1.0, 0.5, 0.0])
    assert mesh.vertices.shape == (3, 12) and mesh.faces.shape == (3, 16)
    second = mesh.vertices[:, 6:]
    np.testing.assert_allclose(second.min(axis=1), [2.8, 3.8, 0.3])
    np.testing.assert_allclose(second.max(axis=1), [3.2, 4.2, 0.7])
    np.testing.assert_allclose(mesh.colors, np.tile([[1.0], [0.5], [0.0]], 12))
    assert markers_mesh(np.zeros((0, 3)), 0.2, [1, 0, 0]).is_empty


def test_path_ribbon_has_one_quad_per_segment():
    points = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.0, 2.0]])  # a repeated point
    mesh = ribbon_mesh(points, 0.2, 0.05, [1.0, 0.0, 1.0])
    quads = mesh.vertices.T.reshape(2, 4, 3)
    np.testing.assert_allclose(quads[0, :, :2], [[0, -0.1], [1, -0.1], [1, 0.1], [0, 0.1]], atol=1e-12)
    np.testing.assert_allclose(quads[1, :, :2], [[1.1, 0], [1.1, 2], [0.9, 2], [0.9, 0]], atol=1e-12)
    np.testing.assert_allclose(quads[..., 2], 0.05)
    v = mesh.vertices.T
    a, b, c = (v[mesh.faces[i]] for i in range(3))
    assert np.all(np.cross(b - a, c - a)[:, 2] > 0)
    assert ribbon_mesh(points[:1], 0.2, 0.05, [1, 0, 1]).is_empty


def test_srgb_to_linear():
    np.testing.assert_allclose(srgb_to_linear([0.0, 0.02, 0.5, 1.0]), [0.0, 0.0015480, 0.2140411, 1.0],
                               atol=1e-7)


def test_concatenate_offsets_faces():
    a = markers_mesh(np.zeros((1, 3)), 0.1, [1, 0, 0])
    b = markers_mesh(np.ones((1, 3)), 0.1, [0, 1, 0])
    both = ColorMesh.concatenate([a, ColorMesh.empty(), b])
    assert both.vertices.shape == (3, 12)
    np.testing.assert_array_equal(both.faces[:, 8:], b.faces + 6)


def test_category_colours_are_stable():
    # crc32(b"chair") % 20 == 9: tab20's 10th colour, the same in every process
    np.testing.assert_allclose(category_rgb("chair"), [0.772549, 0.690196, 0.835294], atol=1e-6)
    assert not np.allclose(category_rgb("chair"), category_rgb("toilet"))


def test_coloring_loads_from_yaml_and_names_bad_fields():
    coloring = yaml_load_typed(schema=MapColoring, data="{cell_size: 0.1, vmax: 0.5, colormap: magma}")
    assert (coloring.cell_size, coloring.vmin, coloring.vmax) == (0.1, None, 0.5)
    coloring.validate()
    with pytest.raises(ValueError, match="colormap.*'nope'"):
        MapColoring(colormap="nope").validate()
    with pytest.raises(ValueError, match="cell_size"):
        MapColoring(cell_size=0).validate()
    with pytest.raises(ValueError, match="vmax"):
        MapColoring(vmin=0.5, vmax=0.5).validate()
    with pytest.raises(ValueError, match="free_rgb"):
        MapColoring(free_rgb=[1, 2, 3]).validate()
