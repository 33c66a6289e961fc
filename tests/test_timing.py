"""Exclusive per-stage timing: nested stages are not counted twice (on a fake clock,
so the numbers are exact on any machine)."""

import pytest

from clue_drake.util import timing
from clue_drake.util.timing import timed_stage


class FakeClock:
    def __init__(self):
        self.now = 0.0

    def perf_counter(self):
        return self.now

    def sleep(self, dt):
        self.now += dt


@pytest.fixture
def clock(monkeypatch):
    c = FakeClock()
    monkeypatch.setattr(timing.time, "perf_counter", c.perf_counter)
    return c


def test_nested_stage_time_is_exclusive(clock):
    class Stage:
        @timed_stage("inner")
        def inner(self):
            clock.sleep(0.020)

        @timed_stage("outer")
        def outer(self):
            clock.sleep(0.010)
            self.inner()
            clock.sleep(0.005)

    s = Stage()
    s.outer()
    s.outer()
    assert s.stage_times["inner"] == pytest.approx([0.020, 0.020])
    assert s.stage_times["outer"] == pytest.approx([0.015, 0.015])  # 20 ms of inner excluded
