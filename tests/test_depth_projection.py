"""Depth -> world points, obstacle band, visible region (clue_drake.core.depth_projection)."""

import numpy as np
import pytest

from clue_drake.core.depth_projection import MappingParams, depth_to_world, pixel_stride, project_depth, valid_depth
from clue_drake.core.grid import GridSpec
from clue_drake.perception.types import CameraIntrinsics

# 64x48, HFOV 90 deg: f = 32 px, so column u looks along xn = (u - 31.5) / 32.
INTR = CameraIntrinsics.from_hfov(64, 48, np.pi / 2)
SPEC = GridSpec((-5.0, -5.0), 0.05, (200, 200))
PARAMS = MappingParams()
H = 0.88  # camera height


def level_camera(x, y, yaw, height=H):
    """X_WC of a level camera looking along ``yaw`` (optical x right, y down, z forward)."""
    c, s = np.cos(yaw), np.sin(yaw)
    X = np.eye(4)
    X[:3, 0] = (s, -c, 0)
    X[:3, 1] = (0, 0, -1)
    X[:3, 2] = (c, s, 0)
    X[:3, 3] = (x, y, height)
    return X


def wall_scene(column_depth):
    """Depth of a level camera over a floor, in front of tall walls perpendicular to the
    optical axis at ``column_depth[u]`` metres (inf: no wall): each pixel takes the
    nearer of the floor (depth H / yn below the horizon) and its column's wall."""
    yn = (np.arange(INTR.height) - INTR.cy) / INTR.fy
    floor = np.where(yn > 0, H / np.where(yn > 0, yn, 1), np.inf)
    return np.minimum(floor[:, None], np.asarray(column_depth, dtype=float)[None, :]).astype(np.float32)


def cell(xy):
    r, c = SPEC.world_to_cell(np.asarray(xy))
    return int(r), int(c)


def full(proj, which):
    return proj.full(getattr(proj, which))


def test_depth_to_world_hand_point():
    # Camera at (1, 2, 0.88) looking along +y: right = +x, down = -z.
    depth = np.full((48, 64), np.nan, np.float32)
    depth[0, 63] = 2.0  # xn = 31.5/32 = 0.984375, yn = -23.5/32 = -0.734375
    P = depth_to_world(depth, level_camera(1.0, 2.0, np.pi / 2), INTR)
    np.testing.assert_allclose(P[0, 63], [1 + 2 * 0.984375, 2 + 2.0, 0.88 + 2 * 0.734375], atol=1e-5)


def test_valid_depth_rejects_zero_nan_inf_and_out_of_range():
    d = np.array([0.0, np.nan, np.inf, -np.inf, -1.0, 0.49, 0.5, 3.0, 5.0, 5.01], np.float32)
    assert valid_depth(d, 0.5, 5.0).tolist() == [False] * 6 + [True] * 3 + [False]


@pytest.mark.parametrize("bad", [0.0, np.nan, np.inf, 7.0, 0.2])
def test_no_valid_return_is_neither_obstacle_nor_seen(bad):
    proj = project_depth(np.full((48, 64), bad, np.float32), level_camera(0, 0, 0), INTR, SPEC,
                         PARAMS)
    assert not proj.visible.any() and not proj.obstacles.any()


def test_wall_ahead_obstacles_visible_cone_and_theta():
    proj = project_depth(wall_scene(np.full(64, 3.0)), level_camera(0, 0, 0), INTR, SPEC, PARAMS)
    obs = full(proj, "obstacles")
    rows, cols = np.nonzero(obs)
    # Wall points lie at x = 3.0 (col 160); heights 0.15-1.5 of a tall wall, |y| <= 3*0.984.
    assert set(cols.tolist()) == {cell((3.0, 0))[1]}
    assert SPEC.cell_to_world(rows.min(), 0)[1] == pytest.approx(-2.975, abs=0.05)
    assert SPEC.cell_to_world(rows.max(), 0)[1] == pytest.approx(2.975, abs=0.05)
    vis = full(proj, "visible")
    assert vis[cell((2.0, 0.0))] and vis[cell((2.0, 1.5))]  # inside the 90 deg cone
    assert not vis[cell((2.0, 2.5))]  # outside the FoV (|y| > x)
    assert not vis[cell((3.5, 0.0))]  # behind the wall
    assert not vis[cell((-0.5, 0.0))]  # behind the camera
    # theta of the cell centred at (2.025, 1.025): atan(1.025 / 2.025).
    assert full(proj, "theta")[cell((2.0, 1.0))] == pytest.approx(np.arctan2(1.025, 2.025), abs=1e-5)
    assert proj.hfov == pytest.approx(np.pi / 2)


