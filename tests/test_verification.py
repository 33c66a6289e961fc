"""The navigation state machine and multi-view verification
(clue_drake.core.verification), driven by an ideal robot that turns and moves to
whatever it is asked within one tick, and a scripted detector."""

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from clue_drake.core.grid import FREE, OCCUPIED, UNKNOWN, GridLayer, GridSpec
from clue_drake.core.planning import PlanningParams, compute_distance_field, traversable_mask
from clue_drake.core.verification import (
    Candidate,
    GoalKind,
    NavigationParams,
    Navigator,
    NavMode,
    StopReason,
    VerificationParams,
    VerifyPhase,
    ViewOutcome,
    classify_view,
    sees,
    select_viewpoints,
    verification_decision,
)
from clue_drake.perception.types import Detection

TARGET_XY = np.array([4.0, 4.0])


def house():
    """An 8 m x 8 m walled room with a 0.4 m box (the candidate object) at (4, 4)."""
    spec = GridSpec((0.0, 0.0), 0.05, (160, 160))
    codes = np.full(spec.shape, FREE, np.uint8)
    codes[:2, :] = codes[-2:, :] = codes[:, :2] = codes[:, -2:] = OCCUPIED
    codes[76:84, 76:84] = OCCUPIED
    return GridLayer(spec, codes)


def box_surface(xy, half=0.2):
    """Points every 5 cm on the sides of a 0.4 m box centred at ``xy``: what the
    localiser reports as a detection's cluster (``extras["points_xy"]``)."""
    t = np.arange(-half, half + 1e-9, 0.05)
    side = np.column_stack([t, np.full_like(t, half)])
    pts = np.vstack([side, -side, side[:, ::-1], -side[:, ::-1]])
    return np.asarray(xy, float) + pts


def det(category, xy, confidence=0.8):
    return Detection(category, confidence, (0, 0, 1, 1), position_W=np.array([xy[0], xy[1], 0.4]),
                     extras={"points_xy": box_surface(xy)})


def seen(pose, xy=TARGET_XY, max_range=3.0, half_fov=math.radians(35)):
    offset = np.asarray(xy) - pose[:2]
    bearing = math.atan2(offset[1], offset[0])
    return (np.linalg.norm(offset) <= max_range
            and abs((bearing - pose[2] + math.pi) % (2 * math.pi) - math.pi) <= half_fov)


def bearing_from_target(pose):
    return math.degrees(math.atan2(pose[1] - TARGET_XY[1], pose[0] - TARGET_XY[0]))


def run(nav, detector, pose, ticks, frontier=True, stuck_at=None, path=True):
    """Step ``nav`` with an ideal robot; returns the goals and the final pose."""
    geo, params = house(), PlanningParams()
    pose = np.array(pose, float)
    goals = []
    for tick in range(ticks):
        cache = {}

        def reach():
            if "f" not in cache:
                cache["f"] = compute_distance_field(
                    traversable_mask(geo, params, agent_xy=pose[:2]), geo.spec, pose[:2])
            return cache["f"]

        goal = nav.step(pose=pose, detections=detector(pose), reachability=reach, geo=geo,
                        frontier_available=frontier, path_available=path,
                        stuck=stuck_at is not None and tick >= stuck_at)
        goals.append(goal)
        if goal.kind == GoalKind.ROTATE:
            pose[2] = goal.heading
        elif goal.kind == GoalKind.POINT and path:
            pose[:2] = goal.point
        if goal.kind == GoalKind.STOP:
            break
    return goals, pose


def explore_start():
    """A navigator past its spin, 2.5 m west of the target, facing it."""
    nav = Navigator("toilet", NavigationParams())
    nav.mode = NavMode.EXPLORE
    return nav, (1.5, 4.0, 0.0)


def test_initial_spin_is_twelve_thirty_degree_steps():
    nav = Navigator("toilet")
    goals, pose = run(nav, lambda p: [], (1.0, 1.0, 0.0), 13)
    headings = [g.heading for g in goals[:12]]
    assert all(g.kind == GoalKind.ROTATE and g.mode == NavMode.INIT_SPIN for g in goals[:12])
    assert np.allclose(np.degrees(np.unwrap(headings)), np.arange(30, 361, 30))
    assert goals[12].kind == GoalKind.FRONTIER and nav.mode == NavMode.EXPLORE


