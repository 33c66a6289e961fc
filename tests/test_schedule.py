"""The tick schedule: the one place that says when each stage acts."""

import pytest

from clue_drake.systems.schedule import TickSchedule


def test_phases_order_the_stages_inside_one_tick():
    s = TickSchedule()
    assert s.period == 0.4
    assert s.offset("perception") == pytest.approx(0.399)  # 1 ms before the tick it serves
    assert s.offset("base") == s.offset("mapping") == 0.0
    assert [s.offset(n) for n in ("verifier", "planner", "follower", "visualizer")] == \
        pytest.approx([0.001, 0.002, 0.003, 0.004])
    assert s.end_of_tick(0) == pytest.approx(0.005) and s.end_of_tick(1) == pytest.approx(0.405)


def test_tick_at_maps_every_phase_back_to_its_tick():
    s = TickSchedule(period=0.5)
    for k in (0, 1, 7):
        for stage in ("mapping", "verifier", "follower", "end_of_tick"):
            assert s.tick_at(k * s.period + s.offset(stage)) == k
        assert s.tick_at((k + 1) * s.period - 0.001) == k + 1  # perception serves the next tick


def test_bad_period_and_stage_are_named():
    with pytest.raises(ValueError, match="TickSchedule.period"):
        TickSchedule(period=0.006)  # the seven phases need 7 ms
    with pytest.raises(ValueError, match="TickSchedule.period"):
        TickSchedule(period=float("nan"))
    with pytest.raises(ValueError, match="warp"):
        TickSchedule().offset("warp")