def test_wall_occludes_cells_behind_it():
    # A 1 m wide panel 1.5 m ahead (|y| <= 0.5) in front of a back wall at 4 m.
    xn = (np.arange(64) - INTR.cx) / INTR.fx
    proj = project_depth(wall_scene(np.where(np.abs(xn * 1.5) <= 0.5, 1.5, 4.0)),
                         level_camera(0, 0, 0), INTR, SPEC, PARAMS)
    vis, obs = full(proj, "visible"), full(proj, "obstacles")
    assert vis[cell((1.0, 0.0))]  # in front of the panel
    # Column u = 48 (xn = 16.5/32) meets the back wall at y = -4 xn = -2.0625.
    assert obs[cell((1.5, 0.0))] and obs[cell((4.0, -2.0625))]
    for xy in [(2.5, 0.0), (3.5, 0.2), (3.5, -0.2)]:  # in the panel's shadow
        assert not vis[cell(xy)] and not obs[cell(xy)]
    assert vis[cell((2.5, 1.2))] and vis[cell((3.5, -1.6))]  # beside the shadow, up to the back wall


def test_height_band_and_farthest_return_bound_the_view():
    # A band nothing reaches: no obstacles, and each ray ends at its farthest return (the wall).
    params = MappingParams(obstacle_height_band=[3.5, 4.0])
    proj = project_depth(wall_scene(np.full(64, 3.0)), level_camera(0, 0, 0), INTR, SPEC, params)
    vis = full(proj, "visible")
    assert not proj.obstacles.any()
    assert vis[cell((2.9, 0.0))] and not vis[cell((3.1, 0.0))]


def test_max_depth_limits_the_view_and_far_walls_are_not_obstacles():
    # Wall at 6 m is beyond max_depth 5: only floor returns count. The farthest valid
    # floor row is v = 30 (yn = 6.5/32, depth 0.88/yn = 4.332 m; v = 29 gives 5.12 m).
    proj = project_depth(wall_scene(np.full(64, 6.0)), level_camera(0, 0, 0), INTR, SPEC, PARAMS)
    vis = full(proj, "visible")
    assert not proj.obstacles.any()
    assert vis[cell((4.25, 0.0))] and not vis[cell((4.4, 0.0))]


def test_half_invalid_image_sees_only_the_valid_half():
    depth = wall_scene(np.full(64, 3.0))
    depth[:, 32:] = np.nan  # right half of the image (world -y when looking along +x)
    vis = full(project_depth(depth, level_camera(0, 0, 0), INTR, SPEC, PARAMS), "visible")
    assert vis[cell((2.0, 1.0))] and not vis[cell((2.0, -1.0))]


def test_window_is_clipped_to_the_grid():
    # Camera near the grid edge looking out of the map: no crash, window inside the grid.
    proj = project_depth(wall_scene(np.full(64, 3.0)), level_camera(4.8, 0, 0), INTR, SPEC, PARAMS)
    r, c = proj.window
    assert 0 <= r.start <= r.stop <= 200 and 0 <= c.start <= c.stop <= 200
    assert proj.visible.shape == proj.theta.shape == proj.obstacles.shape


def test_bad_inputs_raise():
    with pytest.raises(ValueError, match="intrinsics"):
        project_depth(np.zeros((10, 10), np.float32), level_camera(0, 0, 0), INTR, SPEC, PARAMS)
    down = np.eye(4)
    down[:3, :3] = np.diag([1.0, -1.0, -1.0])  # optical axis -z
    with pytest.raises(ValueError, match="vertical"):
        project_depth(np.ones((48, 64), np.float32), down, INTR, SPEC, PARAMS)
    with pytest.raises(ValueError, match="obstacle_height_band"):
        MappingParams(obstacle_height_band=[1.5, 0.15])


