"""The furniture of a generated house, a simplified ProcTHOR sampler (world/generator.py
says how a house is drawn; docs/houses.md gives every rule and number).

Room by room: first the room type's ``PRIORITY_ASSET_TYPES``; then up to
``max_floor_objects`` draws that pick a semantic asset group with probability
``P_CHOOSE_ASSET_GROUP``, else a standalone floor type with a weight > 0 for the room
(weight-1 types dropped with ``P_W1_ASSET_SKIPPED``). Sizes are real asset bounding
boxes; groups are laid out by ProcTHOR's own anchor rules. Objects go against a wall
(edge/corner, facing into the room) or in the middle, never overlapping walls, each
other (with ProcTHOR's ``MARGIN``) or a door's clearance zone, and only if the room's
doors stay connected for a disc robot of ``agent_radius``. Small objects (plants,
vases, laptops, microwaves) stand on receptacles with ProcTHOR's observed frequency
(``receptacles.json``); pictures hang on walls at ProcTHOR's heights. Every house holds
each HM3D target: chair and potted plant are added where ProcTHOR's weight for them is
> 0 if the draws gave none.

The statistics come only from ProcTHOR's databases (``procthor_data``), never from the
agent's knowledge (docs/architecture.md, "Honest evaluation").
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np

from clue_drake.world import procthor_data as pt
from clue_drake.world.categories import PROCTHOR_TO_CATEGORY
from clue_drake.world.floor_plan import room_rect
from clue_drake.world.house import House, HouseObject, Room
from clue_drake.world.occupancy import door_center, fill_polygons, house_grid, rasterize_walls, wall_frame

if TYPE_CHECKING:
    from clue_drake.world.generator import HouseGeneratorConfig

GAP = 0.01  # clearance kept between touching boxes (m), so overlaps are never ambiguous


def furnish(house: House, rng, cfg: HouseGeneratorConfig,
            furnished_as: dict[str, str] | None = None,
            target_destinations: dict[str, list[str]] | None = None) -> list[HouseObject] | None:
    """The objects of ``house``'s rooms, drawn from ``rng``; None when a room or a
    target could not be placed (the caller draws the furnishing again).
    ``furnished_as`` maps a room type to the one whose statistics furnish it, and
    ``target_destinations`` a target to the room types it moves to, first choice first
    (counterfactual houses, ``world/counterfactual.py``); unlisted types are their own,
    unlisted targets stay."""
    hf = _HouseFurnisher(house, rng, cfg, furnished_as or {})
    furnishers = [_RoomFurnisher(hf, r) for r in house.rooms]
    if not all(_furnish_room(rf, house) for rf in furnishers):
        return None
    if cfg.size == "small" and not (_ensure_target(hf, furnishers, "chair", "Chair")
                                    and _ensure_target(hf, furnishers, "potted plant", "HousePlant")):
        return None  # hm3d houses keep the targets their draws gave, as ProcTHOR's weights make them
    # The largest targets first, so the chairs do not take the last room a bed fits in.
    for target in sorted(target_destinations or {}, key=_MOVE_ORDER.index):
        _move_target(hf, furnishers, house, target, target_destinations[target])
    return hf.objects


_MOVE_ORDER = ("bed", "couch", "tv", "toilet", "chair", "potted plant")
# A moved target looks for space in a room already furnished: more poses than a new one.
_MOVE_TRIES = 4
_MOVE_CLEARED = 2  # floor objects a moved target may stand in place of, per room


def category_weight(category: str, room_type: str) -> int:
    """ProcTHOR's 0/1/2 weight of our ``category`` for a room type: the most any of its
    ProcTHOR types gets there, standing alone or in an asset group."""
    types = [t for t, c in PROCTHOR_TO_CATEGORY.items() if c == category]
    groups = [g for g in pt.asset_groups().values() if set(types) & set(g.object_types)]
    return max([type_weight(t, room_type) for t in types] + [_group_weight(g, room_type) for g in groups])


@dataclass
class _Member:
    """One object of a placeable, in the placeable's frame (front = +y)."""

    ptype: str
    asset: pt.AssetBox
    xy: np.ndarray
    yaw: float
    z: float

    def footprint(self) -> np.ndarray:
        w, d = self.asset.width / 2, self.asset.depth / 2
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        local = np.array([[-w, -d], [w, -d], [w, d], [-w, d]])
        return local @ np.array([[c, -s], [s, c]]).T + self.xy


