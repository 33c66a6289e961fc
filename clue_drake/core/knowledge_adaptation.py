"""Online adaptation of the target's knowledge to the house it is in (the paper's future
work; docs/knowledge.md, "Online adaptation").

The offline P(room | target) and cor(target, O_j) are the prior. While exploring, the
agent's own object nodes (one per physical object it detected) that it has detected at
least ``min_detections`` times (one detection per image, bar the rare frame with two boxes
of one object), once at least ``min_confidence`` confident, are each placed
in a room type by its own room value maps: the room type whose channel is highest, on
average, over the observed map cells within ``room_radius`` of the node (a *sighting*).
Most of a detector's nodes in a big house are one-off false positives, which say nothing
about its rooms; a real object is detected again from the next frames.

What a sighting says is read against the knowledge's own P(room | c) of its category c:
a house may furnish a room that reads as type k like a room of type j (a kitchen that
holds the sofa and the TV), and the reading itself is wrong a fifth of the time. With
L[k, j] = P(read k | furnished like j), ``reading_accuracy`` a on the diagonal and
(1 - a) / (n - 1) elsewhere (n room types), a sighting of c read as k was furnished like
j with probability r_j = L[k, j] P(j | c) / sum_j' L[k, j'] P(j' | c), and counts
``1 - H(c)`` (H the normalised entropy of P(. | c): a trash can, found in every room,
says little; a nightstand a lot). N[k, j] sums those counts. Each room type's readings
are a Dirichlet with all s pseudo-counts on reading as itself (s the one strength
parameter, how many sightings the prior is worth)::

    R[k, j] = (s [k = j] + N[k, j]) / (s + sum_k' N[k', j])
    P'(k | target) = sum_j R[k, j] P(j | target)

so a pillow on the living room's sofa (P(living room | pillow) well above 0) says the
living room is furnished as one, and moves nothing, while nightstands read in a
"bathroom" say that bedrooms read as bathrooms here, and move the bed there. Without
sightings R is the identity and P' the prior, bit for bit. The contextual room becomes
the most likely room of P', and H (eq. 7), hence the fusion weights (1 - H, H) of eq.
(9), are those of P'. Each contextual object's correlation is a Beta-style mean in the
same strength: its m_j sightings each score a_i = P'(room_i) / max_k P'(k) (1 where the
target is most likely to be, 0 where it is never), and::

    cor'_j = (s cor_j + sum_i a_i) / (s + m_j)

so a class seen only where the target is not loses its pull. That rule is written as
``prior + (evidence - weight * prior) / (s + weight)``, the prior bit for bit when
nothing was seen.
"""

# No `from __future__ import annotations`: yaml_load_typed needs real field types.
import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from clue_drake.core.entropy import normalized_entropy
from clue_drake.core.grid import GridSpec
from clue_drake.core.object_cues import ObjectNode
from clue_drake.knowledge.rooms import ROOM_TYPES
from clue_drake.knowledge.schema import PROBABILITY_SUM_TOL, TargetKnowledge


