"""The frontier planner's algorithm (paper §IV-A/B), as plain state updated once a tick:
choose the goal frontier (CLUE's conditional rule or ApexNav's switch) and plan a path
to the navigator's current goal on the inflated geometric map.

A goal frontier the agent came within ``frontier_reached_radius`` of and that is still
reported is given up: frontiers within ``goal_match_radius`` of it are ignored from then
on (it cannot be seen away from where the agent stands).

Paths keep r_a + safety margin from obstacles and avoid the points the follower ran
into. When that leaves no frontier (or the point goal) reachable and the agent stands
inside its margin, it first drives the short way out of the margin to a cell with full
clearance that leads on (:func:`~clue_drake.core.planning.escape_path`). Otherwise the
planner plans for that tick without the learnt points, then also with half the margin, then with
r_a from the near edges of the mapped cells, then without any margin, and if still no
frontier is reachable, to the frontiers of any length it finds on the map itself (a gap
between two pieces of furniture just wider than the agent gives a frontier shorter than
the mapping's minimum): one learnt point in a door, or one such gap, otherwise ends the
episode with "no_frontier" in a half-seen house.
"""

import dataclasses
import functools
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from clue_drake.core.exploration import ExplorationParams, FrontierChoice, choose_frontier, frontier_scores
from clue_drake.core.geometric_map import extract_frontiers
from clue_drake.core.grid import GridLayer
from clue_drake.core.planning import (
    DistanceField,
    PlannedPath,
    PlanningParams,
    clearance_speed,
    compute_distance_field,
    escape_path,
    least_margin,
    path_length_matrix,
    traversable_mask,
)
from clue_drake.core.verification import GoalKind, NavGoal

RELAXATIONS = ("no_learnt", "half_margin", "least_margin", "no_margin")
"""The planner's relaxations in the order tried: without the learnt points, then also
with half the safety margin, then with only the least margin (r_a from the near edges
of the mapped cells, :func:`~clue_drake.core.planning.least_margin`), then without
any."""


def reachability(geo: GridLayer, params: PlanningParams, agent_xy, speed=None) -> DistanceField:
    """The distance field from the agent over the inflated map, without learnt
    obstacles: what the navigator checks viewpoints against, and the planner's first
    relaxation (``speed``: see :func:`~clue_drake.core.planning.compute_distance_field`)."""
    return compute_distance_field(traversable_mask(geo, params, agent_xy=agent_xy), geo.spec, agent_xy,
                                  speed)


