"""The house generator over many seeds, and the ProcTHOR data it reads."""

import dataclasses
import hashlib
import json
import math
import statistics

import cv2
import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from clue_drake.world import procthor_data as pt
from clue_drake.world.categories import (
    HM3D_TARGETS,
    PROCTHOR_TO_CATEGORY,
    SMALL_OBJECT_CATEGORIES,
    SMALL_OBJECT_TO_CATEGORY,
)
from clue_drake.world.floor_plan import walls_from_rooms
from clue_drake.world.generator import JACKAL_CIRCUMSCRIBED_RADIUS, HouseGeneratorConfig, generate_house, house_config
from clue_drake.world.ground_truth import GroundTruth, GroundTruthConfig, supports_of
from clue_drake.world.house import House, Room
from clue_drake.world.occupancy import door_center, wall_frame, wall_pieces
from clue_drake.world.small_objects import SURFACE_RECEPTACLES

SEEDS = range(40)


HM3D_SEEDS = range(4)  # a handful in CI; `clue-drake bench houses` measures 50


@pytest.fixture(scope="module")
def houses():
    return {s: generate_house(s) for s in SEEDS}


@pytest.fixture(scope="module")
def hm3d_houses():
    return [generate_house(s, house_config("hm3d")) for s in HM3D_SEEDS]


def _each(houses):
    return [houses[s] for s in SEEDS]


# Every ProcTHOR type a generated object may come from.
ALL_TYPES = {**PROCTHOR_TO_CATEGORY, **SMALL_OBJECT_TO_CATEGORY}


def _area(a, b):
    return cv2.intersectConvexConvex(np.float32(a), np.float32(b))[0]


# ------------------------------------------------------------------ ProcTHOR data

def test_placement_weights_and_asset_boxes_are_procthors():
    ann = pt.placement_annotations()
    assert dict(ann["Chair"].room_weights) == {"Kitchen": 2, "LivingRoom": 2, "Bedroom": 2, "Bathroom": 0}
    assert ann["Toilet"].weight("Bathroom") == 2 and ann["Toilet"].weight("Kitchen") == 0
    assert ann["HousePlant"].weight("LivingRoom") == 1 and not ann["HousePlant"].on_floor
    assert ann["Painting"].on_wall and ann["Bed"].multiple_per_room
    toilet = pt.asset("Toilet_1")  # y-up: boundingBox x = width, z = depth, y = height
    assert (toilet.width, toilet.depth, toilet.height) == pytest.approx((0.52948, 0.97287, 1.03791), abs=1e-5)
    assert len(pt.assets_of_type("Sofa")) == 37
    with pytest.raises(KeyError, match="no asset 'NoSuchAsset'"):
        pt.asset("NoSuchAsset")


def test_asset_groups_and_sampler_constants():
    g = pt.asset_groups()["television-sofa"]
    assert [m.name for m in g.members] == ["TVStand", "Television", "Sofa"]
    stand, tv, sofa = g.members
    assert stand.parent is None and tv.parent == sofa.parent == stand.instance_id
    assert tv.vertical == "above" and sofa.rotation == 180 and sofa.z == pytest.approx(2.21)
    assert g.weight("LivingRoom") == 1 and g.weight("Bathroom") == 0
    c = pt.sampler_constants()
    assert c["P_W1_ASSET_SKIPPED"] == 0.8 and c["P_CHOOSE_ASSET_GROUP"] == 0.6
    assert c["PRIORITY_ASSET_TYPES"]["Bathroom"] == ["Toilet", "Sink"]
    assert c["MARGIN"]["middle"] == 0.35
    assert pt.receptacle_probabilities()["DiningTable"]["HousePlant"] == pytest.approx(15 / 84)
    # The small-object sampler's biases (ProcTHOR's defaultdicts and randomize_bias).
    assert c["PARENT_BIAS"] == {"default": 0.2, "values": {"Chair": 0, "ArmChair": 0, "Countertop": 0.2,
                                                           "ShelvingUnit": 0.4}}
    assert c["CHILD_BIAS"]["default"] == 0 and c["CHILD_BIAS"]["values"]["SprayBottle"] == 0.2
    assert c["MAX_OF_TYPE_ON_RECEPTACLE"] == 3
    assert pt.small_object_house_bias() == (-0.3, 0.1, 3.5, 1.9)


