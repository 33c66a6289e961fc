"""Inflation, distance fields, path extraction and pruning (clue_drake.core.planning)."""

import numpy as np
import pytest
import scipy.ndimage

from clue_drake.core.grid import FREE, OCCUPIED, UNKNOWN, GridLayer, GridSpec
from clue_drake.core.planning import (
    PlanningParams,
    _descend,
    _prune_by_clearance,
    cells_within,
    clearance_speed,
    coarsen,
    compute_distance_field,
    least_margin,
    path_length_matrix,
    prune_path,
    traversable_mask,
)


def free_map(rows, cols, res=0.05):
    spec = GridSpec((0.0, 0.0), res, (rows, cols))
    return GridLayer(spec, np.full(spec.shape, FREE, np.uint8))


def wall_with_gap():
    """4 m x 6 m free room; a wall at x in [2.95, 3.05) from y=0 up to y=3.0."""
    geo = free_map(80, 120)
    geo.data[:60, 59:61] = OCCUPIED
    return geo


def test_inflation_disc_sizes():
    geo = free_map(11, 11)
    geo.data[5, 5] = OCCUPIED
    # r = 0.10 m = 2 cells: lattice points with dx^2+dy^2 <= 4 -> 1 + 4 + 4 + 4 = 13.
    t = traversable_mask(geo, PlanningParams(agent_radius=0.10, safety_margin=0.0))
    assert (~t).sum() == 13
    # r = 0.18 m = 3.6 cells: columns |dx| = 0,1,2,3 hold 7,7,5,3 cells -> 7+14+10+6 = 37.
    t = traversable_mask(geo, PlanningParams(agent_radius=0.18, safety_margin=0.0))
    assert (~t).sum() == 37
    assert not t[5, 8] and t[5, 9]  # 3 cells blocked, 4 cells free


def test_unknown_cells_option_and_start_clearance():
    geo = free_map(20, 20)
    geo.data[:, 10:] = UNKNOWN
    assert traversable_mask(geo, PlanningParams()).sum() == 200
    assert traversable_mask(geo, PlanningParams(unknown_traversable=True)).all()
    # An agent near the unknown half (cell (10, 12)): the 81 cells within 5 cells
    # (0.25 m) of it are cleared. Per column dx = 0, ±1, ±2, ±3, ±4, ±5 the disc holds
    # 11, 9, 9, 9, 7, 1 cells; the unknown ones are dx = -2..5: 9+9+11+9+9+9+7+1 = 64.
    t = traversable_mask(geo, PlanningParams(), agent_xy=(0.625, 0.525))
    assert t.sum() == 200 + 64


def test_virtual_obstacle_is_inflated():
    geo = free_map(21, 21)
    t = traversable_mask(geo, PlanningParams(agent_radius=0.10, safety_margin=0.0, virtual_obstacle_radius=0.05),
                         virtual_obstacles_xy=[[0.525, 0.525]])
    # The point blocks its cell and its 4 neighbours (radius 1 cell); growing that plus
    # by a radius-2 disc (offsets with dx^2 + dy^2 <= 4) reaches (3, 0) = (1, 0) + (2, 0)
    # and (2, 1) = (1, 0) + (1, 1), but neither (4, 0) nor (2, 2).
    assert len(cells_within(geo.spec, (0.525, 0.525), 0.05)[0]) == 5
    assert not t[10, 13] and not t[13, 10] and not t[12, 11]
    assert t[10, 14] and t[12, 12]


def test_distance_field_values():
    geo = free_map(80, 120)
    f = compute_distance_field(traversable_mask(geo, PlanningParams()), geo.spec, (1.0, 1.0))
    assert f.distance[f.source] == 0.0
    # Along a grid axis fast marching is exact: 2.0 m to the cell 40 columns over.
    assert f.cost_to([[3.01, 1.01]], 0.1)[0] == pytest.approx(2.0, abs=1e-9)
    # Diagonals carry the first-order scheme's few-percent error: sqrt(2) = 1.414.
    assert f.cost_to([[2.01, 2.01]], 0.1)[0] == pytest.approx(np.sqrt(2), rel=0.03)


