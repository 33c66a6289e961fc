"""Furniture shapes: each house object drawn as a few primitives inside its box.

The CLUE paper evaluates in HM3D's scanned houses (§V-A); our houses are generated,
so the camera needs objects that look like what they are (a bed has a headboard, a
chair has legs and a back) for the image-text and detection stages to have something
to see. :func:`primitive_parts` turns one :class:`HouseObject` into those parts.

Object frame (see ``house.py``): origin at the centre of the footprint on the floor,
x along the width ``size[0]``, y along the depth ``size[1]``, z up; the object faces
+y, so backs (bed headboard, couch and chair backs, toilet tank) are at -y. Every part
lies inside the box [-w/2, w/2] x [-d/2, d/2] x [0, h] and is axis-aligned in the object
frame, so its pose is just the position of its centre.
"""

from __future__ import annotations

from dataclasses import dataclass

from clue_drake.world.house import HouseObject

BOX = "box"
CYLINDER = "cylinder"  # axis along the object frame's z
SPHERE = "sphere"


@dataclass(frozen=True)
class Part:
    """One primitive. ``size`` is (x, y, z) extents for a box, (radius, length) for a
    cylinder (axis along z) and (radius,) for a sphere; ``center`` is the primitive's
    centre in the object frame; ``rgba`` its diffuse colour in [0, 1]."""

    kind: str
    size: tuple[float, ...]
    center: tuple[float, float, float]
    rgba: tuple[float, float, float, float]


# One colour per material, so similar furniture looks alike across houses.
WOOD = (0.55, 0.38, 0.22, 1.0)
DARK_WOOD = (0.35, 0.22, 0.12, 1.0)
FABRIC_BLUE = (0.25, 0.35, 0.60, 1.0)
FABRIC_RED = (0.62, 0.22, 0.20, 1.0)
LINEN = (0.93, 0.92, 0.88, 1.0)
PORCELAIN = (0.96, 0.96, 0.97, 1.0)
SCREEN = (0.05, 0.05, 0.07, 1.0)
PLASTIC_BLACK = (0.12, 0.12, 0.12, 1.0)
TERRACOTTA = (0.72, 0.38, 0.22, 1.0)
LEAF_GREEN = (0.18, 0.52, 0.20, 1.0)
METAL = (0.70, 0.71, 0.73, 1.0)
LAMP_SHADE = (0.98, 0.92, 0.70, 1.0)

# Colours of the plain-box categories; anything not listed is grey.
BOX_COLOURS: dict[str, tuple[float, float, float, float]] = {
    "dresser": WOOD,
    "tv stand": DARK_WOOD,
    "shelving unit": WOOD,
    "refrigerator": METAL,
    "kitchen counter": (0.80, 0.78, 0.72, 1.0),
    "sink": PORCELAIN,
    "trash can": (0.30, 0.45, 0.35, 1.0),
    "ottoman": FABRIC_RED,
    "picture": (0.85, 0.70, 0.40, 1.0),
    "vase": (0.30, 0.50, 0.75, 1.0),
    "washing machine": PORCELAIN,
    "clothes dryer": PORCELAIN,
    "laundry hamper": (0.75, 0.68, 0.50, 1.0),
    "dog bed": (0.50, 0.35, 0.30, 1.0),
    "laptop": (0.25, 0.25, 0.28, 1.0),
    "microwave": PLASTIC_BLACK,
    "safe": (0.25, 0.27, 0.30, 1.0),
    # Small objects on surfaces (world/small_objects.py): plain boxes; the look-alikes of
    # targets and the larger ones get their material, the rest stay grey.
    "table lamp": LAMP_SHADE,
    "teddy bear": (0.60, 0.42, 0.25, 1.0),
    "pillow": LINEN,
    "book": FABRIC_RED,
    "statue": PORCELAIN,
    "plate": PORCELAIN,
    "bowl": PORCELAIN,
    "toilet paper": PORCELAIN,
    "computer": PLASTIC_BLACK,
    "coffee maker": PLASTIC_BLACK,
    "toaster": METAL,
    "kettle": METAL,
    "pot": METAL,
    "pan": PLASTIC_BLACK,
    "box": (0.70, 0.55, 0.35, 1.0),
}
DEFAULT_COLOUR = (0.60, 0.60, 0.60, 1.0)


