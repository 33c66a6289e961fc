"""Occupancy rasters and the Habitat-like ground truth, on hand-made houses with
hand-computed answers."""

import math
from pathlib import Path

import numpy as np
import pytest

import clue_drake
from clue_drake.core.grid import GridSpec
from clue_drake.world.floor_plan import walls_from_rooms
from clue_drake.world.ground_truth import GroundTruth, GroundTruthConfig
from clue_drake.world.house import Door, House, HouseObject, Room, load_house
from clue_drake.world.occupancy import house_footprint_mask, rasterize_obstacles, wall_pieces

FIXTURE = Path(clue_drake.__file__).parent / "data" / "houses" / "two_rooms.json"


def make_house(rects, doors=(), objects=()):
    """rects: {room id: (type, x0, y0, x1, y1)}; doors: [(room a, room b, offset, width)]."""
    rooms = [Room(rid, t, [[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
             for rid, (t, x0, y0, x1, y1) in rects.items()]
    walls = walls_from_rooms(rooms)
    ds = []
    for k, (a, b, offset, width) in enumerate(doors):
        w = next(w for w in walls if set(w.rooms) == {a, b})
        ds.append(Door(f"door_{k}", w.id, offset, width, 2.1, list(w.rooms)))
    return House(rooms, walls, ds, list(objects))


def box(oid, cat, room, x, y, size, z=0.0, yaw=0.0):
    return HouseObject(oid, cat, room, [x, y, z], yaw, list(size))


def at(gt, mask, xy):
    r, c = gt.spec.world_to_cell(np.asarray(xy, float))
    return bool(mask[r, c])


# Two 4x3 / 3x3 rooms, a door in the wall x = 4 at y in [1.05, 1.95].
TWO = {"a": ("living room", 0.0, 0.0, 4.0, 3.0), "b": ("bedroom", 4.0, 0.0, 7.0, 3.0)}


# -------------------------------------------------------------------- occupancy

def test_walls_doors_and_objects_on_the_grid():
    picture = box("p", "picture", "a", 2.0, 2.935, (0.8, 0.03, 0.6), z=1.0)
    chair = box("c", "chair", "a", 1.0, 1.0, (0.5, 0.5, 0.9))
    h = make_house(TWO, [("a", "b", 1.5, 0.9)], [picture, chair])
    spec = GridSpec((-0.25, -0.25), 0.05, (80, 160))
    occ = rasterize_obstacles(h, spec)
    cell = lambda x, y: tuple(int(v) for v in spec.world_to_cell((x, y)))  # noqa: E731
    # The wall x = 4 covers x in [3.95, 4.05]: two cells across, except in the door.
    assert occ[cell(3.97, 0.5)] and occ[cell(4.03, 0.5)]
    assert not occ[cell(3.93, 0.5)] and not occ[cell(4.07, 0.5)]
    assert not occ[cell(3.97, 1.5)] and not occ[cell(4.03, 1.1)] and occ[cell(4.03, 1.02)]
    # The chair's 0.5 m square is exactly 10 x 10 cells; the picture is on the wall.
    r, c = cell(1.0, 1.0)
    assert occ[r - 5:r + 5, c - 5:c + 5].all() and not occ[r - 6, c] and not occ[r + 5, c]
    assert occ[cell(2.0, 2.935)]
    # A height band below the picture leaves it out, the chair stays.
    low = rasterize_obstacles(h, spec, z_band=(0.0, 1.0))
    assert not low[cell(2.0, 2.935)] and low[cell(1.0, 1.0)]
    assert not rasterize_obstacles(h, spec, z_band=(0.95, 2.0))[cell(1.0, 1.0)]
    with pytest.raises(ValueError, match="z_band"):
        rasterize_obstacles(h, spec, z_band=(1.0, 1.0))
    # Footprint: 4*3 + 3*3 = 21 m^2 = 8400 cells of 0.05 m.
    assert house_footprint_mask(h, spec).sum() == 8400
    assert len(wall_pieces(h)) == 7 + 1  # the door splits the shared wall in two


# -------------------------------------------------------------------- navigable

def test_navigable_keeps_the_agent_radius_from_walls():
    gt = GroundTruth(make_house(TWO, [("a", "b", 1.5, 0.9)]))
    # Wall x = 0 ends at x = 0.05; a cell centre needs 0.18 m to its near edge.
    assert not gt.is_navigable((0.225, 1.5))  # 0.175 m
    assert gt.is_navigable((0.275, 1.5))  # 0.225 m
    assert gt.is_navigable(np.array([[0.275, 1.5], [3.0, 1.5], [-1.0, 1.5]])).tolist() == [True, True, False]
    # The 0.9 m door leaves a 0.9 - 2 * 0.205 = 0.49 m band of navigable cells.
    r, c = gt.spec.world_to_cell((4.0, 1.5))
    column = gt.navigable[:, c]
    assert column.sum() == 10 and column[r]
    assert all(gt.room_reachability().values())
    assert gt.navigable_area == pytest.approx(gt.navigable.sum() * 0.0025)


def test_room_without_door_is_unreachable_and_geodesic_is_inf():
    gt = GroundTruth(make_house(TWO))
    assert gt.room_reachability() == {"a": True, "b": False}
    assert gt.geodesic_distance((1.0, 1.0), (5.5, 1.5)) == math.inf


def test_geodesic_straight_and_through_a_door():
    gt = GroundTruth(make_house(TWO, [("a", "b", 1.5, 0.9)]))
    # Cell centres of (1.0, 1.5) and (3.5, 1.5) are 2.5 m apart on a straight line.
    assert gt.geodesic_distance((1.0, 1.5), (3.5, 1.5)) == pytest.approx(2.5, abs=0.02)
    # Straight through the door: 5.0 m.
    assert gt.geodesic_distance((1.0, 1.5), (6.0, 1.5)) == pytest.approx(5.0, abs=0.03)
    field = gt.geodesic_from([(1.0, 1.5), (6.0, 1.5)])
    assert field[gt.spec.world_to_cell(np.array([3.5, 1.5]))] == pytest.approx(2.5, abs=0.03)
    assert np.isinf(field[~gt.navigable]).all()


def test_geodesic_in_an_l_corridor_wraps_the_inner_corner():
    # Leg 1: x in [0, 6], y in [0, 1.2]; leg 2: x in [4.8, 6], y in [1.2, 6]; the wall
    # between them is one 1.2 m opening.
    h = make_house({"l1": ("hallway", 0.0, 0.0, 6.0, 1.2), "l2": ("hallway", 4.8, 1.2, 6.0, 6.0)},
                   [("l1", "l2", 0.6, 1.2)])
    gt = GroundTruth(h)
    a, b = np.array([0.625, 0.625]), np.array([5.425, 5.425])  # cell centres
    # A cell is navigable when its centre is >= r + res/2 = 0.205 m from every wall cell
    # centre, so the taut path wraps discs of radius 0.205 around the two corner cells of
    # the inner corner: q1 = (4.775, 1.175) (the horizontal wall's last cell) and
    # q2 = (4.825, 1.225) (the vertical wall's first cell), turning left around both.
    rho = 0.205
    q1, q2 = np.array([4.775, 1.175]), np.array([4.825, 1.225])
    d1, d2 = np.linalg.norm(q1 - a), np.linalg.norm(b - q2)
    heading_in = math.atan2(*(q1 - a)[::-1]) - math.asin(rho / d1)
    heading_out = math.atan2(*(b - q2)[::-1]) + math.asin(rho / d2)
    expected = (math.sqrt(d1 ** 2 - rho ** 2) + np.linalg.norm(q2 - q1)
                + math.sqrt(d2 ** 2 - rho ** 2) + rho * (heading_out - heading_in))
    assert expected == pytest.approx(8.776, abs=1e-3)
    got = gt.geodesic_distance(a, b)
    # Within two cells: the masked cells are whole squares (the corner's effective radius
    # grows by up to half a cell) and the marching is first order beside the mask.
    assert expected <= got <= expected + 0.1
    assert got < 9.6 - 0.5  # well short of the centre-line route (4.8 + 4.8 m)
    assert gt.geodesic_distance(b, a) == pytest.approx(got, abs=0.05)


def test_snap_to_navigable():
    gt = GroundTruth(make_house(TWO, [("a", "b", 1.5, 0.9)]))
    inside = np.array([2.013, 1.51])
    assert np.array_equal(gt.snap_to_navigable(inside), inside)
    snapped = gt.snap_to_navigable((4.0, 0.5))  # in the wall x = 4
    assert gt.is_navigable(snapped)
    # Nearest navigable cells to the wall: centres 0.205+ m from its cells' centres.
    assert abs(snapped[0] - 4.0) == pytest.approx(0.275, abs=1e-9) and snapped[1] == pytest.approx(0.525)
    both = gt.snap_to_navigable(np.array([inside, (4.0, 0.5)]))
    assert both.shape == (2, 2) and np.array_equal(both[0], inside)


# ------------------------------------------------------------------ view points

def test_view_points_in_front_not_behind_a_wall():
    chair = box("c", "chair", "a", 3.65, 1.5, (0.5, 0.5, 0.9))  # x in [3.4, 3.9], against x = 4
    gt = GroundTruth(make_house(TWO, [("a", "b", 2.5, 0.9)], [chair]))
    mask = gt.goal_view_mask("chair")
    assert at(gt, mask, (2.6, 1.5))  # 0.8 m in front
    assert not at(gt, mask, (2.3, 1.5))  # 1.1 m in front: too far
    assert gt.is_navigable((4.45, 1.5)) and not at(gt, mask, (4.45, 1.5))  # 0.55 m, behind the wall
    pts = gt.goal_view_points("chair")
    assert pts.shape[1] == 2 and len(pts) == mask.sum()
    assert gt.goal_view_points("bed").shape == (0, 2)
    assert gt.distance_to_goal((1.0, 1.5), "bed") == math.inf
    # Straight to the view points (x >= 2.4 here): from the cell centre x = 1.025 the
    # first view point cell centre is x = 2.425, 1.4 m away.
    assert gt.distance_to_goal((1.0, 1.5), "chair") == pytest.approx(1.4, abs=0.03)
    assert gt.distance_to_goal((2.6, 1.5), "chair") == 0.0


def test_tall_objects_block_sight_low_ones_do_not():
    chair = box("c", "chair", "a", 3.65, 1.5, (0.5, 0.5, 0.9))  # x in [3.4, 3.9]
    # A 0.1 m thin screen between at x in [2.95, 3.05], y in [1.0, 2.0]: 2 m tall or 0.45 m low.
    tall = box("s", "shelving unit", "a", 3.0, 1.5, (0.1, 1.0, 2.0))
    low = box("t", "coffee table", "a", 3.0, 1.5, (0.1, 1.0, 0.45))
    free = GroundTruth(make_house(TWO, [], [chair]))
    gt_tall = GroundTruth(make_house(TWO, [], [chair, tall]))
    gt_low = GroundTruth(make_house(TWO, [], [chair, low]))
    p = (2.51, 1.51)  # cell centre (2.525, 1.525): 0.875 m from the chair, 0.425 m from the screen
    assert gt_tall.is_navigable(p) and gt_low.is_navigable(p)
    assert not at(gt_tall, gt_tall.goal_view_mask("chair"), p)  # every sight line hits the screen
    assert at(gt_low, gt_low.goal_view_mask("chair"), p)
    # The low screen hides nothing: its view points are the free room's minus the cells
    # it makes non-navigable. The tall one hides some.
    expected_low = free.goal_view_mask("chair") & gt_low.navigable
    assert np.array_equal(gt_low.goal_view_mask("chair"), expected_low)
    assert gt_tall.goal_view_mask("chair").sum() < (free.goal_view_mask("chair") & gt_tall.navigable).sum()


def test_fixture_targets_all_have_view_points_and_the_tv_sees_past_its_stand():
    h = load_house(FIXTURE)
    gt = GroundTruth(h)
    assert all(gt.room_reachability().values())
    for cat in ("chair", "bed", "potted plant", "toilet", "tv", "couch"):
        assert (gt.goal_view_mask(cat) & gt.main_component).any(), cat
    # The TV (x in [0.32, 0.48], on its 0.75 m stand x in [0.10, 0.70]) is seen over the
    # stand from 0.6 m in front of it (0.82 m from the TV), not from 1.0 m (1.02 m).
    tv = gt.goal_view_mask("tv")
    assert at(gt, tv, (0.70 + 0.6, 1.2)) and not at(gt, tv, (0.70 + 1.0, 1.2))


# ---------------------------------------------------------------------- episodes

def test_sample_start_is_seeded_and_far_enough():
    gt = GroundTruth(load_house(FIXTURE))
    a = gt.sample_start(np.random.default_rng(4), "toilet", min_distance=3.0)
    b = gt.sample_start(np.random.default_rng(4), "toilet", min_distance=3.0)
    assert a.shape == (2,) and np.array_equal(a, b)
    assert not np.array_equal(a, gt.sample_start(np.random.default_rng(5), "toilet", min_distance=3.0))
    for seed in range(10):
        xy = gt.sample_start(np.random.default_rng(seed), "toilet", min_distance=3.0)
        assert gt.is_navigable(xy) and gt.distance_to_goal(xy, "toilet") >= 3.0
        r, c = gt.spec.world_to_cell(xy)
        assert gt.clearance[r, c] >= 0.3 and gt.main_component[r, c]
    with pytest.raises(ValueError, match="'toilet'"):
        gt.sample_start(np.random.default_rng(0), "toilet", min_distance=50.0)


def test_a_14_m_house_gets_its_whole_grid_and_every_room_reachable():
    rects = {f"r{i}{j}": ("bedroom", 7.0 * i, 7.0 * j, 7.0 * i + 7, 7.0 * j + 7)
             for i in range(2) for j in range(2)}
    doors = [("r00", "r10", 3.5, 0.9), ("r00", "r01", 3.5, 0.9), ("r10", "r11", 3.5, 0.9)]
    chairs = [box(f"o{k}", "chair", "r00", 1.0 + k, 1.0, (0.5, 0.5, 0.9)) for k in range(5)]
    h = make_house(rects, doors, chairs)
    gt = GroundTruth(h, GroundTruthConfig())
    assert gt.spec.shape == (290, 290)
    assert all(gt.room_reachability().values())
    with pytest.raises(ValueError, match="GroundTruthConfig"):
        GroundTruth(h, GroundTruthConfig(resolution=0.0))


def test_in_camera_view_by_field_of_view_walls_pixels_and_the_lowest_ray():
    """Habitat's camera (79 deg x 63.4 deg, f = 320 / tan(39.5 deg) = 388.3 px, 0.5-5 m)."""
    hfov = math.radians(79.0)
    focal = 320 / math.tan(hfov / 2)
    camera = dict(hfov=hfov, vfov=2 * math.atan(240 / focal), depth_range=(0.5, 5.0), focal=focal,
                  min_pixels=20)
    chair = box("c", "chair", "a", 3.65, 1.5, (0.5, 0.5, 0.9))  # x in [3.4, 3.9], y in [1.25, 1.75]
    vase = box("v", "vase", "a", 2.5, 0.5, (0.1, 0.1, 0.1))  # x in [2.45, 2.55]
    gt = GroundTruth(make_house(TWO, [("a", "b", 2.5, 0.9)], [chair, vase]))
    poses = [(1.0, 1.5, 0.0),  # 2.4-2.9 m straight ahead
             (1.0, 1.5, math.pi),  # facing away
             (1.0, 1.5, 0.6),  # the centre 34.4 deg off the axis: inside the 39.5 deg half-angle
             (1.0, 1.5, 0.9),  # its nearest corner 5.95 - 51.6 = -45.6 deg off: outside
             (5.5, 1.5, math.pi)]  # behind the wall x = 4 (the door is at y in [2.05, 2.95])
    assert gt.in_camera_view(poses, "chair", **camera).tolist() == [True, False, True, False, False]
    # The vase spans 388.3 * 0.1 / d pixels: 20 or more up to d = 1.94 m; its top (0.1 m)
    # is above the lowest ray (0.88 - 0.618 d) from d = 1.26 m on.
    poses = [(1.0, 0.5, 0.0),  # d 1.45-1.55 m: 25-27 px, top above the lowest ray
             (1.7, 0.5, 0.0),  # d 0.75-0.85 m: big enough, but under the lowest ray
             (0.2, 0.5, 0.0)]  # d 2.25-2.35 m: 17 px
    assert gt.in_camera_view(poses, "vase", **camera).tolist() == [True, False, False]
    assert gt.in_camera_view(poses, "bed", **camera).tolist() == [False, False, False]