@dataclass
class KnowledgeAdaptationParams:
    """``enabled`` turns the adaptation on (preset ``clue_adaptive``); ``strength`` is
    s, the prior's weight in sightings; ``room_radius`` the disc of map cells whose room
    scores place an object in a room type; ``reading_accuracy`` a, how often that
    placement names the room's true type (measured, not tuned: 78-81 % on the tuning
    houses, docs/knowledge.md, "The room reading"); ``min_detections`` and ``min_confidence``
    which nodes are sightings (:func:`is_sighting`)."""

    enabled: bool = False
    strength: float = 4.0
    room_radius: float = 0.5  # m
    reading_accuracy: float = 0.8
    min_detections: int = 3
    min_confidence: float = 0.6

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raises ValueError naming a bad field. Run on construction and again by each
        consumer, since ``yaml_load_typed`` sets fields after construction."""
        for name in ("strength", "room_radius"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"KnowledgeAdaptationParams.{name} must be a finite number > 0, got {value!r}")
        if not (isinstance(self.min_detections, int) and self.min_detections >= 1):
            raise ValueError("KnowledgeAdaptationParams.min_detections must be an integer >= 1, "
                             f"got {self.min_detections!r}")
        if not 0 <= self.min_confidence <= 1:
            raise ValueError("KnowledgeAdaptationParams.min_confidence must lie in [0, 1], "
                             f"got {self.min_confidence!r}")
        chance = 1.0 / len(ROOM_TYPES)
        if not chance < self.reading_accuracy < 1:
            # At 1 no sighting could ever be furnished unlike its reading: no adaptation; at
            # chance or below the reading says nothing or the opposite.
            raise ValueError(f"KnowledgeAdaptationParams.reading_accuracy must lie in ({chance:g}, 1), "
                             f"got {self.reading_accuracy!r}")


@dataclass(frozen=True)
class RoomSighting:
    """One physical object of ``category`` placed in room type ``room``."""

    category: str
    room: str


def is_sighting(node: ObjectNode, params: KnowledgeAdaptationParams) -> bool:
    """Whether an object node is evidence: detected ``min_detections`` times (in as many
    images, but for a frame with two boxes of it) and once at least ``min_confidence``
    confident (docs/knowledge.md, "False detections")."""
    return node.n_observations >= params.min_detections and node.confidence >= params.min_confidence


def room_scores(position_xy, values: np.ndarray, spec: GridSpec, room_channels: dict[str, int],
                radius: float) -> np.ndarray | None:
    """Each room type's value, in the order of ``room_channels`` (room type -> its channel
    in ``values``, shape (rows, cols, n)), averaged over the observed cells within
    ``radius`` of ``position_xy``; None when no cell there was observed. A cell counts as
    observed when any room channel is > 0 (scores are > 0 wherever a frame wrote them, 0
    where none did)."""
    if values.ndim != 3 or values.shape[:2] != spec.shape:
        raise ValueError(f"room_scores: values of shape {values.shape}, expected {(*spec.shape, 'n')}")
    channels = list(room_channels.values())
    x, y = float(position_xy[0]), float(position_xy[1])
    res, (x0, y0) = spec.resolution, spec.origin
    c0, c1 = max(int(np.floor((x - radius - x0) / res)), 0), min(int(np.ceil((x + radius - x0) / res)), spec.cols)
    r0, r1 = max(int(np.floor((y - radius - y0) / res)), 0), min(int(np.ceil((y + radius - y0) / res)), spec.rows)
    if c0 >= c1 or r0 >= r1:
        return None
    window = values[r0:r1, c0:c1][..., channels]
    dx = x0 + (np.arange(c0, c1) + 0.5) * res - x
    dy = y0 + (np.arange(r0, r1) + 0.5) * res - y
    use = (dy[:, None] ** 2 + dx[None, :] ** 2 <= radius ** 2) & (window.max(axis=2) > 0)
    if not use.any():
        return None
    return window[use].mean(axis=0)


def room_at(position_xy, values: np.ndarray, spec: GridSpec, room_channels: dict[str, int],
            radius: float, margin: float = 0.0) -> str | None:
    """The room type whose :func:`room_scores` is highest; None when no cell near was
    observed or the best score leads the second by less than ``margin``. The raw scores,
    not background-normalised ones, and no margin in the agent: on the tuning set the raw
    scores place the most sightings right, and a margin, though it raised that share,
    cost episodes (docs/knowledge.md, "Online adaptation")."""
    scores = room_scores(position_xy, values, spec, room_channels, radius)
    if scores is None:
        return None
    ranked = np.sort(scores)
    lead = ranked[-1] - ranked[-2] if len(ranked) > 1 else np.inf
    return list(room_channels)[int(np.argmax(scores))] if lead >= margin else None


def room_models(prior: TargetKnowledge, entries: Sequence[TargetKnowledge]) -> dict[str, np.ndarray]:
    """Each category's own P(room | c) over ROOM_TYPES, the sightings' yardstick: the
    target's from ``prior``, the others' from their knowledge ``entries``."""
    return {**{e.category: e.p_room_vector() for e in entries}, prior.category: prior.p_room_vector()}


def reading_model(accuracy: float) -> np.ndarray:
    """L[k, j] = P(a room furnished like type j is read as type k), over ROOM_TYPES:
    ``accuracy`` on the diagonal, the rest spread evenly."""
    n = len(ROOM_TYPES)
    reading = np.full((n, n), (1.0 - accuracy) / (n - 1))
    np.fill_diagonal(reading, accuracy)
    return reading


def furnishing_counts(sightings: Sequence[RoomSighting], models: dict[str, np.ndarray],
                      reading_accuracy: float) -> np.ndarray:
    """N[k, j]: the summed weight 1 - H(c) of the sightings read as room type k, each
    shared over the types j it may have been furnished like, in proportion to
    L[k, j] P(j | c) (``models``: P(. | c) per category; others count 0)."""
    reading = reading_model(reading_accuracy)
    counts = np.zeros_like(reading)
    for s in sightings:
        model = models.get(s.category)
        if model is None:
            continue
        weight = 1.0 - normalized_entropy(model)
        if weight <= 1e-12:  # a category found in every room alike (H = 1, up to rounding)
            continue
        k = ROOM_TYPES.index(s.room)
        joint = reading[k] * model
        counts[k] += weight * joint / joint.sum()
    return counts


def adapt_knowledge(prior: TargetKnowledge, sightings: Sequence[RoomSighting], strength: float,
                    models: dict[str, np.ndarray], reading_accuracy: float) -> TargetKnowledge:
    """The module's update rule: ``prior`` with P(room | target), the contextual room
    and the contextual objects' cor adapted to ``sightings``, each read against
    ``models`` (:func:`room_models`); ``prior`` itself (a copy) when no sighting
    carries weight."""
    if not (np.isfinite(strength) and strength > 0):
        raise ValueError(f"adapt_knowledge: strength must be a finite number > 0, got {strength!r}")
    unknown = sorted({s.room for s in sightings} - set(ROOM_TYPES))
    if unknown:
        raise ValueError(f"adapt_knowledge: sightings name rooms outside ROOM_TYPES: {unknown}")
    counts = furnishing_counts(sightings, models, reading_accuracy)
    readings = (strength * np.eye(len(ROOM_TYPES)) + counts) / (strength + counts.sum(axis=0))
    # The identity times P is P exactly (adding zeros), so no sighting leaves the prior.
    p = readings @ prior.p_room_vector()
    p_room = {r: float(v) for r, v in zip(ROOM_TYPES, p)}
    best = float(p.max())
    # Near-ties keep the prior's contextual room (the schema's own tolerance), so the room
    # channel changes only on evidence.
    contextual_room = (prior.contextual_room if p_room[prior.contextual_room] >= best - PROBABILITY_SUM_TOL
                       else ROOM_TYPES[int(np.argmax(p))])
    cor = {}
    for obj, c0 in prior.contextual_objects.items():
        seen = [p_room[s.room] / best for s in sightings if s.category == obj]
        cor[obj] = c0 + (sum(seen) - len(seen) * c0) / (strength + len(seen))
    return dataclasses.replace(prior, p_room=p_room, contextual_room=contextual_room, contextual_objects=cor)
