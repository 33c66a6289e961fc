"""The frontier planner's algorithm without Drake (clue_drake.core.frontier_planner):
giving up reached frontiers, the relaxation cascade, frontiers found on the map."""

import numpy as np
import pytest

from clue_drake.core.frontier_planner import GoalPlanner, reachability
from clue_drake.core.grid import FREE, OCCUPIED, UNKNOWN, GridLayer, GridSpec
from clue_drake.core.planning import PlanningParams, escape_path, traversable_mask
from clue_drake.core.verification import GoalKind, NavGoal, NavMode

EXPLORE = NavGoal(NavMode.EXPLORE, GoalKind.FRONTIER)


def room(size=8.0):
    spec = GridSpec((0.0, 0.0), 0.05, (int(size / 0.05),) * 2)
    codes = np.full(spec.shape, FREE, np.uint8)
    codes[:2, :] = codes[-2:, :] = codes[:, :2] = codes[:, -2:] = OCCUPIED
    return GridLayer(spec, codes)


def flat(geo):
    layer = GridLayer(geo.spec, np.zeros(geo.spec.shape, np.float32))
    return lambda: layer


def test_a_reached_frontier_still_reported_is_given_up():
    geo = room()
    planner = GoalPlanner()
    frontiers = np.array([[2.0, 1.0], [6.0, 6.0]])
    planner.step(pose=np.array([1.0, 1.0, 0.0]), geo=geo, goal=EXPLORE, frontiers=frontiers, v_sem=flat(geo))
    assert planner.choice.index == 0 and np.allclose(planner.path.goal, [2.025, 0.975])
    # Standing on it while it is still reported: given up, the far one is next.
    planner.step(pose=np.array([2.0, 1.0, 0.0]), geo=geo, goal=EXPLORE, frontiers=frontiers, v_sem=flat(geo))
    assert len(planner.given_up) == 1 and np.allclose(planner.given_up[0], [2.0, 1.0])
    assert planner.reachable_frontiers == 1 and np.allclose(planner.path.goal, [6.025, 6.025])
    # A frontier reported again within goal_match_radius (0.5 m) of it stays ignored.
    planner.step(pose=np.array([2.0, 1.0, 0.0]), geo=geo, goal=EXPLORE,
                 frontiers=np.array([[2.2, 1.1]]), v_sem=flat(geo))
    assert planner.reachable_frontiers == 0 and planner.path.is_empty and len(planner.given_up) == 1


def test_relaxes_margin_and_learnt_points_when_nothing_is_reachable():
    # A wall across the room at x = 4 with a 0.4 m (8 cell) door at y in [3.8, 4.2):
    # r_a + margin = 0.23 m closes it, r_a = 0.18 m leaves its 2 middle cells open.
    geo = room()
    geo.data[:, 80:82] = OCCUPIED
    geo.data[76:84, 80:82] = FREE
    pose = np.array([2.0, 4.0, 0.0])
    assert not reachability(geo, PlanningParams(), pose[:2]).is_reachable([[6.0, 4.0]])[0]
    planner = GoalPlanner()
    planner.step(pose=pose, geo=geo, goal=EXPLORE, frontiers=np.array([[6.0, 4.0]]), v_sem=flat(geo))
    assert planner.reachable_frontiers == 1 and planner.relaxation == "no_margin"
    assert np.allclose(planner.path.goal, [6.025, 4.025]) and planner.path.length == pytest.approx(4.0, abs=0.1)
    # A wide-open door with learnt points in it: the same, for a point goal.
    geo.data[60:100, 80:82] = FREE
    viewpoint = NavGoal(NavMode.VERIFY, GoalKind.POINT, point=np.array([6.0, 4.0]), label="viewpoint 1/3")
    blocked = np.array([[4.05, y] for y in np.arange(3.0, 5.01, 0.2)])
    planner.step(pose=pose, geo=geo, goal=viewpoint, frontiers=np.zeros((0, 2)), v_sem=flat(geo),
                 virtual_obstacles=blocked)
    assert planner.path.label == "viewpoint 1/3" and np.allclose(planner.path.goal, [6.025, 4.025])
    assert planner.relaxation == "no_learnt"
    planner.step(pose=pose, geo=geo, goal=viewpoint, frontiers=np.zeros((0, 2)), v_sem=flat(geo))
    assert planner.relaxation == ""
    # The relaxation reads the shared reachability field when it is given one.
    calls = []

    def shared():
        calls.append(1)
        return reachability(geo, PlanningParams(), pose[:2])

    planner.step(pose=pose, geo=geo, goal=viewpoint, frontiers=np.zeros((0, 2)), v_sem=flat(geo),
                 virtual_obstacles=blocked, reachable=shared)
    assert calls == [1] and np.allclose(planner.path.goal, [6.025, 4.025])


