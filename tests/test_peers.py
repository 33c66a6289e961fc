"""The faithful VLFM and ApexNav presets (docs/peers.md): each field a preset sets, VLFM's
frontier value, frontier map and target cloud, ApexNav's target fusion, by hand."""

import math

import numpy as np
import pytest

from clue_drake.core.depth_projection import MappingParams, project_depth
from clue_drake.core.exploration import frontier_scores
from clue_drake.core.grid import FREE, OCCUPIED, UNKNOWN, GridLayer, GridSpec
from clue_drake.core.peer_maps import agent_component, fill_small_unexplored, vlfm_frontiers, vlfm_navigable
from clue_drake.core.peer_stopping import ApexnavTargetRule, PeerStoppingParams, VlfmTargetRule
from clue_drake.core.planning import PlanningParams, compute_distance_field, traversable_mask
from clue_drake.core.verification import GoalKind, NavigationParams, Navigator, NavMode
from clue_drake.perception.types import CameraIntrinsics, Detection
from clue_drake.sim.scenario import APEXNAV_CLASS_THRESHOLDS, APEXNAV_SIMILAR_OBJECTS, preset_scenario

VLFM_FIELDS = [
    ("fusion.mode", "target_only"),
    ("exploration.exploration.strategy", "clue"),
    ("exploration.exploration.semantic_threshold", -1e9),
    ("exploration.exploration.score_reduction", "median_nonzero"),
    ("exploration.exploration.score_radius", 0.5),
    ("exploration.navigation.verification.enabled", False),
    ("exploration.navigation.stop_distance", 0.9),
    ("exploration.navigation.stopping.rule", "vlfm"),
    ("exploration.navigation.stopping.detection_confidence", 0.4),
    ("exploration.navigation.stopping.min_object_distance", 1.0),
    ("exploration.navigation.stopping.max_depth", 5.0),
    ("exploration.navigation.stopping.camera_hfov", math.radians(79.0)),
    ("value_map.confidence_floor", 0.25),
    ("value_map.weak_view_threshold", 0.35),
    ("mapping.frontier_rule", "vlfm"),
    ("mapping.inflation_square_cells", 7),
    ("mapping.min_unexplored_area", 1.5),
    ("mapping.value_cone", "max_depth"),
    ("mapping.column_angles", "linspace"),
]
APEXNAV_FIELDS = [
    ("fusion.mode", "rooms_only"),
    ("exploration.exploration.strategy", "apexnav"),
    ("exploration.exploration.sigma_threshold", 0.015),
    ("exploration.exploration.max_to_mean_threshold", 1.10),
    ("exploration.exploration.max_to_mean_percentage", 0.90),
    ("exploration.navigation.verification.enabled", False),
    ("exploration.navigation.stopping.rule", "apexnav"),
    ("exploration.navigation.stopping.detection_confidence", 0.4),
    ("exploration.navigation.stopping.min_observations", 2),
    ("exploration.navigation.stopping.class_thresholds", APEXNAV_CLASS_THRESHOLDS),
    ("exploration.navigation.stopping.similar_objects", APEXNAV_SIMILAR_OBJECTS),
    ("value_map.confidence_floor", 0.0),
    ("value_map.weak_view_threshold", 0.0),
]


def _get(obj, path):
    for name in path.split("."):
        obj = getattr(obj, name)
    return obj


@pytest.mark.parametrize("method, path, value", [("vlfm", *f) for f in VLFM_FIELDS]
                         + [("apexnav", *f) for f in APEXNAV_FIELDS])
def test_preset_sets_the_peers_value(method, path, value):
    assert _get(preset_scenario(method), path) == value


def test_apexnav_lists_are_its_llm_answers_in_our_names():
    assert APEXNAV_CLASS_THRESHOLDS == {"couch": 0.6, "tv": 0.45, "chair": 0.5, "toilet": 0.45, "bed": 0.65,
                                        "potted plant": 0.4}
    assert APEXNAV_SIMILAR_OBJECTS["tv"] == ["laptop", "picture"]  # "picture frame"; "window" is not in our houses


@pytest.mark.parametrize("peer", ["vlfm", "apexnav"])
def test_another_method_drops_the_peer_settings(peer):
    s = preset_scenario("clue", preset_scenario(peer))
    default = preset_scenario("clue")
    for path, _ in VLFM_FIELDS + APEXNAV_FIELDS:
        assert _get(s, path) == _get(default, path), path


