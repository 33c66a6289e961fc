"""Simulated perception backends: the paper's BLIP-2 scorer (§III-B, v_target and
§III-C, v_room) and its object detector (§III-E, contextual objects; §III-F, target
candidates), imitated from the rendered label image alone.

Both backends read only what the current frame shows: the label image, mapped through
a :class:`~clue_drake.world.labels.LabelLookup` to instance, category and room. They
never see the house file or anything out of view.

Scorer. Each prompt names one object category or one room type (see
:func:`resolve_prompt`). Its similarity is a saturating function of the
centre-weighted share ``f`` of the view that shows that category (object pixels) or
that room type (floor, wall and object pixels of rooms of that type)::

    w(u, v) = exp(-(du² + dv²) / (2 σ_c²)),  du, dv = pixel offset from the image
              centre in half-widths / half-heights (a VLM attends to the middle)
    f       = Σ w·[pixel shows the prompt] / Σ w
    s       = s_bg + (s_max - s_bg) · (1 - exp(-f / f_sat)) + N(0, σ_s²),
              clipped to [0, 0.5]

With the defaults a view with nothing of the prompt scores s_bg = 0.12, a toilet filling
a tenth of the (weighted) view about 0.31 and a view filled with it about 0.42: VLFM's
BLIP-2 ITC cosines sit in 0.0-0.45 with a background near 0.10-0.15.

Detector. Each visible instance with at least ``min_pixels`` pixels is detected with
probability::

    p = (1 - p_miss) · (1 - exp(-a / a_s)) · exp(-κ t)

``a`` its visible area in pixels, ``t`` its truncation: the share of
its bounding-box perimeter lying on the image border (0 when fully inside). A
detected instance is reported as a look-alike category with the configured confusion
rates (chair/couch, tv/picture, plant/vase, bed/couch), and each queried class gets a
Poisson number of false positives per frame (a rectangle somewhere in the view).

Randomness. Every draw comes from a numpy Generator seeded by (seed, stream, a hash
of the label image, the instance / prompt / class name): the same frame always gives
the same answer (a real model is deterministic on one image too), different frames
give independent errors, and an instance's fate does not depend on which other
classes were asked for. ``Detection.extras`` carries the simulator's ground truth
(``instance_id`` and ``true_category``; both "" for a false positive; with the error
model also ``mask_errors`` and, for a textured-surface false positive,
``surface_instance``) for benchmarks and tests only; the navigation stack must not read it.

Error model. With ``noise_scale`` > 0 (``PerceptionConfig`` defaults to 1) the sources of
:class:`~clue_drake.perception.errors.PerceptionErrorParams` come on top, each scaled:
draws correlated by instance and viewpoint, more look-alikes, per-class confidences,
distance-dependent recall, mask and box errors, false positives on textured surfaces,
a larger per-view score noise, a per-instance/per-room score bias, and a room classifier
with confusions (docs/perception.md). At ``noise_scale`` 0 every output is exactly
that of the model above.
"""


import functools
import math
import re
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import NamedTuple

import numpy as np
from scipy import ndimage

from clue_drake.knowledge.rooms import ROOM_TYPES
from clue_drake.perception.errors import (
    PerceptionErrorParams,
    bleed,
    boundary_error,
    camera_view_bin,
    correlated_rng,
    dilate,
    jitter_box,
    mask_box,
    merge_confusions,
    name_hash,
    object_view_bin,
    partial,
    pick,
    room_row,
    split,
    window_point_W,
)
from clue_drake.perception.types import Detection, Frame
from clue_drake.world.categories import CATEGORIES
from clue_drake.world.labels import LabelLookup

# Look-alike categories a real open-vocabulary detector mixes up, true -> {reported: rate}.
DEFAULT_CONFUSIONS: dict[str, dict[str, float]] = {
    "chair": {"couch": 0.08},
    "couch": {"chair": 0.05, "bed": 0.05},
    "bed": {"couch": 0.05},
    "tv": {"picture": 0.10},
    "picture": {"tv": 0.05},
    "potted plant": {"vase": 0.08},
    "vase": {"potted plant": 0.08},
}