def _box(x0, x1, y0, y1, z0, z1, rgba) -> Part:
    """A box from its extents (easier to check against the bounding box than centres)."""
    return Part(BOX, (x1 - x0, y1 - y0, z1 - z0),
                ((x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2), rgba)


def _cylinder(x, y, radius, z0, z1, rgba) -> Part:
    return Part(CYLINDER, (radius, z1 - z0), (x, y, (z0 + z1) / 2), rgba)


def _legs(w, d, z1, side, rgba, inset=0.0) -> list[Part]:
    """Four square legs of width ``side`` under the corners, from the floor to ``z1``."""
    xs = w / 2 - inset - side / 2
    ys = d / 2 - inset - side / 2
    return [_box(sx * xs - side / 2, sx * xs + side / 2, sy * ys - side / 2, sy * ys + side / 2,
                 0.0, z1, rgba) for sx in (-1, 1) for sy in (-1, 1)]


def _bed(w, d, h):
    head = min(0.08, 0.1 * d)
    frame_top = 0.3 * h
    return [
        _box(-w / 2, w / 2, -d / 2 + head, d / 2, 0.0, frame_top, WOOD),
        _box(-w / 2 + 0.02 * w, w / 2 - 0.02 * w, -d / 2 + head, d / 2 - 0.02 * d,
             frame_top, 0.55 * h, LINEN),
        _box(-w / 2, w / 2, -d / 2, -d / 2 + head, 0.0, h, DARK_WOOD),
    ]


def _chair(w, d, h):
    seat_z = 0.5 * h
    seat_t = 0.06 * h
    leg = min(0.04, 0.1 * min(w, d))
    back = min(0.06, 0.12 * d)
    return [
        *_legs(w, d, seat_z - seat_t, leg, DARK_WOOD),
        _box(-w / 2, w / 2, -d / 2, d / 2, seat_z - seat_t, seat_z, FABRIC_RED),
        _box(-w / 2, w / 2, -d / 2, -d / 2 + back, seat_z, h, DARK_WOOD),
    ]


def _couch(w, d, h):
    back = 0.25 * d
    arm = min(0.2, 0.12 * w)
    seat_z = 0.45 * h
    arm_z = 0.7 * h
    return [
        _box(-w / 2 + arm, w / 2 - arm, -d / 2 + back, d / 2, 0.0, seat_z, FABRIC_BLUE),
        _box(-w / 2, w / 2, -d / 2, -d / 2 + back, 0.0, h, FABRIC_BLUE),
        _box(-w / 2, -w / 2 + arm, -d / 2 + back, d / 2, 0.0, arm_z, FABRIC_BLUE),
        _box(w / 2 - arm, w / 2, -d / 2 + back, d / 2, 0.0, arm_z, FABRIC_BLUE),
    ]


def _tv(w, d, h):
    screen_t = min(0.05, 0.5 * d)
    foot_z = 0.05 * h
    neck_z = 0.15 * h
    return [
        _box(-0.15 * w, 0.15 * w, -d / 2, d / 2, 0.0, foot_z, PLASTIC_BLACK),
        _box(-0.03 * w, 0.03 * w, -screen_t / 2, screen_t / 2, foot_z, neck_z, PLASTIC_BLACK),
        _box(-w / 2, w / 2, -screen_t / 2, screen_t / 2, neck_z, h, SCREEN),
    ]


def _toilet(w, d, h):
    tank_d = 0.3 * d
    radius = min(w / 2, (d - tank_d) / 2)
    bowl_y = d / 2 - radius
    return [
        # Pedestal from the tank to the bowl centre, then the round bowl on it.
        _box(-0.3 * w, 0.3 * w, -d / 2 + tank_d, bowl_y, 0.0, 0.5 * h, PORCELAIN),
        _cylinder(0.0, bowl_y, radius, 0.25 * h, 0.5 * h, PORCELAIN),
        _box(-w / 2, w / 2, -d / 2, -d / 2 + tank_d, 0.0, h, PORCELAIN),
    ]


def _potted_plant(w, d, h):
    r_pot = 0.35 * min(w, d)
    pot_top = 0.3 * h
    r_leaf = min(min(w, d) / 2, 0.35 * h)
    leaf_z = h - r_leaf
    parts = [_cylinder(0.0, 0.0, r_pot, 0.0, pot_top, TERRACOTTA)]
    if leaf_z - r_leaf > pot_top:  # a tall plant: a stem up to the foliage
        parts.append(_cylinder(0.0, 0.0, 0.1 * r_pot, pot_top, leaf_z, DARK_WOOD))
    parts.append(Part(SPHERE, (r_leaf,), (0.0, 0.0, leaf_z), LEAF_GREEN))
    return parts


def _table(w, d, h, rgba=WOOD):
    top_t = min(0.05, 0.1 * h)
    leg = min(0.06, 0.1 * min(w, d))
    return [*_legs(w, d, h - top_t, leg, rgba, inset=0.02 * min(w, d)),
            _box(-w / 2, w / 2, -d / 2, d / 2, h - top_t, h, rgba)]


def _floor_lamp(w, d, h):
    r = min(w, d) / 2
    shade_z = 0.75 * h
    return [
        _cylinder(0.0, 0.0, 0.6 * r, 0.0, 0.03 * h, METAL),
        _cylinder(0.0, 0.0, 0.06 * r, 0.03 * h, shade_z, METAL),
        _cylinder(0.0, 0.0, r, shade_z, h, LAMP_SHADE),
    ]


_SHAPERS = {
    "bed": _bed,
    "chair": _chair,
    "couch": _couch,
    "tv": _tv,
    "toilet": _toilet,
    "potted plant": _potted_plant,
    "dining table": _table,
    "coffee table": _table,
    "side table": _table,
    "desk": lambda w, d, h: _table(w, d, h, DARK_WOOD),
    "stool": _table,
    "floor lamp": _floor_lamp,
}


def primitive_parts(obj: HouseObject) -> list[Part]:
    """The primitives that draw ``obj`` in its own frame (see the module docstring).
    Categories without a recognisable shape here are one box of their full size."""
    w, d, h = (float(s) for s in obj.size)
    if min(w, d, h) <= 0:
        raise ValueError(f"object {obj.id!r}: size must be positive, got {obj.size}")
    shaper = _SHAPERS.get(obj.category)
    if shaper is None:
        return [_box(-w / 2, w / 2, -d / 2, d / 2, 0.0, h,
                     BOX_COLOURS.get(obj.category, DEFAULT_COLOUR))]
    return shaper(w, d, h)