def test_column_stride_two_barely_changes_a_full_size_frame():
    # Habitat's 640x480, 79 deg camera before a 1 m panel 1.5 m ahead, a 0.3 m post 3 m
    # ahead and a back wall at 4.5 m (all tall), over the floor.
    intr = CameraIntrinsics.from_hfov(640, 480, np.radians(79))
    # f = 320 / tan(39.5 deg) = 388.4 px: 1.29 cm per pixel at 5 m, 3 cm allows 2; the
    # tests' 64 px, f = 32 camera (15.6 cm per pixel) projects every pixel.
    assert pixel_stride(intr, MappingParams()) == 2 and pixel_stride(INTR, PARAMS) == 1
    xn = (np.arange(640) - intr.cx) / intr.fx
    cols = np.full(640, 4.5)
    cols[np.abs(xn * 3.0 - 1.0) <= 0.15] = 3.0
    cols[np.abs(xn * 1.5) <= 0.5] = 1.5
    yn = (np.arange(480) - intr.cy) / intr.fy
    floor = np.where(yn > 0, H / np.where(yn > 0, yn, 1), np.inf)
    depth = np.minimum(floor[:, None], cols[None, :]).astype(np.float32)
    X = level_camera(0.0, 0.0, 0.3)
    fine = project_depth(depth, X, intr, SPEC, MappingParams(max_point_spacing=0.0))
    coarse = project_depth(depth, X, intr, SPEC, MappingParams())
    vis_f, vis_c = full(fine, "visible"), full(coarse, "visible")
    obs_f, obs_c = full(fine, "obstacles"), full(coarse, "obstacles")
    # Visible cells differ only along the cone's ragged edges: < 1 % of them.
    assert (vis_f ^ vis_c).sum() < 0.01 * vis_f.sum()
    # With <= 2.6 cm between columns nearly every 5 cm obstacle cell keeps a point, and
    # no new cell appears (a subset of the same returns).
    assert not (obs_c & ~obs_f).any()
    assert obs_c.sum() >= 0.97 * obs_f.sum()


def box_scene(camera_x, box):
    """Depth of the level camera at (camera_x, 0) looking along +x over a floor with one
    axis-aligned box ``box`` = (x0, x1, y0, y1, top) on it: each pixel's ray
    (1, -xn, -yn) per metre of depth meets the floor at H / yn or the box where its
    x, y and z slabs overlap."""
    xn = (np.arange(INTR.width) - INTR.cx) / INTR.fx
    yn = (np.arange(INTR.height) - INTR.cy) / INTR.fy
    xn, yn = np.meshgrid(xn, yn)
    with np.errstate(divide="ignore", invalid="ignore"):
        floor = np.where(yn > 0, H / yn, np.inf)
        slabs = []
        for origin, slope, lo, hi in ((camera_x, np.ones_like(xn), box[0], box[1]), (0.0, -xn, box[2], box[3]),
                                      (H, -yn, 0.0, box[4])):
            a, b = (lo - origin) / slope, (hi - origin) / slope
            slabs.append((np.minimum(a, b), np.maximum(a, b)))
    enter = np.maximum.reduce([s[0] for s in slabs])
    leave = np.minimum.reduce([s[1] for s in slabs])
    hit = (enter <= leave) & (enter > 0)
    depth = np.where(hit, np.minimum(enter, floor), floor)
    depth[depth < PARAMS.min_depth] = 0.0  # the camera reads 0 nearer than its range
    return depth.astype(np.float32)


def test_a_low_box_met_at_close_range_stays_mapped_and_the_path_avoids_it():
    from shapely.geometry import LineString
    from shapely.geometry import box as rectangle

    from clue_drake.core.geometric_map import GeometricMap
    from clue_drake.core.grid import OCCUPIED
    from clue_drake.core.planning import PlanningParams, compute_distance_field, traversable_mask

    box = (2.0, 2.4, -0.2, 0.2, 0.3)  # 0.3 m high: its top shows from (0.88 - 0.3) / 0.75 = 0.77 m
    (r0, c0), (r1, c1) = cell((box[0] + 0.01, box[2] + 0.01)), cell((box[1] - 0.01, box[3] - 0.01))
    footprint = (slice(r0, r1 + 1), slice(c0, c1 + 1))  # its 8 x 8 cells
    far, near = (project_depth(box_scene(x, box), level_camera(x, 0.0, 0.0), INTR, SPEC, PARAMS)
                 for x in (0.0, 1.8))
    # From 2 m its front face and top give obstacle points (this 64-pixel camera's
    # columns lie 6 cm apart there, so 6 of the face's 8 cells and 6 on the top, a
    # cell row apart); from 1.8 m the box lies 0.2-0.6 m ahead, under the FoV and
    # nearer than the 0.5 m minimum depth: that frame alone shows its cells as floor.
    seen_far = full(far, "obstacles")[footprint]
    assert seen_far[:, 0].sum() == 6 and seen_far.sum() == 12
    assert not full(near, "obstacles")[footprint].any() and full(near, "visible")[footprint].all()
    # Obstacles seen earlier are kept: driving up to the box does not erase it.
    geo = GeometricMap(SPEC, PARAMS)
    geo.update(far)
    geo.update(near)
    assert ((geo.codes[footprint] == OCCUPIED) == seen_far).all()
    params = PlanningParams()
    # The straight line between these passes 5 cm from the box (the floor right behind
    # it is hidden by it, so the goal is beside it).
    start, goal = np.array([1.3, 0.0]), np.array([2.7, 0.5])
    field = compute_distance_field(traversable_mask(geo.layer(), params, agent_xy=start), SPEC, start)
    path = field.path_to(goal, max_snap=0.1).waypoints
    assert np.linalg.norm(path[-1] - goal) < 0.05
    clearance = LineString(path).distance(rectangle(box[0], box[2], box[1], box[3]))
    assert clearance >= params.agent_radius  # around the box, not through it


