"""Drake systems for exploration, verification and path following (paper §IV):
thin adapters over :mod:`clue_drake.core.frontier_planner`,
:mod:`~clue_drake.core.verification` and :mod:`~clue_drake.core.path_following`.

All three act on the tick, at the phases :class:`~clue_drake.systems.schedule.TickSchedule`
gives them, after the mapping, so each reads its upstream's freshly updated state
within the same tick::

    verifier  NavigationVerifier  detections, pose, map, reachability  -> nav_goal, mode
    planner   FrontierPlanner     map, frontiers, v_sem, nav_goal      -> path, reachability
    follower  PathFollower        path, nav_goal, pose, contacts       -> command [v, omega]

Every output is read from state, so the loop through the base (command -> pose ->
verifier) has no algebraic loop; the verifier reads the planner's and follower's status
from the previous tick. Once stopped, the verifier ends the simulation at the end of
that tick (a termination event), so ``Simulator.AdvanceTo`` returns there.
"""

from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import DiagramBuilder, EventStatus, LeafSystem

from clue_drake.core.exploration import ExplorationParams, FrontierChoice
from clue_drake.core.frontier_planner import GoalPlanner, reachability
from clue_drake.core.grid import GridLayer
from clue_drake.core.path_following import Command, FollowerParams, StuckMonitor, StuckParams, follow_path, turn_towards
from clue_drake.core.planning import PlannedPath, PlanningParams
from clue_drake.core.verification import GoalKind, NavGoal, NavigationParams, Navigator, NavMode
from clue_drake.systems.schedule import TickSchedule
from clue_drake.util.timing import StageTimer, timed_stage


@dataclass
class ExplorationSystemsConfig:
    """Everything the exploration stack needs; loadable with ``yaml_load_typed``."""

    planning: PlanningParams = field(default_factory=PlanningParams)
    exploration: ExplorationParams = field(default_factory=ExplorationParams)
    navigation: NavigationParams = field(default_factory=NavigationParams)
    follower: FollowerParams = field(default_factory=FollowerParams)
    stuck: StuckParams = field(default_factory=StuckParams)

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raises ValueError on a bad field (also for values loaded from YAML, which
        bypass ``__post_init__``)."""
        for part in (self.planning, self.exploration, self.navigation, self.follower, self.stuck):
            part.validate()


@dataclass(frozen=True)
class PlannerStatus:
    """The FrontierPlanner's message to the NavigationVerifier."""

    reachable_frontiers: int = 0
    has_path: bool = False


@dataclass(frozen=True)
class FollowerStatus:
    """The PathFollower's message to the NavigationVerifier."""

    gave_up: bool = False
    """Recovery gave up: the robot is stuck for good."""
    recovering: bool = False
    recoveries: int = 0
    """Recoveries in a row."""


def _pose(system: LeafSystem, port, context) -> np.ndarray:
    pose = np.asarray(port.Eval(context), dtype=float)
    if pose.shape != (3,) or not np.all(np.isfinite(pose)):
        raise ValueError(f"{system.get_name()}: robot_state must be finite [x, y, theta], got {pose}")
    return pose


def _grid_layer(system: LeafSystem, port, context) -> GridLayer:
    layer = port.Eval(context)
    if not isinstance(layer, GridLayer):
        raise TypeError(f"{system.get_name()}: input '{port.get_name()}' must carry a GridLayer, "
                        f"got {type(layer).__name__}")
    return layer


