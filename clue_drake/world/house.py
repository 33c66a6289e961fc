"""The house file: a versioned, human-editable description of one house.

A house is rooms (polygons with a type), walls (segments with thickness and height),
doors (openings cut into walls) and objects (axis-aligned boxes, rotated by yaw about
z, standing on the floor). JSON or YAML by file extension; loading validates every
field, and the geometry (:mod:`clue_drake.world.house_geometry`), and raises
:class:`HouseFileError` naming the file and the field. Saving and
loading again gives an equal :class:`House` (the round trip is lossless).

Frames: world z-up, metres, radians. An object's ``position`` is the centre of its
footprint on the floor (z of the bottom face), ``yaw`` rotates its local x axis
(the object's width, ``size[0]``) towards world y; ``size`` is (width, depth,
height) in its own frame, and the object "faces" its local +y direction (a couch's
seat opens towards +y, a TV's screen looks along +y).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from clue_drake.knowledge.rooms import ROOM_TYPES
from clue_drake.world.house_geometry import check_house_geometry

SCHEMA_VERSION = 1


# The generator's size presets (world/generator.py, house_config); docs/houses.md.
HOUSE_SIZES = ("small", "hm3d")


class HouseFileError(ValueError):
    """A house file or house dict that does not follow the schema."""


@dataclass
class Room:
    id: str
    type: str
    polygon: list[list[float]]  # counter-clockwise [x, y] vertices

    def contains(self, xy) -> bool:
        from matplotlib.path import Path as MplPath

        return bool(MplPath(np.asarray(self.polygon)).contains_point(tuple(xy)))

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        p = np.asarray(self.polygon)
        return (float(p[:, 0].min()), float(p[:, 1].min()),
                float(p[:, 0].max()), float(p[:, 1].max()))

    @property
    def area(self) -> float:
        p = np.asarray(self.polygon)
        x, y = p[:, 0], p[:, 1]
        return float(0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


@dataclass
class Wall:
    id: str
    start: list[float]  # [x, y]
    end: list[float]
    thickness: float = 0.1
    height: float = 2.5
    # Ids of the rooms on either side; "exterior" for the outside of the house.
    rooms: list[str] = field(default_factory=list)

    @property
    def length(self) -> float:
        return float(math.dist(self.start, self.end))


@dataclass
class Door:
    """An opening in ``wall``, centred ``offset`` metres from the wall's start."""

    id: str
    wall: str
    offset: float
    width: float = 0.9
    height: float = 2.1
    rooms: list[str] = field(default_factory=list)


@dataclass
class HouseObject:
    id: str
    category: str
    room: str
    position: list[float]  # [x, y, z] of the footprint centre, z = bottom face
    yaw: float
    size: list[float]  # [width, depth, height]
    asset: str = ""  # ProcTHOR asset id the size came from, if any

    def footprint(self) -> np.ndarray:
        """The four (x, y) corners of the rotated footprint, counter-clockwise."""
        w, d = self.size[0] / 2, self.size[1] / 2
        local = np.array([[-w, -d], [w, -d], [w, d], [-w, d]])
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        R = np.array([[c, -s], [s, c]])
        return local @ R.T + np.asarray(self.position[:2])


