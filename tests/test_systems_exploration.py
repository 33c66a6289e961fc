"""FrontierPlanner, NavigationVerifier and PathFollower through their ports, and the
three closed around DiffDriveBase on a known map with a scripted detector."""

import math

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator, SimulatorStatus
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantValueSource

from clue_drake.core.grid import FREE, OCCUPIED, GridLayer, GridSpec
from clue_drake.core.planning import PlannedPath, PlanningParams, compute_distance_field, traversable_mask
from clue_drake.core.verification import GoalKind, NavGoal, NavMode
from clue_drake.perception.types import Detection
from clue_drake.systems.diff_drive import DiffDriveBase
from clue_drake.systems.exploration import (
    AddExplorationSystems,
    ExplorationSystemsConfig,
    FollowerStatus,
    FrontierPlanner,
    NavigationVerifier,
    PathFollower,
    PlannerStatus,
)
from clue_drake.systems.schedule import TickSchedule

SCHEDULE = TickSchedule()


def room(size=8.0):
    spec = GridSpec((0.0, 0.0), 0.05, (int(size / 0.05),) * 2)
    codes = np.full(spec.shape, FREE, np.uint8)
    codes[:2, :] = codes[-2:, :] = codes[:, :2] = codes[:, -2:] = OCCUPIED
    return GridLayer(spec, codes)


def after_first_tick(system, context):
    """Run the lone system's first periodic update (tick 0)."""
    Simulator(system, context).AdvanceTo(SCHEDULE.end_of_tick(0))
    return context


def test_frontier_planner_ports():
    planner = FrontierPlanner()
    geo = room()
    frontiers = np.array([[2.0, 1.0], [6.0, 6.0]])  # A near, B far
    v_sem = GridLayer(geo.spec, np.zeros(geo.spec.shape, np.float32))
    v_sem.data[115:125, 115:125] = 0.6  # strong cue at B: > tau_s = 0.3
    ctx = planner.CreateDefaultContext()
    planner.GetInputPort("geometric_map").FixValue(ctx, geo)
    planner.GetInputPort("frontiers").FixValue(ctx, frontiers)
    planner.GetInputPort("v_sem").FixValue(ctx, v_sem)
    planner.GetInputPort("robot_state").FixValue(ctx, [1.0, 1.0, 0.0])
    planner.GetInputPort("nav_goal").FixValue(ctx, NavGoal(NavMode.EXPLORE, GoalKind.FRONTIER))
    after_first_tick(planner, ctx)
    path = planner.GetOutputPort("path").Eval(ctx)
    choice = planner.GetOutputPort("exploration").Eval(ctx)
    assert choice.mode == "semantic" and choice.index == 1
    assert choice.scores == pytest.approx([0.0, 0.6])
    assert np.allclose(path.waypoints[0], [1.025, 1.025]) and np.allclose(path.goal, [6.025, 6.025])
    assert path.label == "frontier"
    assert planner.GetOutputPort("planner_status").Eval(ctx) == PlannerStatus(2, True)
    # Without the cue: geometric mode, open TSP from the agent: A first.
    v_sem.data[:] = 0
    ctx2 = planner.CreateDefaultContext()
    for name in ("geometric_map", "frontiers", "v_sem", "robot_state", "nav_goal"):
        planner.GetInputPort(name).FixValue(ctx2, planner.GetInputPort(name).Eval(ctx))
    planner.GetInputPort("v_sem").FixValue(ctx2, v_sem)
    after_first_tick(planner, ctx2)
    choice = planner.GetOutputPort("exploration").Eval(ctx2)
    assert choice.mode == "geometric" and choice.index == 0 and choice.tour == [0, 1]
    # A point goal (a verification viewpoint) is planned to as given; a turn needs no path.
    planner.GetInputPort("nav_goal").FixValue(
        ctx2, NavGoal(NavMode.VERIFY, GoalKind.POINT, point=np.array([3.0, 5.0]), label="viewpoint 1/3"))
    Simulator(planner, ctx2).AdvanceTo(SCHEDULE.end_of_tick(1))
    path = planner.GetOutputPort("path").Eval(ctx2)
    assert path.label == "viewpoint 1/3" and np.allclose(path.goal, [3.025, 5.025])
    planner.GetInputPort("nav_goal").FixValue(ctx2, NavGoal(NavMode.VERIFY, GoalKind.ROTATE, heading=1.0))
    Simulator(planner, ctx2).AdvanceTo(SCHEDULE.end_of_tick(2))
    assert planner.GetOutputPort("path").Eval(ctx2).is_empty
    assert planner.GetOutputPort("planner_status").Eval(ctx2) == PlannerStatus(2, False)