def test_false_positive_is_rejected_and_remembered():
    # Looks like a toilet only from the west (bearings within 30 deg of 180); from the
    # other sides the detector calls it a sink.
    def detector(pose):
        if not seen(pose):
            return []
        west = abs(abs(bearing_from_target(pose)) - 180) <= 30
        return [det("toilet" if west else "sink", TARGET_XY + [0.1, 0.0])]

    nav, pose = explore_start()
    goals, pose = run(nav, detector, pose, 120)
    assert nav.mode == NavMode.EXPLORE and nav.candidate is None
    assert [e[1] for e in nav.events] == ["candidate", "reject"]
    assert len(nav.rejected) == 1 and np.linalg.norm(nav.rejected[0] - TARGET_XY) < 0.2
    viewpoints = [g.point for g in goals if g.kind == GoalKind.POINT]
    distinct = np.unique(np.round(viewpoints, 3), axis=0)
    assert len(distinct) == 3  # three viewpoints visited, the last one decides
    assert nav.views_taken == 3  # one view at each, counted
    assert all(1.5 - 1e-6 <= np.linalg.norm(v - TARGET_XY) <= 2.2 + 1e-6 for v in distinct)
    # A later sighting of the same spot is ignored; exploring goes on.
    goals, _ = run(nav, lambda p: [det("toilet", TARGET_XY + [0.3, 0.2], 0.95)], pose, 3)
    assert all(g.kind == GoalKind.FRONTIER for g in goals) and nav.candidate is None


def test_true_target_is_accepted_approached_and_stopped_at():
    detector = lambda pose: [det("toilet", TARGET_XY + [0.05, -0.05])] if seen(pose) else []
    nav, pose = explore_start()
    params = nav.params
    params.verification = VerificationParams(accept_fraction=1.0)  # all 3 views must agree
    goals, pose = run(nav, detector, pose, 120)
    assert [e[1] for e in nav.events] == ["candidate", "accept", "stop"]
    assert nav.mode == NavMode.STOPPED and nav.stop_reason == StopReason.SUCCESS
    assert goals[-1].kind == GoalKind.STOP and goals[-1].label == "success"
    views = [g for g in goals if g.kind == GoalKind.POINT and g.label.startswith("viewpoint")]
    assert len({g.label for g in views}) == 3
    # The refined position averages the candidate's samples: all at (4.05, 3.95).
    assert np.allclose(nav.accepted, [4.05, 3.95])
    # It stops within 0.7 m of the target's centre, on reachable floor.
    assert np.linalg.norm(pose[:2] - nav.accepted) <= 0.7


def test_two_of_three_views_accept_early_with_default_rule():
    # Default rule: accept once agree >= max(min(m=2, k=3), ceil(0.6 * 3) = 2).
    nav, pose = explore_start()
    goals, _ = run(nav, lambda p: [det("toilet", TARGET_XY)] if seen(p) else [], pose, 120)
    assert nav.stop_reason == StopReason.SUCCESS
    assert {g.label for g in goals if g.kind == GoalKind.POINT and g.label.startswith("viewpoint")} \
        == {"viewpoint 1/3", "viewpoint 2/3"}


def test_the_first_view_is_taken_where_the_agent_stands_when_it_can_be():
    # 1.7 m from the box's west side (x = 3.8): within the viewpoint radii, in sight.
    detector = lambda pose: [det("toilet", TARGET_XY)] if seen(pose) else []
    nav = Navigator("toilet")
    nav.mode = NavMode.EXPLORE
    goals, _ = run(nav, detector, (2.1, 4.0, 0.5), 120)
    # Turn to face it at once (no trip), observe, then travel to the second viewpoint.
    assert goals[0].kind == GoalKind.ROTATE and goals[0].label == "viewpoint 1/3"
    assert nav.stop_reason == StopReason.SUCCESS
    trips = [g for g in goals if g.kind == GoalKind.POINT and g.label.startswith("viewpoint")]
    assert {g.label for g in trips} == {"viewpoint 2/3"}


def test_viewpoints_without_a_path_are_replaced_then_the_candidate_is_deferred():
    # A viewpoint the agent cannot get to says nothing about the candidate (it used to
    # count as a MISS, which rejected real targets first seen across unmapped floor).
    nav, pose = explore_start()
    goals, _ = run(nav, lambda p: [det("toilet", TARGET_XY)] if seen(p) else [], pose, 70, path=False)
    # The planner answers about a viewpoint on the next tick: each is asked for once and
    # replaced by one at a bearing >= 60 deg from those tried; after the 4th fails
    # (max_viewpoint_failures = 3) the candidate is deferred, not rejected.
    assert [g.label for g in goals[:5]] == ["viewpoint 1/3"] * 4 + ["frontier"]
    tried = np.array([g.point for g in goals[:4]])
    bearings = np.degrees(np.arctan2(*(tried - TARGET_XY).T[::-1]))
    gaps = [abs((a - b + 180) % 360 - 180) for i, a in enumerate(bearings) for b in bearings[i + 1:]]
    assert min(gaps) >= 60 - 1e-6
    assert nav.rejected == []
    # Deferred at tick 5 for defer_ticks = 60: the same toilet is a candidate again at 66
    # (and deferred again 4 ticks later).
    assert [(t, e) for t, e, _ in nav.events] == [(1, "candidate"), (5, "defer"),
                                                  (66, "candidate"), (70, "defer")]
    assert all(g.kind == GoalKind.FRONTIER for g in goals[4:65])