class FrontierPlanner(LeafSystem):
    """Chooses the goal frontier (CLUE's conditional rule or ApexNav's switch) and plans
    a path to the navigator's current goal on the inflated geometric map, every tick:
    a :class:`~clue_drake.core.frontier_planner.GoalPlanner` in abstract state (its
    docstring says how frontiers are given up and how planning relaxes when nothing
    is reachable).

    .. pydrake_system::

        name: FrontierPlanner
        input_ports:
        - geometric_map
        - frontiers
        - v_sem
        - robot_state
        - nav_goal
        - blocked_points
        output_ports:
        - path
        - planner_status
        - exploration
        - reachability

    Inputs: ``geometric_map`` GridLayer of uint8 codes (UNKNOWN/FREE/OCCUPIED);
    ``frontiers`` np.ndarray (N, 2) world xy; ``v_sem`` GridLayer float32 (the fused
    semantic value map); ``robot_state`` [x, y, theta]; ``nav_goal`` the
    NavigationVerifier's NavGoal (FRONTIER: choose a frontier; POINT: plan to its point;
    ROTATE/STOP: no path); ``blocked_points`` np.ndarray (M, 2) points the follower
    ran into, blocked like obstacles (may be left unconnected).

    Outputs: ``path`` PlannedPath (empty when there is nothing to drive to);
    ``planner_status`` :class:`PlannerStatus`;
    ``exploration`` the last FrontierChoice (mode, scores, costs, tour; its indices
    refer to the frontiers planned over, its ``goal`` is the point);
    ``reachability`` the DistanceField from the robot over the inflated map without
    learnt obstacles (:func:`~clue_drake.core.frontier_planner.reachability`), a
    function of the current map and pose computed at most once per tick: the
    verifier reads it, and the planner plans on it whenever the follower has learnt no
    obstacle (and when it relaxes).
    """

    def __init__(self, *, planning: PlanningParams | None = None,
                 exploration: ExplorationParams | None = None,
                 schedule: TickSchedule | None = None, timer: StageTimer | None = None):
        super().__init__()
        self.set_name("frontier_planner")
        self._timer = timer
        schedule = schedule or TickSchedule()
        initial = GoalPlanner(planning or PlanningParams(), exploration or ExplorationParams())
        self._planning = initial.planning
        self._geo = self.DeclareAbstractInputPort("geometric_map", AbstractValue.Make(None))
        self._frontiers = self.DeclareAbstractInputPort("frontiers", AbstractValue.Make(np.zeros((0, 2))))
        self._v_sem = self.DeclareAbstractInputPort("v_sem", AbstractValue.Make(None))
        self._pose = self.DeclareVectorInputPort("robot_state", 3)
        self._nav_goal = self.DeclareAbstractInputPort(
            "nav_goal", AbstractValue.Make(NavGoal(NavMode.INIT_SPIN, GoalKind.STOP)))
        self._blocked = self.DeclareAbstractInputPort("blocked_points", AbstractValue.Make(np.zeros((0, 2))))
        self._state = self.DeclareAbstractState(AbstractValue.Make(initial))
        ticket = {self.abstract_state_ticket(self._state)}
        self.DeclareAbstractOutputPort(
            "path", lambda: AbstractValue.Make(PlannedPath.empty()),
            lambda c, out: out.set_value(self._read(c).path), prerequisites_of_calc=ticket)
        self.DeclareAbstractOutputPort(
            "planner_status", lambda: AbstractValue.Make(PlannerStatus()),
            lambda c, out: out.set_value(PlannerStatus(self._read(c).reachable_frontiers,
                                                       not self._read(c).path.is_empty)),
            prerequisites_of_calc=ticket)
        self.DeclareAbstractOutputPort(
            "exploration", lambda: AbstractValue.Make(FrontierChoice.none()),
            lambda c, out: out.set_value(self._read(c).choice), prerequisites_of_calc=ticket)
        self._reachability = self.DeclareAbstractOutputPort(
            "reachability", lambda: AbstractValue.Make(None),
            lambda c, out: out.set_value(reachability(
                _grid_layer(self, self._geo, c), self._planning, _pose(self, self._pose, c)[:2])),
            prerequisites_of_calc={self.input_port_ticket(self._geo.get_index()),
                                   self.input_port_ticket(self._pose.get_index())})
        self.DeclarePeriodicUnrestrictedUpdateEvent(schedule.period, schedule.offset("planner"),
                                                    self._update)

    def _read(self, context) -> GoalPlanner:
        return context.get_abstract_state(self._state).get_value()

    def _frontier_array(self, context) -> np.ndarray:
        f = np.asarray(self._frontiers.Eval(context), dtype=float)
        if f.size == 0:
            return np.zeros((0, 2))
        if f.ndim != 2 or f.shape[1] != 2 or not np.all(np.isfinite(f)):
            raise ValueError(f"{self.get_name()}: frontiers must be a finite (N, 2) array, got shape {f.shape}")
        return f

    @timed_stage("frontier_planner")
    def _update(self, context, state):
        planner: GoalPlanner = state.get_mutable_abstract_state(self._state).get_mutable_value()
        planner.step(pose=_pose(self, self._pose, context), geo=_grid_layer(self, self._geo, context),
                     goal=self._nav_goal.Eval(context), frontiers=self._frontier_array(context),
                     v_sem=lambda: _grid_layer(self, self._v_sem, context),
                     virtual_obstacles=self._blocked.Eval(context) if self._blocked.HasValue(context) else None,
                     reachable=lambda: self._reachability.Eval(context))
        return EventStatus.Succeeded()