def test_frontier_planner_shares_this_ticks_reachability():
    geo = room()
    geo.data[:, 80:82] = OCCUPIED  # a wall with no door: the east half is cut off
    planner = FrontierPlanner()
    ctx = planner.CreateDefaultContext()
    planner.GetInputPort("geometric_map").FixValue(ctx, geo)
    planner.GetInputPort("robot_state").FixValue(ctx, [2.0, 4.0, 0.0])
    field = planner.GetOutputPort("reachability").Eval(ctx)
    expected = compute_distance_field(traversable_mask(geo, PlanningParams(), agent_xy=[2.0, 4.0]),
                                      geo.spec, [2.0, 4.0])
    np.testing.assert_array_equal(field.distance, expected.distance)
    assert field.is_reachable([[3.0, 4.0], [6.0, 4.0]]).tolist() == [True, False]
    assert planner.GetOutputPort("reachability").Eval(ctx) is field  # cached until map or pose change


def test_navigation_verifier_ports():
    verifier = NavigationVerifier(target="toilet", max_ticks=500)
    ctx = verifier.CreateDefaultContext()
    verifier.GetInputPort("detections").FixValue(ctx, [])
    verifier.GetInputPort("robot_state").FixValue(ctx, [1.0, 1.0, 0.0])
    verifier.GetInputPort("geometric_map").FixValue(ctx, room())
    verifier.GetInputPort("planner_status").FixValue(ctx, PlannerStatus(1, True))
    verifier.GetInputPort("follower_status").FixValue(ctx, FollowerStatus())
    assert verifier.GetOutputPort("mode").Eval(ctx) == NavMode.INIT_SPIN
    after_first_tick(verifier, ctx)
    goal = verifier.GetOutputPort("nav_goal").Eval(ctx)
    assert goal.kind == GoalKind.ROTATE and goal.heading == pytest.approx(math.radians(30))
    verifier.GetInputPort("robot_state").FixValue(ctx, [1.0, 1.0, math.radians(30)])
    Simulator(verifier, ctx).AdvanceTo(SCHEDULE.end_of_tick(1))
    assert verifier.GetOutputPort("nav_goal").Eval(ctx).heading == pytest.approx(math.radians(60))
    assert verifier.GetOutputPort("stop_reason").Eval(ctx) == ""
    verifier.GetInputPort("follower_status").FixValue(ctx, FollowerStatus(gave_up=True, recoveries=5))
    Simulator(verifier, ctx).AdvanceTo(SCHEDULE.end_of_tick(2))
    assert verifier.GetOutputPort("mode").Eval(ctx) == NavMode.STOPPED
    assert verifier.GetOutputPort("stop_reason").Eval(ctx) == "stuck"
    assert verifier.GetOutputPort("nav_goal").Eval(ctx).kind == GoalKind.STOP