def test_a_candidate_without_reachable_viewpoints_is_sought_then_deferred():
    # Only a strip y in [3.5, 4.5), x in [0.1, 1.7) is seen floor; every viewpoint
    # (1.5-2.2 m from the target, so x >= 1.8) lies on unknown floor.
    spec = GridSpec((0.0, 0.0), 0.05, (160, 160))
    geo = GridLayer(spec, np.full(spec.shape, UNKNOWN, np.uint8))
    geo.data[70:90, 2:34] = FREE
    pose = np.array([1.0, 4.0, 0.0])
    field = compute_distance_field(traversable_mask(geo, PlanningParams(), agent_xy=pose[:2]), spec, pose[:2])
    nav = Navigator("toilet", NavigationParams())
    nav.mode = NavMode.EXPLORE
    step = lambda p: nav.step(pose=p, detections=[det("toilet", TARGET_XY)], reachability=lambda: field,
                              geo=geo, frontier_available=True)
    goal = step(pose)
    # It drives to the reachable cell nearest the candidate: the strip's last column
    # (centre x = 1.675), on the target's row.
    assert goal.kind == GoalKind.POINT and goal.label == "seek"
    np.testing.assert_allclose(goal.point, [1.675, 4.0], atol=0.026)
    # Standing there with still no viewpoint in reach, it defers the candidate.
    goal = step(np.array([*goal.point, 0.0]))
    assert goal.kind == GoalKind.FRONTIER and [e for _, e, _ in nav.events] == ["candidate", "defer"]
    assert nav.rejected == [] and len(nav.deferred) == 1


def test_a_rejection_is_reopened_only_from_a_side_its_views_did_not_cover():
    geo, params = house(), PlanningParams()

    def step(nav, pose):
        field = compute_distance_field(traversable_mask(geo, params, agent_xy=pose[:2]), geo.spec, pose[:2])
        return nav.step(pose=np.asarray(pose, float), detections=[det("toilet", TARGET_XY)],
                        reachability=lambda: field, geo=geo, frontier_available=True)

    nav = Navigator("toilet")
    nav.mode = NavMode.EXPLORE
    nav.rejected, nav.rejected_bearings = [TARGET_XY.copy()], [[math.pi]]  # judged from the west
    # From the south-west (bearing -135 deg from the target, 45 deg from the west view).
    assert step(nav, (2.5, 2.5, 0.8)).kind == GoalKind.FRONTIER and nav.candidate is None
    # From the east (bearing 0): a new candidate, whose viewpoints avoid the west.
    goal = step(nav, (6.5, 4.0, math.pi))
    assert goal.label == "viewpoint 1/3" and nav.candidate is not None
    assert abs(math.degrees(math.atan2(*(goal.point - TARGET_XY)[::-1]))) < 120 + 1e-6


def test_deferred_candidates_get_another_chance_when_nothing_is_left_to_explore():
    nav, pose = explore_start()
    nav.deferred = [(TARGET_XY.copy(), 10 ** 6)]  # deferred for good
    detector = lambda p: [det("toilet", TARGET_XY)] if seen(p) else []
    # While frontiers remain the deferred spot is ignored.
    goals, _ = run(nav, detector, pose, 3)
    assert all(g.kind == GoalKind.FRONTIER for g in goals) and nav.candidate is None
    # With none left, the last look around starts and forgets deferrals: facing the
    # target again (its 12th step comes back round to heading 0) makes a candidate.
    goals, _ = run(nav, detector, pose, 20, frontier=False)
    assert nav.deferred == [] and nav.looked_around
    assert [e for _, e, _ in nav.events][:1] == ["candidate"]


def test_single_detection_acceptance_when_verification_is_off():
    nav, pose = explore_start()
    nav.params.verification = VerificationParams(enabled=False)
    goals, pose = run(nav, lambda p: [det("toilet", TARGET_XY)] if seen(p) else [], pose, 30)
    assert [e[1] for e in nav.events] == ["candidate", "stop"]
    assert goals[0].mode == NavMode.APPROACH and goals[0].label == "approach"
    assert nav.stop_reason == StopReason.SUCCESS


