"""Exclusive per-stage timing: nested stages are not counted twice."""

import time

from clue_drake.util.timing import timed_stage


class Stage:
    @timed_stage("inner")
    def inner(self):
        time.sleep(0.02)

    @timed_stage("outer")
    def outer(self):
        time.sleep(0.01)
        self.inner()


def test_nested_stage_time_is_exclusive():
    s = Stage()
    s.outer()
    s.outer()
    assert len(s.stage_times["outer"]) == 2 and len(s.stage_times["inner"]) == 2
    for outer, inner in zip(s.stage_times["outer"], s.stage_times["inner"]):
        assert 0.02 <= inner < 0.03
        assert 0.01 <= outer < 0.02  # the 20 ms of the inner stage are not in here
