"""Per-stage wall time per tick, recorded by the systems themselves.

Decorate a system's per-tick callback with ``@timed_stage("name")``: each call's wall
time lands in ``system.stage_times["name"]`` (seconds). Times are exclusive: when a
timed callback triggers another (perception's update pulls the rendered image), the
inner one's time is counted under its own name only. The episode runner reads them
to report per-stage time per tick beside the render time.
"""

from __future__ import annotations

import functools
import time

# Time spent in timed callbacks nested inside the ones now running, innermost last.
_child_time: list[float] = []


def timed_stage(name: str):
    def decorate(method):
        @functools.wraps(method)
        def wrapper(self, *args, **kwargs):
            _child_time.append(0.0)
            t0 = time.perf_counter()
            try:
                return method(self, *args, **kwargs)
            finally:
                elapsed = time.perf_counter() - t0
                children = _child_time.pop()
                if _child_time:
                    _child_time[-1] += elapsed
                times = self.__dict__.setdefault("stage_times", {})
                times.setdefault(name, []).append(elapsed - children)
        return wrapper
    return decorate
