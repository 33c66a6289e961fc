"""Counterfactual houses: furnishings that break ProcTHOR's room statistics on purpose,
to test an agent whose commonsense is wrong for the house it is in (docs/houses.md,
"Counterfactual houses").

Rule ``room-swap``: the four room types every small house has (bathroom, bedroom,
kitchen, living room) are paired into two swapped pairs, and each room is furnished by
ProcTHOR's statistics of the other room type of its pair (its placement weights, its
priority and required types) while keeping its own type: a room labelled "bathroom" is
furnished as a bedroom (bed, dresser, ...), the "bedroom" as a bathroom (toilet, sink,
...). The house is otherwise drawn as usual (floor plan, sampler, validity), so only
where objects stand relative to room types changes. Which pairing a house gets is drawn
from its seed by a generator of its own, which leaves the house's own generator to draw
the floor plan and furniture as usual. Room types outside the pairs (dining room,
hallway, office, laundry room) keep their own statistics. A counterfactual house records
``furnishing_source: counterfactual-room-swap``, and so does every result row run in it.

Rule ``target-move``: the house is furnished by ProcTHOR's own statistics, then every
instance of each HM3D target (chair, bed, potted plant, toilet, tv, couch) is taken out
of its room and stands again in a room of a type its ProcTHOR weights make rare
(:func:`target_destinations`: the weight-0 types first, in an order drawn per target
from the rule's own generator, then those below the target's most weight), at most one
per room (``world/furnishing.py`` places them); only the targets move, so the objects
that usually stand beside them (the sink beside the toilet, the nightstands beside the
bed) stay where ProcTHOR put them, and both the room cue and the object cues point away
from the target. ``furnishing_source: counterfactual-target-move``.
"""

from __future__ import annotations

import numpy as np

from clue_drake.world.categories import HM3D_TARGETS

RULES = ("room-swap", "target-move")

# Pairings of the four room types into two swaps. Each moves every target with a fixed
# room (toilet, bed, couch, tv) to a room type its ProcTHOR weight gives 0. The third
# pairing (bathroom <-> living room, bedroom <-> kitchen) is left out: a 5-7.5 m^2
# bathroom rarely fits the sofa and TV a living room requires, and 2 of 12 seeds drawn
# with it (900-919, 950-961) found no valid house in 30 attempts.
ROOM_SWAP_PAIRINGS = (
    (("bathroom", "bedroom"), ("kitchen", "living room")),
    (("bathroom", "kitchen"), ("bedroom", "living room")),
)
# The counterfactual draw's own stream: numpy's SeedSequence of (seed, this).
_STREAM = 0xC0FA


def furnishing_source(rule: str) -> str:
    """The ``furnishing_source`` a house of ``rule`` records ("" = ProcTHOR's own)."""
    check_rule(rule)
    return f"counterfactual-{rule}" if rule else "procthor"


def check_rule(rule: str) -> None:
    if rule and rule not in RULES:
        raise ValueError(f"counterfactual rule: expected one of {', '.join(RULES)} (or none), got {rule!r}")


def furnished_as(rule: str, seed: int) -> dict[str, str]:
    """Room type -> the room type whose statistics furnish it, for house ``seed`` under
    ``rule``; {} for ProcTHOR's own statistics (``rule`` "" or ``target-move``)."""
    check_rule(rule)
    if rule != "room-swap":
        return {}
    rng = np.random.default_rng([int(seed), _STREAM])
    pairing = ROOM_SWAP_PAIRINGS[int(rng.integers(len(ROOM_SWAP_PAIRINGS)))]
    return {a: b for pair in pairing for a, b in (pair, pair[::-1])}


def target_destinations(rule: str, seed: int, room_types, weight) -> dict[str, list[str]]:
    """Under ``target-move``: HM3D target -> the room types of ``room_types`` (those the
    house has) its instances move to, the one to fill first leading: the types of least
    ``weight(target, room type)`` (ProcTHOR's 0/1/2), in an order drawn from house
    ``seed``'s own counterfactual generator, then the other types below the target's
    most weight, by weight (where the least ones have no space); none when every type
    has the same weight. {} for the other rules."""
    check_rule(rule)
    if rule != "target-move":
        return {}
    rng = np.random.default_rng([int(seed), _STREAM])
    types = sorted(set(room_types))
    out = {}
    for target in HM3D_TARGETS:
        w = np.array([weight(target, t) for t in types])
        tiebreak = rng.permutation(len(types))
        order = sorted(range(len(types)), key=lambda i: (w[i], tiebreak[i]))
        out[target] = [types[i] for i in order if w[i] < w.max()]
    return out
