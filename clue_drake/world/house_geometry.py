"""Physical plausibility of a house, checked when it is loaded: the schema alone lets
through rooms that overlap or cross themselves, furniture outside its room or under
the floor, doors in walls that do not join the door's rooms, and absurd sizes.

Polygon validity, overlap and distances come from shapely (GEOS); the limits below are
generous bounds around what the generator makes (measured over seeds 0-99: rooms of
5.2-29.7 m2, houses up to 11.6 m across, objects up to 3.05 m, none below z = 0, no
overlap between rooms).
"""

from __future__ import annotations

from shapely import Point, Polygon, unary_union
from shapely.validation import explain_validity

from clue_drake.world.categories import HOUSE_CATEGORIES

MAX_HOUSE_EXTENT = 100.0
"""Largest side of the house's bounding box (m)."""
MAX_OBJECT_SIZE = 6.0
"""Largest object dimension (m): more than any furniture of ProcTHOR's database."""
MIN_ROOM_AREA = 0.5
"""Smallest room area (m2) a robot of the Jackal's size could enter at all."""
OVERLAP_AREA = 1e-3
"""Room overlaps below this (m2) are rounding where rooms share a wall."""
ON_WALL = 1e-3
"""How far (m) a door's centre may lie from the boundary of each room it joins."""


def check_house_geometry(house, source: str, fail) -> None:
    """Calls ``fail(source, field, message)`` (which raises) on the first implausible
    part of ``house``."""
    polygons = []
    for i, room in enumerate(house.rooms):
        poly = Polygon(room.polygon)
        if not poly.is_valid:
            fail(source, f"rooms[{i}].polygon", f"room {room.id!r} is not a simple polygon "
                 f"({explain_validity(poly)})")
        if poly.area < MIN_ROOM_AREA:
            fail(source, f"rooms[{i}].polygon", f"room {room.id!r} has area {poly.area:.3f} m2, "
                 f"below {MIN_ROOM_AREA} m2")
        for j, other in enumerate(polygons):
            overlap = poly.intersection(other).area
            if overlap > OVERLAP_AREA:
                fail(source, f"rooms[{i}].polygon", f"room {room.id!r} overlaps room "
                     f"{house.rooms[j].id!r} by {overlap:.3f} m2")
        polygons.append(poly)
    xmin, ymin, xmax, ymax = unary_union(polygons).bounds
    if max(xmax - xmin, ymax - ymin) > MAX_HOUSE_EXTENT:
        fail(source, "rooms", f"the house spans {xmax - xmin:.1f} x {ymax - ymin:.1f} m, more "
             f"than {MAX_HOUSE_EXTENT:.0f} m")
    by_id = {r.id: p for r, p in zip(house.rooms, polygons)}

    walls = {w.id: w for w in house.walls}
    for i, door in enumerate(house.doors):
        wall = walls[door.wall]
        t = door.offset / wall.length
        centre = Point(wall.start[0] + t * (wall.end[0] - wall.start[0]),
                       wall.start[1] + t * (wall.end[1] - wall.start[1]))
        for k, room_id in enumerate(door.rooms):
            if room_id != "exterior" and by_id[room_id].exterior.distance(centre) > ON_WALL:
                fail(source, f"doors[{i}].rooms[{k}]", f"door {door.id!r} in wall {wall.id!r} "
                     f"does not lie on the boundary of room {room_id!r}")

    for i, obj in enumerate(house.objects):
        where = f"objects[{i}]"
        if obj.category not in HOUSE_CATEGORIES:
            fail(source, f"{where}.category", f"unknown category {obj.category!r}; known: "
                 f"{', '.join(HOUSE_CATEGORIES)}")
        if max(obj.size) > MAX_OBJECT_SIZE:
            fail(source, f"{where}.size", f"{obj.id!r} is {max(obj.size):.2f} m long, more than "
                 f"{MAX_OBJECT_SIZE:.0f} m")
        if obj.position[2] < 0:
            fail(source, f"{where}.position", f"{obj.id!r} starts {-obj.position[2]:.3f} m "
                 "below the floor")
        centre = Point(obj.position[:2])
        if not by_id[obj.room].covers(centre):
            inside = [r.id for r, p in zip(house.rooms, polygons) if p.covers(centre)]
            fail(source, f"{where}.position", f"{obj.id!r} stands outside its room "
                 f"{obj.room!r} (" + (f"in {inside[0]!r})" if inside else "outside every room)"))
