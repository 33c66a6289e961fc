"""The paper's offline LLM queries (§III-D, §III-E) as one prompt per object.

For a target object the LLM is asked, in one message, for the three pieces of
commonsense CLUE uses: P(R_k | target) over the predefined room set (the input of
eq. 7), the contextual room R^C, and contextual objects O^C_j with their semantic
correlation cor(target, O^C_j), scaled so the target's self-correlation is 1.0. The
answer must be one strict JSON object; :func:`clue_drake.knowledge.build.parse_answer`
checks it.

A template is rendered in two steps so a knowledge file can store it once: the room
set and the preferred object vocabulary are filled in first (:func:`template_text`),
leaving ``$object``, which each entry fills (:func:`fill`).
"""

from __future__ import annotations

from string import Template

from clue_drake.knowledge.rooms import ROOM_TYPES
from clue_drake.world.categories import CATEGORIES

TEMPLATE_ID = "clue-v1"
"""Name of :data:`TEMPLATE` inside knowledge files (``prompt_templates``)."""

TEMPLATE = Template(
    """You are the commonsense module of a home robot that searches for objects in houses it has never seen. Answer from general commonsense about where things are in typical homes.

Target object: "$$object"

Predefined room types (use exactly these names): $rooms.

1. For every room type, give the probability P(room | $$object) that the target object, when present in a house, is in a room of that type. Give a value for every room type (0 where it is never found); the values must be non-negative and sum to 1.
2. Give the contextual room: the room type in which the target object is most likely to be found (the room type with the highest probability in 1).
3. List 3 to 10 contextual objects: other household objects that are often found close to the target object, so that seeing one suggests the target object is nearby. For each give its semantic correlation cor($$object, object), a number in (0, 1] on a scale where the correlation of the target object with itself is 1.0. Do not list the target object itself. Use lower-case names and prefer these names where they fit: $vocabulary.

Reply with only one JSON object and no other text, exactly of this form:
{"p_room": {"<room type>": <probability>, ...}, "contextual_room": "<room type>", "contextual_objects": {"<object>": <correlation>, ...}}"""
)


def template_text(*, rooms=ROOM_TYPES, vocabulary=CATEGORIES) -> str:
    """The template with the room set and the preferred object names filled in and
    ``$object`` left open: the text a knowledge file stores once."""
    return TEMPLATE.substitute(rooms=", ".join(rooms), vocabulary=", ".join(vocabulary))


def fill(template: str, object_name: str) -> str:
    """The exact prompt for ``object_name`` from a stored template."""
    if "$object" not in template:
        raise ValueError(f"prompt template has no $object placeholder: {template[:80]!r}...")
    return Template(template).substitute(object=object_name)


def render(object_name: str, *, rooms=ROOM_TYPES, vocabulary=CATEGORIES) -> str:
    """The exact prompt sent to the LLM for one object."""
    return fill(template_text(rooms=rooms, vocabulary=vocabulary), object_name)