# Other words prompts use for our categories.
PROMPT_ALIASES: dict[str, str] = {
    "television": "tv",
    "sofa": "couch",
    "plant": "potted plant",
    "houseplant": "potted plant",
    "painting": "picture",
    "fridge": "refrigerator",
}

# Independent random streams of one frame.
_SCORE_STREAM, _DETECT_STREAM, _FALSE_POSITIVE_STREAM = 1, 2, 3
_ROOM_STREAM, _BIAS_STREAM, _TEXTURE_STREAM = 4, 5, 6


@dataclass
class SimulatedPerceptionParams:
    """Error model of the simulated scorer and detector (module docstring has the
    equations; every default is a rate a real BLIP-2 / GroundingDINO pair shows)."""

    # --- scorer ---
    background_score: float = 0.12
    """s_bg: ITC cosine of a view that shows nothing of the prompt."""
    max_score: float = 0.42
    """s_max: cosine approached as the view fills with the prompt."""
    object_saturation: float = 0.10
    """f_sat for object prompts: weighted view share reaching 63 % of s_max - s_bg."""
    room_saturation: float = 0.40
    """f_sat for room prompts (rooms fill much more of a view than objects)."""
    center_sigma: float = 0.5
    """σ_c: width of the Gaussian centre weight, in half-image units."""
    score_noise: float = 0.01
    """σ_s: standard deviation of the noise added to each score."""
    # --- detector ---
    miss_rate: float = 0.10
    """p_miss: chance a large, fully visible instance is missed."""
    size_scale_px: float = 300.0
    """a_s: visible pixel area where the size factor is 1 - 1/e (a 17x17 px object);
    in pixels, not image share, because detectors lose objects by their pixel size."""
    min_pixels: int = 20
    """Instances with fewer visible pixels are never detected."""
    truncation_penalty: float = 2.0
    """κ: an instance cut along one side of a square box (t = 0.25) is found 61 % as often."""
    confusions: dict[str, dict[str, float]] = field(
        default_factory=lambda: {k: dict(v) for k, v in DEFAULT_CONFUSIONS.items()})
    """true category -> {reported look-alike category: rate}."""
    false_positive_rate: float = 0.02
    """λ_fp: mean number of false positives per frame and queried class."""
    false_positive_min_area: float = 0.002
    """Smallest false-positive box, as a fraction of the image area."""
    false_positive_max_area: float = 0.05
    """Largest false-positive box (areas are drawn log-uniformly in between)."""
    confidence_true: float = 0.55
    """Mean confidence of a correct detection."""
    confidence_confused: float = 0.42
    """Mean confidence of a detection reported as a look-alike category."""
    confidence_false: float = 0.38
    """Mean confidence of a false positive."""
    confidence_std: float = 0.12
    """Standard deviation of every confidence (clipped to [0.01, 0.99])."""

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raise ValueError naming the first bad field (YAML loading skips __post_init__)."""

        def check(name, ok):
            if not ok:
                raise ValueError(f"SimulatedPerceptionParams.{name}: invalid value "
                                 f"{getattr(self, name)!r}")

        check("background_score", 0.0 <= self.background_score <= self.max_score)
        check("max_score", self.max_score <= 0.5)
        for name in ("object_saturation", "room_saturation", "center_sigma", "size_scale_px",
                     "false_positive_min_area"):
            check(name, getattr(self, name) > 0)
        for name in ("score_noise", "truncation_penalty", "false_positive_rate",
                     "confidence_std", "min_pixels"):
            check(name, getattr(self, name) >= 0)
        for name in ("miss_rate", "confidence_true", "confidence_confused", "confidence_false"):
            check(name, 0.0 <= getattr(self, name) <= 1.0)
        check("false_positive_max_area",
              self.false_positive_min_area <= self.false_positive_max_area <= 1.0)
        for true, row in self.confusions.items():
            if any(r < 0 for r in row.values()) or sum(row.values()) > 1.0:
                raise ValueError(f"SimulatedPerceptionParams.confusions[{true!r}]: rates must be "
                                 f">= 0 and sum to <= 1, got {row!r}")


def _frame_hash(frame: Frame) -> int:
    """crc32 of the label image's bytes, once per frame (scorer and detector share it)."""
    return frame.cached("label_crc32", lambda: zlib.crc32(np.ascontiguousarray(frame.label)))


