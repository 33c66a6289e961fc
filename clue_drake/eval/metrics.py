"""ObjectNav metrics exactly as Habitat defines them (Anderson et al. 2018;
docs/architecture.md, "Evaluation").

- success S: the agent called STOP while its geodesic distance to the nearest goal
  view point was at most the success distance;
- SPL = S * d0 / max(d0, L), d0 the geodesic start-to-goal distance, L the path driven;
- SoftSPL = max(0, 1 - d_T / d0) * d0 / max(d0, L): progress instead of success;
- DTG = d_T, the geodesic distance to the goal when the episode ends.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass
class EpisodeMetrics:
    success: float
    spl: float
    soft_spl: float
    distance_to_goal: float
    path_length: float
    start_distance: float
    steps: int

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def episode_metrics(*, called_stop: bool, start_distance: float, final_distance: float,
                    path_length: float, steps: int, success_distance: float) -> EpisodeMetrics:
    """Metrics of one finished episode. Distances in metres (geodesic); an unreachable
    final position (inf) counts as no progress."""
    for name, v in (("start_distance", start_distance), ("path_length", path_length)):
        if not (math.isfinite(v) and v >= 0):
            raise ValueError(f"episode_metrics: {name} must be finite and >= 0, got {v}")
    success = 1.0 if (called_stop and final_distance <= success_distance) else 0.0
    denom = max(start_distance, path_length)
    efficiency = 1.0 if denom == 0 else start_distance / denom
    if start_distance > 0 and math.isfinite(final_distance):
        progress = max(0.0, 1.0 - final_distance / start_distance)
    else:
        progress = 1.0 if final_distance <= success_distance else 0.0
    return EpisodeMetrics(success=success, spl=success * efficiency,
                          soft_spl=progress * efficiency, distance_to_goal=float(final_distance),
                          path_length=float(path_length), start_distance=float(start_distance),
                          steps=int(steps))


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95% Wilson score interval of a success rate (sound at small n and at 0 or 1)."""
    if n == 0:
        return (float("nan"), float("nan"))
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    # Clamped: at p = 1 the bound comes out as 1 - 1e-16, below the estimate itself.
    return (min(max(0.0, centre - half), p), max(min(1.0, centre + half), p))


def bounded_mean(values) -> float:
    """Mean of ``values`` clamped to their range (NaN when empty): a float sum may land
    an ulp outside it, e.g. the mean of three 0.1s is 0.10000000000000002."""
    v = np.asarray(values, dtype=float)
    if v.size == 0:
        return float("nan")
    return float(np.clip(v.mean(), v.min(), v.max()))


def bootstrap_mean_interval(values, *, seed: int = 0, resamples: int = 2000) -> tuple[float, float]:
    """95% percentile-bootstrap interval of a mean (for SPL, bounded and skewed)."""
    from scipy.stats import bootstrap

    v = np.asarray(values, dtype=float)
    if v.size == 0:
        return (float("nan"), float("nan"))
    if v.size == 1 or np.all(v == v[0]):
        return (float(v[0]), float(v[0]))
    res = bootstrap((v,), np.mean, n_resamples=resamples, confidence_level=0.95,
                    method="percentile", random_state=np.random.default_rng(seed))
    # Clamped to the values' range and around the mean: rounding in the resampled
    # means may stray past either by an ulp.
    mean = bounded_mean(v)
    low = float(np.clip(res.confidence_interval.low, v.min(), mean))
    high = float(np.clip(res.confidence_interval.high, mean, v.max()))
    return (low, high)


def bootstrap_ratio_interval(numerators, denominators, *, seed: int = 0,
                             resamples: int = 2000) -> tuple[float, float, float]:
    """A ratio of sums (e.g. contacts over metres driven, summed over episodes) and its
    95% percentile-bootstrap interval, each episode's numerator and denominator resampled
    together; NaN where the denominators sum to zero."""
    from scipy.stats import bootstrap

    n, d = np.asarray(numerators, dtype=float), np.asarray(denominators, dtype=float)
    if n.shape != d.shape:
        raise ValueError(f"bootstrap_ratio_interval: {n.size} numerators against {d.size} denominators")
    if n.size == 0 or d.sum() <= 0:
        return (float("nan"), float("nan"), float("nan"))
    ratio = float(n.sum() / d.sum())
    if n.size == 1 or np.all(n * d.sum() == d * n.sum()):
        return (ratio, ratio, ratio)

    def ratio_of_sums(num, den, axis=-1):
        # A resample whose denominators are all zero has no ratio: it counts as the point.
        total = den.sum(axis=axis)
        return np.where(total > 0, num.sum(axis=axis) / np.where(total > 0, total, 1.0), ratio)

    res = bootstrap((n, d), ratio_of_sums, paired=True, vectorized=True, n_resamples=resamples,
                    confidence_level=0.95, method="percentile", random_state=np.random.default_rng(seed))
    low = float(min(res.confidence_interval.low, ratio))
    high = float(max(res.confidence_interval.high, ratio))
    return (ratio, low, high)


def mcnemar_exact(successes_a, successes_b) -> tuple[int, int, float]:
    """Exact McNemar test of paired successes (the same episodes under two methods):
    the discordant counts (a only, b only) and the two-sided p-value of a binomial
    test on them at 1/2; p = 1 when no pair is discordant, NaN when there is no pair."""
    from scipy.stats import binomtest

    a, b = np.asarray(successes_a, dtype=bool), np.asarray(successes_b, dtype=bool)
    if a.shape != b.shape:
        raise ValueError(f"mcnemar_exact: paired outcomes of different lengths {a.size} and {b.size}")
    only_a, only_b = int((a & ~b).sum()), int((~a & b).sum())
    if a.size == 0:
        return 0, 0, float("nan")
    p = 1.0 if only_a + only_b == 0 else float(binomtest(only_a, only_a + only_b, 0.5).pvalue)
    return only_a, only_b, p


def paired_difference(values_a, values_b, *, seed: int = 0) -> tuple[float, float, float]:
    """Mean of the per-episode differences a - b and its 95% paired-bootstrap interval
    (episodes resampled together, so the spread between episodes cancels)."""
    a, b = np.asarray(values_a, dtype=float), np.asarray(values_b, dtype=float)
    if a.shape != b.shape:
        raise ValueError(f"paired_difference: paired values of different lengths {a.size} and {b.size}")
    d = a - b
    low, high = bootstrap_mean_interval(d, seed=seed)
    return (bounded_mean(d), low, high)