def test_without_learnt_points_the_plan_uses_the_shared_field_and_is_the_same():
    geo = room()
    geo.data[:, 100:102] = OCCUPIED  # a wall at x = 5 m with a door at y in [3, 4)
    geo.data[60:80, 100:102] = FREE
    frontiers = np.array([[7.0, 1.0], [7.0, 6.5], [3.0, 7.0]])
    pose = np.array([1.0, 1.0, 0.0])
    alone = GoalPlanner()
    alone.step(pose=pose, geo=geo, goal=EXPLORE, frontiers=frontiers, v_sem=flat(geo))
    calls = []

    def shared():
        calls.append(1)
        return reachability(geo, PlanningParams(), pose[:2])

    sharing = GoalPlanner()
    sharing.step(pose=pose, geo=geo, goal=EXPLORE, frontiers=frontiers, v_sem=flat(geo),
                 virtual_obstacles=np.zeros((0, 2)), reachable=shared)
    assert calls == [1]
    np.testing.assert_array_equal(sharing.path.waypoints, alone.path.waypoints)
    assert sharing.path.length == alone.path.length > 5.0  # through the door
    np.testing.assert_array_equal(sharing.choice.costs, alone.choice.costs)


def test_the_least_margin_is_tried_before_none():
    # A wall at x in [4.0, 4.1) with a 0.45 m (9 cell) door, rows 76-84. With a 0.2 m
    # margin (r_a + margin = 0.38 m, 7.6 cells; half of it 0.28 m, 5.6 cells) it is
    # closed; with the least margin (0.205 m, 4.1 cells) row 80, 5 cells from both
    # jambs' cells (0.225 m from their near edges), is open: r_a from the mapped cells'
    # edges keeps the path out of reach of what they hold, so that plan is taken
    # before one without any margin (rows 79-81, 4 cells from a jamb's cell).
    geo = room()
    geo.data[:, 80:82] = OCCUPIED
    geo.data[76:85, 80:82] = FREE
    pose = np.array([2.0, 4.0, 0.0])
    planner = GoalPlanner(planning=PlanningParams(safety_margin=0.2))
    planner.step(pose=pose, geo=geo, goal=EXPLORE, frontiers=np.array([[6.0, 4.0]]), v_sem=flat(geo))
    assert planner.relaxation == "least_margin" and planner.reachable_frontiers == 1
    rows, cols = geo.spec.world_to_cell(planner.path.waypoints)
    in_door = (cols >= 80) & (cols <= 81)
    crossing = np.interp([4.0, 4.1], planner.path.waypoints[:, 0], planner.path.waypoints[:, 1])
    assert np.all(np.abs(crossing - 4.025) <= 0.026), crossing  # row 80's centre, y = 4.025
    assert not in_door.any() or set(rows[in_door]) == {80}


def test_finds_a_gap_too_narrow_for_the_mappings_frontiers():
    # Seen floor west of a wall at x in [4.0, 4.1) with a 0.4 m gap at y in [3.8, 4.2)
    # that leads to unseen floor (x >= 4.5). Its frontier, the 2 cells of the gap's
    # mouth more than r_a from the jambs, is shorter than the mapping's 0.3 m minimum,
    # so the frontier list is empty; the planner finds it on the map itself.
    geo = room()
    geo.data[:, 82:] = UNKNOWN
    geo.data[:, 80:82] = OCCUPIED
    geo.data[76:84, 80:90] = FREE  # the gap, 0.5 m long
    geo.data[70:76, 82:90] = OCCUPIED
    geo.data[84:90, 82:90] = OCCUPIED
    planner = GoalPlanner()
    planner.step(pose=np.array([2.0, 4.0, 0.0]), geo=geo, goal=EXPLORE, frontiers=np.zeros((0, 2)),
                 v_sem=flat(geo))
    assert planner.reachable_frontiers == 1 and not planner.path.is_empty and planner.relaxation == "any_size_no_margin"
    assert 4.4 <= planner.path.goal[0] <= 4.5 and abs(planner.path.goal[1] - 4.0) <= 0.05