def _rng(seed: int, stream: int, frame_hash: int, name: str) -> np.random.Generator:
    return np.random.default_rng([seed, stream, frame_hash, zlib.crc32(name.encode())])


def _require_label(frame: Frame, who: str) -> np.ndarray:
    if frame.label is None:
        raise ValueError(f"{who}: the frame has no label image; the simulated backend needs "
                         "the rendered label image (connect the camera's label port)")
    return frame.label


def _label_sums(label: np.ndarray, weights: np.ndarray | None = None,
                counts: np.ndarray | None = None) -> dict[int, float]:
    """Pixel count (or sum of ``weights``) per label value present, in one O(pixels)
    pass (labels are Drake's non-negative RenderLabel values). ``counts``:
    ``_label_bincount(label)`` where the caller has it already."""
    # bincount works in intp; a frame's cached flat labels (_flat_labels) already are.
    flat = np.asarray(label).ravel().astype(np.intp, copy=False)
    if counts is None:
        counts = _label_bincount(flat)
    present = np.flatnonzero(counts)
    sums = counts if weights is None else np.bincount(flat, weights=weights.ravel())
    return dict(zip(present.tolist(), sums[present].tolist()))


def _label_bincount(flat: np.ndarray) -> np.ndarray:
    """Pixels per label value (index) of intp labels ``flat``."""
    if flat.size and flat.min() < 0:
        raise ValueError(f"label image has negative values (min {flat.min()}); expected "
                         "RenderLabel values >= 0")
    return np.bincount(flat)


def _flat_labels(frame: Frame) -> np.ndarray:
    """The frame's label image as one row of bincount's index type, once per frame."""
    return frame.cached("flat_labels", lambda: frame.label.ravel().astype(np.intp))


def _frame_bincount(frame: Frame) -> np.ndarray:
    """:func:`_label_bincount` of the frame's labels, once per frame: the scorer's
    weighted sums and the detector's pixel counts both need it."""
    return frame.cached("label_bincount", lambda: _label_bincount(_flat_labels(frame)))


@lru_cache(maxsize=8)
def center_weights(height: int, width: int, sigma: float) -> np.ndarray:
    """w(u, v) of the module docstring: a Gaussian in half-image units, 1 at the centre."""
    dv = (np.arange(height) - (height - 1) / 2) / (height / 2)
    du = (np.arange(width) - (width - 1) / 2) / (width / 2)
    w = np.exp(-(dv[:, None] ** 2 + du[None, :] ** 2) / (2 * sigma**2))
    w.setflags(write=False)
    return w


def resolve_prompt(prompt: str, lookup: LabelLookup) -> tuple[str, str] | None:
    """What a prompt asks about: ("object", category), ("room", room type) or None.

    Accepts the bare name ("toilet", "living room") or a sentence that contains it
    (VLFM's "Seems like there is a toilet ahead."). Names are matched as whole words,
    case-insensitively, plurals allowed, with :data:`PROMPT_ALIASES` ("sofa" ->
    couch); where several names occur the longest wins, so "tv stand" is not "tv".
    """
    text = prompt.lower()
    objects = set(CATEGORIES) | {i.category for i in lookup if i.kind == "object"}
    rooms = set(ROOM_TYPES) | {i.room_type for i in lookup if i.room_type}
    names = {n: ("object", n) for n in objects}
    names.update({a: ("object", c) for a, c in PROMPT_ALIASES.items()})
    names.update({r: ("room", r) for r in rooms})
    best = None
    for name, meaning in names.items():
        m = re.search(rf"\b{re.escape(name)}(?:e?s)?\b", text)
        if m and (best is None or (len(name), -m.start()) > best[0]):
            best = ((len(name), -m.start()), meaning)
    return None if best is None else best[1]


