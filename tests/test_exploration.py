"""Frontier scores, the CLUE/ApexNav mode switch, TSP choice and hysteresis
(clue_drake.core.exploration)."""

import numpy as np
import pytest

from clue_drake.core.exploration import (
    GEOMETRIC,
    SEMANTIC,
    ExplorationParams,
    choose_frontier,
    frontier_scores,
    high_score_subset,
    is_semantic,
)
from clue_drake.core.grid import GridLayer, GridSpec


def euclid_pairs(points):
    points = np.asarray(points, float)
    return lambda idx: np.linalg.norm(points[idx][:, None] - points[idx][None], axis=2)


def test_scores_read_max_or_median_within_radius():
    spec = GridSpec((0.0, 0.0), 0.1, (20, 20))
    v = np.full(spec.shape, 0.2, np.float32)
    v[10, 14] = 0.8  # 0.4 m east of the frontier at cell (10, 10): inside r_f = 0.5
    v[10, 16] = 0.9  # 0.6 m east: outside
    v[12, 10] = np.nan  # unscored cells are ignored
    layer = GridLayer(spec, v)
    f = [[1.05, 1.05], [50.0, 50.0]]  # second frontier off the map: no cells, score 0
    assert frontier_scores(layer, f, radius=0.5).tolist() == pytest.approx([0.8, 0.0])
    assert frontier_scores(layer, f, radius=0.5, reduction="median")[0] == pytest.approx(0.2)
    assert frontier_scores(layer, f, radius=0.65)[0] == pytest.approx(0.9)


def test_apexnav_mode_switch_on_hand_computed_statistics():
    p = ExplorationParams(strategy="apexnav")
    assert not is_semantic([0.1, 0.1, 0.1], p)  # std 0
    # mean 1/6, std sqrt(((1/15)^2 * 2 + (2/15)^2) / 3) = 0.0943 > 0.015, max/mean 1.8 > 1.1
    assert is_semantic([0.1, 0.1, 0.3], p)
    # std 0.0236 > 0.015 but max/mean = 1.05 / 1.0167 = 1.033 < 1.10
    assert not is_semantic([1.0, 1.0, 1.05], p)
    # max/mean 1.8 but std 0.0094 < 0.015
    assert not is_semantic([0.01, 0.01, 0.03], p)
    assert not is_semantic([0.0, 0.0], p)  # mean 0: no cue at all


def test_clue_mode_switch_on_threshold():
    p = ExplorationParams(strategy="clue", semantic_threshold=0.3)
    assert not is_semantic([0.1, 0.25, 0.29], p)
    assert is_semantic([0.1, 0.31], p)
    assert not is_semantic([0.1, 0.1, 0.3], p)  # "exceeds": 0.3 is not above 0.3


def test_clue_semantic_mode_is_greedy_with_score_hysteresis():
    p = ExplorationParams(strategy="clue", semantic_threshold=0.3)
    frontiers = np.array([[1.0, 0.0], [5.0, 0.0], [0.0, 3.0]])
    costs = np.array([1.0, 5.0, 3.0])
    no_pairs = lambda idx: pytest.fail("greedy mode must not solve a TSP")
    c = choose_frontier(frontiers, [0.2, 0.6, 0.5], costs, no_pairs, p)
    assert (c.mode, c.index) == (SEMANTIC, 1)
    # Previous goal (0.02 m from frontier 2, score 0.5): a rival 0.005 better is not enough...
    c = choose_frontier(frontiers, [0.2, 0.505, 0.5], costs, no_pairs, p, previous_goal=[0.02, 3.0])
    assert c.index == 2 and c.kept_previous
    # ... one 0.02 better is.
    c = choose_frontier(frontiers, [0.2, 0.52, 0.5], costs, no_pairs, p, previous_goal=[0.02, 3.0])
    assert c.index == 1 and not c.kept_previous
    # A previous goal farther than goal_match_radius from every frontier is forgotten.
    c = choose_frontier(frontiers, [0.2, 0.505, 0.5], costs, no_pairs, p, previous_goal=[0.0, 4.0])
    assert c.index == 1


def test_clue_geometric_mode_takes_first_frontier_of_open_tsp():
    # Agent at x=0; frontiers at x=1, 2, -1.5. Open tour via -1.5 first costs 5.0,
    # via 1 first 1 + 1 + 3.5 = 5.5.
    frontiers = np.array([[1.0, 0.0], [2.0, 0.0], [-1.5, 0.0]])
    costs = np.array([1.0, 2.0, 1.5])
    pairs = euclid_pairs(frontiers)
    c = choose_frontier(frontiers, [0.1, 0.1, 0.1], costs, pairs, ExplorationParams())
    assert (c.mode, c.index, c.tour) == (GEOMETRIC, 2, [2, 0, 1])
    # Hysteresis in metres: keeping the previous goal (x=1) costs 0.5 m more.
    keep = ExplorationParams(distance_hysteresis=0.6)
    c = choose_frontier(frontiers, [0.1] * 3, costs, pairs, keep, previous_goal=[1.0, 0.1])
    assert c.index == 0 and c.kept_previous
    switch = ExplorationParams(distance_hysteresis=0.4)
    c = choose_frontier(frontiers, [0.1] * 3, costs, pairs, switch, previous_goal=[1.0, 0.1])
    assert c.index == 2 and not c.kept_previous


