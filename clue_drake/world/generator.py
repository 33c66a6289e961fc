"""Procedural houses furnished from ProcTHOR's statistics (the benchmark's worlds).

Not a paper section: CLUE is evaluated on HM3D, which we cannot ship, so the benchmark
runs in generated houses instead. The furnishing statistics come only from ProcTHOR's
databases (``procthor_data``), never from the agent's knowledge (docs/architecture.md,
"Honest evaluation").

One seed gives one house, bit for bit (``numpy.random.default_rng(seed)``), in two
parts that draw from the same generator in turn:

1. The floor plan (``world/floor_plan.py``): rooms cut from the house rectangle, walls
   along every room edge, doors on a spanning tree of the rooms.
2. The furniture (``world/furnishing.py``): a simplified ProcTHOR sampler, room by
   room, with every HM3D target present.

Small objects on surfaces (``world/small_objects.py``) come last, from a generator of
their own, so they move nothing of the above.

The house is kept only if every room is reachable from the main navigable component
and every target has a reachable goal view point (``GroundTruth``); else the
furnishing is drawn again.

docs/houses.md describes every rule and where each number comes from.
"""

# No `from __future__ import annotations`: yaml_load_typed needs real field types.

from dataclasses import dataclass, field, replace

import numpy as np

from clue_drake.world import counterfactual as counterfactual_module
from clue_drake.world.categories import HM3D_TARGETS
from clue_drake.world.floor_plan import floor_plan
from clue_drake.world.furnishing import category_weight, furnish
from clue_drake.world.ground_truth import GroundTruth, GroundTruthConfig
from clue_drake.world.house import HOUSE_SIZES, House
from clue_drake.world.small_objects import add_small_objects


@dataclass
class HouseGeneratorConfig:
    """Parameters of :func:`generate_house`. Ranges are [low, high], drawn uniformly.
    :func:`house_config` gives the size presets; the defaults are ``small``."""

    size: str = "small"  # "small" (4-7 rooms) or "hm3d" (10-18 rooms, HM3D-scale)

    living_room_area: list[float] = field(default_factory=lambda: [20.0, 30.0])  # m^2, ~5x5 m
    kitchen_area: list[float] = field(default_factory=lambda: [9.0, 15.0])  # m^2
    bedroom_area: list[float] = field(default_factory=lambda: [11.0, 17.0])  # m^2
    bathroom_area: list[float] = field(default_factory=lambda: [5.0, 7.5])  # m^2, ~2.5x2.5 m
    dining_room_area: list[float] = field(default_factory=lambda: [9.0, 14.0])  # m^2
    p_second_bedroom: float = 0.5
    p_dining_room: float = 0.4
    p_hallway: float = 0.4  # a corridor strip between public and private rooms
    hallway_width: list[float] = field(default_factory=lambda: [1.2, 1.5])  # m
    house_aspect: list[float] = field(default_factory=lambda: [0.75, 1.33])  # width/depth
    min_room_side: float = 2.0  # m
    max_room_aspect: float = 2.0  # longer/shorter side of a room (hallways exempt)
    wall_thickness: float = 0.1  # m
    wall_height: float = 2.5  # m
    door_width: list[float] = field(default_factory=lambda: [0.9, 1.0])  # m
    door_height: float = 2.1  # m
    door_corner_margin: float = 0.3  # min distance from a door opening to a wall end (m)
    door_clearance: float = 0.8  # depth of the object-free zone on each side of a door (m)
    p_extra_door: float = 0.5  # per extra wall between two public rooms
    # ProcTHOR's SamplingVars.max_floor_objects: population and weights (procthor/utils/types.py).
    max_floor_objects: list[int] = field(default_factory=lambda: [1, 4, 5, 6, 7])
    max_floor_objects_weights: list[float] = field(
        default_factory=lambda: [1 / 200, 1 / 100, 1 / 50, 1 / 10, 173 / 200])
    # L-shaped counters have a bounding box far larger than the counter: skip deeper ones.
    max_counter_depth: float = 0.8  # m
    placement_tries: int = 25  # poses tried per object or group
    # The hm3d preset's room list (world/floor_plan.py, _draw_hm3d_units); unused at small.
    bedrooms: list[int] = field(default_factory=lambda: [3, 5])
    p_ensuite: float = 0.5  # per bedroom after the first, which always has one
    shared_bathrooms: list[int] = field(default_factory=lambda: [1, 2])
    p_office: float = 0.6
    p_laundry: float = 0.5
    office_area: list[float] = field(default_factory=lambda: [9.0, 14.0])  # m^2
    laundry_area: list[float] = field(default_factory=lambda: [4.5, 7.0])  # m^2
    room_count: list[int] = field(default_factory=lambda: [10, 18])  # hallway included
    agent_radius: float = 0.18  # r: the robot disc every room must stay reachable for (m)
    max_attempts: int = 30  # furnishings drawn before giving up on a seed
    counterfactual: str = ""  # a rule of world/counterfactual.py ("" = ProcTHOR's statistics)
    # Small objects on surfaces (world/small_objects.py), from their own random stream:
    # False gives the houses of before they existed, bit for bit.
    small_objects: bool = True