class RoomSighting(NamedTuple):
    """One room in view, as the simulated room classifier sees it."""

    true_type: str
    predicted: str
    share: float  # centre-weighted share of the view
    confusions: dict[str, float]  # the classifier's row for it in this view


class _SimulatedModel:
    """What the scorer and the detector both start from: the label lookup, the checked
    parameters, the seed, and the error model at ``noise_scale``."""

    def __init__(self, lookup: LabelLookup, params: SimulatedPerceptionParams | None = None,
                 *, seed: int = 0, errors: PerceptionErrorParams | None = None,
                 noise_scale: float = 0.0):
        self.lookup = lookup
        self.params = params or SimulatedPerceptionParams()
        self.params.validate()
        self.seed = int(seed)
        self.noise_scale = float(noise_scale)
        self.errors = (errors or PerceptionErrorParams()).scaled(self.noise_scale)


class SimulatedScorer(_SimulatedModel):
    """:class:`~clue_drake.perception.types.ImageTextScorer` from the label image; with
    ``noise_scale`` > 0 also the per-view noise, the per-instance/per-room bias and the
    room classifier of :class:`~clue_drake.perception.errors.PerceptionErrorParams`."""

    def __init__(self, lookup: LabelLookup, params: SimulatedPerceptionParams | None = None,
                 *, seed: int = 0, errors: PerceptionErrorParams | None = None,
                 noise_scale: float = 0.0):
        super().__init__(lookup, params, seed=seed, errors=errors, noise_scale=noise_scale)
        for true, row in self.errors.room_confusions.items():
            if sum(row.values()) > 1.0:
                raise ValueError(f"room confusion rates of {true!r} sum past 1 at noise_scale "
                                 f"{self.noise_scale}: {row}")
        self._resolved: dict[str, tuple[np.ndarray, float, tuple[str, str] | None]] = {}
        self._bias: dict[tuple[str, str], float] = {}

    def _resolve(self, prompt: str) -> tuple[np.ndarray, float, tuple[str, str] | None]:
        """(label values whose pixels show what ``prompt`` names, its f_sat, its meaning)."""
        if prompt not in self._resolved:
            meaning = resolve_prompt(prompt, self.lookup)
            if meaning is None:  # names nothing we know: no pixel can show it
                labels = np.zeros(0, np.int32)
            elif meaning[0] == "object":
                labels = self.lookup.labels_where(kind="object", category=meaning[1])
            else:
                labels = self.lookup.labels_where(room_type=meaning[1])
            room = meaning is not None and meaning[0] == "room"
            self._resolved[prompt] = (
                labels, self.params.room_saturation if room else self.params.object_saturation,
                meaning)
        return self._resolved[prompt]

    def _weighted_sums(self, frame: Frame) -> tuple[dict[int, float], float]:
        label = _require_label(frame, "SimulatedScorer")
        sigma = self.params.center_sigma
        return frame.cached(("center_weighted_sums", sigma), lambda: (
            _label_sums(_flat_labels(frame), center_weights(*label.shape[:2], sigma), _frame_bincount(frame)),
            float(center_weights(*label.shape[:2], sigma).sum())))

    def view_shares(self, frame: Frame, prompts: Sequence[str], sums=None) -> np.ndarray:
        """f of the module docstring per prompt: centre-weighted share of the view (room
        prompts through the room classifier when ``noise_scale`` > 0). ``sums``:
        ``_weighted_sums(frame)`` where the caller has it already."""
        per_label, total = sums or self._weighted_sums(frame)
        rooms = self.classify_rooms(frame, (per_label, total)) if self.noise_scale > 0 else None
        out = []
        for q in prompts:
            labels, _, meaning = self._resolve(q)
            if rooms is not None and meaning is not None and meaning[0] == "room":
                # The view shows rooms the classifier takes for this type, not rooms that are.
                out.append(sum(r.share for r in rooms.values() if r.predicted == meaning[1]))
            else:
                out.append(sum(per_label.get(int(v), 0.0) for v in labels) / total)
        return np.array(out)

    def classify_rooms(self, frame: Frame, sums=None) -> dict[str, "RoomSighting"]:
        """room id -> :class:`RoomSighting` for every room in view: what the room
        classifier takes it for, from its surfaces and the objects in view; draws
        correlated by the camera's viewpoint bin."""
        per_label, total = sums or self._weighted_sums(frame)
        e = self.errors
        frame_hash = _frame_hash(frame)
        view = camera_view_bin(frame.X_WC, e.viewpoint_sector_deg, e.viewpoint_range_m)
        shares: dict[str, list] = {}
        cues: dict[str, float] = {}
        for v, wsum in per_label.items():
            info = self.lookup.get(v)
            if info is None:
                continue
            if info.room_id and info.room_type:
                shares.setdefault(info.room_id, [info.room_type, 0.0])[1] += wsum / total
            if info.kind == "object" and info.category in e.room_object_cues:
                cue = e.room_object_cues[info.category]
                cues[cue] = cues.get(cue, 0.0) + wsum / total
        out = {}
        for room_id, (room_type, share) in sorted(shares.items()):
            row = room_row(e.room_confusions.get(room_type, {}), room_type, cues, e.room_object_pull)
            u = correlated_rng(self.seed, _ROOM_STREAM, frame_hash, room_id, view,
                               e.viewpoint_correlation).random()
            out[room_id] = RoomSighting(room_type, pick(row, u, room_type), share, row)
        return out

    def _view_bias(self, per_label: dict[int, float], total: float, prompt: str) -> float:
        """Σ over instances (object pixels) and rooms (floor and wall pixels) in view of
        view share x a bias fixed per (instance or room, prompt)."""
        out = 0.0
        for v, wsum in per_label.items():
            info = self.lookup.get(v)
            if info is None:
                continue
            key = info.instance_id if info.kind == "object" else info.room_id
            if not key:
                continue
            if (key, prompt) not in self._bias:
                self._bias[key, prompt] = self.errors.itc_bias * np.random.default_rng(
                    [self.seed, _BIAS_STREAM, name_hash(key), name_hash(prompt)]).standard_normal()
            out += wsum / total * self._bias[key, prompt]
        return out

    def score(self, frame: Frame, prompts: Sequence[str]) -> np.ndarray:
        p, e = self.params, self.errors
        per_label, total = sums = self._weighted_sums(frame)
        shares = self.view_shares(frame, prompts, sums)
        frame_hash = _frame_hash(frame)
        sigma = p.score_noise if self.noise_scale == 0 else math.hypot(p.score_noise, e.itc_view_noise)
        out = np.empty(len(prompts))
        for k, (prompt, f) in enumerate(zip(prompts, shares)):
            f_sat = self._resolve(prompt)[1]
            s = p.background_score + (p.max_score - p.background_score) * (1 - math.exp(-f / f_sat))
            if sigma > 0:
                s += sigma * _rng(self.seed, _SCORE_STREAM, frame_hash, prompt).standard_normal()
            if self.noise_scale > 0 and e.itc_bias > 0:
                s += self._view_bias(per_label, total, prompt)
            out[k] = min(max(s, 0.0), 0.5)
        return out