def test_path_follower_ports():
    follower = PathFollower()
    ctx = follower.CreateDefaultContext()
    follower.GetInputPort("robot_state").FixValue(ctx, [0.0, 0.0, 0.0])
    follower.GetInputPort("path").FixValue(
        ctx, PlannedPath(np.array([[0.0, 0.0], [3.0, 0.0]]), np.array([3.0, 0.0]), 3.0, "frontier"))
    follower.GetInputPort("nav_goal").FixValue(ctx, NavGoal(NavMode.EXPLORE, GoalKind.FRONTIER))
    assert follower.GetOutputPort("command").Eval(ctx).tolist() == [0.0, 0.0]  # before the first tick
    after_first_tick(follower, ctx)
    assert follower.GetOutputPort("command").Eval(ctx).tolist() == [0.5, 0.0]
    follower.GetInputPort("nav_goal").FixValue(ctx, NavGoal(NavMode.VERIFY, GoalKind.ROTATE, heading=0.4))
    Simulator(follower, ctx).AdvanceTo(SCHEDULE.end_of_tick(1))
    assert follower.GetOutputPort("command").Eval(ctx).tolist() == pytest.approx([0.0, 1.0])
    follower.GetInputPort("nav_goal").FixValue(ctx, NavGoal(NavMode.STOPPED, GoalKind.STOP))
    Simulator(follower, ctx).AdvanceTo(SCHEDULE.end_of_tick(2))
    assert follower.GetOutputPort("command").Eval(ctx).tolist() == [0.0, 0.0]
    assert follower.GetOutputPort("follower_status").Eval(ctx) == FollowerStatus()
    assert follower.GetOutputPort("blocked_points").Eval(ctx).shape == (0, 2)


class ScriptedDetector(LeafSystem):
    """Sees each object (category, xy) within 3 m and 35 deg of the robot's heading;
    ``from_bearings`` limits an object to robot bearings (deg, from the object) within
    30 deg of the listed ones, to script a false positive seen from one side only."""

    def __init__(self, objects):
        super().__init__()
        self.set_name("scripted_detector")
        self._objects = objects
        self._pose = self.DeclareVectorInputPort("robot_state", 3)
        self.DeclareAbstractOutputPort("detections", lambda: AbstractValue.Make([]), self._calc)

    def _calc(self, context, output):
        pose = self._pose.Eval(context)
        out = []
        for category, xy, from_bearings in self._objects:
            offset = np.asarray(xy) - pose[:2]
            heading_error = (math.atan2(offset[1], offset[0]) - pose[2] + math.pi) % (2 * math.pi) - math.pi
            seen_from = math.degrees(math.atan2(-offset[1], -offset[0]))
            side_ok = from_bearings is None or any(
                abs((seen_from - b + 180) % 360 - 180) <= 30 for b in from_bearings)
            if np.linalg.norm(offset) <= 3.0 and abs(heading_error) <= math.radians(35) and side_ok:
                # The localiser's cluster: the box's sides (0.4 m box, points every 5 cm).
                t = np.arange(-0.2, 0.2 + 1e-9, 0.05)
                side = np.column_stack([t, np.full_like(t, 0.2)])
                surface = np.asarray(xy) + np.vstack([side, -side, side[:, ::-1], -side[:, ::-1]])
                out.append(Detection(category, 0.8, (0, 0, 1, 1), position_W=np.array([*xy, 0.4]),
                                     extras={"points_xy": surface}))
        output.set_value(out)