@dataclass
class _Placeable:
    """A standalone asset or a laid-out asset group, placed as one rigid unit."""

    members: list[_Member]
    kinds: tuple[str, ...]  # allowed anchors: "corner", "edge", "middle"

    def bounds(self) -> tuple[float, float, float, float]:
        p = np.concatenate([m.footprint() for m in self.members])
        return float(p[:, 0].min()), float(p[:, 1].min()), float(p[:, 0].max()), float(p[:, 1].max())


@dataclass
class _Item:
    obj: HouseObject
    ptype: str
    poly: np.ndarray  # float32 (4, 2) footprint
    z0: float
    z1: float


def polygons_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two convex polygons overlap by more than a sliver (OpenCV)."""
    # Bounds in plain Python: numpy's reductions cost more than the test on four points,
    # and this runs tens of thousands of times per house (the same float32 values).
    (ax, ay), (bx, by) = a.T.tolist(), b.T.tolist()
    if max(ax) <= min(bx) or max(bx) <= min(ax) or max(ay) <= min(by) or max(by) <= min(ay):
        return False
    area, _ = cv2.intersectConvexConvex(a, b)
    return area > 1e-6


def _rect(x0, y0, x1, y1) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], np.float32)


def _rotate(xy: np.ndarray, yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return xy @ np.array([[c, -s], [s, c]]).T


def surface_poses(rng, receptacle: HouseObject, box: pt.AssetBox, wall_height: float, tries: int = 5):
    """Up to ``tries`` poses (xy, yaw, top height) for ``box`` standing on
    ``receptacle``'s top: a quarter-turn of its yaw and a point inside its footprint,
    ``GAP`` in from the edge, each drawn from ``rng`` as the caller asks for the next (so
    a caller that stops at the first free one draws no more); none when the box would
    reach within 0.1 m of the ceiling or does not fit on the top. Shared by furniture on
    furniture and the small objects, so both draw alike."""
    top = receptacle.position[2] + receptacle.size[2]
    if top + box.height > wall_height - 0.1:
        return
    for _ in range(tries):
        k = int(rng.integers(4))
        w, d = (box.width, box.depth) if k % 2 == 0 else (box.depth, box.width)
        hx, hy = receptacle.size[0] / 2 - w / 2 - GAP, receptacle.size[1] / 2 - d / 2 - GAP
        if hx < 0 or hy < 0:
            return
        local = np.array([rng.uniform(-hx, hx), rng.uniform(-hy, hy)])
        yield _rotate(local[None], receptacle.yaw)[0] + receptacle.position[:2], receptacle.yaw + k * math.pi / 2, top


def type_weight(ptype: str, room_type: str) -> int:
    """ProcTHOR's 0/1/2 weight of a type for one of our room types. Room types ProcTHOR
    lacks take the minimum over the ProcTHOR rooms of ``pt.DERIVED_ROOMS`` (a dining
    room: the types common to kitchen and living room), less the types it drops."""
    return _room_weight(pt.placement_annotations()[ptype], room_type, {ptype})


def _group_weight(group: pt.AssetGroup, room_type: str) -> int:
    return _room_weight(group, room_type, group.object_types)


def _room_weight(item, room_type: str, types) -> int:
    if room_type in pt.DERIVED_ROOMS:
        rooms, dropped = pt.DERIVED_ROOMS[room_type]
        return 0 if set(types) & set(dropped) else min(item.weight(r) for r in rooms)
    key = pt.PROCTHOR_ROOMS.get(room_type)
    return item.weight(key) if key else 0


def _assets(ptype: str, cfg) -> tuple[pt.AssetBox, ...]:
    assets = pt.assets_of_type(ptype)
    if ptype == "CounterTop":
        assets = tuple(a for a in assets if a.depth <= cfg.max_counter_depth)
    return assets


def _layout_group(group: pt.AssetGroup, rng, cfg) -> _Placeable | None:
    """ProcTHOR's ``AssetGroupGenerator.sample_object_placement`` (its x flip and anchor
    arithmetic included), with two changes for box-shaped assets: members of types we
    do not map (pillows, faucets) are left out, and a child standing next to its
    parent is pushed out along its anchor side until the boxes no longer overlap
    (a box chair cannot tuck under a box table). Yaw: ours = -ProcTHOR's, front +z -> +y."""
    for _ in range(5):  # ProcTHOR's MAX_INTERSECTING_OBJECT_RETRIES
        chosen: dict[str, tuple[str, str]] = {}
        placed: dict[str, dict] = {}
        members = []
        ok = True
        for m in group.members:
            if m.name not in chosen:
                choices = [c for c in m.assets if c[0] != "CounterTop"
                           or pt.asset(c[1]).depth <= cfg.max_counter_depth]
                chosen[m.name] = choices[int(rng.integers(len(choices)))]
            ptype, aid = chosen[m.name]
            box = pt.asset(aid)
            theta = m.rotation + (rng.random() * 2 - 1) * m.dtheta
            yaw = -math.radians(theta)
            fp = _Member(ptype, box, np.zeros(2), yaw, 0.0).footprint()
            ext = fp.max(axis=0) - fp.min(axis=0)  # rotated box size (x, z)
            if m.parent is None:
                x, z, floor = 0.0, 0.0, 0.0
            else:
                par = placed[m.parent]
                x, z = par["x"] - m.x, par["z"] + m.z  # ProcTHOR flips the x offsets
                px, pz = -par["ext"][0], par["ext"][1]  # and negates the parent's x length
                if m.anchor in (0, 1, 2):
                    z -= pz / 2
                elif m.anchor in (6, 7, 8):
                    z += pz / 2
                if m.anchor in (0, 3, 6):
                    x -= px / 2
                elif m.anchor in (2, 5, 8):
                    x += px / 2
                x += (m.x_alignment - 1) * ext[0] / 2
                z += (m.z_alignment - 1) * ext[1] / 2
                floor = par["floor"] + (par["height"] if m.vertical == "above" else 0.0)
                if m.vertical != "above":
                    # Push out of the parent along the anchor side.
                    if m.anchor in (0, 1, 2, 6, 7, 8):
                        sgn = -1.0 if m.anchor in (0, 1, 2) else 1.0
                        need = (pz / 2 + ext[1] / 2 + GAP) - sgn * (z - par["z"])
                        z += sgn * max(need, 0.0)
                    elif m.anchor in (3, 5):
                        sgn = (x - par["x"]) / max(abs(x - par["x"]), 1e-9)
                        need = (abs(px) / 2 + ext[0] / 2 + GAP) - abs(x - par["x"])
                        x += sgn * max(need, 0.0)
            placed[m.instance_id] = {"x": x, "z": z, "ext": ext, "floor": floor, "height": box.height}
            if ptype in PROCTHOR_TO_CATEGORY:
                members.append(_Member(ptype, box, np.array([x, z]), yaw, floor))
        if not members:
            return None
        # Members may not overlap each other unless one stands on top of the other.
        for i in range(len(members)):
            for j in range(i + 1, len(members)):
                a, b = members[i], members[j]
                if a.z < b.z + b.asset.height - 1e-9 and b.z < a.z + a.asset.height - 1e-9:
                    if polygons_overlap(a.footprint().astype(np.float32), b.footprint().astype(np.float32)):
                        ok = False
        if ok:
            kinds = tuple(k for k, on in (("corner", group.in_corner), ("edge", group.on_edge),
                                          ("middle", group.in_middle)) if on)
            return _Placeable(members, kinds or ("edge",))
    return None