@dataclass(frozen=True, eq=False)
class VisibleInstance:
    """One object instance as the frame shows it: its pixels within its box
    (``window_mask`` on the image rows and columns ``window``), the full-image ``mask``
    made from them on first use (most instances in view are never detected, and a
    full-image mask per instance would cost more than the rest of the detector)."""

    instance_id: str
    category: str
    window: tuple[slice, slice]  # the box's rows and columns
    window_mask: np.ndarray
    image_shape: tuple[int, int]
    area_px: int
    truncation: float  # share of the box perimeter on the image border

    @property
    def box(self) -> tuple[float, float, float, float]:
        """(x0, y0, x1, y1), x1/y1 exclusive pixel edges."""
        rows, cols = self.window
        return float(cols.start), float(rows.start), float(cols.stop), float(rows.stop)

    @functools.cached_property
    def mask(self) -> np.ndarray:
        mask = np.zeros(self.image_shape, bool)
        mask[self.window] = self.window_mask
        mask.setflags(write=False)
        return mask

    def point_W(self, depth: np.ndarray, K, X_WC: np.ndarray) -> np.ndarray | None:
        """:func:`~clue_drake.perception.errors.mask_point_W` of this instance."""
        rows, cols = self.window
        return window_point_W(self.window_mask, depth[self.window], rows.start, cols.start, K, X_WC)


