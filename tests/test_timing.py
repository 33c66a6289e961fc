"""Exclusive per-stage timing: nested stages are not counted twice (on a fake clock,
so the numbers are exact on any machine)."""

import pytest

from clue_drake.util import timing
from clue_drake.util.timing import StageTimer, timed_stage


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


def test_nested_stage_time_is_exclusive_across_systems_sharing_a_timer(clock):
    class Inner:
        def __init__(self, timer):
            self._timer = timer

        @timed_stage("inner")
        def run(self):
            clock.sleep(0.020)

    class Outer:
        def __init__(self, timer, inner):
            self._timer, self._inner = timer, inner

        @timed_stage("outer")
        def run(self):
            clock.sleep(0.010)
            self._inner.run()
            clock.sleep(0.005)

    timer = StageTimer()
    outer = Outer(timer, Inner(timer))
    outer.run()
    outer.run()
    assert timer.samples["inner"] == pytest.approx([0.020, 0.020])
    assert timer.samples["outer"] == pytest.approx([0.015, 0.015])  # 20 ms of inner excluded
    assert timer.per_tick_ms(2) == pytest.approx({"inner": 20.0, "outer": 15.0})
    untimed = Outer(None, Inner(None))
    untimed.run()  # no timer: runs, records nothing
    assert clock.now == pytest.approx(0.105) and len(timer.samples["outer"]) == 2