def test_a_verification_that_cannot_get_a_second_view_does_not_accept():
    # The strip map of the seek test; the candidate has had one view already. The
    # agent seeks another (until seek_timeout_ticks = 40), then tries once more at the
    # fallback separation (none either), then decides on that view without accepting.
    spec = GridSpec((0.0, 0.0), 0.05, (160, 160))
    geo = GridLayer(spec, np.full(spec.shape, UNKNOWN, np.uint8))
    geo.data[70:90, 2:34] = FREE
    pose = np.array([1.0, 4.0, 0.0])
    field = compute_distance_field(traversable_mask(geo, PlanningParams(), agent_xy=pose[:2]), spec, pose[:2])
    for outcome, seeks, events in ((ViewOutcome.MISS, 40, ["defer"]),
                                   (ViewOutcome.AGREE, 40, ["single_view", "defer"])):
        nav = Navigator("toilet")
        nav.mode = NavMode.VERIFY
        nav.candidate = Candidate(TARGET_XY.copy(), 0.8, box_surface(TARGET_XY), outcomes=[outcome],
                                  bearings=[math.pi], observed_bearings=[math.pi])
        labels = []
        while nav.mode == NavMode.VERIFY:
            labels.append(nav.step(pose=pose, detections=[], reachability=lambda: field, geo=geo,
                                   frontier_available=True).label)
        # One view of k' = 1: a miss is too little to reject (min_reject_views = 2),
        # and one agreeing view never accepts: both are deferred, the agreeing one
        # logged as "single_view"; the agent goes back to exploring.
        assert labels.count("seek") == seeks and [e for _, e, _ in nav.events] == events
        assert nav.views_taken == 0  # the view given, none taken here
        assert nav.mode == NavMode.EXPLORE and nav.accepted is None and len(nav.deferred) == 1
        assert nav.candidate is None


def verify_from(geo, nav, pose, ticks=60, next_frontier=None, target=(6.0, 4.0), speed=math.inf):
    """Step ``nav`` (in VERIFY) with an ideal robot (that drives at most ``speed`` m a
    tick) and a detector that agrees whenever the target is in view; returns the goals."""
    pose = np.array(pose, float)
    goals = []
    for _ in range(ticks):
        field = compute_distance_field(traversable_mask(geo, PlanningParams(), agent_xy=pose[:2]), geo.spec,
                                       pose[:2])
        goal = nav.step(pose=pose, detections=[det("toilet", target)] if seen(pose, target) else [],
                        reachability=lambda: field, geo=geo, frontier_available=True, next_frontier=next_frontier)
        goals.append(goal)
        if goal.kind == GoalKind.ROTATE:
            pose[2] = goal.heading
        elif goal.kind == GoalKind.POINT:
            step = goal.point - pose[:2]
            pose[:2] += step * min(1.0, speed / max(np.linalg.norm(step), 1e-12))
        if nav.mode != NavMode.VERIFY:
            break
    return goals


def wedge_room():
    """Seen floor x in [1.0, 3.8), y in [2.5, 5.5) west of the 0.4 m box at (4, 4), the
    rest unknown: every viewpoint lies within 56 deg of due west (bearing 180 deg)."""
    spec = GridSpec((0.0, 0.0), 0.05, (160, 160))
    geo = GridLayer(spec, np.full(spec.shape, UNKNOWN, np.uint8))
    geo.data[50:110, 20:76] = FREE
    geo.data[76:84, 76:84] = OCCUPIED
    return geo


def test_with_no_viewpoint_60_degrees_round_a_second_view_is_taken_30_degrees_round():
    nav = Navigator("toilet")
    nav.mode = NavMode.VERIFY
    nav.candidate = Candidate(TARGET_XY.copy(), 0.8, box_surface(TARGET_XY), outcomes=[ViewOutcome.AGREE],
                              bearings=[math.pi], observed_bearings=[math.pi])
    goals = verify_from(wedge_room(), nav, (2.0, 4.0, 0.0), ticks=30, target=TARGET_XY)
    # None 60 deg round: one seek tick (to the seen cell nearest the box, where the
    # map does not grow), then the fallback viewpoint, whose view agrees: accepted on two.
    trips = [g.point for g in goals if g.kind == GoalKind.POINT and g.label.startswith("viewpoint")]
    assert [g.label for g in goals if g.kind == GoalKind.POINT][:2] == ["seek", "viewpoint 2/3"]
    gap = abs(bearing_from_target(np.array([*trips[0], 0.0])) % 360 - 180)
    assert 30 - 1e-6 <= gap < 60
    assert [e for _, e, _ in nav.events] == ["accept"] and nav.views_taken == 1
    assert nav.mode == NavMode.APPROACH