# Half the diagonal of the Jackal's 0.420 x 0.310 m chassis box (models/jackal.sdf),
# rounded up: a disc this wide fits wherever the Jackal can turn on the spot.
JACKAL_CIRCUMSCRIBED_RADIUS = 0.27


def house_config(size: str = "small", counterfactual: str = "") -> HouseGeneratorConfig:
    """The generator preset for a house size (docs/houses.md, "Sizes"), furnished by a
    ``counterfactual`` rule when one is named (world/counterfactual.py)."""
    counterfactual_module.check_rule(counterfactual)
    return replace(_size_config(size), counterfactual=counterfactual)


def _size_config(size: str) -> HouseGeneratorConfig:
    if size == "small":
        return HouseGeneratorConfig()
    if size == "hm3d":
        # Rooms about HM3D's (docs/houses.md): larger rooms, always a corridor with
        # rooms on both sides of a longer house; bathrooms down to 1.8 m wide and rooms
        # up to 2.5 times as long as wide, as real ones are (else most plans fail); every
        # room reachable for the Jackal turning on the spot, not only Habitat's disc.
        return HouseGeneratorConfig(
            size="hm3d", living_room_area=[40.0, 60.0], kitchen_area=[15.0, 24.0],
            bedroom_area=[15.0, 24.0], bathroom_area=[5.0, 8.0], dining_room_area=[15.0, 22.0],
            office_area=[10.0, 16.0], bedrooms=[4, 6], p_hallway=1.0, house_aspect=[1.3, 1.8],
            min_room_side=1.8, max_room_aspect=2.5, agent_radius=JACKAL_CIRCUMSCRIBED_RADIUS)
    raise ValueError(f"house size: expected one of {', '.join(HOUSE_SIZES)}, got {size!r}")


