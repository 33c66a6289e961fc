"""The RGB-D camera as Drake renders it: depth values, range limits, intrinsics, pose,
and what the label image says, in a small two-room house built here."""

import math

import numpy as np
import pytest

from clue_drake.world.house import Door, House, HouseObject, Room, Wall
from clue_drake.world.scene import HouseRenderer, RgbdCameraParams, intrinsics


def _rect(room_id, room_type, x0, y0, x1, y1):
    return Room(room_id, room_type, [[x0, y0], [x1, y0], [x1, y1], [x0, y1]])


def two_rooms() -> House:
    """Kitchen r0 = [0, 4] x [0, 4], bedroom r1 = [4, 12] x [0, 4]; walls 0.1 m thick on
    the room edges, a 0.9 m door in the shared wall centred at y = 2; a toilet in each."""
    return House(
        rooms=[_rect("r0", "kitchen", 0, 0, 4, 4), _rect("r1", "bedroom", 4, 0, 12, 4)],
        walls=[
            Wall("south", [0, 0], [12, 0], rooms=["r0", "r1", "exterior"]),
            Wall("east", [12, 0], [12, 4], rooms=["r1", "exterior"]),
            Wall("north", [12, 4], [0, 4], rooms=["r0", "r1", "exterior"]),
            Wall("west", [0, 4], [0, 0], rooms=["r0", "exterior"]),
            Wall("shared", [4, 0], [4, 4], rooms=["r0", "r1"]),
        ],
        doors=[Door("d0", "shared", offset=2.0, width=0.9, rooms=["r0", "r1"])],
        objects=[
            # Faces -x (towards a camera at x = 5), so its tank is at world x 7.14..7.35.
            HouseObject("toilet_r1", "toilet", "r1", [7.0, 3.0, 0.0], math.pi / 2, [0.4, 0.7, 0.8]),
            HouseObject("toilet_r0", "toilet", "r0", [2.0, 3.5, 0.0], 0.0, [0.4, 0.7, 0.8]),
        ],
    )


@pytest.fixture(scope="module")
def renderer():
    return HouseRenderer(two_rooms())


