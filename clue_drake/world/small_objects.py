"""Small objects on surfaces: the books, mugs, lamps and remotes a real detector sees on
tables, counters, shelves and desks (docs/houses.md, "Small objects on surfaces").

Not a paper section: the benchmark's houses stand in for HM3D's scans, whose surfaces
are cluttered; these objects are never ObjectNav targets, only distractors for the
detector and occluders for the camera. Every statistic is ProcTHOR's
(``receptacles.json``, ``placement-annotations.json``, ``asset-database.json`` and the
biases of its ``small_objects.py``), never the agent's knowledge.

They are drawn after the house is furnished, from a generator of their own,
``default_rng([seed, SMALL_OBJECT_STREAM])``, so the floor plan and every piece of
furniture of a seed are what they were before small objects existed. ProcTHOR's rule,
per room: each (receptacle, object type) pair with the type's room weight > 0 spawns
with chance ``p + PARENT_BIAS[receptacle] + CHILD_BIAS[type] + house bias`` (``p`` the
type's observed frequency on that receptacle type, the house bias one
``randomize_bias`` draw per house); the spawned pairs in random order, each placing 1
to ``MAX_OF_TYPE_ON_RECEPTACLE`` objects (one more while a draw is <= p). A type that is
not ``multiplePerRoom`` stops at one per room. Where ProcTHOR drops the object on the
receptacle with physics, a box of the asset's real size stands on the receptacle's top,
inside its footprint, at a quarter-turn of its yaw, clear of everything else there.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from clue_drake.world import procthor_data as pt
from clue_drake.world.categories import SMALL_OBJECT_TO_CATEGORY
from clue_drake.world.furnishing import polygons_overlap, surface_poses, type_weight
from clue_drake.world.house import House, HouseObject

if TYPE_CHECKING:
    from clue_drake.world.generator import HouseGeneratorConfig

SMALL_OBJECT_STREAM = 0x5A11  # the second word of the small objects' generator seed

# Receptacles whose box top is the surface ProcTHOR's objects stand on. Left out: seats
# with a back or headboard (chair, armchair, sofa, bed: the box top is the backrest) and
# the containers whose objects lie inside (fridge, sink, garbage can, bowls, boxes).
SURFACE_RECEPTACLES: tuple[str, ...] = ("DiningTable", "CoffeeTable", "SideTable", "Desk", "Dresser",
                                        "CounterTop", "TVStand", "ShelvingUnit", "Toilet", "Stool",
                                        "Ottoman")
_POSES = 5  # poses tried per object on its receptacle


def add_small_objects(house: House, cfg: HouseGeneratorConfig, furnished_as: dict[str, str],
                      stream: int = 0) -> list[HouseObject]:
    """The small objects of a furnished generated ``house``, drawn from
    ``default_rng([house.seed, SMALL_OBJECT_STREAM, stream])``; ``furnished_as`` maps a
    room type to the type whose statistics furnish it (counterfactual houses). Ids
    continue the house's per-category numbering."""
    rng = np.random.default_rng([int(house.seed), SMALL_OBJECT_STREAM, int(stream)])
    consts = pt.sampler_constants()
    parent_bias, child_bias = consts["PARENT_BIAS"], consts["CHILD_BIAS"]
    lower, upper, a, b = pt.small_object_house_bias()
    house_bias = lower + (upper - lower) * rng.beta(a, b)
    rec = pt.receptacle_probabilities()
    ann = pt.placement_annotations()
    counts: dict[str, int] = {}
    for o in house.objects:
        counts[o.category] = counts.get(o.category, 0) + 1
    out: list[HouseObject] = []
    for room in house.rooms:
        rtype = furnished_as.get(room.type, room.type)
        in_room = [o for o in house.objects if o.room == room.id]
        receptacles = [o for o in in_room if o.asset and pt.asset(o.asset).object_type in SURFACE_RECEPTACLES]
        pairs = []
        for r in receptacles:
            rec_type = pt.asset(r.asset).object_type
            for t, p in rec[rec_type].items():
                if t in SMALL_OBJECT_TO_CATEGORY and type_weight(t, rtype) > 0:
                    chance = (p + parent_bias["values"].get(rec_type, parent_bias["default"])
                              + child_bias["values"].get(t, child_bias["default"]) + house_bias)
                    if rng.random() <= chance:
                        pairs.append((r, t, p))
        placed = [(o.footprint().astype(np.float32), o.position[2], o.position[2] + o.size[2])
                  for o in in_room]
        types_in_room: set[str] = set()
        for k in rng.permutation(len(pairs)):
            r, t, p = pairs[k]
            n = 1
            while n < consts["MAX_OF_TYPE_ON_RECEPTACLE"] and rng.random() <= p:
                n += 1
            for _ in range(n):
                if t in types_in_room and not ann[t].multiple_per_room:
                    break
                assets = pt.assets_of_type(t)
                obj = _stand_on(r, assets[int(rng.integers(len(assets)))], rng, placed, cfg.wall_height)
                if obj is None:
                    continue
                cat = SMALL_OBJECT_TO_CATEGORY[t]
                obj.id = f"{cat.replace(' ', '_')}_{counts.get(cat, 0)}"
                counts[cat] = counts.get(cat, 0) + 1
                types_in_room.add(t)
                out.append(obj)
    return out


def _stand_on(receptacle: HouseObject, box: pt.AssetBox, rng, placed: list, wall_height: float
              ) -> HouseObject | None:
    """``box`` standing on ``receptacle``'s top inside its footprint, under the ceiling
    and clear of every box in ``placed`` that shares its height range (appended to
    ``placed`` on success); None when ``_POSES`` poses fail."""
    for xy, yaw, top in surface_poses(rng, receptacle, box, wall_height, _POSES):
        obj = HouseObject("", SMALL_OBJECT_TO_CATEGORY[box.object_type], receptacle.room,
                          [round(float(xy[0]), 4), round(float(xy[1]), 4), round(top, 4)],
                          round(math.atan2(math.sin(yaw), math.cos(yaw)), 6),
                          [round(box.width, 4), round(box.depth, 4), round(box.height, 4)], box.asset_id)
        poly = obj.footprint().astype(np.float32)
        z0, z1 = obj.position[2], obj.position[2] + obj.size[2]
        if all(not (z0 < q1 - 1e-9 and q0 < z1 - 1e-9 and polygons_overlap(poly, q)) for q, q0, q1 in placed):
            placed.append((poly, z0, z1))
            return obj
    return None