@pytest.mark.parametrize("fallback_seek_ticks, seeks", [(10, 10), (0, 0), (40, 26)])
def test_after_one_view_the_fallback_is_taken_once_seeking_has_had_its_ticks(fallback_seek_ticks, seeks):
    # The wedge room, viewed once from the west; the agent drives 0.05 m a tick. The seek
    # point, the reachable cell nearest the box, is (3.575, 4.025), 1.575 m away: it is
    # reached (within the 0.3 m viewpoint tolerance) after ceil(1.275 / 0.05) = 26 ticks.
    # The agent seeks for fallback_seek_ticks, then heads for the viewpoint 30-60 deg
    # round; with 40 (more than the trip) it seeks all the way before it falls back.
    nav = Navigator("toilet", NavigationParams(
        verification=VerificationParams(fallback_seek_ticks=fallback_seek_ticks)))
    nav.mode = NavMode.VERIFY
    nav.candidate = Candidate(TARGET_XY.copy(), 0.8, box_surface(TARGET_XY), outcomes=[ViewOutcome.AGREE],
                              bearings=[math.pi], observed_bearings=[math.pi])
    goals = verify_from(wedge_room(), nav, (2.0, 4.0, 0.0), ticks=120, target=TARGET_XY, speed=0.05)
    labels = [g.label for g in goals if g.kind == GoalKind.POINT]
    assert labels[:seeks + 1] == ["seek"] * seeks + ["viewpoint 2/3"]
    fallback = next(g.point for g in goals if g.label == "viewpoint 2/3")
    assert 30 - 1e-6 <= abs(bearing_from_target(np.array([*fallback, 0.0])) % 360 - 180) < 60
    assert [e for _, e, _ in nav.events] == ["accept"]


def test_a_view_is_taken_where_the_way_to_a_viewpoint_passes_one():
    # Viewed once from the west; on its way round the box to a viewpoint in the east,
    # the agent stands north of it, 1.5 m from its surface (bearing 90 deg, 90 deg from
    # the west view): with views_on_the_way it looks there rather than driving on.
    geo, params = house(), PlanningParams()
    pose = np.array([4.0, 5.7, 0.0])
    field = compute_distance_field(traversable_mask(geo, params, agent_xy=pose[:2]), geo.spec, pose[:2])
    for on_the_way in (True, False):
        nav = Navigator("toilet")
        nav.params.verification.views_on_the_way = on_the_way
        nav.mode = NavMode.VERIFY
        nav.candidate = Candidate(TARGET_XY.copy(), 0.8, box_surface(TARGET_XY), outcomes=[ViewOutcome.AGREE],
                                  viewpoints=np.array([[5.7, 4.0]]), bearings=[math.pi, 0.0],
                                  observed_bearings=[math.pi], phase=VerifyPhase.TRAVEL, phase_ticks=3)
        goal = nav.step(pose=pose, detections=[], reachability=lambda: field, geo=geo, frontier_available=True)
        if on_the_way:
            # Facing the box (south, -90 deg) from where it stands, the viewpoint moved here.
            assert goal.kind == GoalKind.ROTATE and goal.heading == pytest.approx(-math.pi / 2)
            np.testing.assert_allclose(nav.candidate.viewpoints[-1], pose[:2])
            assert nav.candidate.bearings[-1] == pytest.approx(math.pi / 2)
            assert [e for _, e, _ in nav.events] == ["view_on_the_way"]
        else:
            assert goal.kind == GoalKind.POINT and goal.point.tolist() == [5.7, 4.0] and nav.events == []


def test_a_view_ends_at_its_first_agreeing_tick():
    # Facing the box from a viewpoint: observe_ticks = 2, but an agreeing first tick
    # decides the view (AGREE whatever the second shows).
    geo, params = house(), PlanningParams()
    pose = np.array([2.1, 4.0, 0.0])
    field = compute_distance_field(traversable_mask(geo, params, agent_xy=pose[:2]), geo.spec, pose[:2])
    for end_on_agree, ticks in ((True, 1), (False, 2)):
        nav = Navigator("toilet")
        nav.params.verification.end_view_on_agree = end_on_agree
        nav.mode = NavMode.VERIFY
        nav.candidate = Candidate(TARGET_XY.copy(), 0.8, box_surface(TARGET_XY), viewpoints=pose[None, :2].copy(),
                                  bearings=[math.pi], phase=VerifyPhase.OBSERVE)
        for tick in range(1, 4):
            nav.step(pose=pose, detections=[det("toilet", TARGET_XY)] if tick == 1 else [], reachability=lambda: field,
                     geo=geo, frontier_available=True)
            if nav.candidate.outcomes:
                break
        assert tick == ticks and nav.candidate.outcomes == [ViewOutcome.AGREE] and nav.views_taken == 1