def back_project(frame):
    """World points (H, W, 3) of every pixel from depth, intrinsics and X_WC."""
    k = frame.intrinsics
    v, u = np.mgrid[0:k.height, 0:k.width]
    z = frame.depth.astype(float)
    with np.errstate(invalid="ignore"):  # +inf depth (no return) gives NaN points
        p_C = np.stack([(u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z], axis=-1)
        return p_C @ frame.X_WC[:3, :3].T + frame.X_WC[:3, 3]


def kinds_and_rooms(renderer, label):
    infos = [renderer.lookup.get(v) for v in label.ravel()]
    kind = np.array([i.kind if i else "" for i in infos]).reshape(label.shape)
    room = np.array([i.room_id if i else "" for i in infos]).reshape(label.shape)
    return kind, room


def test_intrinsics_match_habitat_and_drake(renderer):
    k = intrinsics(RgbdCameraParams())
    assert (k.width, k.height) == (640, 480)
    assert k.fx == pytest.approx(320 / math.tan(math.radians(39.5)))  # 388.19 px
    assert k.fy == k.fx and (k.cx, k.cy) == (319.5, 239.5)
    assert math.degrees(k.hfov) == pytest.approx(79.0)
    assert renderer.intrinsics == k


def test_wall_two_metres_away(renderer):
    # West wall's inner face is at x = 0.05; the camera at x = 2.05 looks along -x.
    frame = renderer.render(2.05, 1.0, math.pi)
    assert frame.rgb.shape == (480, 640, 3) and frame.rgb.dtype == np.uint8
    assert frame.depth.shape == (480, 640) and frame.depth.dtype == np.float32
    assert frame.label.dtype == np.int32
    assert frame.depth[240, 320] == pytest.approx(2.0, abs=1e-3)
    kind, room = kinds_and_rooms(renderer, frame.label)
    # Wall pixels back-project onto the wall faces: intrinsics and X_WC agree with Drake.
    # The camera is 0.95 m from the south wall's face (y = 0.05) on its left, so columns
    # u < cx - fx * 0.95 / 2.0 = 135.1 show that wall and the rest the west wall.
    pts = back_project(frame)
    wall = (kind == "wall") & np.isfinite(frame.depth)
    u = np.broadcast_to(np.arange(640), wall.shape)
    assert (wall & (u >= 137)).sum() > 100_000
    np.testing.assert_allclose(pts[wall & (u >= 137)][:, 0], 0.05, atol=1e-3)
    np.testing.assert_allclose(pts[wall & (u <= 133)][:, 1], 0.05, atol=1e-3)
    floor = (kind == "floor") & np.isfinite(frame.depth)
    np.testing.assert_allclose(pts[floor][:, 2], 0.0, atol=1e-3)
    # The wall meets the floor at image row 239.5 + fy * 0.88 / 2.0 = 410.30, so row 410
    # (pixel centres at integer coordinates) still shows the wall and row 411 the floor.
    assert (kind[410, 320], kind[411, 320]) == ("wall", "floor")


def test_camera_pose_is_0_88_m_up_and_level(renderer):
    frame = renderer.render(1.0, 2.0, 0.3, channels=("depth",))
    assert frame.rgb is None and frame.label is None
    np.testing.assert_allclose(frame.X_WC[:3, 3], [1.0, 2.0, 0.88], atol=1e-12)
    np.testing.assert_allclose(frame.X_WC[:3, 2], [math.cos(0.3), math.sin(0.3), 0.0], atol=1e-12)
    np.testing.assert_allclose(frame.X_WC[:3, 1], [0.0, 0.0, -1.0], atol=1e-12)  # image y down


def test_out_of_range_depth(renderer):
    # From x = 4.5 the east wall's face (x = 11.95) is 7.45 m away: beyond 5.0 m but
    # inside the 10 m clipping range, so it reads +inf in depth and is still labelled.
    frame = renderer.render(4.5, 1.0, 0.0)
    assert frame.depth[240, 320] == np.inf
    info = renderer.lookup[frame.label[240, 320]]
    assert (info.kind, info.room_id) == ("wall", "r1")
    assert not np.isnan(frame.depth).any()
    # Outside the house looking away from it: nothing drawn, +inf depth, kEmpty labels.
    outside = renderer.render(-1.0, 2.0, math.pi, channels=("depth", "label"))
    assert (outside.depth == np.inf).all() and (outside.label == 32766).all()
    assert renderer.lookup.get(32766) is None
    # 0.25 m from the west wall is nearer than 0.5 m: depth 0.
    assert renderer.render(0.3, 1.0, math.pi, channels=("depth",)).depth[240, 320] == 0.0


def test_label_of_a_known_object(renderer):
    frame = renderer.render(5.0, 3.0, 0.0, channels=("label",))
    # The centre of the r1 toilet's tank, projected with the camera model.
    p_W = np.array([7.25, 3.0, 0.5])
    X_CW = np.linalg.inv(frame.X_WC)
    p_C = X_CW[:3, :3] @ p_W + X_CW[:3, 3]
    k = frame.intrinsics
    u, v = k.fx * p_C[0] / p_C[2] + k.cx, k.fy * p_C[1] / p_C[2] + k.cy
    info = renderer.lookup[frame.label[round(v), round(u)]]
    assert (info.kind, info.category, info.instance_id) == ("object", "toilet", "toilet_r1")
    assert (info.room_id, info.room_type) == ("r1", "bedroom")
    assert len(renderer.lookup.labels_where(category="toilet")) == 2


def test_floor_and_wall_labels_tell_rooms_apart(renderer):
    house = two_rooms()
    # In the kitchen, looking through the door into the bedroom.
    frame = renderer.render(1.0, 2.0, 0.0)
    kind, room = kinds_and_rooms(renderer, frame.label)
    pts = back_project(frame)
    seen = np.isfinite(frame.depth) & (frame.depth > 0)
    floor = (kind == "floor") & seen
    assert set(room[floor]) == {"r0", "r1"}
    for p, r in zip(pts[floor][::97], room[floor][::97]):
        assert house.room_at(p[:2]).id == r
    # A wall pixel belongs to the room on the camera's side of its surface.
    wall = (kind == "wall") & seen
    assert set(room[wall]) == {"r0", "r1"}
    wall &= np.abs(pts[..., 0] - 4.0) > 0.049  # not the door's jambs and lintel
    ray = pts - frame.X_WC[:3, 3]
    before = pts - 0.05 * ray / np.linalg.norm(ray, axis=-1, keepdims=True)
    for p, r in zip(before[wall][::97], room[wall][::97]):
        assert house.room_at(p[:2]).id == r


def test_params_from_yaml_are_checked():
    from pydrake.common.yaml import yaml_load_typed

    from clue_drake.world.scene import camera_config

    params = yaml_load_typed(schema=RgbdCameraParams, data="width: 320\ndepth_range: [0.4, 4.0]\n")
    assert intrinsics(params).cx == 159.5 and params.depth_range == [0.4, 4.0]
    bad = yaml_load_typed(schema=RgbdCameraParams, data="depth_range: [5.0, 0.5]\n")
    with pytest.raises(ValueError, match="depth_range"):
        camera_config(bad)


def test_render_benchmark_figures(renderer):
    from clue_drake.bench.render import CLEARANCE, render_times, sample_poses

    house = two_rooms()
    poses = sample_poses(house, 50, seed=3)
    np.testing.assert_array_equal(poses, sample_poses(house, 50, seed=3))  # seeded
    for x, y, _ in poses:
        assert house.room_at((x + CLEARANCE, y)) and house.room_at((x, y - CLEARANCE))
        # World half-extents of the toilets' footprints (0.4 x 0.7 m; r1's turned 90°).
        for (cx, cy), (hx, hy) in (((2.0, 3.5), (0.2, 0.35)), ((7.0, 3.0), (0.35, 0.2))):
            assert abs(x - cx) >= hx + CLEARANCE or abs(y - cy) >= hy + CLEARANCE
    engines = sorted({"vtk", renderer.render_engine}, reverse=True)  # and "gl" where it runs
    figures = render_times(house, frames=2, seed=0, warmup=1, engines=engines)
    assert figures["image"] == "640x480" and figures["cpu_count"] >= 1
    assert list(figures["engines"]) == engines
    for engine in figures["engines"].values():
        assert 0 < engine["depth_label_median_ms"] <= engine["depth_label_max_ms"]
        assert 0 < engine["rgb_depth_label_median_ms"] and engine["build_ms"] > 0
    with pytest.raises(ValueError, match="timed already"):
        render_times(house, frames=1, warmup=0, engines=("vtk", "vtk"))
