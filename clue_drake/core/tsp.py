"""Open travelling-salesman tours over frontiers (paper §IV-B, geometric exploration,
after ApexNav): node 0 is the agent, arc costs are path lengths on the known map, and
every return to the agent costs 0, so the optimal closed tour is the optimal open path
that starts at the agent and visits every frontier once. The agent heads for the first
frontier of the tour.

Solved with OR-Tools' routing solver (cheapest-arc start, guided local search). The
search stops after a fixed number of solutions rather than a wall-clock limit, so the
same costs always give the same tour. The time limit is only a safety net against a
solver that never finishes, so it is far beyond any solve (milliseconds): at 2 s, one
hm3d benchmark pair on a machine thrashing for memory got no tour at all (an error
row; its rerun succeeded), and a limit that can bite makes the tour depend on the
machine's load.
"""

import itertools

import numpy as np
from ortools.constraint_solver import pywrapcp, routing_enums_pb2

_SCALE = 1000.0  # OR-Tools wants integer arc costs: millimetres
_UNREACHABLE = 10 ** 9  # integer stand-in for an infinite arc (1000 km)


def _check_costs(cost) -> np.ndarray:
    cost = np.asarray(cost, dtype=float)
    if cost.ndim != 2 or cost.shape[0] != cost.shape[1] or cost.shape[0] < 1:
        raise ValueError(f"TSP cost matrix must be square (N, N) with N >= 1, got shape {cost.shape}")
    if np.isnan(cost).any() or (cost < 0).any():
        raise ValueError("TSP cost matrix must hold non-negative costs (inf allowed), "
                         "found NaN or a negative entry")
    return cost


def open_tour_cost(cost, order) -> float:
    """Cost of visiting ``order`` (starting at node 0) without returning."""
    cost = _check_costs(cost)
    return float(sum(cost[a, b] for a, b in zip(order[:-1], order[1:])))


def solve_open_tsp(cost, *, solution_limit: int = 50, time_limit_s: float = 60.0) -> list[int]:
    """Visiting order of every node, starting at node 0 (the agent), that minimises
    the open-tour cost. ``cost[i, j]`` is the cost from i to j (inf = no arc; such arcs
    are used only when nothing else connects)."""
    cost = _check_costs(cost)
    n = len(cost)
    if n <= 2:
        return list(range(n))
    arcs = np.where(np.isfinite(cost), np.round(cost * _SCALE), _UNREACHABLE).astype(np.int64)
    arcs[:, 0] = 0  # the return to the agent is free: an open tour
    manager = pywrapcp.RoutingIndexManager(n, 1, 0)
    routing = pywrapcp.RoutingModel(manager)

    # The matrix, not a Python callback: the solver reads the same costs without
    # calling back into Python for each arc (most of the solve's time).
    routing.SetArcCostEvaluatorOfAllVehicles(routing.RegisterTransitMatrix(arcs.tolist()))
    search = pywrapcp.DefaultRoutingSearchParameters()
    search.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    search.local_search_metaheuristic = (
        routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH)
    search.solution_limit = int(solution_limit)
    search.time_limit.FromMilliseconds(int(time_limit_s * 1000))
    solution = routing.SolveWithParameters(search)
    if solution is None:
        raise RuntimeError(f"OR-Tools found no tour over {n} nodes")
    order = []
    index = routing.Start(0)
    while not routing.IsEnd(index):
        order.append(manager.IndexToNode(index))
        index = solution.Value(routing.NextVar(index))
    return order


def brute_force_open_tsp(cost) -> list[int]:
    """Exact open tour from node 0 by trying every order (reference for tests; N <= 9)."""
    cost = _check_costs(cost)
    n = len(cost)
    if n > 9:
        raise ValueError(f"brute_force_open_tsp: {n} nodes is too many to enumerate (max 9)")
    if n == 1:
        return [0]
    # Every order at once (at most 8! = 40320); legs summed left to right and the first
    # least order taken, as open_tour_cost and min() over the orders would.
    orders = np.array(list(itertools.permutations(range(1, n))), dtype=np.int64).reshape(-1, n - 1)
    stops = np.hstack([np.zeros((len(orders), 1), np.int64), orders])
    legs = cost[stops[:, :-1], stops[:, 1:]]
    total = np.zeros(len(orders))
    for k in range(n - 1):
        total += legs[:, k]
    return [0, *orders[int(np.argmin(total))].tolist()]