def test_path_around_a_wall():
    geo = wall_with_gap()
    params = PlanningParams(safety_margin=0.0)
    t = traversable_mask(geo, params, agent_xy=(1.0, 1.0))
    f = compute_distance_field(t, geo.spec, (1.0, 1.0))
    path = f.path_to((5.0, 1.0), 1.0, label="frontier")
    # Hand geodesic: (1.025,1.025) -> wall top (3.0, 3.155 = 2.975 + 0.18) -> (5.025,1.025):
    # hypot(1.975, 2.13) + hypot(2.025, 2.13) = 2.905 + 2.939 = 5.844 (cells make it ~1-2% longer).
    assert path.length == pytest.approx(5.844, rel=0.03)
    w = path.waypoints
    assert np.allclose(w[0], [1.025, 1.025]) and np.allclose(w[-1], [5.025, 1.025])
    assert path.label == "frontier" and np.allclose(path.goal, w[-1])
    assert w[:, 1].max() > 3.1  # it goes over the end of the wall
    assert 3 <= len(w) <= 6  # pruned to a handful of corners
    # Every segment stays on traversable cells (dense check along each segment).
    for a, b in zip(w[:-1], w[1:]):
        s = np.linspace(0, 1, 200)[:, None]
        rows, cols = geo.spec.world_to_cell(a + s * (b - a))
        assert t[rows, cols].all()
    # The driven polyline is no shorter than the geodesic and only a little longer.
    assert np.linalg.norm(np.diff(w, axis=0), axis=1).sum() == pytest.approx(path.length, rel=0.03)


def test_blocked_goal_snaps_and_unreachable_is_empty():
    geo = wall_with_gap()
    params = PlanningParams()
    f = compute_distance_field(traversable_mask(geo, params), geo.spec, (1.0, 1.0))
    # A goal inside the wall (cells x in [2.95, 3.05)): grown by 0.23 m = 4.6 cells,
    # columns 55..64 are blocked; from the goal's column 59 the nearest reachable cell
    # is column 54, centre x = 2.725 (column 65 is 6 columns away).
    path = f.path_to((2.99, 1.0), 0.5)
    assert not path.is_empty
    assert np.allclose(path.goal, [2.725, 1.025])
    assert f.path_to((2.99, 1.0), 0.1).is_empty  # no reachable cell within 0.1 m
    closed = wall_with_gap()
    closed.data[:, 59:61] = OCCUPIED
    f = compute_distance_field(traversable_mask(closed, params), closed.spec, (1.0, 1.0))
    assert np.isinf(f.cost_to([[5.0, 1.0]], 1.0)[0])
    assert f.path_to((5.0, 1.0), 1.0).is_empty


def test_field_is_cropped_to_traversable_cells():
    spec = GridSpec((-10.0, -10.0), 0.05, (400, 400))
    geo = GridLayer(spec, np.zeros(spec.shape, np.uint8))
    geo.data[200:220, 200:240] = FREE  # a 1 m x 2 m patch at (0..2, 0..1)
    f = compute_distance_field(traversable_mask(geo, PlanningParams(agent_radius=0.0)), spec, (0.5, 0.5))
    assert f.spec.shape == (20, 40) and f.spec.origin == pytest.approx((0.0, 0.0))
    assert f.cost_to([[1.525, 0.525]], 0.05)[0] == pytest.approx(1.0)


def test_path_length_matrix_symmetric():
    geo = wall_with_gap()
    t = traversable_mask(geo, PlanningParams(safety_margin=0.0))
    pts = np.array([[1.025, 1.025], [5.025, 1.025], [1.025, 3.025]])
    m = path_length_matrix(t, geo.spec, pts, 0.1)
    assert np.allclose(m, m.T) and np.all(np.diag(m) == 0)
    assert m[0, 2] == pytest.approx(2.0, abs=1e-6)
    assert m[0, 1] == pytest.approx(5.844, rel=0.03)


def test_coarse_pair_costs():
    fine = np.zeros((4, 5), bool)
    fine[0, 0] = fine[2, 3] = True
    coarse, spec = coarsen(fine, GridSpec((1.0, 2.0), 0.05, (4, 5)), 2)
    # Any traversable fine cell makes its coarse cell traversable; the grid is padded.
    assert coarse.tolist() == [[True, False, False], [False, True, False]]
    assert spec.resolution == 0.1 and spec.origin == (1.0, 2.0) and spec.shape == (2, 3)
    geo = wall_with_gap()
    t = traversable_mask(geo, PlanningParams(safety_margin=0.0))
    pts = np.array([[1.025, 1.025], [5.025, 1.025], [1.025, 3.025]])
    full = path_length_matrix(t, geo.spec, pts, 0.1)
    # 4x coarser (0.2 m cells): within a coarse cell or two of the full-resolution lengths.
    assert np.abs(path_length_matrix(t, geo.spec, pts, 0.1, downsample=4) - full).max() < 0.4


