"""The floor plan of a generated house: rooms, walls and doors (world/generator.py says
how a house is drawn; docs/houses.md gives every rule and number).

1. Rooms: the room list (living room, kitchen, bedroom, bathroom, sometimes a second
   bedroom and a dining room), each with an area drawn from its range, is cut into
   axis-aligned rectangles by recursive balanced guillotine cuts of the house rectangle
   (sometimes with a hallway strip between the public and the private rooms). Plans
   with a room narrower than ``min_room_side`` or more elongated than
   ``max_room_aspect`` are redrawn. Walls 0.1 m thick run along every room edge.
2. Doors: a minimum spanning tree over the rooms that share a long enough wall, with
   random weights and penalties that keep bathrooms and bedrooms off the through-paths
   (a bathroom never opens onto a kitchen or dining room, and has one door), plus
   random extra doors between public rooms. So the door graph spans all rooms.
"""

import math

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components, minimum_spanning_tree

from clue_drake.world.house import Door, Room, Wall

_SNAP = 0.05  # floor-plan coordinates are multiples of this (m)

_PUBLIC = ("living room", "kitchen", "dining room", "hallway", "laundry room")


def _snap(v: float) -> float:
    return round(round(v / _SNAP) * _SNAP, 4)


def _partition(rect, rooms, out):
    """Recursive balanced guillotine cut of ``rect`` (x0, y0, x1, y1) among ``rooms``
    [(type, area)], cutting across the longer side; appends (type, rect) to ``out``."""
    if len(rooms) == 1:
        out.append((rooms[0][0], rect))
        return
    areas = np.array([a for _, a in rooms])
    cum = np.cumsum(areas)[:-1]
    k = int(np.argmin(np.abs(cum - areas.sum() / 2))) + 1
    frac = cum[k - 1] / areas.sum()
    x0, y0, x1, y1 = rect
    if x1 - x0 >= y1 - y0:
        cut = _snap(x0 + frac * (x1 - x0))
        _partition((x0, y0, cut, y1), rooms[:k], out)
        _partition((cut, y0, x1, y1), rooms[k:], out)
    else:
        cut = _snap(y0 + frac * (y1 - y0))
        _partition((x0, y0, x1, cut), rooms[:k], out)
        _partition((x0, cut, x1, y1), rooms[k:], out)


def _draw_room_list(rng, cfg):
    rooms = [("living room", cfg.living_room_area), ("kitchen", cfg.kitchen_area),
             ("bedroom", cfg.bedroom_area), ("bathroom", cfg.bathroom_area)]
    if rng.random() < cfg.p_second_bedroom:
        rooms.append(("bedroom", cfg.bedroom_area))
    if rng.random() < cfg.p_dining_room:
        rooms.append(("dining room", cfg.dining_room_area))
    return [(t, float(rng.uniform(*r))) for t, r in rooms]


def _draw_hm3d_units(rng, cfg):
    """The hm3d preset's rooms as layout units, each a list of (type, area): one room,
    or a wet block of two or three bathrooms / laundry room cut from one rectangle
    after the house is cut (alone, small rooms would be slivers of a 5 m deep wing). A
    block's bathroom that does not reach the hallway opens into the bedroom beside it:
    an en-suite. Counts are redrawn until the house (hallway included) has
    ``room_count`` rooms."""
    while True:
        n_bed = int(rng.integers(cfg.bedrooms[0], cfg.bedrooms[1] + 1))
        n_bath = 1 + int(rng.binomial(n_bed - 1, cfg.p_ensuite)) + int(
            rng.integers(cfg.shared_bathrooms[0], cfg.shared_bathrooms[1] + 1))
        office = rng.random() < cfg.p_office
        laundry = rng.random() < cfg.p_laundry
        n = 3 + n_bed + n_bath + office + laundry + 1
        if cfg.room_count[0] <= n <= cfg.room_count[1]:
            break

    def room(t, r):
        return (t, float(rng.uniform(*r)))

    units = [[room("living room", cfg.living_room_area)], [room("kitchen", cfg.kitchen_area)],
             [room("dining room", cfg.dining_room_area)]]
    units += [[room("bedroom", cfg.bedroom_area)] for _ in range(n_bed)]
    if office:
        units.append([room("office", cfg.office_area)])
    wet = [room("bathroom", cfg.bathroom_area) for _ in range(n_bath)]
    if laundry:
        wet.append(room("laundry room", cfg.laundry_area))
    starts = list(range(0, len(wet) - 1, 2))  # pairs, the last block a triple if odd
    units += [wet[i:j] for i, j in zip(starts, starts[1:] + [len(wet)])]
    return units