class NavigationVerifier(LeafSystem):
    """The navigation state machine (INIT_SPIN -> EXPLORE <-> VERIFY -> APPROACH ->
    STOPPED) with multi-view verification of target candidates (paper §IV-A, §IV-C),
    held as a :class:`~clue_drake.core.verification.Navigator` in abstract state.

    .. pydrake_system::

        name: NavigationVerifier
        input_ports:
        - detections
        - robot_state
        - geometric_map
        - reachability
        - planner_status
        - follower_status
        - exploration
        output_ports:
        - nav_goal
        - mode
        - stop_reason
        - navigator

    Inputs: ``detections`` list[Detection] of this tick (position_W used, None
    ignored); ``robot_state`` [x, y, theta]; ``geometric_map`` GridLayer (for line of
    sight); ``reachability`` the FrontierPlanner's DistanceField of this tick (read
    only when a viewpoint must be checked); ``planner_status`` the FrontierPlanner's
    :class:`PlannerStatus`; ``follower_status`` the PathFollower's :class:`FollowerStatus`;
    ``exploration`` the FrontierPlanner's last FrontierChoice (its ``goal``: the frontier
    that viewpoints are chosen on the way to; may be left unconnected).

    Outputs: ``nav_goal`` NavGoal (spin/face heading, viewpoint or approach point,
    frontier, stop); ``mode`` NavMode; ``stop_reason`` str ("" while running, else "success", "no_frontier", "budget" or
    "stuck"); ``navigator`` the whole Navigator state (candidate, rejections, events).
    """

    def __init__(self, *, target: str, max_ticks: int, navigation: NavigationParams | None = None,
                 schedule: TickSchedule | None = None, timer: StageTimer | None = None):
        super().__init__()
        self.set_name("navigation_verifier")
        self._timer = timer
        schedule = schedule or TickSchedule()
        if not target:
            raise ValueError("NavigationVerifier: target category must be a non-empty string")
        if max_ticks < 1:
            raise ValueError(f"NavigationVerifier: max_ticks (the step budget) must be >= 1, "
                             f"got {max_ticks}")
        navigation = navigation or NavigationParams()
        navigation.validate()
        self._detections = self.DeclareAbstractInputPort("detections", AbstractValue.Make([]))
        self._pose = self.DeclareVectorInputPort("robot_state", 3)
        self._geo = self.DeclareAbstractInputPort("geometric_map", AbstractValue.Make(None))
        self._reachability = self.DeclareAbstractInputPort("reachability", AbstractValue.Make(None))
        self._planner_status = self.DeclareAbstractInputPort("planner_status", AbstractValue.Make(PlannerStatus()))
        self._follower_status = self.DeclareAbstractInputPort("follower_status", AbstractValue.Make(FollowerStatus()))
        self._exploration = self.DeclareAbstractInputPort("exploration", AbstractValue.Make(FrontierChoice.none()))
        self._nav = self.DeclareAbstractState(AbstractValue.Make(
            Navigator(target, navigation, max_ticks)))
        self._goal = self.DeclareAbstractState(AbstractValue.Make(NavGoal(NavMode.INIT_SPIN, GoalKind.STOP)))
        ticket = {self.abstract_state_ticket(self._nav)}
        self.DeclareStateOutputPort("nav_goal", self._goal)
        self.DeclareAbstractOutputPort(
            "mode", lambda: AbstractValue.Make(NavMode.INIT_SPIN),
            lambda c, out: out.set_value(self._read(c).mode), prerequisites_of_calc=ticket)
        self.DeclareAbstractOutputPort(
            "stop_reason", lambda: AbstractValue.Make(""),
            lambda c, out: out.set_value(self._read(c).stop_reason.value), prerequisites_of_calc=ticket)
        self.DeclareStateOutputPort("navigator", self._nav)
        self.DeclarePeriodicUnrestrictedUpdateEvent(schedule.period, schedule.offset("verifier"),
                                                    self._update)
        self.DeclarePeriodicPublishEvent(schedule.period, schedule.offset("end_of_tick"),
                                         self._end_when_stopped)

    def _read(self, context) -> Navigator:
        return context.get_abstract_state(self._nav).get_value()

    def _end_when_stopped(self, context) -> EventStatus:
        """Ends the simulation at the end of the tick the navigator stopped in."""
        nav = self._read(context)
        if nav.mode == NavMode.STOPPED:
            return EventStatus.ReachedTermination(self, nav.stop_reason.value)
        return EventStatus.DidNothing()

    @timed_stage("navigation_verifier")
    def _update(self, context, state):
        if self._read(context).mode == NavMode.STOPPED:
            return EventStatus.DidNothing()
        nav: Navigator = state.get_mutable_abstract_state(self._nav).get_mutable_value()
        pose = _pose(self, self._pose, context)
        geo = _grid_layer(self, self._geo, context)
        detections = self._detections.Eval(context)
        planner: PlannerStatus = self._planner_status.Eval(context)
        goal = nav.step(pose=pose, detections=list(detections),
                        reachability=lambda: self._reachability.Eval(context), geo=geo,
                        frontier_available=planner.reachable_frontiers > 0, path_available=planner.has_path,
                        stuck=self._follower_status.Eval(context).gave_up,
                        next_frontier=self._exploration.Eval(context).goal
                        if self._exploration.HasValue(context) else None)
        state.get_mutable_abstract_state(self._goal).set_value(goal)
        return EventStatus.Succeeded()


