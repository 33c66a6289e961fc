"""``clue-drake bench houses``: the distribution of generated houses at one size preset
beside ``small`` over the same seeds (docs/houses.md, "Sizes").

Per size: rooms (in all and by type), navigable area for Habitat's 0.18 m disc, objects
(in all, small objects on surfaces, and the furnisher's own standing on other objects),
which targets the houses hold, houses redrawn (by cause, see ``generate_house``),
generation time (mean, median, p90, max; after one untimed warm-up house, so loading
ProcTHOR's databases is not counted), the geodesic start-to-goal distance of
``--per-house`` generated episodes per house (mean, p90), and the render time per
640x480 depth + label frame in the first ``--render-houses`` houses, both sizes timed
in the same run.
"""

from __future__ import annotations

import statistics
import time
from collections import Counter

import numpy as np

from clue_drake.util.args import int_at_least
from clue_drake.world.house import HOUSE_SIZES


def add_arguments(parser) -> None:
    parser.add_argument("--size", choices=HOUSE_SIZES, default="hm3d", help="size measured beside small")
    parser.add_argument("--seeds", type=int_at_least(1), default=50, help="houses per size: seeds 0..N-1")
    parser.add_argument("--per-house", type=int_at_least(1), default=2, help="episodes drawn per house")
    parser.add_argument("--render-houses", type=int_at_least(0), default=3,
                        help="houses per size whose render time is measured (0: none)")
    parser.add_argument("--frames", type=int_at_least(1), default=10, help="timed frames per house")


def _stats(values) -> dict:
    v = np.asarray(values, float)
    return {"mean": round(float(v.mean()), 2), "min": round(float(v.min()), 2),
            "p10": round(float(np.percentile(v, 10)), 2), "p90": round(float(np.percentile(v, 90)), 2),
            "max": round(float(v.max()), 2)}


def measure_size(size: str, seeds, *, per_house: int, render_houses: int, frames: int) -> dict:
    """The figures of one size preset over ``seeds``."""
    from clue_drake.bench.render import render_times
    from clue_drake.eval.episodes import generate_episodes
    from clue_drake.world.categories import HM3D_TARGETS, SMALL_OBJECT_CATEGORIES
    from clue_drake.world.generator import generate_house, house_config
    from clue_drake.world.ground_truth import GroundTruth

    cfg = house_config(size)
    generate_house(max(seeds) + 1, cfg)  # a warm-up house: ProcTHOR's databases load once, untimed
    redraws: dict[str, int] = {}
    rows, times, render_ms = [], [], []
    for s in seeds:
        before = sum(redraws.values())
        t = time.perf_counter()
        house = generate_house(s, cfg, redraws)
        times.append(time.perf_counter() - t)
        rows.append({
            "rooms": len(house.rooms), "types": Counter(r.type for r in house.rooms),
            "ensuite": house.ensuite_bathrooms(),
            "navigable": GroundTruth(house).navigable_area, "objects": len(house.objects),
            "small": sum(o.category in SMALL_OBJECT_CATEGORIES for o in house.objects),
            "on_objects": sum(o.position[2] > 0 and o.category != "picture"
                              and o.category not in SMALL_OBJECT_CATEGORIES for o in house.objects),
            "targets": {c for c in HM3D_TARGETS if house.objects_of(c)},
            "redrawn": sum(redraws.values()) > before})
        if len(render_ms) < render_houses:
            r = render_times(house, frames=frames, seed=s, warmup=2)
            render_ms.extend(e["depth_label_median_ms"] for e in r["engines"].values())
    episodes = generate_episodes(house_seeds=seeds, episodes_per_house=per_house, size=size)
    types = sorted({t for r in rows for t in r["types"]})
    return {
        "houses": len(rows),
        "rooms": _stats([r["rooms"] for r in rows]),
        "rooms_by_type_mean": {t: round(statistics.mean(r["types"][t] for r in rows), 2) for t in types},
        "ensuite_bathrooms_mean": round(statistics.mean(r["ensuite"] for r in rows), 2),
        "navigable_area_m2": _stats([r["navigable"] for r in rows]),
        "objects": _stats([r["objects"] for r in rows]),
        "small_objects": _stats([r["small"] for r in rows]),
        "objects_on_objects": _stats([r["on_objects"] for r in rows]),
        "houses_with_target": {c: sum(c in r["targets"] for r in rows) for c in HM3D_TARGETS},
        "houses_redrawn": sum(r["redrawn"] for r in rows),
        "redraws_by_cause": dict(sorted(redraws.items())),
        "generation_s": {"mean": round(statistics.mean(times), 3), "median": round(statistics.median(times), 3),
                         "p90": round(float(np.percentile(times, 90)), 3), "max": round(max(times), 3)},
        "episodes": len(episodes),
        "start_distance_m": {"mean": round(statistics.mean(e.start_distance for e in episodes), 2),
                             "p90": round(float(np.percentile([e.start_distance for e in episodes], 90)), 2)},
        "render_depth_label_ms_median": round(statistics.median(render_ms), 2) if render_ms else None,
    }


def run(args) -> dict:
    seeds = list(range(args.seeds))
    figures = {"seeds": f"0-{args.seeds - 1}"}
    for size in dict.fromkeys(("small", args.size)):  # small first: the reference
        figures[size] = measure_size(size, seeds, per_house=args.per_house,
                                     render_houses=args.render_houses, frames=args.frames)
    return figures
