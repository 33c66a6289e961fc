"""One target's offline commonsense (paper §III-D, §III-E): what the LLM answered."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class TargetKnowledge:
    """``p_room`` is P(room | target) over :data:`clue_drake.knowledge.rooms.ROOM_TYPES`
    (sums to 1); ``contextual_room`` the room R^C where the target most likely is;
    ``contextual_objects`` maps each contextual object O^C_j to cor(target, O^C_j) in
    (0, 1], the target's own correlation being 1.0. ``prompt`` and ``model`` record
    how the entry was obtained; ``estimated_from`` is set when an open-vocabulary name
    was resolved to this known entry."""

    name: str
    p_room: dict[str, float]
    contextual_room: str
    contextual_objects: dict[str, float]
    prompt: str = ""
    model: str = ""
    estimated_from: str = ""