@dataclass
class GoalPlanner:
    """One tick's plan (``path``, ``choice``, ``reachable_frontiers``) and what it keeps
    between ticks (``given_up`` frontiers). Call :meth:`step` once a tick."""

    planning: PlanningParams = field(default_factory=PlanningParams)
    exploration: ExplorationParams = field(default_factory=ExplorationParams)
    path: PlannedPath = field(default_factory=PlannedPath.empty)
    """The path to drive (empty when there is nothing to drive to)."""
    choice: FrontierChoice = field(default_factory=FrontierChoice.none)
    """The last frontier choice; its indices refer to the frontiers planned over (those
    left after the given-up ones, or the relaxation's), its ``goal`` is the point."""
    reachable_frontiers: int = 0
    given_up: list = field(default_factory=list)
    """Goal frontiers reached but still reported (world xy)."""
    relaxation: str = ""
    """Which relaxation gave this tick's plan: "" none, "escape" the way out of the
    margin, else one of RELAXATIONS, with "any_size_" in front when it plans to the
    frontiers of any length on the map."""

    def __post_init__(self):
        self.planning.validate()
        self.exploration.validate()

    def _without_given_up(self, frontiers: np.ndarray) -> np.ndarray:
        """``frontiers`` less those within ``goal_match_radius`` of a given-up one."""
        if not self.given_up or not len(frontiers):
            return frontiers
        gone = np.min(np.linalg.norm(frontiers[:, None] - np.asarray(self.given_up)[None], axis=2), axis=1)
        return frontiers[gone > self.exploration.goal_match_radius]

    def step(self, *, pose: np.ndarray, geo: GridLayer, goal: NavGoal, frontiers: np.ndarray,
             v_sem: Callable[[], GridLayer], virtual_obstacles: np.ndarray | None = None,
             reachable: Callable[[], DistanceField] | None = None) -> None:
        """Plans tick's path to ``goal`` from ``pose`` [x, y, theta] on ``geo``.
        ``frontiers`` (N, 2) world xy; ``v_sem`` gives the fused value map (read only
        when choosing a frontier); ``virtual_obstacles`` (M, 2) points to block;
        ``reachable`` gives :func:`reachability` of this tick (computed here if None;
        without ``virtual_obstacles`` it is also the field the plan is made on)."""
        ex, pl = self.exploration, self.planning
        heading_for_frontier = self.path.label == "frontier" and self.choice.goal is not None
        # A goal frontier the agent reached but that is still there cannot be seen away.
        if heading_for_frontier and \
                np.linalg.norm(pose[:2] - self.path.goal) <= ex.frontier_reached_radius:
            self.given_up.append(self.choice.goal.copy())
            heading_for_frontier = False
        frontiers = self._without_given_up(frontiers)
        if reachable is not None and (virtual_obstacles is None or np.size(virtual_obstacles) == 0):
            # Without learnt points this tick's field is the reachability one: computed
            # once per tick and shared with the verifier.
            distances = reachable()
        else:
            distances = compute_distance_field(
                traversable_mask(geo, pl, agent_xy=pose[:2], virtual_obstacles_xy=virtual_obstacles),
                geo.spec, pose[:2])
        costs = distances.cost_to(frontiers, pl.goal_snap_radius)
        if goal.kind == GoalKind.POINT:
            unreachable = not np.isfinite(distances.cost_to(goal.point, pl.goal_snap_radius)[0])
        else:
            unreachable = not np.isfinite(costs).any() and (len(frontiers) or goal.kind == GoalKind.FRONTIER)
        self.relaxation = ""
        if unreachable and goal.kind in (GoalKind.FRONTIER, GoalKind.POINT):
            # A robot inside its margin plans from the nearest cell with full clearance,
            # which may lead nowhere; before giving up the margin, drive the short way
            # out to a cell that leads on (the relaxed plans are driven with the robot
            # inside its margin at most first contacts: docs/verification.md).
            targets = goal.point[None] if goal.kind == GoalKind.POINT else frontiers
            escape, reachable_targets = escape_path(geo, pl, pose[:2], targets,
                                                    virtual_obstacles_xy=virtual_obstacles)
            if not escape.is_empty:
                self.path, self.relaxation = escape, "escape"
                self.reachable_frontiers = int((np.isfinite(costs) if goal.kind == GoalKind.POINT
                                                else reachable_targets).sum())
                return
        if unreachable:
            # Nothing reachable: the learnt obstacles may have closed the only way on
            # (a door), the safety margin a gap just wider than the agent, or the gap
            # is too narrow to give a frontier of the mapping's minimum length. Relax
            # in that order, the margin last: the map's obstacles can lie a cell short
            # of the real ones, and paths without the margin graze them.
            # Half the margin before none: a path planned without it runs r_a from the
            # mapped cells' centres, half a cell inside what the evaluation lets a disc
            # reach, and grazes them (the contact diagnosis, docs/verification.md); r_a
            # from their near edges comes in between.
            # The plans that give up margin keep to the middle of the gap they cross
            # (a travel time slower near obstacles: docs/verification.md).
            # Each relaxation's field (and the any-size frontiers) only once it is
            # asked for: the first that reaches something ends the search.
            margins = (pl.safety_margin / 2, least_margin(geo.spec), 0.0)
            speed = functools.cache(lambda: clearance_speed(geo, pl))

            @functools.cache
            def field_of(i: int) -> DistanceField:
                if i == 0:
                    return reachable() if reachable is not None else reachability(geo, pl, pose[:2])
                return reachability(geo, dataclasses.replace(pl, safety_margin=margins[i - 1]), pose[:2], speed())

            if goal.kind == GoalKind.POINT:
                chosen = next((i for i in range(len(RELAXATIONS))
                               if np.isfinite(field_of(i).cost_to(goal.point, pl.goal_snap_radius)[0])),
                              len(RELAXATIONS) - 1)
                distances, self.relaxation = field_of(chosen), RELAXATIONS[chosen]
                costs = distances.cost_to(frontiers, pl.goal_snap_radius)
            else:
                def pools():
                    yield frontiers
                    yield self._without_given_up(extract_frontiers(
                        geo.data, geo.spec, agent_radius=pl.agent_radius, min_size=0.0).points)
                # A frontier point lies on a navigable cell, so it must be reachable
                # itself (to within a few cells), not snapped across a wall from 1 m.
                near = 3 * geo.spec.resolution
                found = next(((p, pool, f) for p, pool in enumerate(pools()) for f in range(len(RELAXATIONS))
                              if np.isfinite(field_of(f).cost_to(pool, near)).any()), None)
                if found is not None:
                    p, frontiers, f = found
                    distances = field_of(f)
                    costs = distances.cost_to(frontiers, pl.goal_snap_radius)
                    self.relaxation = ("any_size_" if p else "") + RELAXATIONS[f]
        if self.relaxation == "" and pl.preferred_clearance > pl.agent_radius + pl.safety_margin:
            # A full-margin plan stands off obstacles where the map leaves room
            # (PlanningParams.preferred_clearance); the choice's costs stay geodesic.
            stand_off = clearance_speed(geo, pl, clearance=pl.preferred_clearance, window=distances.spec)
            distances = distances.quickest_under(stand_off)
        path = PlannedPath.empty()
        if goal.kind == GoalKind.FRONTIER:
            scores = frontier_scores(v_sem(), frontiers, radius=ex.score_radius, reduction=ex.score_reduction)
            rows, cols, _ = distances.snap(frontiers, pl.goal_snap_radius)
            snapped = distances.spec.cell_to_world(rows, cols)
            previous = self.choice.goal if heading_for_frontier else None
            self.choice = choose_frontier(
                frontiers, scores, costs,
                lambda idx: path_length_matrix(distances.traversable, distances.spec, snapped[idx],
                                               pl.goal_snap_radius, ex.pair_cost_downsample),
                ex, previous_goal=previous)
            if self.choice.index is not None:
                path = distances.path_to(frontiers[self.choice.index], pl.goal_snap_radius, label="frontier")
        elif goal.kind == GoalKind.POINT:
            path = distances.path_to(goal.point, pl.goal_snap_radius, label=goal.label or "point")
        self.path = path
        self.reachable_frontiers = int(np.isfinite(costs).sum())