@dataclass
class House:
    rooms: list[Room]
    walls: list[Wall]
    doors: list[Door]
    objects: list[HouseObject]
    seed: int | None = None
    # Where the furniture statistics came from, never the agent's knowledge
    # (docs/architecture.md, "Honest evaluation").
    furnishing_source: str = "procthor"
    version: int = SCHEMA_VERSION
    # The generator's size preset ("small", "hm3d"); "custom" for a hand-made house.
    # Written to the file only when not "small", so small house files stay as they were.
    size: str = "small"

    def room(self, room_id: str) -> Room:
        for r in self.rooms:
            if r.id == room_id:
                return r
        raise KeyError(f"no room with id {room_id!r}")

    def wall(self, wall_id: str) -> Wall:
        for w in self.walls:
            if w.id == wall_id:
                return w
        raise KeyError(f"no wall with id {wall_id!r}")

    def objects_of(self, category: str) -> list[HouseObject]:
        return [o for o in self.objects if o.category == category]

    def ensuite_bathrooms(self) -> int:
        """Bathrooms whose every door opens into one bedroom."""
        def ensuite(room):
            others = {rid for d in self.doors if room.id in d.rooms for rid in d.rooms if rid != room.id}
            return len(others) == 1 and self.room(others.pop()).type == "bedroom"

        return sum(ensuite(r) for r in self.rooms if r.type == "bathroom")

    def room_at(self, xy) -> Room | None:
        for r in self.rooms:
            if r.contains(xy):
                return r
        return None

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) over all rooms."""
        b = np.array([r.bounds for r in self.rooms])
        return (float(b[:, 0].min()), float(b[:, 1].min()),
                float(b[:, 2].max()), float(b[:, 3].max()))

    def to_dict(self) -> dict:
        return {
            "version": self.version,
            "seed": self.seed,
            "furnishing_source": self.furnishing_source,
            **({"size": self.size} if self.size != "small" else {}),
            "rooms": [asdict(r) for r in self.rooms],
            "walls": [asdict(w) for w in self.walls],
            "doors": [asdict(d) for d in self.doors],
            "objects": [asdict(o) for o in self.objects],
        }

    @staticmethod
    def from_dict(data: dict, source: str = "<dict>") -> House:
        return _parse_house(data, source)


# ----------------------------------------------------------------------------------
# Parsing with errors that name the field.

def _fail(source: str, where: str, msg: str):
    raise HouseFileError(f"{source}: {where}: {msg}")


def _number(source, where, value, *, positive=False, nonneg=False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        _fail(source, where, f"expected a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        _fail(source, where, f"expected a finite number, got {value!r}")
    if positive and v <= 0:
        _fail(source, where, f"must be > 0, got {value!r}")
    if nonneg and v < 0:
        _fail(source, where, f"must be >= 0, got {value!r}")
    return v


def _vector(source, where, value, n, *, positive=False) -> list[float]:
    if not isinstance(value, (list, tuple)) or len(value) != n:
        _fail(source, where, f"expected a list of {n} numbers, got {value!r}")
    return [_number(source, f"{where}[{i}]", v, positive=positive) for i, v in enumerate(value)]


def _string(source, where, value) -> str:
    if not isinstance(value, str) or not value:
        _fail(source, where, f"expected a non-empty string, got {value!r}")
    return value


def _fields(source, where, item, required: set[str], optional: set[str]) -> dict:
    if not isinstance(item, dict):
        _fail(source, where, f"expected a mapping, got {type(item).__name__}")
    missing = required - item.keys()
    if missing:
        _fail(source, where, f"missing field(s) {sorted(missing)}")
    unknown = item.keys() - required - optional
    if unknown:
        _fail(source, where, f"unknown field(s) {sorted(unknown)}")
    return item


def _unique_ids(source, name, items):
    seen = set()
    for i, it in enumerate(items):
        if it.id in seen:
            _fail(source, f"{name}[{i}].id", f"duplicate id {it.id!r}")
        seen.add(it.id)


def _parse_house(data, source: str) -> House:
    d = _fields(source, "house", data,
                {"version", "rooms", "walls", "doors", "objects"},
                {"seed", "furnishing_source", "size"})
    if d["version"] != SCHEMA_VERSION:
        _fail(source, "version", f"unsupported version {d['version']!r} (this build reads {SCHEMA_VERSION})")
    for key in ("rooms", "walls", "doors", "objects"):
        if not isinstance(d[key], list):
            _fail(source, key, f"expected a list, got {type(d[key]).__name__}")
    if not d["rooms"]:
        _fail(source, "rooms", "a house needs at least one room")

    rooms = []
    for i, r in enumerate(d["rooms"]):
        w = f"rooms[{i}]"
        _fields(source, w, r, {"id", "type", "polygon"}, set())
        rtype = _string(source, f"{w}.type", r["type"])
        if rtype not in ROOM_TYPES:
            _fail(source, f"{w}.type", f"unknown room type {rtype!r}; known: {list(ROOM_TYPES)}")
        poly = r["polygon"]
        if not isinstance(poly, list) or len(poly) < 3:
            _fail(source, f"{w}.polygon", f"expected at least 3 [x, y] vertices, got {poly!r}")
        rooms.append(Room(_string(source, f"{w}.id", r["id"]), rtype,
                          [_vector(source, f"{w}.polygon[{k}]", p, 2) for k, p in enumerate(poly)]))
    _unique_ids(source, "rooms", rooms)
    room_ids = {r.id for r in rooms} | {"exterior"}

    def room_refs(where, refs):
        if not isinstance(refs, list):
            _fail(source, where, f"expected a list of room ids, got {refs!r}")
        for k, ref in enumerate(refs):
            if ref not in room_ids:
                _fail(source, f"{where}[{k}]", f"unknown room id {ref!r}")
        return list(refs)

    walls = []
    for i, wd in enumerate(d["walls"]):
        w = f"walls[{i}]"
        _fields(source, w, wd, {"id", "start", "end"}, {"thickness", "height", "rooms"})
        wall = Wall(_string(source, f"{w}.id", wd["id"]),
                    _vector(source, f"{w}.start", wd["start"], 2),
                    _vector(source, f"{w}.end", wd["end"], 2),
                    _number(source, f"{w}.thickness", wd.get("thickness", 0.1), positive=True),
                    _number(source, f"{w}.height", wd.get("height", 2.5), positive=True),
                    room_refs(f"{w}.rooms", wd.get("rooms", [])))
        if wall.length <= 0:
            _fail(source, f"{w}.end", "wall has zero length")
        walls.append(wall)
    _unique_ids(source, "walls", walls)
    walls_by_id = {w.id: w for w in walls}

    doors = []
    for i, dd in enumerate(d["doors"]):
        w = f"doors[{i}]"
        _fields(source, w, dd, {"id", "wall", "offset"}, {"width", "height", "rooms"})
        wall_id = _string(source, f"{w}.wall", dd["wall"])
        if wall_id not in walls_by_id:
            _fail(source, f"{w}.wall", f"unknown wall id {wall_id!r}")
        door = Door(_string(source, f"{w}.id", dd["id"]), wall_id,
                    _number(source, f"{w}.offset", dd["offset"], nonneg=True),
                    _number(source, f"{w}.width", dd.get("width", 0.9), positive=True),
                    _number(source, f"{w}.height", dd.get("height", 2.1), positive=True),
                    room_refs(f"{w}.rooms", dd.get("rooms", [])))
        length = walls_by_id[wall_id].length
        if door.offset - door.width / 2 < -1e-9 or door.offset + door.width / 2 > length + 1e-9:
            _fail(source, f"{w}.offset", f"opening [{door.offset - door.width / 2:.3f}, "
                  f"{door.offset + door.width / 2:.3f}] m lies outside wall {wall_id!r} "
                  f"of length {length:.3f} m")
        doors.append(door)
    _unique_ids(source, "doors", doors)

    objects = []
    for i, od in enumerate(d["objects"]):
        w = f"objects[{i}]"
        _fields(source, w, od, {"id", "category", "room", "position", "yaw", "size"}, {"asset"})
        room = _string(source, f"{w}.room", od["room"])
        if room not in room_ids - {"exterior"}:
            _fail(source, f"{w}.room", f"unknown room id {room!r}")
        asset = od.get("asset", "")
        if not isinstance(asset, str):
            _fail(source, f"{w}.asset", f"expected a string, got {asset!r}")
        objects.append(HouseObject(
            _string(source, f"{w}.id", od["id"]),
            _string(source, f"{w}.category", od["category"]),
            room,
            _vector(source, f"{w}.position", od["position"], 3),
            _number(source, f"{w}.yaw", od["yaw"]),
            _vector(source, f"{w}.size", od["size"], 3, positive=True),
            asset))
    _unique_ids(source, "objects", objects)

    seed = d.get("seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)):
        _fail(source, "seed", f"expected an integer or null, got {seed!r}")
    fs = d.get("furnishing_source", "procthor")
    if not isinstance(fs, str):
        _fail(source, "furnishing_source", f"expected a string, got {fs!r}")
    size = d.get("size", "small")
    if size not in (*HOUSE_SIZES, "custom"):
        _fail(source, "size", f"expected one of {', '.join((*HOUSE_SIZES, 'custom'))}, got {size!r}")
    house = House(rooms, walls, doors, objects, seed, fs, SCHEMA_VERSION, size)
    check_house_geometry(house, source, _fail)
    return house


# ----------------------------------------------------------------------------------
# Files.

def house_file_sha256(path) -> str:
    """The SHA-256 of a house file's bytes: which house a result row ran in."""
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError as e:
        raise HouseFileError(f"{path}: cannot read house file: {e}") from e


def load_house(path) -> House:
    """Read and validate a house file (``.json``, ``.yaml`` or ``.yml``)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise HouseFileError(f"{path}: cannot read: {e}") from e
    try:
        if path.suffix.lower() in (".yaml", ".yml"):
            import yaml

            data = yaml.safe_load(text)
        else:
            data = json.loads(text)
    except Exception as e:  # noqa: BLE001 - any parse error becomes a HouseFileError
        raise HouseFileError(f"{path}: not valid {path.suffix.lstrip('.') or 'JSON'}: {e}") from e
    return _parse_house(data, str(path))


def save_house(house: House, path) -> None:
    """Write ``house`` atomically, as JSON or YAML by extension."""
    from clue_drake.util.io import atomic_write_text

    path = Path(path)
    data = house.to_dict()
    if path.suffix.lower() in (".yaml", ".yml"):
        import yaml

        text = yaml.safe_dump(data, sort_keys=False)
    else:
        text = json.dumps(data, indent=1)
    atomic_write_text(path, text)