# ------------------------------------------------------------------------ plans

def test_walls_from_rooms_two_rooms_side_by_side():
    rooms = [Room("a", "kitchen", [[0, 0], [4, 0], [4, 3], [0, 3]]),
             Room("b", "bedroom", [[4, 0], [7, 0], [7, 3], [4, 3]])]
    walls = walls_from_rooms(rooms)
    assert len(walls) == 7  # 2 + 2 horizontal stretches, 3 vertical lines
    shared = [w for w in walls if "exterior" not in w.rooms]
    assert len(shared) == 1
    assert (shared[0].start, shared[0].end, shared[0].rooms) == ([4.0, 0.0], [4.0, 3.0], ["a", "b"])
    assert sum(w.length for w in walls) == pytest.approx(2 * 7 + 3 * 3)
    with pytest.raises(ValueError, match="room 'c'.*axis-aligned"):
        walls_from_rooms([Room("c", "kitchen", [[0, 0], [4, 0], [3, 3]])])


def test_floor_plans(houses):
    cfg = HouseGeneratorConfig()
    seen_types = set()
    for h in _each(houses):
        types = [r.type for r in h.rooms]
        seen_types |= set(types)
        for t in ("living room", "kitchen", "bedroom", "bathroom"):
            assert t in types
        for r in h.rooms:
            x0, y0, x1, y1 = r.bounds
            lo, hi = sorted((x1 - x0, y1 - y0))
            if r.type != "hallway":
                assert lo >= cfg.min_room_side - 1e-9 and hi / lo <= cfg.max_room_aspect + 1e-9
        assert all(w.thickness == 0.1 and w.height == 2.5 for w in h.walls)
        # Rooms tile the house rectangle.
        xmin, ymin, xmax, ymax = h.bounds
        assert sum(r.area for r in h.rooms) == pytest.approx((xmax - xmin) * (ymax - ymin))
        assert 6.0 <= xmax - xmin <= 14.0 and 6.0 <= ymax - ymin <= 14.0
    assert {"hallway", "dining room"} <= seen_types


def test_door_graph_spans_all_rooms(houses):
    for h in _each(houses):
        ids = {r.id: i for i, r in enumerate(h.rooms)}
        adj = np.zeros((len(ids), len(ids)))
        for d in h.doors:
            assert 0.9 <= d.width <= 1.0
            w = h.wall(d.wall)
            assert d.rooms == w.rooms and "exterior" not in d.rooms
            adj[ids[d.rooms[0]], ids[d.rooms[1]]] = 1
            # At least 0.3 m of wall on each side of the opening.
            assert d.offset - d.width / 2 >= 0.3 - 1e-9 and d.offset + d.width / 2 <= w.length - 0.3 + 1e-9
        assert connected_components(csr_matrix(adj), directed=False)[0] == 1
        for r in h.rooms:
            if r.type == "bathroom":
                doors = [d for d in h.doors if r.id in d.rooms]
                assert len(doors) == 1
                other = h.room(next(x for x in doors[0].rooms if x != r.id))
                assert other.type not in ("kitchen", "dining room")


# ---------------------------------------------------------------------- furniture

def test_every_room_reachable_and_every_target_present(houses):
    for h in _each(houses):
        gt = GroundTruth(h)
        assert all(gt.room_reachability().values())
        start = gt.spec.cell_to_world(*[a[0] for a in np.nonzero(gt.main_component)])
        for cat in HM3D_TARGETS:
            assert h.objects_of(cat), cat
            assert math.isfinite(gt.distance_to_goal(start, cat)), cat


def test_no_object_overlaps_an_object_a_wall_or_a_door(houses):
    _assert_no_overlaps(_each(houses))


