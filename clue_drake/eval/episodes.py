"""Episode sets: deterministic from seeds, saved to a file and reloadable.

An episode is (house, target category present in the house, start pose on the
navigable grid, perception seed). The house is a generator seed and size preset
(regenerated, so an episode file is small and self-contained) or a house file
(``house_file``, e.g. a user's own or an edited house; its seed is then null). A seeded
house may be furnished by a counterfactual rule (``house_counterfactual``,
``world/counterfactual.py``); its episode ids start with "c" instead of "h".
Files written before ``house_size``/``house_file`` existed read as small seeded houses.
Starts are drawn on the navigable grid of the collision model the set is for
(``collision``: Habitat's 0.18 m disc, or the Jackal's box, which the episode build
checks against its circumscribed disc), so a ``base.collision: box`` benchmark never
starts in a cell only the disc fits; files without the field are disc sets.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from clue_drake.util.io import atomic_write_text
from clue_drake.world.categories import CATEGORIES, HM3D_TARGETS
from clue_drake.world.counterfactual import RULES as COUNTERFACTUAL_RULES
from clue_drake.world.house import HOUSE_SIZES

EPISODES_VERSION = 1


@dataclass
class EpisodeSpec:
    episode_id: str
    house_seed: int | None
    target: str
    start: list[float]  # [x, y, yaw] in the world frame
    seed: int  # seeds perception noise and every other random choice in the run
    start_distance: float  # geodesic d0 to the nearest goal view point, metres
    house_size: str = "small"  # the generator preset of house_seed
    house_file: str = ""  # a house file instead of house_seed (then house_seed is None)
    collision: str = "disc"  # the base.collision whose navigable grid the start was drawn on
    house_counterfactual: str = ""  # the generator's counterfactual rule for house_seed ("" = none)


_OPTIONAL = {"house_size": "small", "house_file": "", "collision": "disc", "house_counterfactual": ""}
COLLISIONS = ("disc", "box")


def generate_episodes(*, house_seeds=(), episodes_per_house: int, targets=HM3D_TARGETS,
                      seed: int = 0, min_start_distance: float = 1.5, size: str = "small",
                      house_files=(), collision: str = "disc", counterfactual: str = "",
                      shuffle: bool = False) -> list[EpisodeSpec]:
    """``episodes_per_house`` episodes in each house (the seeds' houses at ``size``, then
    the house files), cycling through the ``targets`` each house holds so every target
    gets its share; starts are sampled at least ``min_start_distance`` (geodesic) from
    the target's view points, on the ground truth the episode build uses for the
    ``collision`` model; a target whose view points that robot cannot reach is left
    out of its house; the seeds' houses are furnished by the ``counterfactual`` rule
    when one is named. A house holding none of ``targets`` (reachable) is a ValueError.
    ``shuffle`` lists the same episodes in an order drawn from ``seed`` (a stream of its
    own), so the first pairs a long benchmark finishes are a sample of every house."""
    from clue_drake.world.generator import generate_house, house_config
    from clue_drake.world.ground_truth import GroundTruth, GroundTruthConfig
    from clue_drake.world.house import load_house

    if collision not in COLLISIONS:
        raise ValueError(f"collision: expected one of {', '.join(COLLISIONS)}, got {collision!r}")
    if collision == "box":
        from clue_drake.systems.diff_drive import DiffDriveBaseParams

        gt_config = GroundTruthConfig(agent_radius=DiffDriveBaseParams(collision="box").circumscribed_radius)
    else:
        gt_config = GroundTruthConfig()
    rng = np.random.default_rng(seed)
    cfg = house_config(size, counterfactual)
    prefix = "c" if counterfactual else "h"
    houses = [(int(s), f"{prefix}{int(s):04d}", "", lambda s=s: generate_house(int(s), cfg))
              for s in house_seeds]
    houses += [(None, f"f{i:03d}", str(f), lambda f=f: load_house(f)) for i, f in enumerate(house_files)]
    episodes = []
    k = 0
    for house_seed, tag, house_file, make in houses:
        house = make()
        gt = GroundTruth(house, gt_config)
        # Targets the collision model can reach (a disc-valid house may hide one from the box).
        present = [t for t in targets if (gt.goal_view_mask(t) & gt.main_component).any()]
        if not present:
            raise ValueError(f"house {house_file or f'seed {house_seed}'}: holds none of the "
                             f"targets {list(targets)} where a {collision} robot reaches it")
        for _ in range(episodes_per_house):
            target = present[k % len(present)]
            k += 1
            x, y = gt.sample_start(rng, category=target, min_distance=min_start_distance)
            yaw = float(rng.uniform(-np.pi, np.pi))
            d0 = gt.distance_to_goal((x, y), target)
            episodes.append(EpisodeSpec(
                episode_id=f"{tag}-{len(episodes):04d}-{target.replace(' ', '_')}",
                house_seed=house_seed, target=target,
                start=[round(float(x), 4), round(float(y), 4), round(yaw, 4)],
                seed=int(rng.integers(0, 2**31 - 1)), start_distance=round(float(d0), 4),
                house_size=house.size if house_file else size, house_file=house_file,
                collision=collision,
                house_counterfactual="" if house_file else counterfactual))
    if shuffle:
        episodes = [episodes[i] for i in np.random.default_rng([seed, 1]).permutation(len(episodes))]
    return episodes


def save_episodes(episodes: list[EpisodeSpec], path) -> None:
    """Optional fields at their defaults are left out, so small seeded sets read as before."""
    rows = [{k: v for k, v in asdict(e).items() if _OPTIONAL.get(k, object()) != v} for e in episodes]
    atomic_write_text(path, json.dumps({"version": EPISODES_VERSION, "episodes": rows}, indent=1))


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v) -> bool:
    return (_is_int(v) or isinstance(v, float)) and math.isfinite(v)


def _field_error(e: dict) -> str | None:
    """The first field of episode ``e`` whose value cannot be run, with why."""
    checks = (
        ("episode_id", isinstance(e["episode_id"], str) and e["episode_id"] != "", "a non-empty string"),
        ("house_seed", (_is_int(e["house_seed"]) and e["house_seed"] >= 0)
         or (e["house_seed"] is None and e["house_file"] != ""),
         "an integer >= 0 (null only with a house_file)"),
        ("house_size", e["house_size"] in HOUSE_SIZES or (e["house_file"] and e["house_size"] == "custom"),
         f"one of {', '.join(HOUSE_SIZES)}"),
        ("house_file", isinstance(e["house_file"], str), "a path string"),
        ("house_counterfactual", e["house_counterfactual"] == ""
         or (e["house_counterfactual"] in COUNTERFACTUAL_RULES and not e["house_file"]),
         f"\"\" or, with a house_seed, one of {', '.join(COUNTERFACTUAL_RULES)}"),
        ("target", e["target"] in CATEGORIES, f"a category the houses hold ({', '.join(CATEGORIES)})"),
        ("start", isinstance(e["start"], list) and len(e["start"]) == 3
         and all(_is_number(v) for v in e["start"]), "[x, y, yaw], finite numbers"),
        ("seed", _is_int(e["seed"]) and e["seed"] >= 0, "an integer >= 0"),
        ("collision", e["collision"] in COLLISIONS, f"one of {', '.join(COLLISIONS)}"),
        ("start_distance", _is_number(e["start_distance"]) and e["start_distance"] >= 0,
         "a finite number >= 0"),
    )
    for name, ok, expected in checks:
        if not ok:
            return f"{name}: expected {expected}, got {e[name]!r}"
    return None


def load_episodes(path) -> list[EpisodeSpec]:
    """Reads and checks an episode file: every field of every episode is checked here,
    so a benchmark never starts on an episode it cannot run."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as e:  # ValueError: bad JSON or bad UTF-8
        raise ValueError(f"{path}: cannot read episodes: {e}") from e
    if not isinstance(data, dict) or data.get("version") != EPISODES_VERSION:
        raise ValueError(f"{path}: version: expected {EPISODES_VERSION}")
    fields = set(EpisodeSpec.__dataclass_fields__)
    out = []
    episodes = data.get("episodes")
    if not isinstance(episodes, list) or not episodes:
        raise ValueError(f"{path}: episodes: expected a non-empty list of episodes")
    for i, e in enumerate(episodes):
        if not isinstance(e, dict) or not set(fields) - set(_OPTIONAL) <= set(e) <= fields:
            raise ValueError(f"{path}: episodes[{i}]: expected fields {sorted(fields)} "
                             f"({', '.join(_OPTIONAL)} optional)")
        e = {**_OPTIONAL, **e}
        if (problem := _field_error(e)) is not None:
            raise ValueError(f"{path}: episodes[{i}].{problem}")
        out.append(EpisodeSpec(**e))
    ids = [e.episode_id for e in out]
    if len(set(ids)) != len(ids):
        raise ValueError(f"{path}: episodes: duplicate episode_id")
    return out
