"""Online adaptation of the target's knowledge to the house it is in (the paper's future
work; docs/knowledge.md, "Online adaptation").

The offline P(room | target) and cor(target, O_j) are the prior. While exploring, the
agent's own object nodes (one per physical object it detected) are each placed in a room
type by its own room value maps: the room type whose channel is highest, on average,
over the observed map cells within ``room_radius`` of the node. Each sighting of the
target, or of a contextual object O_j, is evidence about where the target is in *this*
house, weighted by what it says about the target: 1 for the target itself, and
``w_j = cor(target, O_j) (1 - H(O_j))`` for a contextual object: the knowledge's own
statement of how often the two stand together, times how much O_j's room says at all
(H(O_j) the normalised entropy of the knowledge's own P(room | O_j); a trash can, H =
0.78, found in every room, says little; a nightstand, H = 0.07, a lot). With ``s`` the
one strength parameter (how many sightings the prior is worth), W the summed weight and
n_k the weight seen in room type k::

    P'(k | target) = (s P(k | target) + n_k) / (s + W)

the posterior mean of a Dirichlet with pseudo-counts s P(. | target). The contextual
room becomes the most likely room of P', and H (eq. 7), hence the fusion weights (1 - H,
H) of eq. (9), are those of P'. Each contextual object's correlation is a Beta-style
mean in the same strength: its m_j sightings each score a_i = P'(room_i) / max_k P'(k)
(1 where the target is most likely to be, 0 where it is never), and::

    cor'_j = (s cor_j + sum_i a_i) / (s + m_j)

so a class seen only where the target is not loses its pull. Both rules are written as
``prior + (evidence - weight * prior) / (s + weight)``, which is the prior bit for bit
when nothing was seen: without sightings the adapted knowledge *is* the prior.
"""

# No `from __future__ import annotations`: yaml_load_typed needs real field types.
import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from clue_drake.core.grid import GridSpec
from clue_drake.knowledge.rooms import ROOM_TYPES
from clue_drake.knowledge.schema import PROBABILITY_SUM_TOL, TargetKnowledge


@dataclass
class KnowledgeAdaptationParams:
    """``enabled`` turns the adaptation on (preset ``clue_adaptive``); ``strength`` is
    s, the prior's weight in sightings; ``room_radius`` the disc of map cells whose room
    scores place an object in a room type."""

    enabled: bool = False
    strength: float = 4.0
    room_radius: float = 0.5  # m

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raises ValueError naming a bad field. Run on construction and again by each
        consumer, since ``yaml_load_typed`` sets fields after construction."""
        for name in ("strength", "room_radius"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"KnowledgeAdaptationParams.{name} must be a finite number > 0, got {value!r}")


@dataclass(frozen=True)
class RoomSighting:
    """One physical object of ``category`` placed in room type ``room``."""

    category: str
    room: str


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


def evidence_weights(prior: TargetKnowledge, room_entropy: dict[str, float]) -> dict[str, float]:
    """What one sighting of each category says about where the target is: 1 for the
    target, cor(target, O_j) (1 - H(O_j)) for each contextual object O_j whose own
    H(O_j) is in ``room_entropy`` (from the knowledge base), 0 for the others."""
    weights = {obj: cor * (1.0 - room_entropy[obj]) if obj in room_entropy else 0.0
               for obj, cor in prior.contextual_objects.items()}
    return {**weights, prior.category: 1.0}


def adapt_knowledge(prior: TargetKnowledge, sightings: Sequence[RoomSighting], strength: float,
                    weights: dict[str, float]) -> TargetKnowledge:
    """The module's update rule: ``prior`` with P(room | target), the contextual room
    and the contextual objects' cor adapted to ``sightings``, each weighing ``weights``
    of its category (:func:`evidence_weights`; unlisted: 0); ``prior`` itself (a copy)
    when no sighting carries weight."""
    if not (np.isfinite(strength) and strength > 0):
        raise ValueError(f"adapt_knowledge: strength must be a finite number > 0, got {strength!r}")
    unknown = sorted({s.room for s in sightings} - set(ROOM_TYPES))
    if unknown:
        raise ValueError(f"adapt_knowledge: sightings name rooms outside ROOM_TYPES: {unknown}")
    p0 = prior.p_room_vector()
    counts = np.zeros(len(ROOM_TYPES))
    for s in sightings:
        counts[ROOM_TYPES.index(s.room)] += weights.get(s.category, 0.0)
    weight = float(counts.sum())
    p = p0 + (counts - weight * p0) / (strength + weight)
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
