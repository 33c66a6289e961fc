"""M_geo accumulation and frontier extraction (clue_drake.core.geometric_map)."""

import numpy as np
import pytest

from clue_drake.core.depth_projection import FrameProjection, MappingParams
from clue_drake.core.geometric_map import GeometricMap, extract_frontiers, navigable_mask
from clue_drake.core.grid import FREE, OCCUPIED, UNKNOWN, GridSpec

SPEC = GridSpec((0.0, 0.0), 0.05, (70, 100))  # 5 m x 3.5 m, cell (r, c) centre ((c+.5)/20, (r+.5)/20)


def room_with_door(door_rows=(20, 40)):
    """A room of FREE cells, cols 1..79 x rows 1..59, walled by OCCUPIED cells, with a
    door in the right wall (col 80) over ``door_rows`` seen through as UNKNOWN."""
    codes = np.full(SPEC.shape, UNKNOWN, np.uint8)
    codes[0:61, 0:81] = OCCUPIED
    codes[1:60, 1:80] = FREE
    codes[door_rows[0]:door_rows[1], 80] = UNKNOWN
    return codes


def projection(visible, obstacles, row0=0, col0=0):
    return FrameProjection(SPEC, row0, col0, visible, np.zeros(visible.shape, np.float32),
                           obstacles, np.zeros(2), 0.0, np.pi / 2)


def test_update_marks_free_then_occupied_and_obstacles_stick():
    gm = GeometricMap(SPEC, MappingParams())
    vis = np.ones((3, 4), bool)
    obs = np.zeros((3, 4), bool)
    obs[1, 2] = True
    gm.update(projection(vis, obs, row0=10, col0=20))
    assert gm.codes[10, 20] == FREE and gm.codes[11, 22] == OCCUPIED
    assert gm.codes[9, 20] == UNKNOWN and gm.codes[10, 24] == UNKNOWN
    gm.update(projection(vis, np.zeros((3, 4), bool), row0=10, col0=20))  # a view that misses it
    assert gm.codes[11, 22] == OCCUPIED
    assert gm.explored().sum() == 12
    gm.reset()
    assert not gm.explored().any()


def test_frontier_exactly_at_the_door_without_inflation():
    # Door rows 20..39 at col 80: the free cells of col 79 touching UNKNOWN (8-neighbours)
    # are rows 19..40, 22 cells: arc length 21 * 0.05 m, midpoint row 29.5.
    f = extract_frontiers(room_with_door(), SPEC, agent_radius=0.0, min_size=0.3)
    assert len(f) == 1
    np.testing.assert_allclose(f.points[0], [79.5 * 0.05, 30 * 0.05])  # (3.975, 1.5)
    assert f.sizes[0] == pytest.approx(21 * 0.05)


def test_frontier_with_agent_radius_is_trimmed_by_the_door_jambs():
    # Radius 0.18 m = 3.6 cells: a col-79 cell at row r is navigable when its distance to
    # the jamb (19, 80) exceeds 3.6 cells: (r-19)^2 + 1 > 12.96, r >= 23; likewise r <= 36.
    f = extract_frontiers(room_with_door(), SPEC, agent_radius=0.18, min_size=0.3)
    assert len(f) == 1
    np.testing.assert_allclose(f.points[0], [3.975, 1.5])
    assert f.sizes[0] == pytest.approx(13 * 0.05)
    nav = navigable_mask(room_with_door(), 0.05, 0.18)
    assert nav[23, 79] and nav[36, 79] and not nav[22, 79] and not nav[37, 79]


def test_min_frontier_size_drops_narrow_gaps():
    # Door of 4 rows (20..23): frontier rows 19..24, arc 5 * 0.05 = 0.25 m.
    codes = room_with_door((20, 24))
    assert len(extract_frontiers(codes, SPEC, agent_radius=0.0, min_size=0.3)) == 0
    f = extract_frontiers(codes, SPEC, agent_radius=0.0, min_size=0.2)
    assert f.sizes.tolist() == pytest.approx([0.25])


def test_two_doors_longest_first():
    codes = room_with_door((10, 20))
    codes[30:50, 80] = UNKNOWN
    f = extract_frontiers(codes, SPEC, agent_radius=0.0, min_size=0.3)
    assert f.sizes.tolist() == pytest.approx([21 * 0.05, 11 * 0.05])
    np.testing.assert_allclose(f.points[:, 1], [40 * 0.05, 15 * 0.05])


def test_closed_room_has_no_frontier_and_open_island_is_all_frontier():
    codes = room_with_door((20, 20))
    assert len(extract_frontiers(codes, SPEC, agent_radius=0.0, min_size=0.0)) == 0
    island = np.full(SPEC.shape, UNKNOWN, np.uint8)
    island[10:20, 10:20] = FREE  # 10x10 cells, boundary loop of 36 cells, all touching UNKNOWN
    f = extract_frontiers(island, SPEC, agent_radius=0.18, min_size=0.3)
    assert len(f) == 1 and f.sizes[0] == pytest.approx(36 * 0.05)  # the whole loop


def test_update_checks_grid():
    other = GridSpec((1.0, 0.0), 0.05, (70, 100))
    gm = GeometricMap(SPEC, MappingParams())
    bad = FrameProjection(other, 0, 0, np.ones((1, 1), bool), np.zeros((1, 1), np.float32),
                          np.zeros((1, 1), bool), np.zeros(2), 0.0, 1.0)
    with pytest.raises(ValueError, match="not the map grid"):
        gm.update(bad)


def test_frontiers_do_not_depend_on_the_unexplored_rest_of_the_map():
    # The same room in the corner of a 4x larger grid: same frontiers, same places
    # (frontiers are computed on the explored window only).
    big = GridSpec((0.0, 0.0), 0.05, (280, 400))
    codes = np.full(big.shape, UNKNOWN, np.uint8)
    codes[:70, :100] = room_with_door()
    for r in (0.0, 0.18):
        a = extract_frontiers(room_with_door(), SPEC, agent_radius=r, min_size=0.3)
        b = extract_frontiers(codes, big, agent_radius=r, min_size=0.3)
        np.testing.assert_allclose(b.points, a.points)
        np.testing.assert_allclose(b.sizes, a.sizes)
    # Shifted away from the grid's corner as well.
    shifted = np.full(big.shape, UNKNOWN, np.uint8)
    shifted[100:170, 150:250] = room_with_door()
    b = extract_frontiers(shifted, big, agent_radius=0.18, min_size=0.3)
    np.testing.assert_allclose(b.points, a.points + [150 * 0.05, 100 * 0.05])
    assert len(extract_frontiers(np.full(big.shape, UNKNOWN, np.uint8), big, agent_radius=0.18,
                                 min_size=0.3)) == 0
