"""The error model that makes the simulated backend err like real models (issue 12):
its knobs, and the pure mask, viewpoint and room-classifier operations it needs.

Every rate in :class:`PerceptionErrorParams` is its value at ``noise_scale`` 1 (the
documented default, ``docs/perception.md`` gives each one's source); the backends
multiply each by ``noise_scale`` (0: today's near-oracle exactly, 2: harsh), see
:meth:`PerceptionErrorParams.scaled`.

Correlated errors. A real detector that mistakes a chair for a couch does it again
from the same side. An instance's draws (detected?, confused?, its mask's errors) come,
with probability ``viewpoint_correlation``, from a generator seeded by the instance id
and a coarse viewpoint bin (the bearing from the object to the camera in 45° sectors,
the range in 1 m bins), otherwise from one seeded by the frame: errors repeat where
the view repeats, and every marginal rate stays what is configured, since both
generators give the same distribution.
"""

import math
import zlib
from dataclasses import dataclass, field, fields

import cv2
import numpy as np

# Look-alikes by appearance beyond the four pairs of simulated.DEFAULT_CONFUSIONS,
# true -> {reported: rate} (assumed: pairs of similar shape and material).
EXTRA_CONFUSIONS: dict[str, dict[str, float]] = {
    "chair": {"stool": 0.03},
    "stool": {"chair": 0.06},
    "ottoman": {"chair": 0.04, "couch": 0.04},
    "dog bed": {"bed": 0.05},
    "laptop": {"tv": 0.05},
    "microwave": {"tv": 0.03},
    "floor lamp": {"potted plant": 0.03},
    "sink": {"toilet": 0.03},
    "toilet": {"sink": 0.02},
    "washing machine": {"clothes dryer": 0.10},
    "clothes dryer": {"washing machine": 0.10},
    "side table": {"coffee table": 0.08},
    "coffee table": {"side table": 0.08},
    "desk": {"dining table": 0.06},
    "dining table": {"desk": 0.06},
    # Small objects on surfaces, only those ApexNav's list of a target's look-alikes
    # names (docs/perception.md, "Small objects as look-alikes"); rates assumed.
    "table lamp": {"potted plant": 0.03},
    "teddy bear": {"potted plant": 0.03},
}

# Offset of a true positive's mean confidence per class: 0.4 x (its COCO AP - the six
# targets' mean AP 42.0) / 100, AutoAssign R50 per-class AP (chair 26.0, plant 25.5,
# couch 42.7, bed 45.0, tv 55.2, toilet 57.6), so hard classes score lower.
CLASS_CONFIDENCE_OFFSETS: dict[str, float] = {
    "chair": -0.064, "potted plant": -0.066, "couch": 0.003, "bed": 0.012,
    "tv": 0.053, "toilet": 0.062,
}

# Rooms a room classifier mixes up, true -> {predicted: rate} (assumed; see docs).
ROOM_CONFUSIONS: dict[str, dict[str, float]] = {
    "bedroom": {"living room": 0.12},
    "living room": {"bedroom": 0.08, "dining room": 0.04},
    "kitchen": {"dining room": 0.12},
    "dining room": {"kitchen": 0.12, "living room": 0.04},
    "office": {"bedroom": 0.06, "living room": 0.04},
    "hallway": {"living room": 0.06},
    "laundry room": {"bathroom": 0.06, "kitchen": 0.04},
    "bathroom": {"laundry room": 0.03},
}

# Objects that make a view look like a room type to a room classifier (assumed).
ROOM_OBJECT_CUES: dict[str, str] = {
    "bed": "bedroom", "couch": "living room", "tv": "living room", "dining table": "dining room",
    "refrigerator": "kitchen", "kitchen counter": "kitchen", "microwave": "kitchen",
    "toilet": "bathroom", "washing machine": "laundry room", "clothes dryer": "laundry room",
    "desk": "office",
}

# Surfaces whose texture a detector hallucinates objects on (assumed).
TEXTURED_CATEGORIES: tuple[str, ...] = ("picture", "shelving unit", "dresser", "kitchen counter",
                                        "laundry hamper")


def _copy_rows(rows):
    return {k: dict(v) for k, v in rows.items()}