def _plan_rects(rng, cfg) -> list[tuple[str, tuple]]:
    if cfg.size == "hm3d":
        units = _draw_hm3d_units(rng, cfg)
        rooms = [u[0] if len(u) == 1 else (f"block {k}", sum(a for _, a in u))
                 for k, u in enumerate(units)]
    else:
        rooms = _draw_room_list(rng, cfg)
    order = rng.permutation(len(rooms))
    rooms = [rooms[i] for i in order]
    aspect = float(rng.uniform(*cfg.house_aspect))
    total = sum(a for _, a in rooms)
    out: list[tuple[str, tuple]] = []
    if rng.random() < cfg.p_hallway:
        public = [r for r in rooms if r[0] in _PUBLIC]
        private = [r for r in rooms if r[0] not in _PUBLIC]
        if cfg.size == "hm3d":  # a double-loaded corridor: private rooms fill both sides
            while sum(a for _, a in public) + private[0][1] < sum(a for _, a in private):
                public.append(private.pop(0))
        h = _snap(rng.uniform(*cfg.hallway_width))
        aspect = max(aspect, 1.0)  # the corridor runs along the longer side
        width = _snap((aspect * h + math.sqrt((aspect * h) ** 2 + 4 * aspect * total)) / 2)
        hp = _snap(sum(a for _, a in public) / width)
        hq = _snap(sum(a for _, a in private) / width)
        bottom, top = (public, private) if rng.random() < 0.5 else (private, public)
        hb = hp if bottom is public else hq
        ht = hq if bottom is public else hp
        _partition((0.0, 0.0, width, hb), bottom, out)
        out.append(("hallway", (0.0, hb, width, _snap(hb + h))))
        _partition((0.0, _snap(hb + h), width, _snap(hb + h + ht)), top, out)
    else:
        width = _snap(math.sqrt(total * aspect))
        _partition((0.0, 0.0, width, _snap(total / width)), rooms, out)
    if cfg.size == "hm3d":
        blocks, out = out, []
        for t, r in blocks:
            if t.startswith("block "):
                _partition(r, units[int(t.split()[1])], out)
            else:
                out.append((t, r))
    if rng.random() < 0.5:  # transpose for variety: corridors and cuts both ways
        out = [(t, (y0, x0, y1, x1)) for t, (x0, y0, x1, y1) in out]
    return out


def _plan_ok(rects, cfg) -> bool:
    for t, (x0, y0, x1, y1) in rects:
        lo, hi = sorted((x1 - x0, y1 - y0))
        if t == "hallway":
            if lo < cfg.hallway_width[0] - 1e-9:
                return False
        elif lo < cfg.min_room_side - 1e-9 or hi / lo > cfg.max_room_aspect + 1e-9:
            return False
    return True


def _rect_polygon(x0, y0, x1, y1) -> list[list[float]]:
    return [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]


def room_rect(room: Room) -> tuple[float, float, float, float]:
    p = np.asarray(room.polygon, float)
    xs, ys = np.unique(np.round(p[:, 0], 9)), np.unique(np.round(p[:, 1], 9))
    if len(p) != 4 or len(xs) != 2 or len(ys) != 2:
        raise ValueError(f"room {room.id!r}: walls_from_rooms needs axis-aligned rectangles, "
                         f"got polygon {room.polygon}")
    return float(xs[0]), float(ys[0]), float(xs[1]), float(ys[1])


