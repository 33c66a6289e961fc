"""Episode sets: deterministic from seeds, saved to a file and reloadable.

An episode is (house seed, target category present in the house, start pose on the
navigable grid, perception seed). Houses are regenerated from their seed, so an
episode file is small and self-contained.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from clue_drake.util.io import atomic_write_text
from clue_drake.world.categories import CATEGORIES, HM3D_TARGETS

EPISODES_VERSION = 1


@dataclass
class EpisodeSpec:
    episode_id: str
    house_seed: int
    target: str
    start: list[float]  # [x, y, yaw] in the world frame
    seed: int  # seeds perception noise and every other random choice in the run
    start_distance: float  # geodesic d0 to the nearest goal view point, metres


def generate_episodes(*, house_seeds, episodes_per_house: int, targets=HM3D_TARGETS,
                      seed: int = 0, min_start_distance: float = 1.5) -> list[EpisodeSpec]:
    """``episodes_per_house`` episodes in each house, cycling through ``targets`` so
    every target gets its share; starts are sampled at least ``min_start_distance``
    (geodesic) from the target's view points."""
    from clue_drake.world.generator import generate_house
    from clue_drake.world.ground_truth import GroundTruth

    rng = np.random.default_rng(seed)
    episodes = []
    k = 0
    for house_seed in house_seeds:
        house = generate_house(int(house_seed))
        gt = GroundTruth(house)
        present = [t for t in targets if house.objects_of(t)]
        for _ in range(episodes_per_house):
            target = present[k % len(present)]
            k += 1
            x, y = gt.sample_start(rng, category=target, min_distance=min_start_distance)
            yaw = float(rng.uniform(-np.pi, np.pi))
            d0 = gt.distance_to_goal((x, y), target)
            episodes.append(EpisodeSpec(
                episode_id=f"h{int(house_seed):04d}-{len(episodes):04d}-{target.replace(' ', '_')}",
                house_seed=int(house_seed), target=target,
                start=[round(float(x), 4), round(float(y), 4), round(yaw, 4)],
                seed=int(rng.integers(0, 2**31 - 1)), start_distance=round(float(d0), 4)))
    return episodes


def save_episodes(episodes: list[EpisodeSpec], path) -> None:
    atomic_write_text(path, json.dumps(
        {"version": EPISODES_VERSION, "episodes": [asdict(e) for e in episodes]}, indent=1))


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v) -> bool:
    return (_is_int(v) or isinstance(v, float)) and math.isfinite(v)


def _field_error(e: dict) -> str | None:
    """The first field of episode ``e`` whose value cannot be run, with why."""
    checks = (
        ("episode_id", isinstance(e["episode_id"], str) and e["episode_id"] != "", "a non-empty string"),
        ("house_seed", _is_int(e["house_seed"]) and e["house_seed"] >= 0, "an integer >= 0"),
        ("target", e["target"] in CATEGORIES, f"a category the houses hold ({', '.join(CATEGORIES)})"),
        ("start", isinstance(e["start"], list) and len(e["start"]) == 3
         and all(_is_number(v) for v in e["start"]), "[x, y, yaw], finite numbers"),
        ("seed", _is_int(e["seed"]) and e["seed"] >= 0, "an integer >= 0"),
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
        if not isinstance(e, dict) or set(e) != fields:
            raise ValueError(f"{path}: episodes[{i}]: expected fields {sorted(fields)}")
        if (problem := _field_error(e)) is not None:
            raise ValueError(f"{path}: episodes[{i}].{problem}")
        out.append(EpisodeSpec(**e))
    ids = [e.episode_id for e in out]
    if len(set(ids)) != len(ids):
        raise ValueError(f"{path}: episodes: duplicate episode_id")
    return out