@dataclass
class PerceptionErrorParams:
    """Error sources of the simulated backend at ``noise_scale`` 1 (docs/perception.md)."""

    # --- correlation ---
    viewpoint_correlation: float = 0.8
    """Probability that an instance's or room's draws are those of its viewpoint bin,
    not fresh for the frame (module docstring). Capped at 1 when scaled."""
    viewpoint_sector_deg: float = 45.0
    """Width of a bearing sector of the viewpoint bin (not scaled)."""
    viewpoint_range_m: float = 1.0
    """Width of a range bin (objects) and of a camera-position cell (rooms); not scaled."""
    # --- detector ---
    extra_confusions: dict[str, dict[str, float]] = field(
        default_factory=lambda: _copy_rows(EXTRA_CONFUSIONS))
    """Look-alike confusions added to ``SimulatedPerceptionParams.confusions``."""
    class_confidence_offsets: dict[str, float] = field(
        default_factory=lambda: dict(CLASS_CONFIDENCE_OFFSETS))
    """Added to a true positive's mean confidence, per class."""
    distance_recall_drop: float = 0.3
    """Recall lost from ``distance_recall_near`` to ``distance_recall_far`` (linear)."""
    distance_recall_near: float = 2.0
    distance_recall_far: float = 5.0
    texture_false_positive_rate: float = 0.02
    """Chance per frame, textured surface in view and queried class of a detection of
    that class on the surface (it localises on the surface, so it repeats in 3D)."""
    textured_categories: list[str] = field(default_factory=lambda: list(TEXTURED_CATEGORIES))
    # --- masks and boxes ---
    mask_boundary_px: float = 2.0
    """σ of the signed erode (<0) / dilate (>0) radius applied to a mask, pixels."""
    partial_mask_rate: float = 0.2
    """Chance that a large (>= ``partial_mask_min_share`` of the image) or border-cut
    instance's mask covers only part of it (a half-plane keeps 40-80 %)."""
    partial_mask_min_share: float = 0.05
    bleed_rate: float = 0.1
    """Chance that a mask spreads ``bleed_px`` onto the surface behind it."""
    bleed_px: int = 8
    split_rate: float = 0.05
    """Chance that an instance comes back as two detections (mask cut across its long side)."""
    merge_rate: float = 0.05
    """Chance that an instance's mask and box swallow a touching neighbour instance."""
    box_jitter: float = 0.05
    """σ of each box edge's shift, as a share of the box side."""
    # --- image-text scorer ---
    itc_view_noise: float = 0.02
    """Per-view σ added (in quadrature) to ``score_noise``."""
    itc_bias: float = 0.015
    """σ of a fixed bias per (instance or room, prompt), weighted by its view share."""
    room_confusions: dict[str, dict[str, float]] = field(
        default_factory=lambda: _copy_rows(ROOM_CONFUSIONS))
    """Room classifier: true room type -> {predicted type: rate}."""
    room_object_pull: float = 0.5
    """Added to a room's chance of being taken for type r, per unit of centre-weighted view
    share of objects that cue r (``room_object_cues``): a couch filling a fifth of a
    bedroom view adds 0.1 to "living room"."""
    room_object_cues: dict[str, str] = field(default_factory=lambda: dict(ROOM_OBJECT_CUES))
    """Object category -> the room type it makes a view look like."""

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raise ValueError naming the first bad field (YAML loading skips __post_init__)."""
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, (int, float)) and not v >= 0:
                raise ValueError(f"PerceptionErrorParams.{f.name}: must be >= 0, got {v!r}")
        for name in ("viewpoint_sector_deg", "viewpoint_range_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"PerceptionErrorParams.{name}: must be > 0")
        if not self.distance_recall_near < self.distance_recall_far:
            raise ValueError("PerceptionErrorParams.distance_recall_near must be < _far")
        for name in ("extra_confusions", "room_confusions"):
            for true, row in getattr(self, name).items():
                if any(r < 0 for r in row.values()):
                    raise ValueError(f"PerceptionErrorParams.{name}[{true!r}]: rates must be >= 0")

    def scaled(self, noise_scale: float) -> "PerceptionErrorParams":
        """A copy with every rate and magnitude multiplied by ``noise_scale`` (bin sizes
        and distances kept; the correlation capped at 1)."""
        if not noise_scale >= 0:
            raise ValueError(f"noise_scale must be >= 0, got {noise_scale!r}")
        keep = {"viewpoint_sector_deg", "viewpoint_range_m", "distance_recall_near",
                "distance_recall_far", "partial_mask_min_share", "bleed_px", "textured_categories",
                "room_object_cues"}
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in keep:
                out[f.name] = v
            elif isinstance(v, dict):
                out[f.name] = ({k: {r: noise_scale * x for r, x in row.items()}
                                for k, row in v.items()} if f.name.endswith("confusions")
                               else {k: noise_scale * x for k, x in v.items()})
            else:
                out[f.name] = noise_scale * v
        out["viewpoint_correlation"] = min(1.0, out["viewpoint_correlation"])
        return PerceptionErrorParams(**out)


def merge_confusions(base: dict, extra: dict) -> dict[str, dict[str, float]]:
    """``base`` rows with ``extra``'s non-zero rates added; raises where a row sums past 1."""
    out = _copy_rows(base)
    for true, row in extra.items():
        for reported, rate in row.items():
            if rate > 0:
                out.setdefault(true, {})
                out[true][reported] = out[true].get(reported, 0.0) + rate
    for true, row in out.items():
        if sum(row.values()) > 1.0:
            raise ValueError(f"confusion rates of {true!r} sum past 1 at this noise_scale: {row}")
    return out


