"""Open TSP (clue_drake.core.tsp) against brute force and hand-made instances."""

import numpy as np
import pytest

from clue_drake.core.tsp import brute_force_open_tsp, open_tour_cost, solve_open_tsp


@pytest.mark.parametrize("seed", range(8))
def test_matches_brute_force_on_random_points(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(5, 8))  # agent + 4..6 frontiers
    points = rng.uniform(0, 10, (n, 2))
    cost = np.linalg.norm(points[:, None] - points[None], axis=2)
    order = solve_open_tsp(cost)
    assert order[0] == 0 and sorted(order) == list(range(n))
    assert open_tour_cost(cost, order) == pytest.approx(
        open_tour_cost(cost, brute_force_open_tsp(cost)), abs=2e-3)  # mm rounding


def test_open_tour_is_not_the_closed_tour():
    # Agent at x=0, frontiers at x=1, 2 and -1.5 on a line. Open tours: 0,1,2 then back
    # to -1.5 costs 1+1+3.5 = 5.5; going left first costs 1.5+2.5+1 = 5.0: the optimum.
    # A closed tour (return to the agent) would cost 8.0 either way.
    x = np.array([0.0, 1.0, 2.0, -1.5])
    cost = np.abs(x[:, None] - x[None])
    order = solve_open_tsp(cost)
    assert order == [0, 3, 1, 2]
    assert open_tour_cost(cost, order) == pytest.approx(5.0)
    assert brute_force_open_tsp(cost) == [0, 3, 1, 2]


def test_asymmetric_costs_and_tiny_instances():
    cost = np.array([[0, 1, 9], [9, 0, 1], [1, 9, 0]], float)
    assert solve_open_tsp(cost) == [0, 1, 2]  # 1 + 1 = 2 beats 0->2->1 = 18
    assert solve_open_tsp(np.zeros((1, 1))) == [0]
    assert solve_open_tsp(np.array([[0, 3.0], [3.0, 0]])) == [0, 1]


def test_same_costs_same_tour():
    rng = np.random.default_rng(3)
    points = rng.uniform(0, 10, (12, 2))
    cost = np.linalg.norm(points[:, None] - points[None], axis=2)
    assert solve_open_tsp(cost) == solve_open_tsp(cost)


def test_bad_cost_matrix_raises():
    with pytest.raises(ValueError, match="square"):
        solve_open_tsp(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="NaN or a negative"):
        solve_open_tsp(np.array([[0, -1.0], [1.0, 0]]))


@pytest.mark.parametrize("seed", range(4))
def test_brute_force_takes_the_first_least_order_like_min(seed):
    """Ties (integer costs) and missing arcs: the same order as min() over
    itertools.permutations with open_tour_cost, the rule the enumeration replaces."""
    import itertools

    rng = np.random.default_rng(seed)
    n = 3 + seed
    cost = rng.integers(1, 4, (n, n)).astype(float)
    cost[rng.random((n, n)) < 0.2] = np.inf
    expected = min(itertools.permutations(range(1, n)), key=lambda p: open_tour_cost(cost, (0,) + p))
    assert brute_force_open_tsp(cost) == [0, *expected]
    assert brute_force_open_tsp(np.zeros((1, 1))) == [0]