@pytest.mark.parametrize("method", ["vlfm_first_detection", "apexnav_first_detection"])
def test_first_detection_ablations_keep_clue_maps_and_accept_at_once(method):
    s = preset_scenario(method)
    assert s.exploration.navigation.stopping.rule == "clue"
    assert s.exploration.navigation.verification.enabled is False
    assert s.mapping.frontier_rule == "clue" and s.exploration.exploration.score_reduction == "max"


# -- VLFM's frontier value ----------------------------------------------------------


def test_vlfm_frontier_value_is_the_median_of_the_positive_cells_within_half_a_metre():
    spec = GridSpec((0.0, 0.0), 0.1, (40, 40))
    v = np.zeros(spec.shape, np.float32)
    # Around the frontier at (2.05, 2.05) (cell (20, 20)): three seen cells and one
    # beyond 0.5 m (cell (20, 26) is 0.6 m away), the rest unseen (0).
    v[20, 20], v[20, 21], v[23, 20], v[20, 26] = 0.2, 0.9, 0.4, 5.0
    layer = GridLayer(spec, v)
    f = np.array([[2.05, 2.05], [0.55, 3.55]])
    assert frontier_scores(layer, f, radius=0.5, reduction="median_nonzero").tolist() == pytest.approx([0.4, -1.0])
    # The max reads the brightest cell, the plain median the unseen zeros.
    assert frontier_scores(layer, f[:1], radius=0.5, reduction="max")[0] == pytest.approx(0.9)
    assert frontier_scores(layer, f[:1], radius=0.5, reduction="median")[0] == 0.0


# -- VLFM's frontier map ------------------------------------------------------------


def room_codes():
    """A 3 m x 2 m seen room (cells 0.05 m, x 1-4 m, y 2-4 m) walled on three sides,
    open to the unknown on the east, inside a 6 m x 6 m grid."""
    spec = GridSpec((0.0, 0.0), 0.05, (120, 120))
    codes = np.full(spec.shape, UNKNOWN, np.uint8)
    codes[40:80, 20:80] = FREE
    codes[40:42, 20:80] = codes[78:80, 20:80] = codes[40:80, 20:22] = OCCUPIED
    return spec, codes


def test_vlfm_navigable_is_a_7x7_square_around_obstacles():
    codes = np.full((11, 11), FREE, np.uint8)
    codes[5, 5] = OCCUPIED
    nav = vlfm_navigable(codes, 7)
    assert not nav[2:9, 2:9].any() and nav[1, 5] and nav[5, 9] and nav[1, 1]


def test_vlfm_frontier_is_the_open_side_of_the_room():
    spec, codes = room_codes()
    f = vlfm_frontiers(codes, spec, (2.5, 3.0), MappingParams())
    # The seen cells end at x = 4 m (column 79); grown by 3 x 3 then 5 x 5 the explored
    # area ends at column 82, whose run between the inflated walls (rows 45-74) is the
    # one frontier, its middle at y = 3.0 m.
    assert len(f) == 1
    assert f.points[0] == pytest.approx([82.5 * 0.05, 3.0])
    assert f.sizes[0] == pytest.approx(29 * 0.05)


def test_small_unexplored_pockets_are_filled_but_large_ones_are_not():
    navigable = np.ones((40, 40), bool)
    explored = np.ones((40, 40), bool)
    explored[10:14, 10:14] = False  # 16 cells
    explored[20:30, 20:30] = False  # 100 cells
    out = fill_small_unexplored(navigable, explored, max_cells=50)
    assert out[10:14, 10:14].all() and not out[21:29, 21:29].any()


def test_explored_area_is_the_agents_contour_only():
    mask = np.zeros((30, 30), bool)
    mask[2:10, 2:10] = True
    mask[15:25, 15:25] = True
    mask[18:20, 18:20] = False  # a hole inside the agent's contour is filled
    kept = agent_component(mask, (20, 16))
    assert kept[15:25, 15:25].all() and not kept[2:10, 2:10].any()


# -- VLFM's value-map cone ----------------------------------------------------------