def room_row(base: dict[str, float], true_type: str, cues: dict[str, float], pull: float
             ) -> dict[str, float]:
    """The room classifier's confusion row for a room of ``true_type``: ``base`` plus
    ``pull`` x the view share of objects cueing each other type (``cues``), scaled down
    to sum to 1 where it would exceed it."""
    row = dict(base)
    if pull > 0:
        for room_type, share in cues.items():
            if room_type != true_type and share > 0:
                row[room_type] = row.get(room_type, 0.0) + pull * share
        total = sum(row.values())
        if total > 1:
            row = {k: v / total for k, v in row.items()}
    return row


def pick(row: dict[str, float], u: float, default: str) -> str:
    """The entry of ``row`` that ``u`` in [0, 1) falls on (rates stacked in order), else ``default``."""
    edge = 0.0
    for name, rate in row.items():
        edge += rate
        if u < edge:
            return name
    return default


def name_hash(name: str) -> int:
    return zlib.crc32(name.encode())


def correlated_rng(seed: int, stream: int, frame_hash: int, name: str, view_bin: tuple[int, ...],
                   correlation: float) -> np.random.Generator:
    """The generator of ``name``'s draws in this frame: its viewpoint bin's with
    probability ``correlation`` (module docstring), else the frame's. With
    ``correlation`` 0 it is exactly ``default_rng([seed, stream, frame_hash, crc(name)])``."""
    if correlation > 0:
        choose = np.random.default_rng([seed, stream + 1000, frame_hash, name_hash(name)]).random()
        if choose < correlation:
            return np.random.default_rng([seed, stream + 2000, *view_bin, name_hash(name)])
    return np.random.default_rng([seed, stream, frame_hash, name_hash(name)])


_BIN_OFFSET = 1 << 20  # seeds must be non-negative; bins can be negative