def test_small_and_large_tours_agree_with_the_exact_one():
    # Agent at x=0; frontiers at x = 1, 2, 3, -1, -2. Left first: 1 + 1 + 3 + 1 + 1 = 7;
    # right first: 1 + 1 + 1 + 4 + 1 = 8. Five frontiers are enumerated exactly; with
    # two more far to the right (x = 6, 7) OR-Tools solves it: left first, 1 + 1 + 3 +
    # 1 + 1 + 3 + 1 = 11, beats right first, 3 + ... + 9 + 1 = 16.
    xs = [1.0, 2.0, 3.0, -1.0, -2.0]
    for extra in ([], [6.0, 7.0]):
        frontiers = np.array([[x, 0.0] for x in xs + extra])
        c = choose_frontier(frontiers, [0.1] * len(frontiers), np.abs(frontiers[:, 0]),
                            euclid_pairs(frontiers), ExplorationParams())
        assert c.tour == [3, 4, 0, 1, 2] + list(range(5, 5 + len(extra))) and c.index == 3


def test_apexnav_geometric_nearest_and_semantic_tsp_over_high_scores():
    p = ExplorationParams(strategy="apexnav")
    frontiers = np.array([[1.0, 0.0], [4.0, 0.0], [0.0, 2.0], [0.0, 3.0]])
    costs = np.linalg.norm(frontiers, axis=1)  # agent at the origin, open floor
    c = choose_frontier(frontiers, [0.1, 0.1, 0.1, 0.1], costs, euclid_pairs(frontiers), p)
    assert (c.mode, c.index) == (GEOMETRIC, 0)
    # scores / mean (0.195): 0.51, 0.51, 1.54, 1.44; cut = max(1.10, 0.9 * 1.54) = 1.385
    scores = [0.1, 0.1, 0.3, 0.28]
    assert high_score_subset(scores, p).tolist() == [2, 3]
    c = choose_frontier(frontiers, scores, costs, euclid_pairs(frontiers), p)
    # TSP over frontiers 2 (2 m away) and 3 (3 m): 2 then 3 costs 3, 3 then 2 costs 4.
    assert (c.mode, c.index, c.tour) == (SEMANTIC, 2, [2, 3])
    # Nearest-frontier hysteresis: previous goal 3.0 m away vs nearest 1.0 m.
    near = ExplorationParams(strategy="apexnav", distance_hysteresis=2.5)
    c = choose_frontier(frontiers, [0.1] * 4, costs, euclid_pairs(frontiers), near, previous_goal=[0, 3])
    assert c.index == 3 and c.kept_previous


def test_apexnav_forgets_a_previous_goal_that_lost_its_high_score():
    p = ExplorationParams(strategy="apexnav", distance_hysteresis=100.0)
    frontiers = np.array([[1.0, 0.0], [4.0, 0.0], [0.0, 2.0], [0.0, 3.0]])
    costs = np.linalg.norm(frontiers, axis=1)
    c = choose_frontier(frontiers, [0.1, 0.1, 0.3, 0.28], costs, euclid_pairs(frontiers), p,
                        previous_goal=[1.0, 0.0])  # frontier 0: not among the high scores
    assert c.index == 2 and not c.kept_previous


def test_unreachable_frontiers_are_never_chosen():
    frontiers = np.array([[1.0, 0.0], [2.0, 0.0]])
    p = ExplorationParams(semantic_threshold=0.3)
    c = choose_frontier(frontiers, [0.9, 0.4], [np.inf, 2.0], euclid_pairs(frontiers), p)
    assert c.index == 1
    c = choose_frontier(frontiers, [0.9, 0.4], [np.inf, np.inf], euclid_pairs(frontiers), p)
    assert c.index is None and c.goal is None


def test_tsp_pool_is_limited_to_nearest_frontiers():
    rng = np.random.default_rng(0)
    frontiers = rng.uniform(-5, 5, (20, 2))
    costs = np.linalg.norm(frontiers, axis=1)
    asked = []
    pairs = euclid_pairs(frontiers)
    c = choose_frontier(frontiers, np.zeros(20), costs, lambda idx: asked.append(idx) or pairs(idx),
                        ExplorationParams(max_tsp_frontiers=5))
    assert sorted(asked[0].tolist()) == sorted(np.argsort(costs)[:5].tolist())
    assert c.index in asked[0]


def test_bad_params_raise():
    with pytest.raises(ValueError, match="strategy"):
        ExplorationParams(strategy="vlfm")
    with pytest.raises(ValueError, match="score_reduction"):
        ExplorationParams(score_reduction="mean")