def door_wall():
    """The room with a wall at x in [4.0, 4.1) (columns 80-81) and a 0.5 m door in it at
    y in [3.5, 4.0) (rows 70-79)."""
    geo = room()
    geo.data[:, 80:82] = OCCUPIED
    geo.data[70:80, 80:82] = FREE
    return geo


def test_half_the_margin_is_tried_before_none():
    # A wall at x in [4.0, 4.1) with a 0.5 m door at y in [3.5, 4.0) (rows 70-79): the
    # jamb cells' centres are at y = 3.475 and 4.025. With r_a + margin = 0.28 m the
    # door is closed; with half the margin (0.23 m) rows 74-75 are open (0.25 m from
    # the jambs), without it rows 73-76. From (2, 2) to (6, 2), below the door, the plan
    # without the margin would cross it in row 73, 0.20 m from the lower jamb.
    geo = door_wall()
    pose = np.array([2.0, 2.0, 0.0])
    goal = NavGoal(NavMode.VERIFY, GoalKind.POINT, point=np.array([6.0, 2.0]), label="viewpoint")

    def crossing_row(path):
        # The row where the path crosses the middle of the wall, x = 4.05.
        wp = path.waypoints
        i = int(np.flatnonzero(wp[:, 0] >= 4.05)[0])
        t = (4.05 - wp[i - 1, 0]) / (wp[i, 0] - wp[i - 1, 0])
        return int(np.floor((wp[i - 1, 1] + t * (wp[i, 1] - wp[i - 1, 1])) / 0.05))

    none = reachability(geo, PlanningParams(safety_margin=0.0), pose[:2]).path_to(goal.point, 1.0)
    assert crossing_row(none) == 73
    planner = GoalPlanner(planning=PlanningParams(safety_margin=0.10))
    planner.step(pose=pose, geo=geo, goal=goal, frontiers=np.zeros((0, 2)), v_sem=flat(geo))
    assert planner.relaxation == "half_margin" and np.allclose(planner.path.goal, [6.025, 2.025])
    assert crossing_row(planner.path) in (74, 75)


def test_an_agent_inside_its_margin_escapes_before_any_relaxed_plan():
    # The wall and 0.5 m door of the test above (x in [4.0, 4.1), y in [3.5, 4.0)),
    # closed at r_a + margin = 0.28 m. The agent stands in the door at (4.0, 3.75),
    # 0.276 m from the lower jamb's cell centre (4.025, 3.475), i.e. inside its
    # margin; its nearest cell with full clearance lies on the left, where the point
    # goal (6, 2) is not reachable. The escape goes through the door to the right.
    geo = door_wall()
    pose = np.array([4.0, 3.75, 0.0])
    goal = NavGoal(NavMode.VERIFY, GoalKind.POINT, point=np.array([6.0, 2.0]), label="viewpoint")
    params = PlanningParams(safety_margin=0.10)
    full = traversable_mask(geo, params, agent_xy=pose[:2])
    assert not full[geo.spec.world_to_cell(pose[:2])]
    planner = GoalPlanner(planning=params)
    planner.step(pose=pose, geo=geo, goal=goal, frontiers=np.zeros((0, 2)), v_sem=flat(geo))
    assert planner.relaxation == "escape" and planner.path.label == "escape"
    path = planner.path
    # It ends at full clearance on the right of the wall, within escape_length.
    end = geo.spec.world_to_cell(path.goal)
    assert full[end] and path.goal[0] > 4.1 and path.length <= params.escape_length
    occupied = np.argwhere(geo.data == OCCUPIED)
    centres = geo.spec.cell_to_world(occupied[:, 0], occupied[:, 1])
    assert np.min(np.linalg.norm(centres - path.goal, axis=1)) >= 0.28
    # Driven, from the agent on, it crosses no occupied cell and keeps r_a from them
    # (to within the half cell of the grid).
    line = np.concatenate([np.linspace(a, b, 50) for a, b in zip(np.vstack([pose[:2], path.waypoints[:-1]]),
                                                                   path.waypoints)])
    assert not (geo.data[geo.spec.world_to_cell(line)] == OCCUPIED).any()
    assert np.min(np.linalg.norm(line[:, None] - centres[None], axis=2)) >= 0.18 - 0.025
    # From its end the normal plan, margin kept, reaches the goal.
    planner.step(pose=np.array([*path.goal, 0.0]), geo=geo, goal=goal, frontiers=np.zeros((0, 2)), v_sem=flat(geo))
    assert planner.relaxation == "" and np.linalg.norm(planner.path.goal - goal.point) < 0.05