def object_view_bin(point_W: np.ndarray | None, X_WC: np.ndarray, sector_deg: float,
                    range_m: float) -> tuple[int, int]:
    """(bearing sector from the object to the camera, range bin); without a 3D point
    (no valid depth on the object) the camera heading's sector and range bin -1."""
    cam = X_WC[:2, 3]
    if point_W is None:
        axis = X_WC[:2, 2]
        bearing, rng_bin = math.atan2(-axis[1], -axis[0]), -1
    else:
        d = cam - point_W[:2]
        bearing, rng_bin = math.atan2(d[1], d[0]), int(math.hypot(*d) // range_m)
    sector = int((bearing % (2 * math.pi)) // math.radians(sector_deg))
    return sector, rng_bin + 1


def camera_view_bin(X_WC: np.ndarray, sector_deg: float, cell_m: float) -> tuple[int, int, int]:
    """(camera cell x, cell y, heading sector), offset non-negative: a room seen from
    about the same place and heading."""
    axis = X_WC[:2, 2]
    sector = int((math.atan2(axis[1], axis[0]) % (2 * math.pi)) // math.radians(sector_deg))
    ix, iy = (int(math.floor(c / cell_m)) + _BIN_OFFSET for c in X_WC[:2, 3])
    return ix, iy, sector


def mask_point_W(mask: np.ndarray, depth: np.ndarray, K, X_WC: np.ndarray, box=None
                 ) -> np.ndarray | None:
    """World point at the mask's pixel centroid and median valid depth (None: no valid
    depth). ``box`` (x0, y0, x1, y1), where known, bounds the pixels looked at."""
    if box is None:
        return window_point_W(mask, depth, 0, 0, K, X_WC)
    x0, y0 = int(box[0]), int(box[1])
    win = (slice(y0, int(math.ceil(box[3]))), slice(x0, int(math.ceil(box[2]))))
    return window_point_W(mask[win], depth[win], y0, x0, K, X_WC)


def window_point_W(mask: np.ndarray, depth: np.ndarray, y0: int, x0: int, K, X_WC: np.ndarray
                   ) -> np.ndarray | None:
    """:func:`mask_point_W` of a mask and depth cut from the image at row ``y0``,
    column ``x0``."""
    z = depth[mask]
    z = z[np.isfinite(z) & (z > 0)]
    if z.size == 0:
        return None
    v, u = np.nonzero(mask)
    v, u = v + y0, u + x0
    zc = float(np.median(z))
    p_C = np.array([(u.mean() - K.cx) / K.fx * zc, (v.mean() - K.cy) / K.fy * zc, zc, 1.0])
    return (X_WC @ p_C)[:3]


def _disk(radius: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))


def dilate(mask: np.ndarray, radius: int) -> np.ndarray:
    return cv2.dilate(mask.astype(np.uint8), _disk(radius)).astype(bool)


def boundary_error(mask: np.ndarray, radius: int) -> np.ndarray:
    """Dilate (radius > 0) or erode (< 0) by |radius| pixels; an erosion that would
    empty the mask leaves it as it is (a detector still returns something)."""
    if radius == 0:
        return mask
    if radius > 0:
        return dilate(mask, radius)
    out = cv2.erode(mask.astype(np.uint8), _disk(-radius)).astype(bool)
    return out if out.any() else mask


def partial(mask: np.ndarray, angle: float, keep: float) -> np.ndarray:
    """The share ``keep`` of ``mask``'s pixels on one side of a line at ``angle``."""
    v, u = np.nonzero(mask)
    proj = u * math.cos(angle) + v * math.sin(angle)
    cut = np.quantile(proj, keep)
    out = np.zeros_like(mask)
    sel = proj <= cut
    out[v[sel], u[sel]] = True
    return out


def bleed(mask: np.ndarray, depth: np.ndarray, radius: int, behind_m: float = 0.1) -> np.ndarray:
    """``mask`` grown by ``radius`` px onto pixels at least ``behind_m`` farther than its
    median depth (the wall or floor behind; no return beyond range counts as behind)."""
    ring = dilate(mask, radius) & ~mask
    z = depth[mask]
    z = z[np.isfinite(z) & (z > 0)]
    if z.size == 0:
        return mask
    behind = ring & ((depth > np.median(z) + behind_m) | np.isinf(depth))
    return mask | behind


def split(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``mask`` cut in two across the middle of its longer box side."""
    v, u = np.nonzero(mask)
    horizontal = np.ptp(u) >= np.ptp(v)
    coord = u if horizontal else v
    mid = np.median(coord)
    a, b = np.zeros_like(mask), np.zeros_like(mask)
    a[v[coord <= mid], u[coord <= mid]] = True
    b[v[coord > mid], u[coord > mid]] = True
    return a, b


def mask_box(mask: np.ndarray) -> tuple[float, float, float, float]:
    """(x0, y0, x1, y1) of ``mask``, x1/y1 exclusive."""
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    return float(cols[0]), float(rows[0]), float(cols[-1] + 1), float(rows[-1] + 1)


def jitter_box(box, shifts: np.ndarray, width: int, height: int):
    """``box`` with each edge moved by ``shifts`` (shares of its side), kept in the image
    and at least one pixel wide."""
    x0, y0, x1, y1 = box
    bw, bh = x1 - x0, y1 - y0
    x0 = min(max(0.0, x0 + shifts[0] * bw), width - 1.0)
    y0 = min(max(0.0, y0 + shifts[1] * bh), height - 1.0)
    x1 = min(max(x0 + 1.0, x1 + shifts[2] * bw), float(width))
    y1 = min(max(y0 + 1.0, y1 + shifts[3] * bh), float(height))
    return float(x0), float(y0), float(x1), float(y1)


def iou(a: np.ndarray, b: np.ndarray) -> float:
    union = np.count_nonzero(a | b)
    return np.count_nonzero(a & b) / union if union else 1.0
