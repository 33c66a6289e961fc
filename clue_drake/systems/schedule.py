"""The tick schedule: when each stage acts, in one place.

Every stage acts on one periodic tick of ``period`` seconds (one paper "step": at the
0.5 m/s cruise, 0.4 s is the paper's 0.2 m forward step). Inside a tick the stages act
in a fixed order, ``stagger`` apart, so each reads its upstream's state as freshly
updated in the same tick (docs/architecture.md, "One tick")::

    phase  time       stage
     -1    T - 1 ms   perception: renders and scores the frame the mapping projects at T
      0    T          diff-drive base, depth projection, value maps, object cues
      1    T + 1 ms   navigation verifier
      2    T + 2 ms   frontier planner
      3    T + 3 ms   path follower
      4    T + 4 ms   navigation visualizer (draws the finished tick)
      5    T + 5 ms   end of tick: the verifier ends the run here once it has stopped

Perception acts before the tick because the robot's pose only changes at ticks: the
image it renders at T - 1 ms is the view at T. It keeps that depth image in state and
the depth projection projects it at T, so the frame is rendered once per tick and
scores, detections and visibility all come from it (docs/architecture.md, "One tick").
"""

import math
from dataclasses import dataclass
from typing import ClassVar


@dataclass
class TickSchedule:
    """The tick period and the order of the stages inside a tick; loadable with
    ``yaml_load_typed`` (only ``period`` is a field)."""

    period: float = 0.4
    """T (s): one decision step."""

    STAGGER: ClassVar[float] = 0.001
    """(s) between consecutive phases."""
    PHASES: ClassVar[dict[str, int]] = {
        "perception": -1, "base": 0, "mapping": 0, "verifier": 1, "planner": 2,
        "follower": 3, "visualizer": 4, "end_of_tick": 5}
    """Each stage's phase: it acts ``phase * STAGGER`` after the tick (before, if < 0)."""

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raises ValueError when the phases do not fit inside one period."""
        span = (max(self.PHASES.values()) - min(self.PHASES.values()) + 1) * self.STAGGER
        if not (math.isfinite(self.period) and self.period > span):
            raise ValueError(f"TickSchedule.period must be > {span:g} s (the phases of one "
                             f"tick), got {self.period!r}")

    def offset(self, stage: str) -> float:
        """The offset (s, in [0, period)) of ``stage``'s periodic event."""
        try:
            phase = self.PHASES[stage]
        except KeyError:
            raise ValueError(f"TickSchedule: unknown stage {stage!r}; known: {sorted(self.PHASES)}") from None
        return phase * self.STAGGER if phase >= 0 else self.period + phase * self.STAGGER

    def end_of_tick(self, k: int) -> float:
        """The time (s) by which every stage of tick ``k`` (at k T) has acted."""
        return k * self.period + self.offset("end_of_tick")

    def tick_at(self, time: float) -> int:
        """The tick whose phases ``time`` falls among (the tick at k T owns
        [k T - 1 ms, (k + 1) T - 1 ms))."""
        return int((time - self.PHASES["perception"] * self.STAGGER) // self.period)
