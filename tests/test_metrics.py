"""Habitat ObjectNav metrics against hand-computed values."""

import math

import pytest

from clue_drake.eval.metrics import (
    bootstrap_mean_interval,
    bootstrap_ratio_interval,
    episode_metrics,
    wilson_interval,
)


def test_success_spl_softspl_by_hand():
    # d0 = 4 m, drove L = 5 m, stopped 0.1 m from a view point (d_s = 0.2): success.
    m = episode_metrics(called_stop=True, start_distance=4.0, final_distance=0.1,
                        path_length=5.0, steps=80, success_distance=0.2)
    assert m.success == 1.0
    assert m.spl == pytest.approx(4.0 / 5.0)
    assert m.soft_spl == pytest.approx((1 - 0.1 / 4.0) * 4.0 / 5.0)
    assert m.distance_to_goal == 0.1


def test_stop_too_far_fails_but_keeps_soft_progress():
    m = episode_metrics(called_stop=True, start_distance=4.0, final_distance=1.0,
                        path_length=3.0, steps=60, success_distance=0.2)
    assert m.success == 0.0 and m.spl == 0.0
    # L < d0: efficiency is d0 / max(d0, L) = 1.
    assert m.soft_spl == pytest.approx(0.75)


def test_no_stop_is_failure_even_at_goal():
    m = episode_metrics(called_stop=False, start_distance=2.0, final_distance=0.0,
                        path_length=2.0, steps=500, success_distance=0.2)
    assert m.success == 0.0 and m.spl == 0.0 and m.soft_spl == pytest.approx(1.0)


def test_unreachable_end_counts_no_progress():
    m = episode_metrics(called_stop=False, start_distance=2.0, final_distance=math.inf,
                        path_length=1.0, steps=500, success_distance=0.2)
    assert m.soft_spl == 0.0


def test_bad_distances_raise():
    with pytest.raises(ValueError, match="start_distance"):
        episode_metrics(called_stop=True, start_distance=float("nan"), final_distance=0.0,
                        path_length=1.0, steps=1, success_distance=0.2)


def test_wilson_interval_by_hand():
    # 6 of 10, z = 1.96: centre = (0.6 + 0.19208)/1.38415 = 0.57225,
    # half = 1.96*sqrt(0.024 + 0.0096040)/1.38415 = 0.25956.
    lo, hi = wilson_interval(6, 10)
    assert lo == pytest.approx(0.3127, abs=1e-3)
    assert hi == pytest.approx(0.8318, abs=1e-3)
    assert wilson_interval(0, 5)[0] == 0.0


def test_bootstrap_interval_brackets_mean_and_is_seeded():
    values = [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]
    a = bootstrap_mean_interval(values, seed=3)
    assert a == bootstrap_mean_interval(values, seed=3)
    assert a[0] < 0.5 < a[1]


def test_bootstrap_ratio_interval_by_hand():
    # Two episodes, 0 and 2 contacts over 1 m each: a resample holds the 0 twice (ratio 0,
    # p = 1/4), one of each (1, p = 1/2) or the 2 twice (2, p = 1/4), so the 2.5% and
    # 97.5% percentiles are 0 and 2, around the ratio of sums 1.
    assert bootstrap_ratio_interval([0, 2], [1, 1], seed=0) == (1.0, 0.0, 2.0)
    # Resampling pairs, not numerators alone: every episode at the same rate leaves no spread.
    assert bootstrap_ratio_interval([1, 2, 4], [10, 20, 40]) == (0.1, 0.1, 0.1)
    # A ratio of sums, not a mean of ratios (3/4, not (1 + 2/3) / 2); resamples 2/2, 3/4, 4/6.
    assert bootstrap_ratio_interval([1, 2], [1, 3], seed=1) == pytest.approx((0.75, 4 / 6, 1.0))
    assert all(math.isnan(x) for x in bootstrap_ratio_interval([], []))
    assert all(math.isnan(x) for x in bootstrap_ratio_interval([3], [0.0]))
    with pytest.raises(ValueError, match="2 numerators against 1 denominators"):
        bootstrap_ratio_interval([1, 2], [1])


def test_mcnemar_exact_by_hand():
    from clue_drake.eval.metrics import mcnemar_exact

    # Discordant: 3 where only a succeeded, 1 where only b did; concordant pairs do not count.
    a, b = [1, 1, 1, 0, 0, 1, 0], [0, 0, 0, 0, 1, 1, 0]
    only_a, only_b, p = mcnemar_exact(a, b)
    assert (only_a, only_b) == (3, 1)
    assert p == pytest.approx(10 / 16)  # P(X <= 1) + P(X >= 3), X ~ Bin(4, 1/2)
    assert mcnemar_exact([1] * 6, [0] * 6)[2] == pytest.approx(2 / 64)
    assert mcnemar_exact([1, 0], [1, 0]) == (0, 0, 1.0)
    only_a, only_b, p = mcnemar_exact([], [])  # nothing to compare: no p-value at all
    assert (only_a, only_b) == (0, 0) and math.isnan(p)
    with pytest.raises(ValueError, match="different lengths"):
        mcnemar_exact([1, 0], [1])


def test_paired_difference_cancels_the_spread_between_episodes():
    from clue_drake.eval.metrics import paired_difference

    # Episodes differ a lot, a beats b by exactly 0.1 on each: the paired interval is that point.
    a, b = [0.9, 0.5, 0.2, 0.7], [0.8, 0.4, 0.1, 0.6]
    mean, low, high = paired_difference(a, b)
    assert (mean, low, high) == pytest.approx((0.1, 0.1, 0.1))
    mean, low, high = paired_difference([1.0, 0.5, 0.0], [0.5, 0.5, 0.5])
    assert mean == pytest.approx(0.0) and -0.5 <= low < 0.0 < high <= 0.5
