"""Value maps of image-text scores: v_target (paper §III-C, eqs. 1-3) and v_room
(§III-D, same rule with the contextual-room prompt), one channel each; more channels
are allowed.

Per frame every visible cell receives the frame's score of each channel with the
confidence of eq. (1), ``c = cos^2((theta / (theta_FoV/2)) * pi/2)``, theta the cell's
angle from the optical axis. A cell seen for the first time takes the current value and
confidence; a cell seen before is fused by eqs. (2)-(3):
``v <- (c_cur v_cur + c_prev v_prev)/(c_cur + c_prev)``,
``c <- (c_cur^2 + c_prev^2)/(c_cur + c_prev)``.
Cells not visible this frame (outside the FoV, occluded, beyond range) keep their values.
"Visible" is the projection's ``value_visible`` where it has one (VLFM's cone, to each
column's farthest return: ``MappingParams.value_cone``).

The confidence depends only on the view geometry, so all channels share one confidence
map. :meth:`ValueMapParams.vlfm` gives VLFM's variant instead: confidence floored at
0.25 at the cone edge, and a weak new view (c_cur < 0.35 and below c_prev) leaves a
cell unchanged.
"""

# No `from __future__ import annotations`: yaml_load_typed needs real field types.
import copy
from dataclasses import dataclass

import numpy as np

from clue_drake.core.depth_projection import FrameProjection
from clue_drake.core.grid import GridLayer, GridSpec, union_window


@dataclass
class ValueMapParams:
    """Defaults are the paper's rule; both knobs at 0 turn VLFM's variant off."""

    confidence_floor: float = 0.0  # c at the FoV edge: c = floor + (1 - floor) cos^2(...)
    weak_view_threshold: float = 0.0  # a view with c_cur below this and below c_prev is ignored

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raises ValueError naming a bad field. Run on construction and again by each
        consumer, since ``yaml_load_typed`` sets fields after construction."""
        for name in ("confidence_floor", "weak_view_threshold"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"ValueMapParams.{name} must be in [0, 1], got {getattr(self, name)}")

    @staticmethod
    def vlfm() -> "ValueMapParams":
        return ValueMapParams(confidence_floor=0.25, weak_view_threshold=0.35)


def confidence(theta, hfov: float, floor: float = 0.0) -> np.ndarray:
    """Eq. (1): cos^2((theta / (hfov/2)) * pi/2), 1 on the optical axis and 0 at the FoV
    edge, remapped onto [floor, 1]; theta beyond the edge counts as the edge."""
    x = np.minimum(np.abs(np.asarray(theta, dtype=np.float32)) / np.float32(hfov / 2), 1.0)
    c = 0.5 * (1 + np.cos(x * np.float32(np.pi)))  # = cos^2(x pi/2), exactly 0 at the edge
    return (floor + (1 - floor) * c).astype(np.float32)


class ValueMap:
    """n-channel value map on ``spec``: ``values`` (rows, cols, n) float32 (channel 0 =
    target, 1 = contextual room), ``confidence`` (rows, cols) float32, ``observed``
    (rows, cols) bool. ``reset()``, ``update(projection, scores)``, ``layer(k)``."""

    def __init__(self, spec: GridSpec, n_channels: int = 2,
                 params: ValueMapParams | None = None):
        if n_channels < 1:
            raise ValueError(f"ValueMap: n_channels must be >= 1, got {n_channels}")
        self.spec = spec
        self.n_channels = n_channels
        self.params = params or ValueMapParams()
        self.params.validate()
        self.values = np.zeros((*spec.shape, n_channels), dtype=np.float32)
        self.confidence = np.zeros(spec.shape, dtype=np.float32)
        self.observed = np.zeros(spec.shape, dtype=bool)
        self.window: tuple[slice, slice] = (slice(0, 0), slice(0, 0))
        """Bounding box of the observed cells: values and confidence are 0 outside it."""
        self._shared = False

    def __deepcopy__(self, memo):
        # Copy on write: Drake clones this state twice a tick, and update() writes once.
        # A copy shares the arrays; whichever of the two writes next copies them first
        # (the arrays are written by update() and reset() only).
        out = copy.copy(self)
        out._shared = self._shared = True
        return out

    def _own_arrays(self) -> None:
        if self._shared:
            self.values, self.confidence, self.observed = (
                self.values.copy(), self.confidence.copy(), self.observed.copy())
            self._shared = False

    def reset(self) -> None:
        self.values = np.zeros_like(self.values)
        self.confidence = np.zeros_like(self.confidence)
        self.observed = np.zeros_like(self.observed)
        self._shared = False
        self.window = (slice(0, 0), slice(0, 0))

    def update(self, projection: FrameProjection, scores) -> None:
        """Write this frame's ``scores`` (one per channel) into its visible cells."""
        scores = np.asarray(scores, dtype=np.float32).reshape(-1)
        if scores.shape != (self.n_channels,):
            raise ValueError(f"ValueMap.update: got {scores.size} scores for "
                             f"{self.n_channels} channels")
        if not np.all(np.isfinite(scores)):
            raise ValueError(f"ValueMap.update: scores must be finite, got {scores.tolist()}")
        if projection.spec != self.spec:
            raise ValueError(f"ValueMap.update: projection grid {projection.spec} is not "
                             f"the map grid {self.spec}")
        in_view = projection.visible if projection.value_visible is None else projection.value_visible
        rr, cc = np.nonzero(in_view)
        if rr.size == 0:
            return
        c_cur = confidence(projection.theta[rr, cc], projection.hfov,
                           self.params.confidence_floor)
        rr = rr + projection.row0
        cc = cc + projection.col0
        self._own_arrays()
        seen = self.observed[rr, cc]
        c_prev = self.confidence[rr, cc]
        v_prev = self.values[rr, cc]  # (K, n)

        # A weak view that would lower the stored confidence is ignored (VLFM; off = paper).
        c_cur = np.where(seen & (c_cur < self.params.weak_view_threshold) & (c_cur < c_prev),
                         np.float32(0), c_cur)
        den = c_cur + c_prev
        # den == 0 (edge-on view of an edge-on cell): neither view carries weight; keep v_prev.
        safe = np.where(den > 0, den, 1)
        v_fused = np.where((den > 0)[:, None],
                           (c_cur[:, None] * scores + c_prev[:, None] * v_prev) / safe[:, None],
                           v_prev)
        c_fused = (c_cur ** 2 + c_prev ** 2) / safe
        self.values[rr, cc] = np.where(seen[:, None], v_fused, scores)
        self.confidence[rr, cc] = np.where(seen, c_fused, c_cur)
        self.observed[rr, cc] = True
        self.window = union_window([self.window, (slice(int(rr.min()), int(rr.max()) + 1),
                                                  slice(int(cc.min()), int(cc.max()) + 1))])

    def layer(self, channel: int) -> GridLayer:
        return GridLayer(self.spec, self.values[..., channel], self.window)