def _assert_no_overlaps(house_list):
    cfg = HouseGeneratorConfig()
    for h in house_list:
        walls = [p.polygon() for p in wall_pieces(h)]
        zones = []
        for d in h.doors:
            _, u, n = wall_frame(h.wall(d.wall))
            c, a, b = door_center(h, d), d.width / 2, cfg.door_clearance
            zones.append(np.array([c - a * u - b * n, c + a * u - b * n,
                                   c + a * u + b * n, c - a * u + b * n]))
        objs = h.objects
        fps = [o.footprint() for o in objs]
        for i, o in enumerate(objs):
            for w in walls:
                assert _area(fps[i], w) < 1e-6, (h.seed, o.id)
            for z in zones:
                assert _area(fps[i], z) < 1e-6, (h.seed, o.id)
            for j in range(i + 1, len(objs)):
                p = objs[j]
                vertical = (o.position[2] < p.position[2] + p.size[2] - 1e-9
                            and p.position[2] < o.position[2] + o.size[2] - 1e-9)
                if vertical:
                    assert _area(fps[i], fps[j]) < 1e-6, (h.seed, o.id, p.id)


def test_objects_inside_their_room_with_real_asset_sizes(houses):
    for h in _each(houses):
        assert h.furnishing_source == "procthor"
        for o in h.objects:
            x0, y0, x1, y1 = h.room(o.room).bounds
            fp = o.footprint()
            assert fp[:, 0].min() >= x0 + 0.05 - 1e-6 and fp[:, 0].max() <= x1 - 0.05 + 1e-6, (h.seed, o.id)
            assert fp[:, 1].min() >= y0 + 0.05 - 1e-6 and fp[:, 1].max() <= y1 - 0.05 + 1e-6, (h.seed, o.id)
            a = pt.asset(o.asset)
            assert ALL_TYPES[a.object_type] == o.category
            assert o.size == [round(a.width, 4), round(a.depth, 4), round(a.height, 4)]
            assert o.position[2] + o.size[2] <= 2.5


def test_tvs_stand_on_stands_pictures_hang_and_small_objects_sit_on_tables(houses):
    pictures = []
    for h in _each(houses):
        for o in h.objects:
            if o.category == "tv":
                stands = supports_of(h, o)
                assert [s.category for s in stands] == ["tv stand"]
                assert o.position[2] == pytest.approx(stands[0].position[2] + stands[0].size[2])
            elif o.category == "picture":
                assert o.size[1] < 0.05 and 0.0 < o.position[2] and o.position[2] + o.size[2] <= 2.5
                pictures.append(o.position[2] + o.size[2] / 2)
            elif o.category in ("vase", "laptop", "microwave") or o.category in SMALL_OBJECT_CATEGORIES:
                assert o.position[2] > 0 and len(supports_of(h, o)) == 1
            elif o.position[2] > 0:
                assert o.category == "potted plant" and len(supports_of(h, o)) == 1
    # ProcTHOR's Beta(12, 12) centre heights: 1.25 m on a bare 2.5 m wall, higher above
    # furniture (the range starts at the top of what stands below).
    assert 1.1 < statistics.median(pictures) < 1.8 and min(pictures) > 0.3


def test_same_seed_same_house_different_seeds_differ(houses):
    assert generate_house(3).to_dict() == houses[3].to_dict()
    assert houses[3].to_dict() != houses[4].to_dict()
    with pytest.raises(ValueError, match="seed must be a non-negative integer"):
        generate_house(-1)


def test_config_loads_from_yaml_and_bad_values_are_named():
    from pydrake.common.yaml import yaml_load_typed

    cfg = yaml_load_typed(schema=HouseGeneratorConfig, data="p_hallway: 1.0\np_dining_room: 0.0\n")
    types = [r.type for r in generate_house(2, cfg).rooms]
    assert "hallway" in types and "dining room" not in types
    with pytest.raises(ValueError, match=r"HouseGeneratorConfig.p_hallway: expected a probability"):
        generate_house(0, HouseGeneratorConfig(p_hallway=1.5))
    with pytest.raises(ValueError, match=r"HouseGeneratorConfig.bathroom_area: expected \[low, high\]"):
        generate_house(0, HouseGeneratorConfig(bathroom_area=[7.0, 5.0]))
    with pytest.raises(ValueError, match=r"HouseGeneratorConfig.small_objects: expected true or false, got 'no'"):
        generate_house(0, HouseGeneratorConfig(small_objects="no"))
    bare = yaml_load_typed(schema=HouseGeneratorConfig, data="small_objects: false\n")
    assert not any(o.category in SMALL_OBJECT_CATEGORIES for o in generate_house(2, bare).objects)


# ---------------------------------------------------------------------- sizes