class PathFollower(LeafSystem):
    """Turns the planned path (or the navigator's heading request) into a base command
    within the Jackal's limits, with stuck detection and recovery.

    .. pydrake_system::

        name: PathFollower
        input_ports:
        - path
        - nav_goal
        - robot_state
        - contact_count
        output_ports:
        - command
        - follower_status
        - blocked_points

    Inputs: ``path`` the FrontierPlanner's PlannedPath; ``nav_goal`` the
    NavigationVerifier's NavGoal (ROTATE: turn to its heading; STOP: stand still;
    FRONTIER/POINT: follow the path); ``robot_state`` [x, y, theta];
    ``contact_count`` [contacts] the bumper (DiffDriveBase's "contact_count"; optional:
    unconnected, only the stuck detection acts).

    Outputs: ``command`` [v (m/s), omega (rad/s)], held for the whole tick (feed it to
    DiffDriveBase's "command"); ``follower_status`` :class:`FollowerStatus`;
    ``blocked_points`` np.ndarray (M, 2) points it ran into (the planner blocks them).
    """

    def __init__(self, *, follower: FollowerParams | None = None, stuck: StuckParams | None = None,
                 schedule: TickSchedule | None = None, timer: StageTimer | None = None):
        super().__init__()
        self.set_name("path_follower")
        self._timer = timer
        schedule = schedule or TickSchedule()
        self._params = follower or FollowerParams()
        stuck = stuck or StuckParams()
        self._params.validate()
        stuck.validate()
        self._path = self.DeclareAbstractInputPort("path", AbstractValue.Make(PlannedPath.empty()))
        self._nav_goal = self.DeclareAbstractInputPort(
            "nav_goal", AbstractValue.Make(NavGoal(NavMode.INIT_SPIN, GoalKind.STOP)))
        self._pose = self.DeclareVectorInputPort("robot_state", 3)
        self._contacts = self.DeclareVectorInputPort("contact_count", 1)
        self._command = self.DeclareDiscreteState(2)
        self._state = self.DeclareAbstractState(AbstractValue.Make(
            StuckMonitor(stuck, schedule.period)))
        ticket = {self.abstract_state_ticket(self._state)}
        self.DeclareStateOutputPort("command", self._command)
        self.DeclareAbstractOutputPort(
            "follower_status", lambda: AbstractValue.Make(FollowerStatus()),
            lambda c, out: out.set_value(FollowerStatus(
                self._read(c).gave_up, self._read(c).recovering, self._read(c).recoveries)),
            prerequisites_of_calc=ticket)
        self.DeclareAbstractOutputPort(
            "blocked_points", lambda: AbstractValue.Make(np.zeros((0, 2))),
            lambda c, out: out.set_value(np.asarray(self._read(c).blocked_points, float).reshape(-1, 2)),
            prerequisites_of_calc=ticket)
        self.DeclarePeriodicUnrestrictedUpdateEvent(schedule.period, schedule.offset("follower"),
                                                    self._update)

    def _read(self, context) -> StuckMonitor:
        return context.get_abstract_state(self._state).get_value()

    @timed_stage("path_follower")
    def _update(self, context, state):
        pose = _pose(self, self._pose, context)
        goal: NavGoal = self._nav_goal.Eval(context)
        path: PlannedPath = self._path.Eval(context)
        monitor: StuckMonitor = state.get_mutable_abstract_state(self._state).get_mutable_value()
        contacts = int(self._contacts.Eval(context)[0]) if self._contacts.HasValue(context) else None
        if goal.kind == GoalKind.STOP:
            command = Command(0.0, 0.0)
        elif goal.kind == GoalKind.ROTATE:
            command = monitor.update(pose, turn_towards(pose, goal.heading, self._params), contacts)
        elif path.is_empty:
            command = monitor.update(pose, Command(0.0, 0.0), contacts)
        else:
            command = monitor.update(pose, follow_path(path.waypoints, pose, self._params), contacts)
        state.get_mutable_discrete_state(self._command).SetFromVector([command.v, command.omega])
        return EventStatus.Succeeded()