def _standalone(ptype: str, rng, cfg) -> _Placeable | None:
    assets = _assets(ptype, cfg)
    if not assets:
        return None
    return _single(ptype, assets[int(rng.integers(len(assets)))])


def _single(ptype: str, box: pt.AssetBox) -> _Placeable:
    """One asset standing alone, at the anchors ProcTHOR's annotations allow it."""
    ann = pt.placement_annotations()[ptype]
    kinds = tuple(k for k, on in (("corner", ann.in_corner), ("edge", ann.on_edge),
                                  ("middle", ann.in_middle)) if on)
    return _Placeable([_Member(ptype, box, np.zeros(2), 0.0, 0.0)], kinds or ("edge",))


class _RoomFurnisher:
    """Places placeables in one rectangular room, keeping its doors connected."""

    def __init__(self, house_f: _HouseFurnisher, room: Room):
        self.hf = house_f
        self.cfg = house_f.cfg
        self.rng = house_f.rng
        self.room = room
        x0, y0, x1, y1 = room_rect(room)
        t = self.cfg.wall_thickness / 2
        self.interior = (x0 + t, y0 + t, x1 - t, y1 - t)
        # The interior less/plus 1e-6, rounded to float32 as numpy compares a float32
        # footprint with a Python float (so plain-float tests give the same answers).
        self.inside_limits = tuple(float(np.float32(v + e)) for v, e in zip(self.interior, (-1e-6, -1e-6, 1e-6, 1e-6)))
        self.items: list[_Item] = []
        # Each placed unit's keep-out polygon, with the unit's items (held, so their ids
        # stay theirs while the keep-out is there).
        self.keepout: list[tuple[np.ndarray, tuple[_Item, ...]]] = []
        self.door_zones = house_f.door_zones_of(room.id)
        # Reachability is checked on a window around the room (doors' zones included).
        spec = house_f.spec
        m = 0.5 + self.cfg.door_clearance
        r0, c0 = spec.world_to_cell((x0 - m, y0 - m))
        r1, c1 = spec.world_to_cell((x1 + m, y1 + m))
        rows = slice(max(int(r0), 0), min(int(r1) + 1, spec.rows))
        cols = slice(max(int(c0), 0), min(int(c1) + 1, spec.cols))
        self.window = (rows, cols)
        self.sub = spec.window(rows, cols)
        self.region = fill_polygons(np.zeros(self.sub.shape, np.uint8), self.sub,
                                    [room.polygon] + [z for z, _ in self.door_zones]).astype(bool)
        self.obstacles = house_f.walls[self.window].astype(np.uint8)
        # A cell 0.4 m inside each door: all of them must stay in one navigable component.
        self.approach = [tuple(int(v) for v in self.sub.world_to_cell(c + 0.4 * n))
                         for _, (c, n) in self.door_zones]

    # -- checks

    def _inside(self, poly) -> bool:
        x0, y0, x1, y1 = self.inside_limits
        xs, ys = poly.T.tolist()
        return min(xs) >= x0 and max(xs) <= x1 and min(ys) >= y0 and max(ys) <= y1

    def _free(self, poly, z0, z1, *, floor: bool) -> bool:
        for zone, _ in self.door_zones:
            if polygons_overlap(poly, zone):
                return False
        for it in self.items:
            if z0 < it.z1 - 1e-9 and it.z0 < z1 - 1e-9 and polygons_overlap(poly, it.poly):
                return False
        if floor:
            for k, _ in self.keepout:
                if polygons_overlap(poly, k):
                    return False
        return True

    def _connected(self, polys) -> bool:
        cand = fill_polygons(self.obstacles.copy(), self.sub, polys)
        blocked = cand.astype(bool) | ~self.region
        res = self.sub.resolution
        # OpenCV's exact Euclidean transform (float32) and 4-connected labels: the same
        # cells as scipy's (distances are square roots of integers, none within float32
        # error of the threshold), several times faster on every placement tried.
        edt = cv2.distanceTransform((~blocked).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        nav = ~blocked & (edt * res - res / 2 >= self.cfg.agent_radius - 1e-6)
        _, labels = cv2.connectedComponents(nav.astype(np.uint8), connectivity=4)
        ids = {int(labels[r, c]) if 0 <= r < labels.shape[0] and 0 <= c < labels.shape[1] else 0
               for r, c in self.approach}
        return 0 not in ids and len(ids) <= 1

    # -- placement

    def _pose(self, kind, b):
        """(x, y, yaw) putting the placeable's local bounds ``b`` at ``kind``."""
        rng = self.rng
        x0, y0, x1, y1 = self.interior
        pad = pt.sampler_constants()["PADDING_AGAINST_WALL"]
        if kind == "middle":
            m = pt.sampler_constants()["MARGIN"]["middle"]
            yaw = (math.pi / 2) * int(rng.integers(4))
            bx0, by0, bx1, by1 = _rot_bounds(b, yaw)
            lo_x, hi_x = x0 + m - bx0, x1 - m - bx1
            lo_y, hi_y = y0 + m - by0, y1 - m - by1
            if lo_x > hi_x or lo_y > hi_y:
                return None
            return rng.uniform(lo_x, hi_x), rng.uniform(lo_y, hi_y), yaw
        lengths = np.array([x1 - x0, y1 - y0, x1 - x0, y1 - y0])
        side = int(rng.choice(4, p=lengths / lengths.sum()))  # S, E, N, W walls
        yaw = (0.0, math.pi / 2, math.pi, -math.pi / 2)[side]
        bx0, by0, bx1, by1 = _rot_bounds(b, yaw)
        if side in (0, 2):
            lo, hi = x0 + pad - bx0, x1 - pad - bx1
            y = y0 + pad - by0 if side == 0 else y1 - pad - by1
        else:
            lo, hi = y0 + pad - by0, y1 - pad - by1
            x = x1 - pad - bx1 if side == 1 else x0 + pad - bx0
        if lo > hi:
            return None
        s = (lo if rng.random() < 0.5 else hi) if kind == "corner" else rng.uniform(lo, hi)
        return (s, y, yaw) if side in (0, 2) else (x, s, yaw)

    def place(self, p: _Placeable, tries: int | None = None) -> list[_Item] | None:
        """Try ``tries`` poses (default ``placement_tries``); on success add and return
        the new items."""
        consts = pt.sampler_constants()
        b = p.bounds()
        wall_kinds = tuple(k for k in p.kinds if k in ("corner", "edge"))
        for _ in range(tries or self.cfg.placement_tries):
            if wall_kinds and ("middle" not in p.kinds or self.rng.random() < consts["P_CHOOSE_EDGE"]):
                kind = wall_kinds[int(self.rng.integers(len(wall_kinds)))]
            else:
                kind = "middle"
            pose = self._pose(kind, b)
            if pose is None:
                continue
            x, y, yaw = pose
            items = [self.hf.make_item(self.room, m.ptype, m.asset,
                                       _rotate(m.xy[None], yaw)[0] + (x, y), yaw + m.yaw, m.z)
                     for m in p.members]
            if not all(self._inside(it.poly) for it in items):
                continue
            if not all(self._free(it.poly, it.z0, it.z1, floor=True) for it in items):
                continue
            # The unit's keep-out: ProcTHOR's front margin against a wall, all round in the middle.
            if kind == "middle":
                m = consts["MARGIN"]["middle"]
                ko_local = _rect(b[0] - m, b[1] - m, b[2] + m, b[3] + m)
            else:
                ko_local = _rect(b[0], b[1], b[2], b[3] + consts["MARGIN"][kind]["front"])
            ko = (_rotate(ko_local.astype(float), yaw) + (x, y)).astype(np.float32)
            if any(polygons_overlap(ko, it.poly) for it in self.items if it.z0 < 1e-9):
                continue
            if not self._connected([it.poly for it in items]):
                continue
            fill_polygons(self.obstacles, self.sub, [it.poly for it in items])
            self.items.extend(items)
            self.keepout.append((ko, tuple(items)))
            self.hf.commit(items)
            return items
        return None

    def place_on(self, receptacle: _Item, ptype: str, box: pt.AssetBox) -> bool:
        """Stand ``box`` on ``receptacle``'s top, inside its footprint."""
        ro = receptacle.obj
        for xy, yaw, top in surface_poses(self.rng, ro, box, self.cfg.wall_height):
            it = self.hf.make_item(self.room, ptype, box, xy, yaw, top)
            if self._free(it.poly, it.z0, it.z1, floor=False):
                self.items.append(it)
                self.hf.commit([it])
                return True
        return False

    def hang_picture(self, box: pt.AssetBox) -> bool:
        """ProcTHOR's wall paintings: a wall side drawn by length, never above an object
        taller than NO_PAINTINGS_ABOVE_ASSETS_OF_HEIGHT, centre height from Beta(12, 12)
        between the top of what stands below and min(ceiling, 3 m)."""
        consts = pt.sampler_constants()
        x0, y0, x1, y1 = self.interior
        lengths = np.array([x1 - x0, y1 - y0, x1 - x0, y1 - y0])
        side = int(self.rng.choice(4, p=lengths / lengths.sum()))
        if box.width > lengths[side] - 0.2:
            return False
        yaw = (0.0, math.pi / 2, math.pi, -math.pi / 2)[side]
        s = self.rng.uniform(0.1 + box.width / 2, lengths[side] - 0.1 - box.width / 2)
        off = consts["PAINTING_WALL_PADDING"] + box.depth / 2
        xy = ((x0 + s, y0 + off), (x1 - off, y0 + s), (x1 - s, y1 - off), (x0 + off, y1 - s))[side]
        below = _rotate(np.array([[-box.width / 2, -box.depth / 2], [box.width / 2, -box.depth / 2],
                                  [box.width / 2, 0.5], [-box.width / 2, 0.5]]), yaw) + xy
        below = below.astype(np.float32)
        bottom = 0.0
        for it in self.items:
            if it.z0 < 1e-9 and polygons_overlap(below, it.poly):
                if it.z1 > consts["NO_PAINTINGS_ABOVE_ASSETS_OF_HEIGHT"]:
                    return False
                bottom = max(bottom, it.z1)
        top = min(self.cfg.wall_height, 3.0)
        room_left = top - bottom - box.height
        if room_left < 0:
            return False
        center = bottom + box.height / 2 + self.rng.beta(12, 12) * room_left
        it = self.hf.make_item(self.room, "Painting", box, np.asarray(xy), yaw, center - box.height / 2)
        if not self._free(it.poly, it.z0, it.z1, floor=False):
            return False
        self.items.append(it)
        self.hf.commit([it])
        return True


def _rot_bounds(b, yaw):
    xs, ys = _rotate(np.array([[b[0], b[1]], [b[2], b[1]], [b[2], b[3]], [b[0], b[3]]]), yaw).T.tolist()
    return min(xs), min(ys), max(xs), max(ys)


class _HouseFurnisher:
    def __init__(self, house: House, rng, cfg: HouseGeneratorConfig, furnished_as: dict[str, str]):
        self.house, self.rng, self.cfg = house, rng, cfg
        self.furnished_as = furnished_as
        self.spec = house_grid(house, 0.05)
        self.walls = rasterize_walls(house, self.spec)
        self.objects: list[HouseObject] = []
        self.counts: dict[str, int] = {}

    def statistics_type(self, room: Room) -> str:
        """The room type whose statistics furnish ``room``."""
        return self.furnished_as.get(room.type, room.type)

    def door_zones_of(self, room_id: str):
        """[(clearance polygon, (door centre, unit normal into the room))] of the room's doors."""
        out = []
        room = self.house.room(room_id)
        for d in self.house.doors:
            if room_id not in d.rooms:
                continue
            _, u, n = wall_frame(self.house.wall(d.wall))
            c = door_center(self.house, d)
            if not room.contains(c + 0.2 * n):
                n = -n
            a, dd = d.width / 2, self.cfg.door_clearance
            zone = np.array([c - a * u - dd * n, c + a * u - dd * n, c + a * u + dd * n, c - a * u + dd * n],
                            np.float32)
            out.append((zone, (c, n)))
        return out

    def make_item(self, room, ptype, box, xy, yaw, z) -> _Item:
        cat = PROCTHOR_TO_CATEGORY[ptype]
        yaw = math.atan2(math.sin(yaw), math.cos(yaw))
        obj = HouseObject("", cat, room.id,
                          [round(float(xy[0]), 4), round(float(xy[1]), 4), round(float(z), 4)],
                          round(yaw, 6), [round(box.width, 4), round(box.depth, 4), round(box.height, 4)],
                          box.asset_id)
        return _Item(obj, ptype, obj.footprint().astype(np.float32), obj.position[2],
                     obj.position[2] + obj.size[2])

    def commit(self, items):
        for it in items:
            k = self.counts.get(it.obj.category, 0)
            self.counts[it.obj.category] = k + 1
            it.obj.id = f"{it.obj.category.replace(' ', '_')}_{k}"
            self.objects.append(it.obj)


def _priority_types(room_type: str, house: House) -> list[str]:
    pri = pt.sampler_constants()["PRIORITY_ASSET_TYPES"]
    if room_type in _DERIVED_PRIORITY:
        return [_DERIVED_PRIORITY[room_type]]
    types = list(pri.get(pt.PROCTHOR_ROOMS.get(room_type, ""), []))
    if room_type == "living room" and any(r.type == "dining room" for r in house.rooms):
        types.remove("DiningTable")  # the dining room has it
    return types


# The one priority type of each room type ProcTHOR lacks (what makes the room that room).
_DERIVED_PRIORITY = {"dining room": "DiningTable", "office": "Desk", "laundry room": "WashingMachine"}
_REQUIRED = {"bathroom": ("Toilet",), "bedroom": ("Bed",), "living room": ("Television", "Sofa")}
# The mapped types ProcTHOR never stands on the floor (onFloor False, not on walls).
_SMALL_TYPES = ("HousePlant", "Vase", "Laptop", "Microwave")


def _furnish_room(rf: _RoomFurnisher, house: House) -> bool:
    rng, cfg, room = rf.rng, rf.cfg, rf.room
    consts = pt.sampler_constants()
    ann = pt.placement_annotations()
    rtype = rf.hf.statistics_type(room)
    placed_types: set[str] = set()
    groups = [g for g in pt.asset_groups().values() if _group_weight(g, rtype) > 0]
    if rng.random() >= consts["P_ALLOW_HOUSE_PLANT_GROUP"]:
        groups = [g for g in groups if g.name != "floor-house-plant"]
    if rng.random() >= consts["P_ALLOW_TV_GROUP"]:
        groups = [g for g in groups if g.name != "television"]
    standalone = [t for t, a in ann.items() if a.on_floor and t in PROCTHOR_TO_CATEGORY
                  and type_weight(t, rtype) > 0 and _assets(t, cfg)]

    def accepted(items, group):
        nonlocal groups, standalone
        for it in items:
            placed_types.add(it.ptype)
            if not ann[it.ptype].multiple_per_room:
                groups = [g for g in groups if it.ptype not in g.object_types]
                standalone = [t for t in standalone if t != it.ptype]
        if group is not None:
            groups = [g for g in groups if g.name != group or g.allow_duplicates]

    def try_group(g) -> bool:
        p = _layout_group(g, rng, cfg)
        items = rf.place(p) if p is not None else None
        if items:
            accepted(items, g.name)
        return bool(items)

    def try_standalone(t) -> bool:
        p = _standalone(t, rng, cfg)
        items = rf.place(p) if p is not None else None
        if items:
            accepted(items, None)
        return bool(items)

    for t in _priority_types(rtype, house):
        if t in placed_types:
            continue
        with_t = [g for g in groups if t in g.object_types]
        can_alone = t in standalone
        done = False
        for _ in range(3):
            if with_t and (not can_alone or rng.random() <= consts["P_CHOOSE_ASSET_GROUP"]):
                done = try_group(with_t[int(rng.integers(len(with_t)))])
            if not done and can_alone:
                done = try_standalone(t)
            if done:
                break
        if not done and t in _REQUIRED.get(rtype, ()):
            return False
    n_floor = int(rng.choice(cfg.max_floor_objects, p=np.asarray(cfg.max_floor_objects_weights)
                             / np.sum(cfg.max_floor_objects_weights)))
    for _ in range(n_floor):
        if groups and rng.random() <= consts["P_CHOOSE_ASSET_GROUP"]:
            if try_group(groups[int(rng.integers(len(groups)))]):
                continue
        cands = standalone
        if rng.random() <= consts["P_W1_ASSET_SKIPPED"]:
            cands = [t for t in cands if type_weight(t, rtype) != 1]
        if cands:
            try_standalone(cands[int(rng.integers(len(cands)))])
    if any(t not in placed_types for t in _REQUIRED.get(rtype, ())):
        return False
    # Small objects on receptacles, with ProcTHOR's observed frequency.
    rec = pt.receptacle_probabilities()
    for it in [i for i in rf.items if i.ptype in rec]:
        for t in _SMALL_TYPES:
            p = rec[it.ptype].get(t, 0.0)
            if p <= 0 or type_weight(t, rtype) == 0 or rng.random() >= p:
                continue
            assets = [a for a in _assets(t, cfg)
                      if t != "HousePlant" or a.height < consts["HOUSE_PLANT_MAX_HEIGHT"]]
            rf.place_on(it, t, assets[int(rng.integers(len(assets)))])
    # Wall pictures.
    pc = consts["PAINTINGS_PER_ROOM"]
    paintings = _assets("Painting", cfg)
    n_pic = int(rng.choice(pc["population"], p=np.asarray(pc["weights"]) / np.sum(pc["weights"])))
    for _ in range(n_pic):
        rf.hang_picture(paintings[int(rng.integers(len(paintings)))])
    return True


def _move_target(hf: _HouseFurnisher, furnishers, house: House, category: str, room_types: list[str]) -> None:
    """Take every ``category`` object out of its room (and what stands on it), then stand
    each again in a room of ``room_types``, at most one per room: the rooms of the first
    type first, in a drawn order, then the next type's (target-move houses,
    world/counterfactual.py). Each keeps its asset; a plant stands on the floor as
    ProcTHOR's floor plants do. Where a room has no space for it, it stands in place of
    up to ``_MOVE_CLEARED`` of the room's largest floor objects that neither a target
    nor one of the room's priority types (what makes it that room) is. Objects no room
    takes are left out. With no ``room_types`` (no room type rarer for it) they stay."""
    if not room_types:
        return
    moved = []
    for rf in furnishers:
        out = [it for it in rf.items if it.obj.category == category]
        _take_out(hf, rf, out)
        moved += out
    rng = hf.rng
    rooms = [furnishers[i] for t in room_types for i in rng.permutation(len(furnishers))
             if furnishers[i].room.type == t]
    for it in moved:
        for rf in rooms:
            if _stand_in(hf, rf, house, it):
                rooms.remove(rf)
                break


def _stand_in(hf: _HouseFurnisher, rf: _RoomFurnisher, house: House, it: _Item) -> bool:
    """Place a moved target ``it`` in ``rf``'s room, in place of up to ``_MOVE_CLEARED``
    of its spare floor objects, largest first, where it does not fit beside them; the
    room as it was when it does not fit at all."""
    keep = set(_priority_types(rf.room.type, house))
    spare = sorted((o for o in rf.items if o.z0 < 1e-9 and o.ptype not in keep
                    and o.obj.category not in _MOVE_ORDER), key=lambda o: -cv2.contourArea(o.poly))
    before = (list(rf.items), list(hf.objects), rf.obstacles, list(rf.keepout))
    for cleared in range(min(len(spare), _MOVE_CLEARED) + 1):
        if cleared:
            _take_out(hf, rf, [spare[cleared - 1]])
        p = _moved_placeable(it, hf.rng, hf.cfg)
        if p is not None and rf.place(p, _MOVE_TRIES * hf.cfg.placement_tries):
            return True
    rf.items, hf.objects, rf.obstacles, rf.keepout = before
    return False


def _take_out(hf: _HouseFurnisher, rf: _RoomFurnisher, items: list[_Item]) -> None:
    """Remove ``items`` from ``rf``'s room, with what stands on them."""
    if not items:
        return
    out = {id(it) for it in items}
    riders = [it for it in rf.items if id(it) not in out and any(_stands_on(it, o) for o in items)]
    gone = out | {id(it) for it in riders}
    gone_objects = {id(it.obj) for it in items + riders}
    rf.items = [it for it in rf.items if id(it) not in gone]
    rf.keepout = [(k, owners) for k, owners in rf.keepout if not all(id(o) in gone for o in owners)]
    hf.objects = [o for o in hf.objects if id(o) not in gone_objects]
    rf.obstacles = fill_polygons(hf.walls[rf.window].astype(np.uint8), rf.sub,
                                 [it.poly for it in rf.items if it.z0 < 1e-9])


def _stands_on(it: _Item, base: _Item) -> bool:
    """Whether ``it`` stands on ``base``'s top (its bottom at that height, its centre
    inside the footprint)."""
    return abs(it.z0 - base.z1) < 1e-3 and cv2.pointPolygonTest(
        base.poly, (float(it.obj.position[0]), float(it.obj.position[1])), False) >= 0


def _moved_placeable(it: _Item, rng, cfg) -> _Placeable | None:
    if it.ptype == "HousePlant":
        return _layout_group(pt.asset_groups()["floor-house-plant"], rng, cfg)
    return _single(it.ptype, pt.asset(it.obj.asset))


def _ensure_target(hf: _HouseFurnisher, furnishers, category: str, ptype: str) -> bool:
    """Add a ``ptype`` (a floor plant for HousePlant) where ProcTHOR's weight for it is
    > 0, if the house has no ``category`` yet."""
    if any(o.category == category for o in hf.objects):
        return True
    rng = hf.rng
    order = rng.permutation(len(furnishers))
    for i in order:
        rf = furnishers[i]
        if type_weight(ptype, hf.statistics_type(rf.room)) == 0:
            continue
        for _ in range(3):
            if ptype == "HousePlant":
                g = pt.asset_groups()["floor-house-plant"]
                p = _layout_group(g, rng, hf.cfg)
            else:
                p = _standalone(ptype, rng, hf.cfg)
            if p is not None and rf.place(p):
                return True
        if ptype == "HousePlant":
            rec = pt.receptacle_probabilities()
            assets = [a for a in _assets(ptype, hf.cfg)
                      if a.height < pt.sampler_constants()["HOUSE_PLANT_MAX_HEIGHT"]]
            for it in [i for i in rf.items if i.ptype in rec and rec[i.ptype].get(ptype, 0) > 0]:
                if rf.place_on(it, ptype, assets[int(rng.integers(len(assets)))]):
                    return True
    return False
