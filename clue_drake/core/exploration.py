"""Conditional frontier exploration (paper §IV-B).

A frontier's score is read off the fused semantic value map v_sem: the maximum (or,
as an option, the median) of v_sem over the cells within ``score_radius`` of the
frontier point. The maximum is the default because a frontier lies on the boundary of
the seen area, so about half of that disc is unseen (value 0) and a median would be
dragged down by cells that carry no evidence at all; cells outside the map or NaN are
ignored, and a frontier with no scored cell scores 0.

Strategies (``ExplorationParams.strategy``):

- ``"clue"`` (the paper's rule, default): while no frontier score exceeds the threshold
  tau_s, explore geometrically by an open TSP over the frontiers from the agent (costs
  are path lengths on the known map) and head for the tour's first frontier; once any
  score exceeds tau_s, head greedily for the highest-scoring frontier.
- ``"apexnav"`` (ApexNav's released code): "semantic" when the scores' standard
  deviation exceeds sigma and max/mean exceeds rho; then an open TSP over the
  high-score frontiers (score/mean >= max(rho, p * max/mean)); otherwise the nearest
  frontier by path length.

Hysteresis keeps the previous goal (the current frontier nearest to it, within
``goal_match_radius``) unless the new choice is better by more than a margin in the
mode's own currency: ``score_hysteresis`` in v_sem units for a greedy choice (VLFM's
0.01), ``distance_hysteresis`` metres of tour or path length for a TSP or nearest one.
"""

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from clue_drake.core.grid import GridLayer
from clue_drake.core.planning import cells_within
from clue_drake.core.tsp import brute_force_open_tsp, open_tour_cost, solve_open_tsp

STRATEGIES = ("clue", "apexnav")
EXACT_TOUR_NODES = 6  # the agent and up to 5 frontiers: tours enumerated exactly
REDUCTIONS = ("max", "median", "median_nonzero")
SEMANTIC = "semantic"
GEOMETRIC = "geometric"