def test_escape_path_only_for_an_agent_inside_its_margin_with_a_way_on_nearby():
    geo = door_wall()
    params = PlanningParams(safety_margin=0.10)
    targets = np.array([[6.0, 2.0], [1.0, 1.0]])
    # Outside the margin (the half-margin test's start): no escape, the relaxations act.
    path, reachable = escape_path(geo, params, [2.0, 2.0], targets)
    assert path.is_empty and not reachable.any()
    # Inside it, 0.025 m left of the wall: the nearer side that leads to a target is
    # the left one, 0.15 m away (x = 3.875, the first cell centre outside the jambs'
    # inflated discs); from there only the left target is reachable.
    path, reachable = escape_path(geo, params, [4.0, 3.75], targets)
    assert path.length == pytest.approx(0.15) and np.allclose(path.goal, [3.875, 3.775])
    assert reachable.tolist() == [False, True]
    # With the right target alone, the way on is through the door: 0.2 m to x = 4.225.
    path, reachable = escape_path(geo, params, [4.0, 3.75], targets[:1])
    assert path.length == pytest.approx(0.2) and np.allclose(path.goal, [4.225, 3.775]) and reachable.all()
    # With escape_length below that, none.
    short = PlanningParams(safety_margin=0.10, escape_length=0.1)
    path, reachable = escape_path(geo, short, [4.0, 3.75], targets[:1])
    assert path.is_empty and not reachable.any()


def test_a_relaxed_plan_keeps_to_the_middle_of_a_narrow_gap():
    # A corridor 2 m long (x in [3.0, 5.0), columns 60-99) between walls whose nearest
    # cells' centres lie at y = 3.575 (row 71) and 4.225 (row 84), 13 cells apart. With
    # a 0.3 m margin (r_a + margin = 0.48 m, 9.6 cells; half of it 0.33 m, 6.6 cells) no
    # cell of it has the clearance; with only the least margin (r_a from the cells' near
    # edges, 0.205 m, 4.1 cells) rows 76-79 do. From (2, 2), below the corridor's west
    # end, to (6, 5), above its east end,
    # the shortest path cuts across it from the lower wall to the upper one, 0.23 m
    # from each at x = 3.2 and 4.8; the relaxed plan keeps to the middle, y = 3.9.
    geo = room()
    geo.data[70:72, 60:100] = OCCUPIED
    geo.data[84:86, 60:100] = OCCUPIED
    geo.data[:70, 60:62] = OCCUPIED  # walls closing the ways round the corridor
    geo.data[86:, 98:100] = OCCUPIED
    pose = np.array([2.0, 2.0, 0.0])
    goal = NavGoal(NavMode.VERIFY, GoalKind.POINT, point=np.array([6.0, 5.0]), label="viewpoint")
    planner = GoalPlanner(planning=PlanningParams(safety_margin=0.3))
    planner.step(pose=pose, geo=geo, goal=goal, frontiers=np.zeros((0, 2)), v_sem=flat(geo))
    assert planner.relaxation == "least_margin" and np.allclose(planner.path.goal, [6.025, 5.025])

    def clearances(path):
        # Clearance (m) to the lower and to the upper wall's cell centres along the
        # corridor, x = 3.2 ... 4.8.
        wp = path.waypoints
        assert np.all(np.diff(wp[:, 0]) > 0)
        y = np.interp(np.arange(3.2, 4.85, 0.1), wp[:, 0], wp[:, 1])
        return y - 3.575, 4.225 - y

    below, above = clearances(planner.path)
    assert np.all(np.abs(below - above) <= 0.05)  # within a cell of each other
    below, above = clearances(reachability(geo, PlanningParams(safety_margin=0.0), pose[:2])
                              .path_to(goal.point, 1.0))
    assert np.abs(below - above).max() >= 0.15  # the shortest path cuts across, wall to wall


