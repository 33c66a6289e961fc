"""One target's offline commonsense (paper §III-D, §III-E): what the LLM answered.

:class:`TargetKnowledge` holds the answer to the paper's three offline queries for one
object: P(room | object) over the predefined room set (eq. 7's input), the contextual
room R^C and the contextual objects O^C_j with cor(target, O^C_j). ``validate`` is the
one schema check shared by the knowledge-file loader and the LLM build tool, so a file
and a live answer are held to the same rules.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from clue_drake.knowledge.rooms import ROOM_TYPES

# Tolerance on sum_k P(R_k | target) = 1, the same as normalized_entropy's.
PROBABILITY_SUM_TOL = 1e-6
# How many contextual objects (m = |O^C|) an entry may list.
MIN_CONTEXTUAL_OBJECTS = 3
MAX_CONTEXTUAL_OBJECTS = 10
ANSWER_FIELDS = ("p_room", "contextual_room", "contextual_objects")

# Names are lower case words separated by single spaces ("potted plant"), as the
# categories and detector prompts use them.
_NAME_RE = re.compile(r"^[a-z0-9]+(?: [a-z0-9]+)*$")


class KnowledgeSchemaError(ValueError):
    """A knowledge entry (from a file or an LLM answer) that breaks the schema; the
    message names the source, the entry and the field."""

    def __init__(self, source: str, entry: str, field: str, problem: str):
        self.source, self.entry, self.field, self.problem = source, entry, field, problem
        super().__init__(f"{source}: entry '{entry}', field '{field}': {problem}")


def is_valid_name(name) -> bool:
    """True for a lower-case, single-spaced object or room name such as 'tv stand'."""
    return isinstance(name, str) and bool(_NAME_RE.match(name))


def check_fields(raw, fields: tuple[str, ...], *, source: str, name: str) -> None:
    """``raw`` is a JSON object with exactly ``fields``, else a KnowledgeSchemaError
    naming the entry and the first missing or unexpected field."""
    if not isinstance(raw, dict):
        raise KnowledgeSchemaError(source, name, "(entry)", f"expected a JSON object, got {type(raw).__name__}")
    for f in fields:
        if f not in raw:
            raise KnowledgeSchemaError(source, name, f, "missing")
    extra = sorted(set(raw) - set(fields))
    if extra:
        raise KnowledgeSchemaError(source, name, extra[0], f"unexpected field (allowed: {', '.join(fields)})")


@dataclass
class TargetKnowledge:
    """``p_room`` is P(room | target) over :data:`clue_drake.knowledge.rooms.ROOM_TYPES`
    (sums to 1); ``contextual_room`` the room R^C where the target most likely is;
    ``contextual_objects`` maps each contextual object O^C_j to cor(target, O^C_j) in
    (0, 1], the target's own correlation being 1.0. ``prompt`` and ``model`` record
    how the entry was obtained; ``estimated_from`` is set when an open-vocabulary name
    was resolved to this known entry: then ``name`` is the name asked for and
    ``estimated_from`` the known category whose knowledge it carries."""

    name: str
    p_room: dict[str, float]
    contextual_room: str
    contextual_objects: dict[str, float]
    prompt: str = ""
    model: str = ""
    estimated_from: str = ""

    @property
    def category(self) -> str:
        """The known category this knowledge belongs to (what a detector looks for)."""
        return self.estimated_from or self.name

    def p_room_vector(self) -> np.ndarray:
        """P(R_k | target) in :data:`ROOM_TYPES` order, the input of eq. (7)."""
        return np.array([self.p_room[r] for r in ROOM_TYPES], dtype=float)

    @classmethod
    def from_answer(cls, name: str, raw, *, source: str, prompt: str = "", model: str = "") -> TargetKnowledge:
        """Parse and validate the three answer fields of one entry from JSON data.

        ``raw`` must be a dict with exactly the keys p_room, contextual_room and
        contextual_objects; every problem raises :class:`KnowledgeSchemaError`.
        """
        check_fields(raw, ANSWER_FIELDS, source=source, name=name)
        for f in ("p_room", "contextual_objects"):
            if not isinstance(raw[f], dict):
                raise KnowledgeSchemaError(source, name, f, f"expected a JSON object, got {type(raw[f]).__name__}")
            for key, value in raw[f].items():
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise KnowledgeSchemaError(source, name, f"{f}.{key}", f"expected a number, got {value!r}")
        if not isinstance(raw["contextual_room"], str):
            raise KnowledgeSchemaError(source, name, "contextual_room",
                                       f"expected a string, got {raw['contextual_room']!r}")
        knowledge = cls(
            name=name,
            p_room={k: float(v) for k, v in raw["p_room"].items()},
            contextual_room=raw["contextual_room"],
            contextual_objects={k: float(v) for k, v in raw["contextual_objects"].items()},
            prompt=prompt,
            model=model,
        )
        knowledge.validate(source=source)
        return knowledge

    def to_answer(self) -> dict:
        """The three answer fields as JSON data, rooms in :data:`ROOM_TYPES` order."""
        return {
            "p_room": {r: self.p_room[r] for r in ROOM_TYPES},
            "contextual_room": self.contextual_room,
            "contextual_objects": dict(self.contextual_objects),
        }

    def validate(self, *, source: str = "knowledge") -> None:
        """Raise :class:`KnowledgeSchemaError` unless: the name is a lower-case name;
        ``p_room`` covers exactly :data:`ROOM_TYPES` with finite probabilities >= 0
        summing to 1 (within 1e-6); ``contextual_room`` is a room of highest
        probability; 3 to 10 contextual objects, other than the target, with cor in
        (0, 1]."""

        def fail(field, problem):
            raise KnowledgeSchemaError(source, self.name, field, problem)

        if not is_valid_name(self.name):
            fail("(name)", f"{self.name!r} is not a lower-case name with single spaces")
        unknown = [r for r in self.p_room if r not in ROOM_TYPES]
        if unknown:
            fail(f"p_room.{unknown[0]}", f"unknown room {unknown[0]!r} (rooms: {', '.join(ROOM_TYPES)})")
        for r in ROOM_TYPES:
            if r not in self.p_room:
                fail(f"p_room.{r}", "missing (give every predefined room, 0 where the target never is)")
            p = self.p_room[r]
            if not math.isfinite(p) or p < 0 or p > 1:
                fail(f"p_room.{r}", f"probability {p!r} is not in [0, 1]")
        total = math.fsum(self.p_room.values())
        if abs(total - 1.0) > PROBABILITY_SUM_TOL:
            fail("p_room", f"probabilities sum to {total:.6f}, not 1")
        if self.contextual_room not in ROOM_TYPES:
            fail("contextual_room", f"unknown room {self.contextual_room!r} (rooms: {', '.join(ROOM_TYPES)})")
        best = max(self.p_room.values())
        if self.p_room[self.contextual_room] < best - PROBABILITY_SUM_TOL:
            fail("contextual_room", f"{self.contextual_room!r} has P = {self.p_room[self.contextual_room]:g}, "
                 f"below the most likely room's {best:g}")
        m = len(self.contextual_objects)
        if not MIN_CONTEXTUAL_OBJECTS <= m <= MAX_CONTEXTUAL_OBJECTS:
            fail("contextual_objects", f"{m} objects, need {MIN_CONTEXTUAL_OBJECTS} to {MAX_CONTEXTUAL_OBJECTS}")
        for obj, cor in self.contextual_objects.items():
            if not is_valid_name(obj):
                fail(f"contextual_objects.{obj}", f"{obj!r} is not a lower-case name with single spaces")
            if obj == self.name:
                fail(f"contextual_objects.{obj}", "the target itself (its correlation is 1.0 by definition)")
            if not math.isfinite(cor) or not 0.0 < cor <= 1.0:
                fail(f"contextual_objects.{obj}", f"correlation {cor!r} is not in (0, 1]")