def test_vlfm_value_cone_ends_at_each_columns_farthest_return():
    intr = CameraIntrinsics.from_hfov(64, 48, math.radians(79))
    # Level camera at (0, 0, 0.88) looking along +x: optical z = world x, optical x = -world y.
    X_WC = np.eye(4)
    X_WC[:3, :3] = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], float)
    X_WC[:3, 3] = [0, 0, 0.88]
    depth = np.full((48, 64), 4.0, np.float32)
    depth[:, 28:36] = 1.0  # a 1 m high obstacle up to the top of the image blocks the centre
    depth[40:, 28:36] = 3.0  # the floor below it, farther (lower rows see farther floor)
    spec = GridSpec((-1.0, -5.0), 0.05, (200, 200))
    ours = project_depth(depth, X_WC, intr, spec, MappingParams(max_point_spacing=0))
    vlfm = project_depth(depth, X_WC, intr, spec, MappingParams(max_point_spacing=0, value_cone="max_depth",
                                                               column_angles="linspace"))
    assert ours.value_visible is None
    cell = spec.world_to_cell(np.array([2.0, 0.0]))  # behind the obstacle, on the axis
    full = vlfm.full(vlfm.value_visible)
    assert full[cell] and not ours.full(ours.visible)[cell]
    assert not full[spec.world_to_cell(np.array([3.2, 0.0]))]  # past the column's 3 m


# -- VLFM's target cloud and stopping -----------------------------------------------


def det(category, points, confidence=0.8, mask_width=None, box=(300, 0, 340, 10)):
    points = np.asarray(points, float).reshape(-1, 2)
    mask = None if mask_width is None else np.zeros((480, mask_width), bool)
    return Detection(category, confidence, box, mask=mask,
                     position_W=np.array([*points.mean(axis=0), 0.4]), extras={"points_xy": points})


def vlfm_rule():
    return VlfmTargetRule("toilet", PeerStoppingParams(rule="vlfm", detection_confidence=0.4))


def test_vlfm_goal_is_the_nearest_cloud_point_updated_by_redetections():
    rule, pose = vlfm_rule(), np.array([0.0, 0.0, 0.0])
    assert rule.observe([det("toilet", [[3.0, 0.0]], confidence=0.39)], pose) is None  # below 0.4
    assert rule.observe([det("chair", [[3.0, 0.0]])], pose) is None  # another class
    assert rule.observe([det("toilet", [[0.8, 0.0]])], pose) is None  # too close to trust
    assert rule.observe([det("toilet", [[3.0, 0.0], [3.4, 0.0]])], pose).tolist() == [3.0, 0.0]
    # Nearer by 0.05 m: kept; by 0.3 m while the agent is 2.7 m away (> 2): kept.
    assert rule.observe([det("toilet", [[2.95, 0.0]])], pose).tolist() == [3.0, 0.0]
    assert rule.observe([det("toilet", [[2.7, 0.0]])], pose).tolist() == [3.0, 0.0]
    # From 1.7 m the same 0.3 m matters: the goal moves; with no detection it stays.
    pose = np.array([1.0, 0.0, 0.0])
    assert rule.observe([], pose).tolist() == [2.7, 0.0]
    # A 0.5 m jump is taken from any range.
    assert rule.observe([det("toilet", [[2.2, 0.0]])], np.array([-1.0, 0.0, 0.0])).tolist() == [2.2, 0.0]


def test_vlfm_provisional_detections_vanish_when_looked_at_from_close():
    rule, pose = vlfm_rule(), np.array([0.0, 0.0, 0.0])
    # 4.9 m > 0.95 x 5 m: provisional.
    assert rule.observe([det("toilet", [[4.9, 0.0]])], pose).tolist() == [4.9, 0.0]
    # A box in the right third touching the border (>= 0.95 x 640) is provisional too.
    assert rule.observe([det("toilet", [[0.0, 4.0]], mask_width=640, box=(500, 0, 620, 50))],
                        pose).tolist() == [0.0, 4.0]
    assert rule.ids.tolist() == [1, 2]
    # 2.4 m (< 0.5 x 5 m) away facing the first one: dropped; the second one stays.
    assert rule.observe([], np.array([2.5, 0.0, 0.0])).tolist() == [0.0, 4.0]
    # Looked at too: the cloud is empty, no goal.
    assert rule.observe([], np.array([0.0, 2.0, math.pi / 2])) is None


def test_vlfm_points_within_range_outrank_provisional_ones():
    rule, pose = vlfm_rule(), np.array([0.0, 0.0, 0.0])
    # Provisional (box at the right border), nearer, out of view: not dropped.
    rule.observe([det("toilet", [[0.0, 3.0]], mask_width=640, box=(500, 0, 620, 50))], pose)
    assert rule.observe([det("toilet", [[4.0, 0.0]])], pose).tolist() == [4.0, 0.0]
    assert len(rule.points) == 2