def test_small_houses_are_those_of_before_the_size_presets():
    """The committed benchmarks regenerate small houses from their seeds: these digests
    are of the houses generated before the hm3d preset existed."""
    before = {0: "c51f71df3416d0f6", 1: "3821043c32fd5cfd", 7: "4bf8084995bb9a2b"}
    for seed, digest in before.items():
        house = generate_house(seed, dataclasses.replace(HouseGeneratorConfig(), small_objects=False))
        assert "size" not in house.to_dict() and house.size == "small"
        assert _digest(house) == digest, seed


def _digest(house) -> str:
    return hashlib.sha256(json.dumps(house.to_dict(), sort_keys=True).encode()).hexdigest()[:16]


# ------------------------------------------------------------- small objects

# Digests of houses generated before small objects existed (commit db9464d).
_BEFORE_SMALL_OBJECTS = {("small", 0): "c51f71df3416d0f6", ("small", 7): "4bf8084995bb9a2b",
                         ("hm3d", 0): "b7946eb133c9ba6e", ("hm3d", 1): "6cec67e979fe49b2"}


def test_small_objects_leave_the_floor_plan_and_furniture_as_before():
    for (size, seed), digest in _BEFORE_SMALL_OBJECTS.items():
        cfg = house_config(size)
        bare = generate_house(seed, dataclasses.replace(cfg, small_objects=False))
        assert _digest(bare) == digest, (size, seed)
        full = generate_house(seed, cfg)
        furniture = [o for o in full.objects if o.category not in SMALL_OBJECT_CATEGORIES]
        assert furniture == bare.objects and len(full.objects) > len(bare.objects), (size, seed)
        assert (full.rooms, full.walls, full.doors) == (bare.rooms, bare.walls, bare.doors)


def _small_objects(h):
    return [o for o in h.objects if o.category in SMALL_OBJECT_CATEGORIES]


def test_small_objects_stand_on_a_surface_top_inside_its_footprint(houses, hm3d_houses):
    n = 0
    for h in _each(houses) + hm3d_houses:
        for o in _small_objects(h):
            n += 1
            assert o.position[2] > 0.1, (h.seed, o.id)  # never on the floor
            (support,) = supports_of(h, o)
            assert pt.asset(support.asset).object_type in SURFACE_RECEPTACLES, (h.seed, o.id)
            assert support.room == o.room
            assert o.position[2] == pytest.approx(support.position[2] + support.size[2], abs=1e-4)
            # Every corner inside the support's top, in the support's own frame.
            c, s_ = math.cos(support.yaw), math.sin(support.yaw)
            rel = o.footprint() - support.position[:2]
            local = rel @ np.array([[c, -s_], [s_, c]])
            assert (np.abs(local) <= np.array(support.size[:2]) / 2 + 1e-4).all(), (h.seed, o.id)
            # A quarter-turn of the support's yaw.
            turns = (o.yaw - support.yaw) / (math.pi / 2)
            assert abs(turns - round(turns)) < 1e-4, (h.seed, o.id)
    # ProcTHOR's receptacles.json clutters surfaces: dozens per house on average.
    assert n / (len(SEEDS) + len(hm3d_houses)) > 20


def test_small_objects_are_seeded_and_hm3d_generation_is_deterministic(houses, hm3d_houses):
    assert _small_objects(generate_house(3)) == _small_objects(houses[3])
    assert _small_objects(houses[3]) != _small_objects(houses[4])
    again = generate_house(HM3D_SEEDS[1], house_config("hm3d"))
    assert again.to_dict() == hm3d_houses[1].to_dict()
    kinds = {o.category for h in _each(houses) + hm3d_houses for o in _small_objects(h)}
    assert {"book", "table lamp", "remote control", "toilet paper", "plate"} <= kinds


def test_a_small_object_draw_that_hides_a_target_is_drawn_again(monkeypatch):
    """Small objects may occlude at camera height; a draw after which some target has no
    reachable view point is replaced by the next stream's, and after three by none."""
    from clue_drake.world import generator

    streams = []
    real_add = generator.add_small_objects

    def add(house, cfg, furnished_as, stream=0):
        streams.append(stream)
        return real_add(house, cfg, furnished_as, stream)

    real_valid = generator._valid
    monkeypatch.setattr(generator, "add_small_objects", add)
    # The first small-object draw "fails": stream 1's objects are kept.
    monkeypatch.setattr(generator, "_valid", lambda h, c: real_valid(h, c) and (
        not _small_objects(h) or streams[-1] >= 1))
    house = generate_house(7)
    assert streams == [0, 1] and _small_objects(house)
    # Every draw fails: the house keeps its furniture only.
    streams.clear()
    monkeypatch.setattr(generator, "_valid", lambda h, c: real_valid(h, c) and not _small_objects(h))
    house = generate_house(7)
    assert streams == [0, 1, 2] and not _small_objects(house)
    assert _digest(house) == _BEFORE_SMALL_OBJECTS[("small", 7)]


