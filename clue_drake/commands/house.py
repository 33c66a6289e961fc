"""``clue-drake house generate|check|view``: make, validate and look at house files.

``check`` prints a summary of a house file (size preset, rooms by type, objects by
category and in all, small objects on surfaces, navigable area, reachability of every
room for the Habitat agent radius, where the furniture statistics came from) and exits
1 if some room is unreachable; a file that breaks the schema fails with one line naming
the file and the field (exit 2).
"""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import replace
from pathlib import Path

from clue_drake.util.args import float_at_least, int_at_least
from clue_drake.util.text import figures_table
from clue_drake.world.counterfactual import RULES as COUNTERFACTUAL_RULES
from clue_drake.world.house import HOUSE_SIZES


def register(sub):
    p = sub.add_parser("house", help="generate, check and view house files")
    hsub = p.add_subparsers(dest="house_command", metavar="ACTION", required=True)

    g = hsub.add_parser("generate", help="generate a furnished house from a seed")
    g.add_argument("--seed", type=int_at_least(0), required=True, help="random seed (same seed, same house)")
    g.add_argument("--out", type=Path, required=True, help="output file, .json or .yaml/.yml")
    g.add_argument("--size", choices=HOUSE_SIZES, default="small",
                   help="house size preset: small (4-7 rooms, the default) or hm3d (10-18 rooms)")
    g.add_argument("--no-small-objects", dest="small_objects", action="store_false",
                   help="leave out the small objects on surfaces: the house of before they existed")
    g.add_argument("--counterfactual", choices=COUNTERFACTUAL_RULES, default="",
                   help="furnish against ProcTHOR's room statistics on purpose: room-swap furnishes "
                        "two seeded pairs of room types each as the other, target-move stands every "
                        "target in a room type ProcTHOR's weights make rare (docs/houses.md)")
    g.set_defaults(func=_generate)

    c = hsub.add_parser(
        "check", help="validate a house file and summarise it",
        description="Prints one line per figure: rooms by type, objects by category, doors, "
                    "navigable area, whether every room is reachable for the Habitat agent "
                    "radius (and each room's), where the furniture statistics came from. Exits "
                    "1 if a room is unreachable, 2 if the file breaks the schema.",
        epilog="example: clue-drake house check out/house7.json  ->  rooms_by_type.bedroom  2 "
               "... all_rooms_reachable  yes")
    c.add_argument("file", type=Path)
    c.add_argument("--json", action="store_true", help="print the summary as JSON")
    c.set_defaults(func=_check)

    v = hsub.add_parser("view", help="show a house in Meshcat (prints the URL)")
    v.add_argument("file", type=Path)
    v.add_argument("--seconds", type=float_at_least(0.0), default=60.0, help="how long to keep it shown")
    v.set_defaults(func=_view)


def _generate(args) -> int:
    from clue_drake.world.generator import generate_house, house_config
    from clue_drake.world.house import save_house

    if args.out.suffix.lower() not in (".json", ".yaml", ".yml"):
        raise ValueError(f"{args.out}: output must end in .json, .yaml or .yml")
    house = generate_house(args.seed, replace(house_config(args.size, args.counterfactual),
                                              small_objects=args.small_objects))
    save_house(house, args.out)
    print(f"wrote {args.out}: {len(house.rooms)} rooms, {len(house.objects)} objects "
          f"(seed {args.seed}, size {args.size}, furnishing {house.furnishing_source})")
    return 0


def house_summary(house) -> dict:
    """The figures ``house check`` prints, as a dict."""
    from clue_drake.world.categories import SMALL_OBJECT_CATEGORIES
    from clue_drake.world.ground_truth import GroundTruth

    gt = GroundTruth(house)
    reach = gt.room_reachability()
    return {
        "size": house.size,
        "rooms": len(house.rooms),
        "rooms_by_type": dict(sorted(Counter(r.type for r in house.rooms).items())),
        "ensuite_bathrooms": house.ensuite_bathrooms(),
        "objects": len(house.objects),
        # Small objects on surfaces (world/small_objects.py), counted in "objects" too.
        "small_objects": sum(o.category in SMALL_OBJECT_CATEGORIES for o in house.objects),
        "objects_by_category": dict(sorted(Counter(o.category for o in house.objects).items())),
        "doors": len(house.doors),
        "navigable_area_m2": round(gt.navigable_area, 3),
        "all_rooms_reachable": all(reach.values()),
        "room_reachability": reach,
        "furnishing_source": house.furnishing_source,
        "seed": house.seed,
    }


def _check(args) -> int:
    from clue_drake.world.house import load_house

    summary = {"file": str(args.file), **house_summary(load_house(args.file))}
    if args.json:
        print(json.dumps(summary, indent=1))
    else:
        print(figures_table(summary))
    return 0 if summary["all_rooms_reachable"] else 1


def _view(args) -> int:
    from clue_drake.viz.house_view import show_house  # lazily: it starts Meshcat
    from clue_drake.world.house import load_house

    show_house(load_house(args.file), seconds=args.seconds)
    return 0