def free_room():
    spec = GridSpec((0.0, 0.0), 0.05, (120, 120))
    codes = np.full(spec.shape, FREE, np.uint8)
    codes[:2, :] = codes[-2:, :] = codes[:, :2] = codes[:, -2:] = OCCUPIED
    return GridLayer(spec, codes)


def step(nav, geo, pose, detections):
    field_ = compute_distance_field(traversable_mask(geo, PlanningParams(), agent_xy=pose[:2]), geo.spec, pose[:2])
    return nav.step(pose=pose, detections=detections, reachability=lambda: field_, geo=geo,
                    frontier_available=True)


def test_vlfm_navigator_approaches_stops_within_0p9_and_explores_again_when_the_target_vanishes():
    geo = free_room()
    params = NavigationParams(stop_distance=0.9, stopping=PeerStoppingParams(rule="vlfm"))
    nav = Navigator("toilet", params)
    nav.mode = NavMode.EXPLORE
    pose = np.array([0.5, 3.0, 0.0])
    goal = step(nav, geo, pose, [det("toilet", [[5.45, 3.0]])])  # 4.95 m: provisional
    assert goal.mode == NavMode.APPROACH and goal.kind == GoalKind.POINT
    pose = np.array([3.0, 3.0, 0.0])  # 2.45 m from it, facing it: the point is dropped
    goal = step(nav, geo, pose, [])
    assert goal.mode == NavMode.EXPLORE and [e[1] for e in nav.events] == ["candidate", "lost"]
    step(nav, geo, pose, [det("toilet", [[4.5, 3.0]])])
    goal = step(nav, geo, np.array([3.7, 3.0, 0.0]), [])  # 0.8 m < 0.9 m from it
    assert goal.kind == GoalKind.STOP and nav.stop_reason.value == "success"


# -- ApexNav's target fusion --------------------------------------------------------


def cells(x0, n, y=1.025):
    """``n`` points 5 cm apart from ``x0`` along y: ``n`` distinct 5 cm cells."""
    return [[x0 + 0.05 * i, y] for i in range(n)]


def apexnav_rule(target="chair"):
    return ApexnavTargetRule(target, PeerStoppingParams(
        rule="apexnav", detection_confidence=0.3, similar_objects=APEXNAV_SIMILAR_OBJECTS,
        class_thresholds=APEXNAV_CLASS_THRESHOLDS))


def test_apexnav_confidence_is_the_point_weighted_mean_and_needs_two_detections():
    rule, pose = apexnav_rule(), np.zeros(3)
    assert rule.observe([det("chair", cells(1.025, 4), confidence=0.9)], pose) is None  # one detection
    # (4 x 0.9 + 2 x 0.35) / 6 = 0.7167 >= chair's 0.5, two detections: accepted.
    position = rule.observe([det("chair", cells(1.075, 2), confidence=0.35)], pose)
    (cluster,) = rule.clusters
    assert cluster.confidence[0] == pytest.approx((4 * 0.9 + 2 * 0.35) / 6)
    assert cluster.observations[0] == 2 and cluster.point_sums[0] == 6
    assert position == pytest.approx([1.1, 1.025], abs=1e-9)  # centre of the four cells


def test_apexnav_below_the_class_threshold_is_not_accepted():
    rule, pose = apexnav_rule("bed"), np.zeros(3)  # bed needs 0.65
    rule.observe([det("bed", cells(1.025, 4), confidence=0.7)], pose)
    assert rule.observe([det("bed", cells(1.025, 4), confidence=0.5)], pose) is None  # fused 0.6


def test_apexnav_a_look_alike_explaining_the_object_better_suppresses_it():
    rule, pose = apexnav_rule(), np.zeros(3)
    for confidence in (0.8, 0.6):
        rule.observe([det("chair", cells(1.025, 3), confidence=confidence)], pose)
    assert rule.target_position() is not None  # S c = 6 x 0.7 = 4.2
    # A couch (chair's look-alike) over the same cells, 10 cells at 0.5: S c = 5 > 4.2.
    assert rule.observe([det("couch", cells(1.025, 10), confidence=0.5)], pose) is None
    assert len(rule.clusters) == 1 and rule.clusters[0].best_label(0.1) == 1


def test_apexnav_detections_apart_make_separate_objects():
    rule, pose = apexnav_rule(), np.zeros(3)
    rule.observe([det("chair", cells(1.025, 2), confidence=0.9), det("chair", cells(3.025, 2), confidence=0.6)],
                 pose)
    assert len(rule.clusters) == 2