@dataclass
class ExplorationParams:
    """Frontier scoring and choice."""

    strategy: str = "clue"
    """"clue" (paper §IV-B) or "apexnav" (ApexNav's mode switch)."""
    score_radius: float = 0.5
    """r_f (m): a frontier's score is read from v_sem within this radius (VLFM: 0.5)."""
    score_reduction: str = "max"
    """"max" or "median" of v_sem over that disc, or "median_nonzero": the median of
    its positive cells only (VLFM's ``pixel_value_within_radius``: unseen cells, 0,
    carry no evidence; a disc with no positive cell scores -1, as there)."""
    semantic_threshold: float = 0.3
    """tau_s: CLUE turns semantic once any frontier score exceeds this. The paper gives
    no number; it depends on the scorer's scale, so tune it per perception backend.
    With the simulated BLIP-2 (0.12 for a view of nothing relevant) v_sem's background
    is 0.12 (1 + w_room): 0.13 for chair and potted plant (H ~ 0.9), 0.19 for tv, 0.23
    for toilet, bed and couch. Over 24 closed-loop episodes the best frontier scored
    0.24-0.33 (10th-90th percentile) and 0.4-0.7 with the contextual room or the
    target in view: 0.3 lies above every target's background and below the cues, so
    a tenth of the view showing the contextual room (f ~ 0.1) or a close correlated
    object is enough to turn semantic."""
    sigma_threshold: float = 0.015
    """sigma: ApexNav's threshold on the standard deviation of the frontier scores."""
    max_to_mean_threshold: float = 1.10
    """rho: ApexNav's threshold on max/mean of the frontier scores."""
    max_to_mean_percentage: float = 0.90
    """p: ApexNav keeps frontiers with score/mean >= max(rho, p * max/mean) for its TSP."""
    score_hysteresis: float = 0.01
    """Keep the previous greedy goal unless a rival scores more than this higher."""
    distance_hysteresis: float = 0.5
    """Keep the previous TSP/nearest goal unless switching saves more than this (m)."""
    goal_match_radius: float = 0.75
    """The previous goal is the current frontier nearest to it within this (m):
    frontier points move as the map grows."""
    frontier_reached_radius: float = 0.4
    """A goal frontier the agent came this close to (m) and that still exists is
    given up (it cannot be observed away) and ignored from then on."""
    max_tsp_frontiers: int = 10
    """The TSP runs over at most this many frontiers, the nearest by path length
    (bounds the per-tick cost: one distance field per frontier)."""
    pair_cost_downsample: int = 4
    """Path lengths between frontiers (for the TSP) are computed on a grid this many
    times coarser than the map: 16x cheaper at 4, good to about 0.2 m."""
    tsp_solution_limit: int = 10
    """OR-Tools guided local search stops after this many solutions (deterministic).
    On random 9-node instances 10 solutions come within 1 % of the optimal tour (50:
    within 0.8 %) in a third of the time (7 vs 31 ms here), far inside the 0.5 m
    ``distance_hysteresis``."""

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raises ValueError on a bad field (also for values loaded from YAML, which
        bypass ``__post_init__``)."""
        if self.strategy not in STRATEGIES:
            raise ValueError(f"ExplorationParams.strategy must be one of {STRATEGIES}, got {self.strategy!r}")
        if self.score_reduction not in REDUCTIONS:
            raise ValueError(f"ExplorationParams.score_reduction must be one of {REDUCTIONS}, "
                             f"got {self.score_reduction!r}")
        if self.pair_cost_downsample < 1:
            raise ValueError(f"ExplorationParams.pair_cost_downsample must be >= 1, got {self.pair_cost_downsample}")
        if self.max_tsp_frontiers < 1:
            raise ValueError(f"ExplorationParams.max_tsp_frontiers must be >= 1, got {self.max_tsp_frontiers}")


@dataclass
class FrontierChoice:
    """One tick's decision. ``index`` indexes the frontiers given (None: no reachable
    frontier); ``tour`` is the visiting order (frontier indices) when a TSP chose it."""

    index: int | None
    goal: np.ndarray | None
    mode: str
    scores: np.ndarray
    costs: np.ndarray
    tour: list[int] = field(default_factory=list)
    kept_previous: bool = False

    @staticmethod
    def none(mode: str = "") -> "FrontierChoice":
        return FrontierChoice(None, None, mode, np.zeros(0), np.zeros(0))


def frontier_scores(v_sem: GridLayer, frontiers, *, radius: float,
                    reduction: str = "max") -> np.ndarray:
    """Score of each frontier (N, 2): max, median or median of the non-zero cells of
    v_sem within ``radius``."""
    if reduction not in REDUCTIONS:
        raise ValueError(f"frontier_scores: reduction must be one of {REDUCTIONS}, got {reduction!r}")
    frontiers = np.asarray(frontiers, dtype=float).reshape(-1, 2)
    reduce = np.max if reduction == "max" else np.median
    scores = np.zeros(len(frontiers))
    for i, f in enumerate(frontiers):
        values = np.asarray(v_sem.data[cells_within(v_sem.spec, f, radius)], dtype=float)
        values = values[np.isfinite(values)]
        if reduction == "median_nonzero":
            values = values[values > 0]
            scores[i] = np.median(values) if values.size else -1.0
            continue
        if values.size:
            scores[i] = reduce(values)
    return scores


def is_semantic(scores, params: ExplorationParams) -> bool:
    """Whether the semantic cues are strong enough, by the chosen strategy's rule."""
    scores = np.asarray(scores, dtype=float)
    if scores.size == 0:
        return False
    if params.strategy == "clue":
        return bool(scores.max() > params.semantic_threshold)
    mean = scores.mean()
    if mean <= 0:
        return False
    return bool(scores.std() > params.sigma_threshold
                and scores.max() / mean > params.max_to_mean_threshold)


def high_score_subset(scores, params: ExplorationParams) -> np.ndarray:
    """ApexNav's high-score frontiers: indices, best first, with
    score/mean >= max(rho, p * max/mean)."""
    scores = np.asarray(scores, dtype=float)
    mean = scores.mean()
    ratio = scores / mean
    cut = max(params.max_to_mean_threshold, params.max_to_mean_percentage * ratio.max())
    order = np.argsort(-scores, kind="stable")
    return order[ratio[order] >= cut - 1e-12]


def _match_previous(frontiers, candidates, previous_goal, radius) -> int | None:
    if previous_goal is None or len(candidates) == 0:
        return None
    d = np.linalg.norm(frontiers[candidates] - np.asarray(previous_goal, float)[:2], axis=1)
    k = int(np.argmin(d))
    return int(candidates[k]) if d[k] <= radius else None