def closed_loop(objects, frontiers, start, seconds):
    geo = room()
    # Two 0.4 m boxes: the toilet in the far corner, a bin (the false positive) midway.
    geo.data[128:136, 128:136] = OCCUPIED  # toilet at (6.6, 6.6)
    geo.data[76:84, 96:104] = OCCUPIED  # bin at (5.0, 4.0)
    builder = DiagramBuilder()
    free = GridLayer(geo.spec, traversable_mask(geo, PlanningParams(safety_margin=0.0)))
    base = builder.AddNamedSystem("base", DiffDriveBase(schedule=SCHEDULE, collision_free=free,
                                                        initial_pose=start))
    detector = builder.AddSystem(ScriptedDetector(objects))
    builder.Connect(base.GetOutputPort("robot_state"), detector.GetInputPort("robot_state"))
    sources = {name: builder.AddNamedSystem(name, ConstantValueSource(AbstractValue.Make(value)))
               for name, value in (("map", geo), ("frontier_list", np.asarray(frontiers, float)),
                                   ("semantics", GridLayer(geo.spec, np.zeros(geo.spec.shape, np.float32))))}
    handles = AddExplorationSystems(
        builder=builder, target="toilet", max_ticks=500, config=ExplorationSystemsConfig(),
        schedule=SCHEDULE,
        geometric_map=sources["map"].get_output_port(), frontiers=sources["frontier_list"].get_output_port(),
        v_sem=sources["semantics"].get_output_port(), detections=detector.GetOutputPort("detections"),
        robot_state=base.GetOutputPort("robot_state"), command=base.GetInputPort("command"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    ctx = simulator.get_mutable_context()
    verifier_ctx = handles.navigation_verifier.GetMyContextFromRoot(ctx)
    status = simulator.AdvanceTo(seconds)  # the verifier ends it at the end of its stop's tick
    nav = handles.navigation_verifier.GetOutputPort("navigator").Eval(verifier_ctx)
    assert status.reason() == SimulatorStatus.ReturnReason.kReachedTerminationCondition
    assert status.FormatMessage().endswith(f'"{nav.stop_reason.value}"')
    assert ctx.get_time() == pytest.approx(SCHEDULE.end_of_tick(nav.tick - 1))
    pose = base.GetOutputPort("robot_state").Eval(base.GetMyContextFromRoot(ctx))
    return nav, pose


def test_closed_loop_rejects_a_false_positive_then_finds_the_target():
    objects = [("toilet", (5.0, 4.0), [180.0]),  # the bin looks like a toilet from the west only
               ("toilet", (6.6, 6.6), None)]
    nav, pose = closed_loop(objects, frontiers=[[6.0, 5.5]], start=(1.0, 4.0, 0.0), seconds=200)
    kinds = [e[1] for e in nav.events]
    assert kinds == ["candidate", "reject", "candidate", "accept", "stop"], nav.events
    assert np.linalg.norm(nav.rejected[0] - [5.0, 4.0]) < 0.1
    assert nav.stop_reason.value == "success" and nav.tick < 500
    assert np.linalg.norm(pose[:2] - [6.6, 6.6]) <= 0.7 + 0.05


def test_closed_loop_stops_when_no_frontier_is_left():
    nav, pose = closed_loop([], frontiers=[[3.0, 4.0]], start=(1.0, 4.0, 0.0), seconds=100)
    # The spin, then drive 2 m to the only frontier; once there it is given up, and
    # with nothing left the navigator stops after its patience of 3 ticks.
    assert nav.stop_reason.value == "no_frontier"
    assert np.linalg.norm(pose[:2] - [3.0, 4.0]) <= 0.45
    assert nav.tick < 60


def test_config_loads_from_yaml_and_is_validated_at_use():
    from pydrake.common.yaml import yaml_load_typed
    config = yaml_load_typed(schema=ExplorationSystemsConfig, data="""
        exploration: {strategy: apexnav}
        navigation:
          spin_steps: 6
          verification: {num_viewpoints: 4, viewpoint_radii: [1.2, 1.5]}
        """)
    assert config.exploration.strategy == "apexnav" and config.navigation.spin_steps == 6
    assert config.navigation.verification.viewpoint_radii == [1.2, 1.5]
    handles = AddExplorationSystems(builder=DiagramBuilder(), target="toilet", max_ticks=300,
                                    config=config, prefix="a/")
    assert handles.navigation_verifier.GetOutputPort("navigator").Eval(
        handles.navigation_verifier.CreateDefaultContext()).max_ticks == 300
    with pytest.raises(RuntimeError, match="max_ticks"):  # a build value, not a YAML key
        yaml_load_typed(schema=ExplorationSystemsConfig, data="navigation: {max_ticks: 300}")
    assert handles.frontier_planner.get_name() == "a/frontier_planner"
    bad = yaml_load_typed(schema=ExplorationSystemsConfig, data="exploration: {strategy: vlfm}")
    with pytest.raises(ValueError, match="strategy"):
        AddExplorationSystems(builder=DiagramBuilder(), target="toilet", max_ticks=300, config=bad)