def walls_from_rooms(rooms: list[Room], thickness: float = 0.1, height: float = 2.5) -> list[Wall]:
    """Walls along the edges of axis-aligned rectangular rooms: one wall per maximal
    stretch of an edge line with the same room on each side. ``Wall.rooms`` is
    [room below/left, room above/right], "exterior" where no room is."""
    # (orientation, line coordinate) -> [(a, b, room id, side)], side +1 = room on the + side.
    lines: dict[tuple[str, float], list] = {}
    for r in rooms:
        x0, y0, x1, y1 = room_rect(r)
        for key, a, b, side in ((("h", y0), x0, x1, +1), (("h", y1), x0, x1, -1),
                                (("v", x0), y0, y1, +1), (("v", x1), y0, y1, -1)):
            lines.setdefault((key[0], round(key[1], 9)), []).append((a, b, r.id, side))
    walls = []
    for (orient, coord), edges in sorted(lines.items()):
        cuts = sorted({round(v, 9) for a, b, _, _ in edges for v in (a, b)})
        runs = []  # [start, end, below, above]
        for p, q in zip(cuts[:-1], cuts[1:]):
            m = (p + q) / 2
            below = next((rid for a, b, rid, s in edges if s == -1 and a < m < b), None)
            above = next((rid for a, b, rid, s in edges if s == +1 and a < m < b), None)
            if below is None and above is None:
                continue
            if runs and abs(runs[-1][1] - p) < 1e-9 and runs[-1][2:] == [below, above]:
                runs[-1][1] = q
            else:
                runs.append([p, q, below, above])
        for p, q, below, above in runs:
            start, end = ([p, coord], [q, coord]) if orient == "h" else ([coord, p], [coord, q])
            walls.append(Wall(f"wall_{len(walls)}", start, end, thickness, height,
                              [below or "exterior", above or "exterior"]))
    return walls


def _door_penalty(a: str, b: str) -> float:
    pair = {a, b}
    if "bathroom" in pair:
        return 50.0 if pair & {"kitchen", "dining room", "bathroom"} else 5.0
    if "hallway" in pair:
        return 0.0
    if "bedroom" in pair:
        return 3.0 if pair & {"kitchen", "dining room", "bedroom"} else 1.5
    return 0.5


def _doors(rng, rooms: list[Room], walls: list[Wall], cfg) -> list[Door] | None:
    """Door graph spanning all rooms, or None if the shared walls cannot connect them."""
    index = {r.id: i for i, r in enumerate(rooms)}
    rtype = {r.id: r.type for r in rooms}
    need = cfg.door_width[1] + 2 * cfg.door_corner_margin
    cand = [w for w in walls if "exterior" not in w.rooms and w.length >= need - 1e-9]
    n = len(rooms)
    weights = np.zeros((n, n))
    for w in cand:
        i, j = index[w.rooms[0]], index[w.rooms[1]]
        penalty = _door_penalty(rtype[w.rooms[0]], rtype[w.rooms[1]])
        weights[i, j] = weights[j, i] = 1.0 + rng.random() + penalty
    if connected_components(csr_matrix(weights), directed=False)[0] != 1:
        return None
    tree = minimum_spanning_tree(csr_matrix(weights)).toarray()
    chosen = []
    for w in cand:
        i, j = index[w.rooms[0]], index[w.rooms[1]]
        in_tree = tree[i, j] > 0 or tree[j, i] > 0
        public = rtype[w.rooms[0]] in _PUBLIC and rtype[w.rooms[1]] in _PUBLIC
        if in_tree or (public and rng.random() < cfg.p_extra_door):
            chosen.append(w)
    degree = {r.id: 0 for r in rooms}
    for w in chosen:
        types = {rtype[rid] for rid in w.rooms}
        if "bathroom" in types and types & {"kitchen", "dining room"}:
            return None  # the tree could not avoid it: redraw the plan
        for rid in w.rooms:
            degree[rid] += 1
    if any(degree[r.id] > 1 for r in rooms if r.type == "bathroom"):
        return None
    doors = []
    for w in chosen:
        width = _snap(rng.uniform(*cfg.door_width))
        lo = cfg.door_corner_margin + width / 2
        offset = float(np.clip(_snap(rng.uniform(lo, w.length - lo)), lo, w.length - lo))
        doors.append(Door(f"door_{len(doors)}", w.id, round(offset, 4), width,
                          cfg.door_height, list(w.rooms)))
    return doors


def floor_plan(rng, cfg) -> tuple[list[Room], list[Wall], list[Door]]:
    for _ in range(500):
        rects = _plan_rects(rng, cfg)
        if not _plan_ok(rects, cfg):
            continue
        counts: dict[str, int] = {}
        rooms = []
        for t, (x0, y0, x1, y1) in sorted(rects, key=lambda tr: (tr[1][1], tr[1][0])):
            k = counts.get(t, 0)
            counts[t] = k + 1
            rooms.append(Room(f"{t.replace(' ', '_')}_{k}", t, _rect_polygon(x0, y0, x1, y1)))
        walls = walls_from_rooms(rooms, cfg.wall_thickness, cfg.wall_height)
        doors = _doors(rng, rooms, walls, cfg)
        if doors is not None:
            return rooms, walls, doors
    raise RuntimeError("generate_house: no valid floor plan in 500 draws; "
                       "check the room areas and min_room_side/max_room_aspect")
