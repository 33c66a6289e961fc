"""ProcTHOR's furnishing statistics, read from the JSON files of the ``procthor`` package.

This is the house generator's only source of furnishing statistics (docs/architecture.md,
"Honest evaluation"): the
agent's commonsense knowledge (``clue_drake.knowledge``) must never furnish the houses
it is evaluated in, or the benchmark would measure agreement with itself.

The package's Python modules import ai2thor, so nothing here imports them: the JSON
databases are read by path, and the few numeric constants of ProcTHOR's own sampler
(e.g. ``P_W1_ASSET_SKIPPED``) are read from its source files with :func:`ast.literal_eval`
so they stay ProcTHOR's numbers rather than copies. ProcTHOR is y-up: an asset's
bounding box ``x`` is its width, ``z`` its depth and ``y`` its height. Every load is
cached; the returned containers are read-only.
"""

from __future__ import annotations

import ast
import importlib.util
import json
from dataclasses import dataclass
from functools import cache, cached_property
from pathlib import Path
from types import MappingProxyType

# Our room type -> ProcTHOR's room name (as in PRIORITY_ASSET_TYPES) and the suffix of
# its placement-annotation column (``in<Key>s``) and asset-group room weight.
PROCTHOR_ROOMS: MappingProxyType = MappingProxyType({
    "kitchen": "Kitchen",
    "living room": "LivingRoom",
    "bedroom": "Bedroom",
    "bathroom": "Bathroom",
})
# Our room types ProcTHOR's databases lack, furnished from the ones they have: a type's
# weight is its minimum over these ProcTHOR rooms, 0 for the dropped types (docs/houses.md).
DERIVED_ROOMS: MappingProxyType = MappingProxyType({
    "dining room": (("Kitchen", "LivingRoom"), ()),
    "office": (("Bedroom", "LivingRoom"), ()),
    "laundry room": (("Bathroom",), ("Toilet",)),
})
_GROUP_ROOM_KEYS = {"Kitchen": "kitchens", "LivingRoom": "livingRooms",
                    "Bedroom": "bedrooms", "Bathroom": "bathrooms"}


class ProcthorDataError(RuntimeError):
    """The procthor package or one of its data files is missing or malformed."""


@dataclass(frozen=True)
class PlacementAnnotation:
    """One object type's row of ``placement-annotations.json``."""

    object_type: str
    room_weights: MappingProxyType  # ProcTHOR room name -> 0 (never), 1 (rare), 2 (common)
    on_floor: bool
    on_edge: bool
    in_corner: bool
    in_middle: bool
    on_wall: bool
    multiple_per_room: bool

    def weight(self, procthor_room: str) -> int:
        return int(self.room_weights.get(procthor_room, 0))


@dataclass(frozen=True)
class AssetBox:
    """One asset's real bounding box (metres) in our z-up naming."""

    asset_id: str
    object_type: str
    width: float  # ProcTHOR boundingBox.x
    depth: float  # ProcTHOR boundingBox.z
    height: float  # ProcTHOR boundingBox.y


@dataclass(frozen=True)
class GroupMember:
    """One node of an asset group's tree (``asset_groups/*.json``).

    The layout fields keep ProcTHOR's meaning (see its ``AssetGroupGenerator``):
    ``anchor`` is the 3x3 cell (0..8, row-major over z then x) of the parent's box the
    child hangs from, ``x_alignment``/``z_alignment`` 0/1/2 shift the child by minus
    half, zero or plus half its own box, ``x``/``z`` are extra offsets in metres,
    ``rotation`` is the yaw in degrees (ProcTHOR: about y) and ``dtheta`` the uniform
    yaw jitter half-width in degrees."""

    instance_id: str
    name: str  # members with the same name share one chosen asset
    parent: str | None  # instance id of the parent, None for a root
    assets: tuple[tuple[str, str], ...]  # (object type, asset id) choices
    x: float
    z: float
    anchor: int
    x_alignment: int
    z_alignment: int
    vertical: str  # "nextTo" (same floor as the parent) or "above" (on top of it)
    rotation: float
    dtheta: float