def _least_clearance(path, geo):
    """Least distance (m) from the path, sampled every 2 cm, to an occupied cell centre."""
    wp = path.waypoints
    steps = [np.linspace(a, b, max(2, int(np.linalg.norm(b - a) / 0.02) + 1)) for a, b in zip(wp[:-1], wp[1:])]
    samples = np.vstack(steps)
    rows, cols = np.nonzero(geo.data == OCCUPIED)
    centres = geo.spec.cell_to_world(rows, cols)
    return float(min(np.min(np.linalg.norm(centres - p, axis=1)) for p in samples))


def _plan_with_preference(geo, goal, preferred):
    """The plan from (2, 2) to ``goal`` with the closed loop's 0.10 m margin and
    ``preferred`` clearance; a normal one (no relaxation)."""
    planner = GoalPlanner(planning=PlanningParams(safety_margin=0.10, preferred_clearance=preferred))
    planner.step(pose=np.array([2.0, 2.0, 0.0]), geo=geo, goal=goal, frontiers=np.zeros((0, 2)), v_sem=flat(geo))
    assert planner.relaxation == ""
    return planner.path


def test_a_full_margin_plan_stands_off_the_corner_it_turns_round():
    # A 2 m block (x, y in [3, 5)) between (2, 2) and (6, 6): the shortest path turns
    # round one of its corners touching the inflated margin, r_a + 0.10 = 0.28 m from
    # the corner cell's centre (within a cell); with a preferred clearance of 0.5 m,
    # which the 3 m to the walls leaves room for, it keeps 0.5 m (within a cell), 0.19 m
    # longer (6.64 -> 6.83 m). The plan is a normal one either way.
    geo = room()
    geo.data[60:100, 60:100] = OCCUPIED
    goal = NavGoal(NavMode.VERIFY, GoalKind.POINT, point=np.array([6.0, 6.0]), label="viewpoint")
    paths = {preferred: _plan_with_preference(geo, goal, preferred) for preferred in (0.0, 0.5)}
    assert all(np.allclose(path.goal, [6.025, 6.025]) for path in paths.values())
    assert 0.27 <= _least_clearance(paths[0.0], geo) <= 0.31
    assert 0.45 <= _least_clearance(paths[0.5], geo) <= 0.55
    assert paths[0.0].length + 0.15 <= paths[0.5].length <= paths[0.0].length + 0.25


def test_a_full_margin_plan_keeps_to_the_middle_of_a_gap_narrower_than_it_prefers():
    # A corridor like the one above but wider: wall cells' centres at y = 3.575 (row 71)
    # and 4.425 (row 88), 0.425 m from its middle, above r_a + 0.10 = 0.28 m and below
    # the preferred 0.5 m. A normal plan goes through it either way: along the middle
    # (y = 4.0; its clearances to the two walls within a cell of each other) with the
    # preference, cutting across it (clearances 0.19 m apart) without it.
    geo = room()
    geo.data[70:72, 60:100] = OCCUPIED
    geo.data[88:90, 60:100] = OCCUPIED
    geo.data[:70, 60:62] = OCCUPIED
    geo.data[90:, 98:100] = OCCUPIED
    goal = NavGoal(NavMode.VERIFY, GoalKind.POINT, point=np.array([6.0, 5.0]), label="viewpoint")
    spread = {}
    for preferred in (0.0, 0.5):
        wp = _plan_with_preference(geo, goal, preferred).waypoints
        y = np.interp(np.arange(3.2, 4.85, 0.1), wp[:, 0], wp[:, 1])
        spread[preferred] = np.abs((y - 3.575) - (4.425 - y)).max()
    assert spread[0.5] <= 0.05 + 1e-9 and spread[0.0] >= 0.15
