"""Per-stage wall time per tick, into one timer the diagram's builder hands every system.

A system keeps the :class:`StageTimer` it was built with as ``self._timer`` and
decorates its per-tick callbacks with ``@timed_stage("name")``; each call's wall time
lands in ``timer.samples["name"]`` (seconds). Times are exclusive: when a timed
callback triggers another (perception's update pulls the rendered image), the inner
one's time is counted under its own name only. A system built without a timer is not
timed. The episode runner reads the timer to report per-stage time per tick beside
the render time.
"""

from __future__ import annotations

import contextlib
import functools
import time

import numpy as np


class StageTimer:
    """Exclusive wall times (s) per stage name, over one diagram's systems."""

    def __init__(self):
        self.samples: dict[str, list[float]] = {}
        # Time spent in stages nested inside the ones now running, innermost last.
        self._child_time: list[float] = []

    @contextlib.contextmanager
    def measure(self, name: str):
        self._child_time.append(0.0)
        t0 = time.perf_counter()
        try:
            yield
        finally:
            elapsed = time.perf_counter() - t0
            children = self._child_time.pop()
            if self._child_time:
                self._child_time[-1] += elapsed
            self.samples.setdefault(name, []).append(elapsed - children)

    def per_tick_ms(self, ticks: int) -> dict[str, float]:
        """Each stage's total time per tick (ms): a stage called several times in one
        tick counts all of them."""
        return {name: float(np.sum(s) * 1e3 / max(ticks, 1)) for name, s in self.samples.items()}


def timed_stage(name: str):
    """Times the decorated method of a system into its ``_timer`` (if it has one)."""
    def decorate(method):
        @functools.wraps(method)
        def wrapper(self, *args, **kwargs):
            if self._timer is None:
                return method(self, *args, **kwargs)
            with self._timer.measure(name):
                return method(self, *args, **kwargs)
        return wrapper
    return decorate