@dataclass(frozen=True)
class AssetGroup:
    """A semantic asset group: several assets laid out together (TV + sofa, chairs
    around a dining table, a desk with its chair)."""

    name: str
    members: tuple[GroupMember, ...]  # parents before children
    room_weights: MappingProxyType  # ProcTHOR room name -> 0/1/2
    in_corner: bool
    on_edge: bool
    in_middle: bool
    allow_duplicates: bool

    def weight(self, procthor_room: str) -> int:
        return int(self.room_weights.get(procthor_room, 0))

    @cached_property  # asked on every room furnished; a frozen group's types never change
    def object_types(self) -> frozenset[str]:
        return frozenset(t for m in self.members for t, _ in m.assets)


@cache
def procthor_dir() -> Path:
    """The installed ``procthor`` package directory (found without importing it)."""
    spec = importlib.util.find_spec("procthor")
    if spec is None or not spec.submodule_search_locations:
        raise ProcthorDataError("the 'procthor' package (ProcTHOR's databases) is not "
                                "installed; it is a dependency of clue_drake")
    return Path(list(spec.submodule_search_locations)[0])


def _load_json(relative: str):
    path = procthor_dir() / relative
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise ProcthorDataError(f"{path}: cannot read ProcTHOR data: {e}") from e


@cache
def placement_annotations() -> MappingProxyType:
    """object type -> :class:`PlacementAnnotation` (``placement-annotations.json``);
    missing values count as 0/False, as ProcTHOR's own loader fills them."""
    raw = _load_json("databases/placement-annotations.json")
    out = {}
    for t in raw["instances"]:
        def flag(key):
            return bool(raw[key].get(t) or False)

        weights = {room: int(raw[f"in{room}s"].get(t) or 0) for room in _GROUP_ROOM_KEYS}
        out[t] = PlacementAnnotation(t, MappingProxyType(weights), flag("onFloor"),
                                     flag("onEdge"), flag("inCorner"), flag("inMiddle"),
                                     flag("onWall"), flag("multiplePerRoom"))
    return MappingProxyType(out)


@cache
def _asset_database() -> tuple[MappingProxyType, MappingProxyType]:
    raw = _load_json("databases/asset-database.json")
    by_type, by_id = {}, {}
    for t, assets in raw.items():
        boxes = []
        for a in assets:
            bb = a["boundingBox"]
            box = AssetBox(a["assetId"], a["objectType"], float(bb["x"]), float(bb["z"]),
                           float(bb["y"]))
            boxes.append(box)
            by_id[box.asset_id] = box
        by_type[t] = tuple(boxes)
    return MappingProxyType(by_type), MappingProxyType(by_id)


def assets_of_type(object_type: str) -> tuple[AssetBox, ...]:
    """Every asset of a ProcTHOR object type (empty if the type has none)."""
    return _asset_database()[0].get(object_type, ())


def asset(asset_id: str) -> AssetBox:
    """One asset by id; KeyError naming the id if ProcTHOR has no such asset."""
    try:
        return _asset_database()[1][asset_id]
    except KeyError:
        raise KeyError(f"ProcTHOR asset-database.json has no asset {asset_id!r}") from None


@cache
def asset_groups() -> MappingProxyType:
    """group name (file stem) -> :class:`AssetGroup`, in file-name order."""
    out = {}
    for path in sorted((procthor_dir() / "databases" / "asset_groups").glob("*.json")):
        raw = _load_json(f"databases/asset_groups/{path.name}")
        meta = raw["assetMetadata"]
        members = []
        stack = [(None, node) for node in reversed(raw["treeData"])]
        while stack:  # depth first, parents before children, as ProcTHOR walks it
            parent, node = stack.pop()
            iid = str(node["instanceId"])
            for child in reversed(node.get("children", [])):
                stack.append((iid, child))
            m = meta[iid]
            pos = m["position"]
            members.append(GroupMember(
                iid, m["name"], parent,
                tuple((t, a) for t, ids in m["assetIds"].items() for a in ids),
                float(pos["x"]), float(pos["z"]), int(pos["relativeAnchorToParent"]),
                int(pos["xAlignment"]), int(pos["zAlignment"]), pos["verticalAlignment"],
                float(m["rotation"]), float(m["randomness"]["dtheta"])))
        props = raw["groupProperties"]
        weights = {room: int(props["roomWeights"][key]) for room, key in _GROUP_ROOM_KEYS.items()}
        loc = props["location"]
        out[path.stem] = AssetGroup(path.stem, tuple(members), MappingProxyType(weights),
                                    bool(loc["corner"]), bool(loc["edge"]), bool(loc["middle"]),
                                    bool(props["properties"]["allowDuplicates"]))
    return MappingProxyType(out)