def choose_frontier(frontiers, scores, agent_costs,
                    pair_costs: Callable[[np.ndarray], np.ndarray],
                    params: ExplorationParams, previous_goal=None) -> FrontierChoice:
    """Pick the goal frontier.

    ``agent_costs`` (N,) are path lengths from the agent (inf: unreachable, never
    chosen); ``pair_costs(indices)`` returns the (K, K) path lengths between those
    frontiers, asked only when a TSP is solved; ``previous_goal`` is last tick's goal
    point (or None) for hysteresis.
    """
    frontiers = np.asarray(frontiers, dtype=float).reshape(-1, 2)
    scores = np.asarray(scores, dtype=float)
    agent_costs = np.asarray(agent_costs, dtype=float)
    if not (len(scores) == len(agent_costs) == len(frontiers)):
        raise ValueError(f"choose_frontier: {len(frontiers)} frontiers, {len(scores)} scores "
                         f"and {len(agent_costs)} costs must match")
    reachable = np.flatnonzero(np.isfinite(agent_costs))
    if reachable.size == 0:
        return FrontierChoice(None, None, "", scores, agent_costs)
    mode = SEMANTIC if is_semantic(scores[reachable], params) else GEOMETRIC
    previous = _match_previous(frontiers, reachable, previous_goal, params.goal_match_radius)
    tour: list[int] = []
    if params.strategy == "clue" and mode == SEMANTIC:
        best = int(reachable[np.lexsort((agent_costs[reachable], -scores[reachable]))[0]])
        keep = previous is not None and scores[best] - scores[previous] <= params.score_hysteresis
    elif params.strategy == "apexnav" and mode == GEOMETRIC:
        best = int(reachable[np.argmin(agent_costs[reachable])])
        keep = (previous is not None
                and agent_costs[previous] - agent_costs[best] <= params.distance_hysteresis)
    else:
        pool = reachable if params.strategy == "clue" else reachable[high_score_subset(scores[reachable], params)]
        best, tour, keep = _tsp_choice(pool, agent_costs, pair_costs, params, previous)
    chosen = previous if keep else best
    return FrontierChoice(chosen, frontiers[chosen].copy(), mode, scores, agent_costs,
                          tour, kept_previous=bool(keep and previous != best))


def _tsp_choice(pool, agent_costs, pair_costs, params, previous):
    """First frontier of the open tour over ``pool`` (limited to the nearest few, plus
    the previous goal if it is in the pool), and whether the previous goal is kept: it
    is when starting the tour there costs at most ``distance_hysteresis`` more than
    the best tour."""
    pool = np.asarray(pool)
    if previous not in pool:
        previous = None  # e.g. no longer among ApexNav's high-score frontiers
    pool = pool[np.argsort(agent_costs[pool], kind="stable")][:params.max_tsp_frontiers]
    if previous is not None and previous not in pool:
        pool = np.append(pool, previous)
    k = len(pool)
    cost = np.zeros((k + 1, k + 1))
    cost[0, 1:] = agent_costs[pool]
    cost[1:, 1:] = pair_costs(pool)
    order = _open_tour(cost, params)
    tour = [int(pool[i - 1]) for i in order[1:]]
    best = tour[0]
    if previous is None or previous == best:
        return best, tour, False
    # Best tour that must start at the previous goal: the agent's leg plus an open tour
    # from there over the rest.
    p = int(np.flatnonzero(pool == previous)[0]) + 1
    rest = [i for i in range(k + 1) if i not in (0, p)]
    sub = cost[np.ix_([p, *rest], [p, *rest])]
    forced = cost[0, p] + open_tour_cost(sub, _open_tour(sub, params))
    keep = forced - open_tour_cost(cost, order) <= params.distance_hysteresis
    return best, tour, bool(keep)


def _open_tour(cost: np.ndarray, params: ExplorationParams) -> list[int]:
    """The open tour from node 0: exact by enumeration up to ``EXACT_TOUR_NODES`` nodes
    (at most 120 orders, ~1 ms against 5-7 ms for the routing solver), else OR-Tools."""
    if len(cost) <= EXACT_TOUR_NODES:
        return brute_force_open_tsp(cost)
    return solve_open_tsp(cost, solution_limit=params.tsp_solution_limit)