def test_approach_without_a_reachable_cell_near_the_target_drives_nearest_faces_then_stops():
    # Seen floor only in a strip x in [0.1, 1.7): the reachable cell nearest the target
    # (4, 4) is the strip's end (centre x = 1.675), 2.3 m from it, beyond the 2 m
    # approach_snap_radius: the agent drives there, turns to face the target, stops.
    spec = GridSpec((0.0, 0.0), 0.05, (160, 160))
    geo = GridLayer(spec, np.full(spec.shape, UNKNOWN, np.uint8))
    geo.data[70:90, 2:34] = FREE
    nav = Navigator("toilet", NavigationParams(verification=VerificationParams(enabled=False)))
    nav.mode = NavMode.EXPLORE
    pose = np.array([1.0, 4.0, math.pi])
    kinds = []
    for _ in range(5):
        trav = traversable_mask(geo, PlanningParams(), agent_xy=pose[:2])
        field = compute_distance_field(trav, spec, pose[:2])
        goal = nav.step(pose=pose, detections=[det("toilet", TARGET_XY)], reachability=lambda: field,
                        geo=geo, frontier_available=True)
        kinds.append(goal.kind)
        if goal.kind == GoalKind.POINT:
            np.testing.assert_allclose(goal.point, [1.675, 4.0], atol=0.026)
            pose[:2] = goal.point
        elif goal.kind == GoalKind.ROTATE:
            assert goal.heading == pytest.approx(math.atan2(*(TARGET_XY - pose[:2])[::-1]))
            pose[2] = goal.heading
        else:
            break
    assert kinds == [GoalKind.POINT, GoalKind.ROTATE, GoalKind.STOP]
    assert nav.stop_reason == StopReason.SUCCESS


def test_weak_or_wrong_detections_make_no_candidate():
    nav, pose = explore_start()
    goals, _ = run(nav, lambda p: [det("toilet", TARGET_XY, 0.4), det("sink", TARGET_XY, 0.99),
                                   Detection("toilet", 0.9, (0, 0, 1, 1), position_W=None)], pose, 3)
    assert all(g.kind == GoalKind.FRONTIER for g in goals) and nav.candidate is None


def test_stop_reasons_budget_no_frontier_stuck():
    nav = Navigator("toilet", max_ticks=20)
    goals, _ = run(nav, lambda p: [], (1.0, 1.0, 0.0), 30)
    assert len(goals) == 21 and nav.stop_reason == StopReason.BUDGET
    nav = Navigator("toilet")
    goals, _ = run(nav, lambda p: [], (1.0, 1.0, 0.0), 40, frontier=False)
    # 12 spin ticks; the spin's end tick (13) and the next 2 find no frontier; instead of
    # stopping, tick 15 starts the last look around (ticks 15..26), then ticks 27, 28
    # and 29 find no frontier: stop on the 29th.
    assert [g.label for g in goals[12:16]] == ["frontier", "frontier", "spin 1/12", "spin 2/12"]
    assert len(goals) == 29 and nav.stop_reason == StopReason.NO_FRONTIER
    nav = Navigator("toilet")
    goals, _ = run(nav, lambda p: [], (1.0, 1.0, 0.0), 30, stuck_at=5)
    assert len(goals) == 6 and nav.stop_reason == StopReason.STUCK
    # Once stopped it stays stopped.
    assert nav.step(pose=np.zeros(3), detections=[], reachability=None, geo=None,
                    frontier_available=True).kind == GoalKind.STOP


def test_viewpoints_are_reachable_with_distinct_bearings():
    geo, params = house(), PlanningParams()
    field = compute_distance_field(traversable_mask(geo, params), geo.spec, (1.5, 4.0))
    vps = select_viewpoints(TARGET_XY, field, geo, VerificationParams(),
                            candidate_points=box_surface(TARGET_XY))
    assert vps.shape == (3, 2)
    # The first radius tried, 1.5 m, out from the box's side 0.2 m from its centre.
    assert np.allclose(np.linalg.norm(vps - TARGET_XY, axis=1), 0.2 + 1.5)
    assert field.is_reachable(vps).all()
    bearings = np.degrees(np.arctan2(*(vps - TARGET_XY).T[::-1]))
    assert bearings[0] == pytest.approx(180)  # the nearest to the agent first
    gaps = [abs((a - b + 180) % 360 - 180) for i, a in enumerate(bearings) for b in bearings[i + 1:]]
    assert min(gaps) >= 60
    # At the end of a 1 m wide dead-end corridor only bearings along it are free:
    # one viewpoint (at 180 deg; the east side is behind the end wall).
    corridor = GridLayer(geo.spec, np.full(geo.spec.shape, OCCUPIED, np.uint8))
    corridor.data[70:90, 2:158] = FREE  # y in [3.5, 4.5), x in [0.1, 7.9)
    field = compute_distance_field(traversable_mask(corridor, params), corridor.spec, (1.0, 4.0))
    vps = select_viewpoints([7.0, 4.0], field, corridor, VerificationParams())
    assert len(vps) == 1 and vps[0][0] < 7.0 and abs(vps[0][1] - 4.0) < 0.25