@cache
def receptacle_probabilities() -> MappingProxyType:
    """receptacle type -> {object type -> p}: how often ProcTHOR's source scenes have that
    object on that receptacle (``receptacles.json``)."""
    raw = _load_json("databases/receptacles.json")
    return MappingProxyType({r: MappingProxyType({t: float(v["p"]) for t, v in objs.items()})
                             for r, objs in raw.items()})


# The constants of ProcTHOR's sampler we follow, and the source file each lives in.
_CONSTANT_FILES = {
    "constants.py": ("PRIORITY_ASSET_TYPES", "P_CHOOSE_ASSET_GROUP", "P_W1_ASSET_SKIPPED",
                     "P_CHOOSE_EDGE", "PADDING_AGAINST_WALL", "MARGIN"),
    "generation/objects.py": ("P_ALLOW_HOUSE_PLANT_GROUP", "P_ALLOW_TV_GROUP"),
    "generation/wall_objects.py": ("PAINTINGS_PER_ROOM", "NO_PAINTINGS_ABOVE_ASSETS_OF_HEIGHT",
                                   "PAINTING_WALL_PADDING"),
    "generation/small_objects.py": ("HOUSE_PLANT_MAX_HEIGHT", "MAX_OF_TYPE_ON_RECEPTACLE",
                                    "PARENT_BIAS", "CHILD_BIAS"),
}


def _literal(node):
    """A literal, or ProcTHOR's ``defaultdict(lambda: c, {...})`` as {"default": c, "values": {...}}."""
    if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "defaultdict"
            and len(node.args) == 2 and isinstance(node.args[0], ast.Lambda)):
        return {"default": ast.literal_eval(node.args[0].body), "values": ast.literal_eval(node.args[1])}
    return ast.literal_eval(node)


def _parse(relative: str) -> ast.Module:
    path = procthor_dir() / relative
    try:
        return ast.parse(path.read_text())
    except (OSError, SyntaxError) as e:
        raise ProcthorDataError(f"{path}: cannot read ProcTHOR constants: {e}") from e


@cache
def sampler_constants() -> MappingProxyType:
    """ProcTHOR's sampler constants by name (literal top-level assignments of its source
    files, evaluated with :func:`ast.literal_eval`, never imported)."""
    out = {}
    for relative, names in _CONSTANT_FILES.items():
        for node in _parse(relative).body:
            target = node.target if isinstance(node, ast.AnnAssign) else (
                node.targets[0] if isinstance(node, ast.Assign) and len(node.targets) == 1 else None)
            if isinstance(target, ast.Name) and target.id in names and node.value is not None:
                out[target.id] = _literal(node.value)
        missing = [n for n in names if n not in out]
        if missing:
            raise ProcthorDataError(f"{procthor_dir() / relative}: constants {missing} not found")
    return MappingProxyType(out)


@cache
def small_object_house_bias() -> tuple[float, float, float, float]:
    """(lower, upper, a, b) of ProcTHOR's ``randomize_bias``: one bias per house,
    ``lower + (upper - lower) * Beta(a, b)``, added to every small object's spawn chance.
    Read from the function's body (its ``lower``/``upper`` assignments and the keywords
    of its ``beta`` call), never imported."""
    relative = "generation/small_objects.py"
    for fn in _parse(relative).body:
        if isinstance(fn, ast.FunctionDef) and fn.name == "randomize_bias":
            found = {}
            for node in ast.walk(fn):
                if isinstance(node, ast.Assign) and isinstance(node.targets[0], ast.Name):
                    if node.targets[0].id in ("lower", "upper"):
                        found[node.targets[0].id] = ast.literal_eval(node.value)
                elif isinstance(node, ast.Call) and getattr(node.func, "attr", "") == "beta":
                    found.update({k.arg: ast.literal_eval(k.value) for k in node.keywords})
            if set(found) >= {"lower", "upper", "a", "b"}:
                return (float(found["lower"]), float(found["upper"]), float(found["a"]), float(found["b"]))
    raise ProcthorDataError(f"{procthor_dir() / relative}: randomize_bias's lower, upper, a, b not found")