def test_prune_straight_line_keeps_ends():
    t = np.ones((10, 10), bool)
    cells = np.array([[0, i] for i in range(10)])
    assert prune_path(cells, t).tolist() == [0, 9]


def _one_line_free(traversable, a, b):
    """The segment test as one np.linspace per segment (the per-pair form the batched
    pruning replaced): the specification the batches must match exactly."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    n = int(np.ceil(4 * np.abs(b - a).max())) + 1
    t = np.linspace(0.0, 1.0, n)[:, None]
    cells = np.floor(a + t * (b - a) + 0.5).astype(np.int64)
    return bool(traversable[cells[:, 0], cells[:, 1]].all())


def test_prune_corner_keeps_the_turn():
    # An L-shaped corridor: row 0 then column 9; the inner block hides the far leg.
    t = np.zeros((10, 10), bool)
    t[0, :] = True
    t[:, 9] = True
    cells = np.array([[0, c] for c in range(10)] + [[r, 9] for r in range(1, 10)])
    assert prune_path(cells, t).tolist() == [0, 9, 18]


def test_batched_pruning_matches_the_segment_by_segment_one():
    # Real descents on random rooms with pillars: the batched tests keep exactly the
    # waypoints that skipping ahead one segment test at a time keeps.
    rng = np.random.default_rng(3)
    for trial in range(12):
        geo = free_map(60, 90)
        for r, c in rng.integers([5, 5], [55, 85], size=(25, 2)):
            geo.data[r:r + 3, c:c + 3] = OCCUPIED
        t = traversable_mask(geo, PlanningParams(safety_margin=0.0))
        field = compute_distance_field(t, geo.spec, (0.3, 0.3))
        goals = np.argwhere(field.reachable)[rng.integers(0, field.reachable.sum(), 5)]
        for goal in goals:
            cells = _descend(field.distance, tuple(goal))
            keep, i = [0], 0
            while i < len(cells) - 1:
                j = i + 1
                while j + 1 < len(cells) and _one_line_free(field.traversable, cells[i], cells[j + 1]):
                    j += 1
                keep.append(j)
                i = j
            assert prune_path(cells, field.traversable).tolist() == keep, (trial, goal)


def test_bad_map_codes_raise():
    geo = free_map(5, 5)
    geo.data[2, 2] = 7
    with pytest.raises(ValueError, match="cell codes"):
        traversable_mask(geo, PlanningParams())


def test_grid_clamp_takes_indices_off_the_grid_to_its_nearest_edge_cells():
    rows, cols = GridSpec((0.0, 0.0), 0.05, (5, 6)).clamp(np.array([-3, 2, 9]), np.array([7, -1, 4]))
    assert rows.tolist() == [0, 2, 4] and cols.tolist() == [5, 0, 4]


def test_a_source_off_the_map_plans_from_the_nearest_edge_cell():
    # 5 x 5 cells of 0.05 m, free but for column 4 of rows 0-2 and cell (2, 3); the source
    # (3.0, 0.1) lies far to the right of the map in row 2: clamped to the edge cell
    # (2, 4), which is blocked, so the field starts from its nearest traversable cell
    # (3, 4), one cell up ((1, 3) is a diagonal away, (2, 2) two cells).
    traversable = np.ones((5, 5), bool)
    traversable[0:3, 4] = False
    traversable[2, 3] = False
    field = compute_distance_field(traversable, GridSpec((0.0, 0.0), 0.05, (5, 5)), (3.0, 0.1))
    assert field.source == (3, 4)
    assert field.distance[3, 0] == pytest.approx(0.20, abs=0.01)  # four cells left along row 3
    assert field.distance[4, 4] == pytest.approx(0.05, abs=0.005)
    path = field.path_to(np.array([0.025, 0.175]), max_snap=0.0)  # cell (3, 0)
    assert path.length == pytest.approx(0.20, abs=1e-9)


def test_traversable_mask_does_not_depend_on_the_unexplored_rest_of_the_map():
    # The room with its wall, an agent in an unknown corner of it and a learnt point, in
    # the middle of a grid 4x its size and unknown elsewhere: the same mask, shifted
    # (the work is done on the box around what was seen).
    small = wall_with_gap()
    small.data[70:, :10] = UNKNOWN
    big = GridLayer(GridSpec((-4.0, -3.0), 0.05, (240, 360)), np.full((240, 360), UNKNOWN, np.uint8))
    big.data[60:140, 80:200] = small.data
    agent, virtual = (0.3, 3.65), [[1.0, 1.0]]  # its clearance disc inside the small grid
    for params in (PlanningParams(), PlanningParams(safety_margin=0.0)):
        t_small = traversable_mask(small, params, agent_xy=agent, virtual_obstacles_xy=virtual)
        t_big = traversable_mask(big, params, agent_xy=agent, virtual_obstacles_xy=virtual)
        assert t_big[60:140, 80:200].tolist() == t_small.tolist()
        assert t_big.sum() == t_small.sum() > 0
    # Nothing seen and no agent: nothing is traversable.
    assert not traversable_mask(GridLayer(big.spec, np.zeros((240, 360), np.uint8)), PlanningParams()).any()


def test_snap_of_reachable_points_skips_the_transform_and_agrees_with_it():
    # Points on reachable cells snap to their own cell without the distance transform;
    # a later call with a blocked point computes it, and both agree with the transform.
    geo = wall_with_gap()
    field = compute_distance_field(traversable_mask(geo, PlanningParams()), geo.spec, (1.0, 1.0))
    reachable = np.argwhere(field.reachable)[::97]
    pts = field.spec.cell_to_world(reachable[:, 0], reachable[:, 1])
    rows, cols, ok = field.snap(pts, 0.5)
    assert field._nearest is None
    assert ok.all() and rows.tolist() == reachable[:, 0].tolist() and cols.tolist() == reachable[:, 1].tolist()
    wall = np.array([[3.0, 1.0]])  # on the wall: the transform is needed
    r, c, ok_wall = field.snap(np.vstack([pts, wall]), 0.5)
    assert field._nearest is not None and ok_wall.all()
    assert r[:-1].tolist() == rows.tolist() and c[:-1].tolist() == cols.tolist()
    # The wall point's stand-in: the transform's nearest reachable cell, 5 cells east of
    # its cell (column 60, the wall's east one: r_a + margin = 0.23 m = 4.6 cells blocked).
    _, (ir, ic) = scipy.ndimage.distance_transform_edt(~field.reachable, return_indices=True)
    wr, wc = field.spec.world_to_cell(wall)
    assert (r[-1], c[-1]) == (ir[wr[0], wc[0]], ic[wr[0], wc[0]])
    assert np.hypot(r[-1] - wr[0], c[-1] - wc[0]) == 5


def test_least_margin_agrees_with_the_evaluations_navigable_rule():
    # One OCCUPIED cell: with the least margin a cell is traversable exactly when its
    # centre lies r_a = 0.18 m from the occupied cell's near edge (centre distance less
    # half a cell, the ground truth's rule, docs/houses.md): offset (4, 1) cells
    # (0.206 - 0.025 = 0.181 m) is, (4, 0) (0.175 m) is not; without any margin (4, 0)
    # would be, half a cell inside it.
    geo = free_map(41, 41)
    geo.data[20, 20] = OCCUPIED
    assert least_margin(geo.spec) == 0.025
    params = PlanningParams(safety_margin=least_margin(geo.spec))
    free = traversable_mask(geo, params, agent_xy=(1.025, 1.025))
    rr, cc = np.mgrid[0:41, 0:41]
    clearance = np.hypot(rr - 20, cc - 20) * 0.05 - 0.025
    assert free.tolist() == (clearance >= 0.18 - 1e-9).tolist()
    assert free[24, 21] and not free[24, 20]
    assert traversable_mask(geo, PlanningParams(safety_margin=0.0), agent_xy=(1.025, 1.025))[24, 20]


def test_clearance_speed_is_clearance_over_the_reference():
    # One occupied cell at the centre of a 2 m map: the cell 5 cells (0.25 m) east is
    # 0.25 m from it; over the default r_a + margin (0.18 + 0.05) that clips to 1, over
    # a preferred 0.5 m it is 0.5; the occupied cell itself (clearance 0) gets the floor.
    geo = free_map(40, 40)
    geo.data[20, 20] = OCCUPIED
    assert clearance_speed(geo, PlanningParams())[20, 25] == pytest.approx(1.0)
    # Two cells (0.10 m) off: 0.10 / 0.23 by default, 0.10 / 0.5 with the given clearance.
    assert clearance_speed(geo, PlanningParams())[20, 22] == pytest.approx(0.10 / 0.23)
    speed = clearance_speed(geo, PlanningParams(), clearance=0.5)
    assert speed[20, 25] == pytest.approx(0.5) and speed[20, 20] == pytest.approx(0.1)
    assert speed[20, 22] == pytest.approx(0.2)
    with pytest.raises(ValueError, match="clearance must be > 0"):
        clearance_speed(geo, PlanningParams(), clearance=0.0)


def test_clearance_speed_over_a_window_equals_the_whole_maps_crop():
    # Random obstacles on a 60 x 90 map; windows inside it, at its edges and one cell
    # wide. An occupied cell 0.45 m outside a window still lowers the speed inside it.
    rng = np.random.default_rng(3)
    geo = free_map(60, 90)
    geo.data[rng.random((60, 90)) < 0.03] = OCCUPIED
    spec = geo.spec
    for r0, c0, rows, cols in ((10, 20, 30, 40), (0, 0, 60, 90), (0, 70, 15, 20), (45, 0, 15, 1), (30, 30, 1, 1)):
        window = GridSpec((spec.origin[0] + c0 * 0.05, spec.origin[1] + r0 * 0.05), 0.05, (rows, cols))
        for clearance in (None, 0.40):
            whole = clearance_speed(geo, PlanningParams(), clearance=clearance)
            part = clearance_speed(geo, PlanningParams(), clearance=clearance, window=window)
            # OpenCV's float32 transform may round the last bit differently on a crop.
            np.testing.assert_allclose(part, whole[r0:r0 + rows, c0:c0 + cols], rtol=1e-6, atol=0)
    geo.data[:] = FREE
    geo.data[20, 29] = OCCUPIED  # 9 cells (0.45 m) west of the window below: a pad of 9 is needed
    window = GridSpec((spec.origin[0] + 38 * 0.05, spec.origin[1] + 20 * 0.05), 0.05, (1, 4))
    part = clearance_speed(geo, PlanningParams(), clearance=0.5, window=window)
    np.testing.assert_allclose(part[0], [0.45 / 0.5, 1.0, 1.0, 1.0])
    for outside in (GridSpec((spec.origin[0] - 0.05, spec.origin[1]), 0.05, (2, 2)),
                    GridSpec((spec.origin[0], spec.origin[1] + 59 * 0.05), 0.05, (2, 2))):
        with pytest.raises(ValueError, match="not inside the map"):
            clearance_speed(geo, PlanningParams(), window=outside)
    with pytest.raises(ValueError, match="resolution"):
        clearance_speed(geo, PlanningParams(), window=GridSpec(spec.origin, 0.1, (2, 2)))


def test_quickest_under_cuts_the_speed_map_to_the_fields_window():
    # A 40 x 80 map traversable only in rows 10-29, columns 30-69: the field's window
    # starts 10 rows and 30 columns in, and its speed is that crop of the whole map's.
    spec = GridSpec((0.0, 0.0), 0.05, (40, 80))
    traversable = np.zeros(spec.shape, bool)
    traversable[10:30, 30:70] = True
    field_ = compute_distance_field(traversable, spec, spec.cell_to_world(20, 50))
    assert field_.spec.shape == (20, 40)
    speed = 0.5 + np.arange(40 * 80).reshape(40, 80) / (2 * 40 * 80)  # every cell its own value
    quick = field_.quickest_under(speed, spec)
    assert np.array_equal(quick.speed, speed[10:30, 30:70]) and np.array_equal(quick.distance, field_.distance)
    assert np.array_equal(field_.quickest_under(speed[10:30, 30:70]).speed, quick.speed)  # the window's own map
    with pytest.raises(ValueError, match="resolution"):
        field_.quickest_under(speed, GridSpec((0.0, 0.0), 0.1, (40, 80)))
    with pytest.raises(ValueError, match="does not cover"):
        field_.quickest_under(speed[:20], spec)


def test_prune_by_clearance_straightens_each_stretch_over_its_own_clearance():
    # An L at full speed, (0, 0) -> (0, 10) -> (10, 10) (path indices 0-20), then a slow
    # stretch along row 10 to (10, 15) (indices 21-25, speeds 0.95, 0.8, 0.6, 0.6, 0.6).
    # Inside the L the speed is 0.9. The full stretch (with the junction, least 0.95)
    # may not cut through the inside, so it keeps its corner: waypoints 0, 10, then the
    # junction 21, then the slow stretch straight to 25. Pruned as one path over its
    # narrowest speed (0.6) it would cut straight from 0 to 25.
    speed = np.ones((20, 20))
    speed[1:, :10] = 0.9
    cells = np.array([(0, c) for c in range(11)] + [(r, 10) for r in range(1, 11)]
                     + [(10, c) for c in range(11, 16)])
    speed[10, 11:16] = [0.95, 0.8, 0.6, 0.6, 0.6]
    traversable = np.ones((20, 20), bool)
    assert _prune_by_clearance(cells, traversable, speed).tolist() == [0, 10, 21, 25]
    assert prune_path(cells, traversable & (speed >= 0.6)).tolist() == [0, 25]