def test_sight_line_ends_at_the_candidates_surface_or_its_solid_support():
    # The candidate's seen surface: its face at x = 4.3 (points at y 3.8..4.2); the
    # agent looks from (2, 4) along +x. Cell column c covers x in [0.05 c, 0.05 (c + 1)).
    face = np.column_stack([np.full(9, 4.3), np.linspace(3.8, 4.2, 9)])
    tree = cKDTree(face)
    p = VerificationParams()

    def geo_with(cols, code):
        geo = house()
        geo.data[76:84, 76:84] = FREE
        geo.data[60:100, 86:90] = OCCUPIED  # the object itself, x in [4.3, 4.5)
        geo.data[60:100, cols] = code
        return geo

    # A stand 0.4 m deep in front of the face, solid up to it: seen over.
    assert sees(geo_with(slice(78, 86), OCCUPIED), [2.0, 4.0], [4.4, 4.0], tree, p.surface_tolerance)
    # A 0.1 m wall 0.15 m in front of the face, floor (seen or not) behind it: hidden.
    for gap in (FREE, UNKNOWN):
        geo = geo_with(slice(81, 83), OCCUPIED)
        geo.data[60:100, 83:86] = gap
        assert not sees(geo, [2.0, 4.0], [4.4, 4.0], tree, p.surface_tolerance)
    # Unknown floor before the object may hide a wall: hidden; floor up to it: seen.
    assert not sees(geo_with(slice(70, 71), UNKNOWN), [2.0, 4.0], [4.4, 4.0], tree, p.surface_tolerance)
    assert sees(geo_with(slice(0, 0), FREE), [2.0, 4.0], [4.4, 4.0], tree, p.surface_tolerance)


def test_classify_view_and_decision_rule():
    p = VerificationParams()
    c = np.array([4.0, 4.0])
    assert classify_view([det("toilet", [4.5, 4.0])], c, "toilet", p)[0] == ViewOutcome.AGREE
    outcome, votes, _ = classify_view([det("sink", [4.2, 4.0]), det("toilet", [6.0, 4.0])], c, "toilet", p)
    assert outcome == ViewOutcome.DISAGREE and dict(votes) == {"sink": 1}  # the far toilet is another object
    assert classify_view([det("toilet", [4.0, 4.0], 0.2)], c, "toilet", p)[0] == ViewOutcome.MISS
    # Two partial views of a 2 m couch along y = 4: the candidate saw x in [3, 4], this
    # view x in [3.8, 5]; centres 1 m apart, beyond r_assoc = 0.5, but the points overlap.
    seen = np.column_stack([np.linspace(3.0, 4.0, 21), np.full(21, 4.0)])
    view = Detection("couch", 0.6, (0, 0, 1, 1), position_W=np.array([4.4, 4.0, 0.4]),
                     extras={"points_xy": np.column_stack([np.linspace(3.8, 5.0, 25), np.full(25, 4.0)])})
    assert classify_view([view], seen, "couch", p)[0] == ViewOutcome.AGREE
    view.extras["points_xy"] = view.extras["points_xy"] + [0.6, 0.0]  # x from 4.4: 0.4 m gap
    assert classify_view([view], seen, "couch", p)[0] == ViewOutcome.AGREE
    view.extras["points_xy"] = view.extras["points_xy"] + [0.2, 0.0]  # x from 4.6: 0.6 m gap
    assert classify_view([view], seen, "couch", p)[0] == ViewOutcome.MISS
    A, D, M = ViewOutcome.AGREE, ViewOutcome.DISAGREE, ViewOutcome.MISS
    assert verification_decision([A], 3, p) is None
    assert verification_decision([A, A], 3, p) == "accept"
    assert verification_decision([M, D], 3, p) == "reject"  # 0 + 1 left < 2
    assert verification_decision([A, M, D], 3, p) == "reject"
    assert verification_decision([A], 1, p) == "accept"  # m capped at the views found
    strict = VerificationParams(accept_fraction=1.0)
    assert verification_decision([A, A], 3, strict) is None
    assert verification_decision([A, A, M], 3, strict) == "reject"