def visible_instances(label: np.ndarray, lookup: LabelLookup, min_pixels: int = 1, counts=None
                      ) -> list[VisibleInstance]:
    """Object instances in ``label`` with at least ``min_pixels`` pixels, sorted by id.
    ``counts``: ``_label_sums(label)`` where the caller has it already. One pass over the
    image maps labels to instances and finds every instance's box (scipy's
    ``find_objects``); each mask is then made within its box."""
    by_instance: dict[str, list[int]] = {}
    area: dict[str, int] = {}
    category: dict[str, str] = {}
    counts = counts if counts is not None else _label_sums(label)
    for v, n in counts.items():
        info = lookup.get(v)
        if info is not None and info.kind == "object":
            by_instance.setdefault(info.instance_id, []).append(v)
            area[info.instance_id] = area.get(info.instance_id, 0) + n
            category[info.instance_id] = info.category
    ids = [iid for iid in sorted(by_instance) if area[iid] >= min_pixels]
    if not ids:
        return []
    # Label value -> 1 + the instance's index in `ids` (0: not a kept instance).
    index = np.zeros(max(counts) + 1, np.int32)
    for k, iid in enumerate(ids):
        index[by_instance[iid]] = k + 1
    label = np.asarray(label)
    instance_image = index[label]
    h, w = label.shape[:2]
    out = []
    for k, (iid, window) in enumerate(zip(ids, ndimage.find_objects(instance_image, len(ids)))):
        rows, cols = window
        sub = instance_image[window] == k + 1
        x0, y0, x1, y1 = cols.start, rows.start, cols.stop, rows.stop
        # The mask's pixels on the image border: rows 0 and h - 1, columns 0 and w - 1.
        on_border = ((sub[0].sum() if y0 == 0 else 0) + (sub[-1].sum() if y1 == h else 0)
                     + (sub[:, 0].sum() if x0 == 0 else 0) + (sub[:, -1].sum() if x1 == w else 0))
        truncation = min(1.0, on_border / (2.0 * ((x1 - x0) + (y1 - y0))))
        out.append(VisibleInstance(iid, category[iid], window, sub, (h, w), area[iid], float(truncation)))
    return out


def _overlap(a: tuple[slice, slice], b: tuple[slice, slice]) -> bool:
    """Whether two (rows, columns) windows share a pixel."""
    return all(p.start < q.stop and q.start < p.stop for p, q in zip(a, b))