def _check_config(cfg: HouseGeneratorConfig) -> None:
    """Raise ValueError naming the first bad field (YAML loading sets fields after
    construction, so the consumer checks)."""
    def bad(name, msg):
        raise ValueError(f"HouseGeneratorConfig.{name}: {msg}, got {getattr(cfg, name)!r}")

    if cfg.size not in HOUSE_SIZES:
        bad("size", f"expected one of {', '.join(HOUSE_SIZES)}")
    for name in ("living_room_area", "kitchen_area", "bedroom_area", "bathroom_area",
                 "dining_room_area", "office_area", "laundry_area", "hallway_width",
                 "house_aspect", "door_width"):
        v = getattr(cfg, name)
        if len(v) != 2 or not 0 < v[0] <= v[1]:
            bad(name, "expected [low, high] with 0 < low <= high")
    for name in ("bedrooms", "shared_bathrooms", "room_count"):
        v = getattr(cfg, name)
        if len(v) != 2 or not 1 <= v[0] <= v[1]:
            bad(name, "expected [low, high] integers with 1 <= low <= high")
    for name in ("p_second_bedroom", "p_dining_room", "p_hallway", "p_extra_door",
                 "p_ensuite", "p_office", "p_laundry"):
        if not 0.0 <= getattr(cfg, name) <= 1.0:
            bad(name, "expected a probability in [0, 1]")
    for name in ("min_room_side", "wall_thickness", "wall_height", "door_height",
                 "door_clearance", "max_counter_depth", "agent_radius"):
        if not getattr(cfg, name) > 0:
            bad(name, "must be > 0")
    if cfg.max_room_aspect < 1:
        bad("max_room_aspect", "must be >= 1")
    if (len(cfg.max_floor_objects) != len(cfg.max_floor_objects_weights) or not cfg.max_floor_objects
            or min(cfg.max_floor_objects) < 0 or min(cfg.max_floor_objects_weights) < 0
            or sum(cfg.max_floor_objects_weights) <= 0):
        bad("max_floor_objects_weights", "expected one weight >= 0 per max_floor_objects value, not all 0")
    try:
        counterfactual_module.check_rule(cfg.counterfactual)
    except ValueError as e:
        bad("counterfactual", str(e))
    if not isinstance(cfg.small_objects, bool):
        bad("small_objects", "expected true or false")
    if cfg.placement_tries < 1 or cfg.max_attempts < 1:
        bad("max_attempts" if cfg.max_attempts < 1 else "placement_tries", "must be >= 1")


def _valid(house: House, cfg) -> bool:
    """Every room reachable; every target present has a reachable view point (small
    houses hold every target, hm3d houses those their furnishing drew, at least one)."""
    gt = GroundTruth(house, GroundTruthConfig(agent_radius=cfg.agent_radius))
    if not all(gt.room_reachability().values()):
        return False
    present = [cat for cat in HM3D_TARGETS if house.objects_of(cat)]
    return bool(present) and all(
        any((gt.instance_view_mask(o) & gt.main_component).any() for o in house.objects_of(cat))
        for cat in present)


# Small-object draws tried (streams 0, 1, ...) before a house keeps none: a lamp on a
# nightstand can hide a target's last view point at camera height.
_SMALL_OBJECT_DRAWS = 3


def _with_small_objects(house: House, cfg, furnished_as: dict[str, str]) -> House:
    """``house`` with its small objects, the first draw that keeps it valid."""
    furniture = house.objects
    for stream in range(_SMALL_OBJECT_DRAWS):
        small = add_small_objects(house, cfg, furnished_as, stream)
        house.objects = furniture + small
        if _valid(house, cfg):
            return house
        house.objects = furniture
    return house


def generate_house(seed: int, config: HouseGeneratorConfig = HouseGeneratorConfig(),
                   redraws: dict | None = None) -> House:
    """A furnished house, the same for the same ``seed`` and ``config``. ``redraws``, if
    given, counts the redrawn houses by cause: "furnishing" (a room's required
    furniture did not fit) and "passability" (a room or a target unreachable for
    ``agent_radius``)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"generate_house: seed must be a non-negative integer, got {seed!r}")
    _check_config(config)
    rng = np.random.default_rng(int(seed))
    furnished_as = counterfactual_module.furnished_as(config.counterfactual, int(seed))
    source = counterfactual_module.furnishing_source(config.counterfactual)
    for _ in range(config.max_attempts):
        rooms, walls, doors = floor_plan(rng, config)
        house = House(rooms, walls, doors, [], seed=int(seed), furnishing_source=source, size=config.size)
        destinations = counterfactual_module.target_destinations(
            config.counterfactual, int(seed), [r.type for r in rooms], category_weight)
        objects = furnish(house, rng, config, furnished_as, destinations)
        if objects is not None:
            house.objects = objects
            if _valid(house, config):
                return _with_small_objects(house, config, furnished_as) if config.small_objects else house
        if redraws is not None:
            cause = "furnishing" if objects is None else "passability"
            redraws[cause] = redraws.get(cause, 0) + 1
    raise RuntimeError(f"generate_house(seed={seed}): no valid house in {config.max_attempts} attempts")