@dataclass
class ExplorationHandles:
    """The three systems :func:`AddExplorationSystems` added."""

    frontier_planner: FrontierPlanner
    navigation_verifier: NavigationVerifier
    path_follower: PathFollower


def AddExplorationSystems(*, builder: DiagramBuilder, target: str, max_ticks: int,
                          config: ExplorationSystemsConfig | None = None,
                          schedule: TickSchedule | None = None,
                          timer: StageTimer | None = None,
                          geometric_map=None, frontiers=None, v_sem=None, detections=None,
                          robot_state=None, command=None, contact_count=None,
                          prefix: str = "") -> ExplorationHandles:
    """Adds FrontierPlanner, NavigationVerifier and PathFollower, wires them together
    (goal, path, reachability, status, blocked points), and connects whichever outside ports are
    given: the output ports ``geometric_map``, ``frontiers``, ``v_sem``, ``detections``,
    ``robot_state`` (e.g. DiffDriveBase's "robot_state") and ``contact_count`` (its
    "contact_count", the follower's bumper) to the systems' inputs, and the follower's
    command to the input port ``command`` (e.g. DiffDriveBase's "command")."""
    config = config or ExplorationSystemsConfig()
    config.validate()
    planner = FrontierPlanner(planning=config.planning, exploration=config.exploration,
                              schedule=schedule, timer=timer)
    verifier = NavigationVerifier(target=target, max_ticks=max_ticks, navigation=config.navigation,
                                  schedule=schedule, timer=timer)
    follower = PathFollower(follower=config.follower, stuck=config.stuck, schedule=schedule,
                            timer=timer)
    for system in (planner, verifier, follower):
        system.set_name(prefix + system.get_name())
        builder.AddSystem(system)
    # Every edge joins ports of the same name.
    for source, sink, name in ((verifier, planner, "nav_goal"), (verifier, follower, "nav_goal"),
                               (planner, follower, "path"), (planner, verifier, "planner_status"),
                               (planner, verifier, "reachability"), (planner, verifier, "exploration"),
                               (follower, verifier, "follower_status"),
                               (follower, planner, "blocked_points")):
        builder.Connect(source.GetOutputPort(name), sink.GetInputPort(name))
    for port, inputs in ((geometric_map, [planner.GetInputPort("geometric_map"),
                                          verifier.GetInputPort("geometric_map")]),
                         (frontiers, [planner.GetInputPort("frontiers")]),
                         (v_sem, [planner.GetInputPort("v_sem")]),
                         (detections, [verifier.GetInputPort("detections")]),
                         (robot_state, [planner.GetInputPort("robot_state"),
                                        verifier.GetInputPort("robot_state"),
                                        follower.GetInputPort("robot_state")]),
                         (contact_count, [follower.GetInputPort("contact_count")])):
        if port is not None:
            for inp in inputs:
                builder.Connect(port, inp)
    if command is not None:
        builder.Connect(follower.GetOutputPort("command"), command)
    return ExplorationHandles(planner, verifier, follower)