def dead_end(west_end: float):
    """A 1 m wide corridor (y in [3.5, 4.5)) from x = ``west_end`` to the 0.4 m box at
    (6, 4) against its east end: every viewpoint lies on the box's west bearing."""
    spec = GridSpec((0.0, 0.0), 0.05, (160, 160))
    geo = GridLayer(spec, np.full(spec.shape, OCCUPIED, np.uint8))
    geo.data[70:90, int(round(west_end / 0.05)):130] = FREE
    geo.data[76:84, 116:124] = OCCUPIED
    return geo


@pytest.mark.parametrize("west_end, counted", [(0.1, True), (3.6, False)])
def test_a_second_view_on_the_same_bearing_counts_only_from_another_range(west_end, counted):
    # One agreeing view from the west, 1.5 m out from the box's side (1.7 m from its
    # centre). No other bearing is to be had: at 1.5 m out, 10 deg round is 0.26 m
    # sideways, past the 0.27 m the corridor leaves the disc (0.5 - 0.18 - 0.05).
    target = np.array([6.0, 4.0])
    nav = Navigator("toilet")
    nav.mode = NavMode.VERIFY
    nav.candidate = Candidate(target.copy(), 0.8, box_surface(target), outcomes=[ViewOutcome.AGREE],
                              bearings=[math.pi], observed_bearings=[math.pi], observed_ranges=[1.7])
    goals = verify_from(dead_end(west_end), nav, (4.3, 4.0, 0.0), target=target)
    trips = [g.point for g in goals if g.kind == GoalKind.POINT and g.label.startswith("viewpoint")]
    events = [e for _, e, _ in nav.events]
    if counted:
        # Ranges 0.8-1.4 m and 2.0-2.6 m are within 1.0 m of 1.7 m; the first radius in
        # another_range_radii far enough is 2.7 m out: x = 6 - 0.2 - 2.7 = 3.1.
        assert len(trips) == 1 and trips[0] == pytest.approx([3.1, 4.0])
        assert events == ["view_another_range", "accept"] and nav.views_taken == 1
        assert nav.mode == NavMode.APPROACH
    else:
        # The corridor ends at x = 3.6 (the disc's centre reaches 3.83: 2.17 m from the
        # centre at most), and 0.6 m out is 0.8 m: nothing 1.0 m in range from 1.7 m.
        assert trips == [] and events == ["single_view", "defer"] and nav.views_taken == 0
        assert nav.mode == NavMode.EXPLORE and nav.accepted is None


def test_the_next_viewpoint_is_chosen_on_the_way_to_the_frontier():
    # Viewed once from the west; the agent stands south-west of the box. The nearest
    # viewpoint 60 deg round is south-west (bearing -120 deg); with frontier_weight 1 and
    # the frontier north of the room, the viewpoint is the one north-west, nearly on the
    # agent's straight way there (120 deg: 2.19 m + 2.15 m against 4.34 m).
    pose = np.array([2.1, 3.6, 0.0])
    frontier = np.array([4.0, 7.5])
    chosen = {}
    for weight, next_frontier in ((1.0, None), (0.0, frontier), (1.0, frontier)):
        nav = Navigator("toilet")
        nav.params.verification.frontier_weight = weight
        nav.mode = NavMode.VERIFY
        nav.candidate = Candidate(TARGET_XY.copy(), 0.8, box_surface(TARGET_XY), outcomes=[ViewOutcome.AGREE],
                                  bearings=[math.pi], observed_bearings=[math.pi], observed_ranges=[1.7],
                                  phase=VerifyPhase.SEEK)
        geo, params = house(), PlanningParams()
        field = compute_distance_field(traversable_mask(geo, params, agent_xy=pose[:2]), geo.spec, pose[:2])
        goal = nav.step(pose=pose, detections=[], reachability=lambda: field, geo=geo, frontier_available=True,
                        next_frontier=next_frontier)
        assert goal.kind == GoalKind.POINT and goal.label == "viewpoint 2/3"
        chosen[(weight, next_frontier is None)] = round(bearing_from_target(np.array([*goal.point, 0.0])))
    assert chosen[(1.0, True)] == chosen[(0.0, False)] == -120
    assert chosen[(1.0, False)] in (110, 120)
    # A frontier in the wall's band (off the field's window of traversable cells) counts
    # from the reachable cell nearest it.
    nav.candidate.phase, nav.candidate.bearings = VerifyPhase.SEEK, [math.pi]
    goal = nav.step(pose=pose, detections=[], reachability=lambda: field, geo=geo, frontier_available=True,
                    next_frontier=[4.0, 7.97])
    assert round(bearing_from_target(np.array([*goal.point, 0.0]))) in (110, 120)