def test_a_dog_bed_is_an_obstacle_on_the_map():
    # ProcTHOR's lowest floor obstacle, 0.11 m high: from 2 m its front face (0.10-0.11 m)
    # and top (0.11 m) fall in the default band [0.10, 1.5]; under the old lower bound of
    # 0.15 m the same frame mapped it as floor.
    bed = (2.0, 2.7, -0.35, 0.35, 0.11)
    (r0, c0), (r1, c1) = cell((bed[0] + 0.01, bed[2] + 0.01)), cell((bed[1] - 0.01, bed[3] - 0.01))
    footprint = (slice(r0, r1 + 1), slice(c0, c1 + 1))
    depth, X = box_scene(0.0, bed), level_camera(0.0, 0.0, 0.0)
    mapped = full(project_depth(depth, X, INTR, SPEC, PARAMS), "obstacles")[footprint]
    # 12 of its 14 cell rows (this 64-pixel camera's columns lie 6 cm apart at 2 m), in
    # its first 3 cell columns (the face and the near part of the top the camera sees).
    assert mapped.any(axis=1).sum() == 12 and mapped.any(axis=0).sum() == 3
    old = MappingParams(obstacle_height_band=[0.15, 1.5])
    seen = project_depth(depth, X, INTR, SPEC, old)
    assert not full(seen, "obstacles")[footprint].any() and full(seen, "visible")[footprint].any()


def _fields(proj):
    return [proj.row0, proj.col0, proj.visible.tobytes(), proj.theta.tobytes(), proj.obstacles.tobytes(),
            proj.camera_xy.tobytes(), proj.yaw, proj.visible.shape,
            None if proj.value_visible is None else proj.value_visible.tobytes()]


def test_kept_work_arrays_give_each_frame_its_own_projection():
    # One Scratch over a stream of frames (boxes seen from several places, holes, NaN
    # and inf, the column stride and the value cone changing between frames): each
    # projection is field by field the one a fresh call gives, whatever the frame
    # before left in the work arrays, and holds none of them.
    from clue_drake.util.scratch import Scratch

    work, rng, kept = Scratch(), np.random.default_rng(7), []
    for k in range(8):
        depth = box_scene(0.4 * k, (2.0 + 0.3 * k, 2.5 + 0.3 * k, -0.6, 0.1 * k, 0.2 + 0.2 * k))
        depth[rng.random(depth.shape) < 0.05] = (0.0, np.nan, np.inf)[k % 3]
        params = MappingParams(value_cone=("first_obstacle", "max_depth")[k % 2])
        X = level_camera(0.4 * k, 0.1 * k, 0.05 * k)
        proj = project_depth(depth, X, INTR, SPEC, params, work)
        assert proj.obstacles.any() and proj.visible.any()
        assert _fields(proj) == _fields(project_depth(depth, X, INTR, SPEC, params))
        kept.append((proj, _fields(proj)))
    assert all(_fields(proj) == fields for proj, fields in kept)  # later frames changed none


def test_obstacle_cells_are_the_plain_points_in_the_band():
    # The obstacle cells are the cells of depth_to_world's points (every column, kept
    # as (H, W, 3)) that lie in the height band, NaN pixels left out.
    depth = box_scene(0.0, (1.5, 1.9, -0.3, 0.3, 0.5))
    depth[::7, ::5] = np.nan
    X = level_camera(0.0, 0.0, 0.3)
    proj = project_depth(depth, X, INTR, SPEC, PARAMS)
    P = depth_to_world(depth, X, INTR)
    lo, hi = PARAMS.obstacle_height_band
    band = valid_depth(depth, PARAMS.min_depth, PARAMS.max_depth) & (P[..., 2] >= lo) & (P[..., 2] <= hi)
    r, c = SPEC.world_to_cell(P[band][:, :2].astype(float))
    expected = np.zeros(SPEC.shape, bool)
    expected[r, c] = True
    assert expected.sum() > 20
    np.testing.assert_array_equal(full(proj, "obstacles"), expected)