class SimulatedDetector(_SimulatedModel):
    """:class:`~clue_drake.perception.types.ObjectDetector` from the label image, with
    the misses, confusions and false positives of :class:`SimulatedPerceptionParams`
    and, scaled by ``noise_scale`` (0: none), the correlated errors, mask and box errors
    and textured-surface false positives of
    :class:`~clue_drake.perception.errors.PerceptionErrorParams`."""

    def __init__(self, lookup: LabelLookup, params: SimulatedPerceptionParams | None = None,
                 *, seed: int = 0, errors: PerceptionErrorParams | None = None,
                 noise_scale: float = 0.0):
        super().__init__(lookup, params, seed=seed, errors=errors, noise_scale=noise_scale)
        self.confusions = merge_confusions(self.params.confusions, self.errors.extra_confusions)

    def detection_probability(self, inst: VisibleInstance, distance: float | None = None) -> float:
        """p of the module docstring for one visible instance, times the distance factor
        of the error model where ``distance`` (m, its median depth) is given."""
        p, e = self.params, self.errors
        prob = ((1 - p.miss_rate) * (1 - math.exp(-inst.area_px / p.size_scale_px))
                * math.exp(-p.truncation_penalty * inst.truncation))
        if distance is not None and e.distance_recall_drop > 0:
            ramp = (distance - e.distance_recall_near) / (e.distance_recall_far - e.distance_recall_near)
            prob *= 1 - min(1.0, e.distance_recall_drop * min(max(ramp, 0.0), 1.0))
        return prob

    def _confidence(self, rng: np.random.Generator, mean: float) -> float:
        return float(np.clip(rng.normal(mean, self.params.confidence_std), 0.01, 0.99))

    def detect(self, frame: Frame, classes: Sequence[str]) -> list[Detection]:
        label = _require_label(frame, "SimulatedDetector")
        p, e = self.params, self.errors
        noisy = self.noise_scale > 0
        wanted = set(classes)
        frame_hash = _frame_hash(frame)
        instances = visible_instances(label, self.lookup, p.min_pixels,
                                      frame.cached("label_counts", lambda: _label_sums(
                                          _flat_labels(frame), counts=_frame_bincount(frame))))
        points = {inst.instance_id: inst.point_W(frame.depth, frame.intrinsics, frame.X_WC)
                  if noisy else None for inst in instances}
        views = {iid: object_view_bin(point, frame.X_WC, e.viewpoint_sector_deg, e.viewpoint_range_m)
                 for iid, point in points.items()}
        detections = []
        for inst in instances:
            point, view = points[inst.instance_id], views[inst.instance_id]
            rng = correlated_rng(self.seed, _DETECT_STREAM, frame_hash, inst.instance_id, view,
                                 e.viewpoint_correlation)
            # Draw all numbers every time so an instance's fate is independent of `classes`.
            u_detect, u_confuse = rng.random(2)
            distance = None if point is None else float(np.linalg.norm(point - frame.X_WC[:3, 3]))
            if u_detect >= self.detection_probability(inst, distance):
                continue
            reported = pick(self.confusions.get(inst.category, {}), u_confuse, inst.category)
            mean = (p.confidence_true + e.class_confidence_offsets.get(reported, 0.0)
                    if reported == inst.category else p.confidence_confused)
            confidence = self._confidence(rng, mean)
            if reported not in wanted:
                continue  # the mask's draws come later from this instance's own rng
            if not noisy:
                detections.append(Detection(
                    reported, confidence, inst.box, inst.mask.copy(),
                    extras={"instance_id": inst.instance_id, "true_category": inst.category}))
                continue
            for mask, box, errs in self._mask_errors(rng, inst, instances, frame):
                detections.append(Detection(
                    reported, confidence, box, mask,
                    extras={"instance_id": inst.instance_id, "true_category": inst.category,
                            "mask_errors": errs}))
        for cls in classes:
            detections.extend(self._false_positives(label.shape[:2], frame_hash, cls))
            if noisy:
                detections.extend(self._texture_false_positives(instances, views, frame_hash, cls))
        return detections

    def _mask_errors(self, rng: np.random.Generator, inst: VisibleInstance,
                     instances: list[VisibleInstance], frame: Frame):
        """[(mask, box, names of the errors applied)] for one detected instance: its
        true mask through partial cover, bleed, boundary error, merge and split, with a
        jittered box (a fixed number of draws, so the outcome depends only on ``rng``).
        Partial cover, bleed and boundary work on a window around the box (their cost
        is the object's, not the image's)."""
        e = self.errors
        h, w = inst.image_shape
        u = rng.random(6)
        radius = int(round(rng.normal(0.0, e.mask_boundary_px))) if e.mask_boundary_px > 0 else 0
        shifts = rng.normal(0.0, e.box_jitter, size=4) if e.box_jitter > 0 else np.zeros(4)
        pad = e.bleed_px + abs(radius) + 4
        x0, y0, x1, y1 = inst.box
        win = (slice(max(0, int(y0) - pad), min(h, int(y1) + pad)),
               slice(max(0, int(x0) - pad), min(w, int(x1) + pad)))
        sub, box, errs = inst.mask[win], inst.box, []
        large = inst.area_px >= e.partial_mask_min_share * h * w or inst.truncation > 0
        if large and u[0] < e.partial_mask_rate:
            sub = partial(sub, 2 * math.pi * u[1], 0.4 + 0.4 * u[2])
            errs.append("partial")
        if u[3] < e.bleed_rate:
            sub = bleed(sub, frame.depth[win], e.bleed_px)
            errs.append("bleed")
        sub = boundary_error(sub, radius)
        if radius:
            errs.append("boundary")
        mask = np.zeros((h, w), bool)
        mask[win] = sub
        if u[4] < e.merge_rate:
            near = dilate(inst.mask[win], 3)
            touching = [o for o in instances
                        if o.instance_id != inst.instance_id and _overlap(o.window, win)
                        and (o.mask[win] & near).any()]
            if touching:
                other = max(touching, key=lambda o: o.area_px)
                mask |= other.mask
                box = mask_box(inst.mask | other.mask)
                errs.append("merge")
        box = jitter_box(box, shifts, w, h)
        if u[5] < e.split_rate and np.count_nonzero(mask) >= 2:
            a, b = split(mask)
            if a.any() and b.any():
                return [(a, mask_box(a), errs + ["split"]), (b, mask_box(b), errs + ["split"])]
        return [(mask, box, errs)]

    def _texture_false_positives(self, instances, views, frame_hash: int, cls: str
                                 ) -> list[Detection]:
        """Detections of ``cls`` hallucinated on textured surfaces in view: a box inside
        the surface, masked by it, so they localise on the surface (and repeat there).
        ``views``: instance id -> viewpoint bin."""
        e = self.errors
        out = []
        for inst in instances:
            if inst.category not in e.textured_categories:
                continue
            rng = correlated_rng(self.seed, _TEXTURE_STREAM, frame_hash, f"{inst.instance_id}/{cls}",
                                 views[inst.instance_id], e.viewpoint_correlation)
            u = rng.random(5)
            if u[0] >= e.texture_false_positive_rate:
                continue
            x0, y0, x1, y1 = inst.box
            bw, bh = (x1 - x0) * (0.3 + 0.5 * u[1]), (y1 - y0) * (0.3 + 0.5 * u[2])
            bx0, by0 = x0 + u[3] * (x1 - x0 - bw), y0 + u[4] * (y1 - y0 - bh)
            mask = np.zeros(inst.image_shape, bool)
            mask[int(by0):int(math.ceil(by0 + bh)), int(bx0):int(math.ceil(bx0 + bw))] = True
            mask &= inst.mask
            if not mask.any():
                continue
            out.append(Detection(cls, self._confidence(rng, self.params.confidence_false),
                                 mask_box(mask), mask,
                                 extras={"instance_id": "", "true_category": "",
                                         "surface_instance": inst.instance_id}))
        return out

    def _false_positives(self, shape, frame_hash: int, cls: str) -> list[Detection]:
        p = self.params
        rng = _rng(self.seed, _FALSE_POSITIVE_STREAM, frame_hash, cls)
        h, w = shape
        out = []
        for _ in range(rng.poisson(p.false_positive_rate)):
            area = h * w * math.exp(rng.uniform(math.log(p.false_positive_min_area),
                                                math.log(p.false_positive_max_area)))
            aspect = math.exp(rng.uniform(math.log(0.5), math.log(2.0)))  # width / height
            bw = int(np.clip(round(math.sqrt(area * aspect)), 2, w - 2))
            bh = int(np.clip(round(area / bw), 2, h - 2))
            # Inside the image with a one-pixel margin: hallucinations are not edge-cut.
            x0 = int(rng.integers(1, w - bw))
            y0 = int(rng.integers(1, h - bh))
            mask = np.zeros((h, w), bool)
            mask[y0:y0 + bh, x0:x0 + bw] = True
            out.append(Detection(cls, self._confidence(rng, p.confidence_false),
                                 (float(x0), float(y0), float(x0 + bw), float(y0 + bh)), mask,
                                 extras={"instance_id": "", "true_category": ""}))
        return out