def test_hm3d_houses_rooms_doors_and_jackal_reachability(hm3d_houses):
    cfg = house_config("hm3d")
    ensuite = shared = 0
    for h in hm3d_houses:
        assert h.size == "hm3d" and h.to_dict()["size"] == "hm3d"
        assert House.from_dict(h.to_dict()) == h  # the load-time geometry validator passes
        types = [r.type for r in h.rooms]
        assert 10 <= len(h.rooms) <= 18
        assert types.count("bedroom") >= 4 and types.count("bathroom") >= 2 and "hallway" in types
        assert {"living room", "kitchen", "dining room"} <= set(types)
        xmin, ymin, xmax, ymax = h.bounds
        assert sum(r.area for r in h.rooms) == pytest.approx((xmax - xmin) * (ymax - ymin))
        for r in h.rooms:
            x0, y0, x1, y1 = r.bounds
            lo, hi = sorted((x1 - x0, y1 - y0))
            if r.type != "hallway":
                assert lo >= 1.8 - 1e-9 and hi / lo <= cfg.max_room_aspect + 1e-9, (h.seed, r.id)
        for r in h.rooms:
            if r.type == "bathroom":
                doors = [d for d in h.doors if r.id in d.rooms]
                assert len(doors) == 1, (h.seed, r.id)
                other = h.room(next(x for x in doors[0].rooms if x != r.id)).type
                ensuite += other == "bedroom"
                shared += other != "bedroom"
        # Every room reachable for the Jackal turning on the spot (its circumscribed
        # disc), every target present reachable, and some target absent somewhere.
        gt = GroundTruth(h, GroundTruthConfig(agent_radius=JACKAL_CIRCUMSCRIBED_RADIUS))
        assert all(gt.room_reachability().values()), h.seed
        start = gt.spec.cell_to_world(*[a[0] for a in np.nonzero(gt.main_component)])
        for cat in HM3D_TARGETS:
            if h.objects_of(cat):
                assert math.isfinite(gt.distance_to_goal(start, cat)), (h.seed, cat)
        assert GroundTruth(h).navigable_area > 80.0
    assert ensuite >= 2 and shared >= 2


def test_hm3d_houses_no_overlaps_and_objects_from_procthor(hm3d_houses):
    _assert_no_overlaps(hm3d_houses)
    for h in hm3d_houses:
        assert h.furnishing_source == "procthor" and len(h.objects) >= 70
        assert all(ALL_TYPES[pt.asset(o.asset).object_type] == o.category for o in h.objects)
        desks = [o for o in h.objects if o.category == "desk"]
        for r in h.rooms:
            if r.type == "office":  # furnished as min(bedroom, living room): a desk, no bed
                assert any(o.room == r.id for o in desks)
                assert not any(o.room == r.id and o.category == "bed" for o in h.objects)


def test_targets_not_forced_at_hm3d_size():
    """Small houses get a chair and a plant added if the draws gave none; hm3d houses
    keep what ProcTHOR's weights drew. With priority furniture only (no floor-object
    draws), seed 1 draws no potted plant at hm3d size, and gets one added at small."""
    def sparse(size):
        return dataclasses.replace(house_config(size), max_floor_objects=[0], max_floor_objects_weights=[1.0])

    assert not generate_house(1, sparse("hm3d")).objects_of("potted plant")
    assert generate_house(1, sparse("small")).objects_of("potted plant")
    with pytest.raises(ValueError, match="house size: expected one of small, hm3d, got 'huge'"):
        house_config("huge")
    with pytest.raises(ValueError, match=r"HouseGeneratorConfig.size: expected one of small, hm3d"):
        generate_house(0, HouseGeneratorConfig(size="huge"))
