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
"""

from __future__ import annotations

import numpy as np

RULES = ("room-swap",)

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
    ``rule``; {} for ProcTHOR's own statistics (``rule`` "")."""
    check_rule(rule)
    if not rule:
        return {}
    rng = np.random.default_rng([int(seed), _STREAM])
    pairing = ROOM_SWAP_PAIRINGS[int(rng.integers(len(ROOM_SWAP_PAIRINGS)))]
    return {a: b for pair in pairing for a, b in (pair, pair[::-1])}
