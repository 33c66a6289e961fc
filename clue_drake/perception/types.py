"""What perception consumes and produces: the two protocols the rest of the system
depends on (an image-text scorer and an object detector), and their data types.

Camera frame convention (Drake's): the optical frame C has +x right, +y down and +z
forward along the optical axis; ``X_WC`` is its pose in the world as a 4x4 matrix.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics in pixels; ``hfov`` in radians."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @staticmethod
    def from_hfov(width: int, height: int, hfov_rad: float) -> CameraIntrinsics:
        """Square pixels, principal point at the image centre (as Drake's
        ``CameraInfo(width, height, fov_y)`` makes them)."""
        f = (width / 2) / math.tan(hfov_rad / 2)
        return CameraIntrinsics(width, height, f, f, width / 2 - 0.5, height / 2 - 0.5)

    @property
    def hfov(self) -> float:
        return 2 * math.atan((self.width / 2) / self.fx)

    @property
    def vfov(self) -> float:
        return 2 * math.atan((self.height / 2) / self.fy)

    def matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])


@dataclass
class Frame:
    """One RGB-D observation. ``rgb`` is None where no colour image was rendered (the
    simulated backend reads only ``label``); ``depth`` in metres (float32; 0, NaN and inf mean no
    return); ``label`` is the rendered label image (int32) where the simulator gives
    one, else None; ``X_WC`` the 4x4 camera pose in the world.

    A frame is one observation: its images are not modified once it is made, so what
    backends derive from them (a label image's hash, its per-label pixel sums) is
    computed once per frame and kept in :meth:`cached`, shared by scorer and detector."""

    rgb: np.ndarray | None
    depth: np.ndarray
    X_WC: np.ndarray
    intrinsics: CameraIntrinsics
    label: np.ndarray | None = None
    time: float = 0.0
    _derived: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def cached(self, key, compute: Callable[[], Any]) -> Any:
        """``compute()``, computed once per frame and ``key``."""
        if key not in self._derived:
            self._derived[key] = compute()
        return self._derived[key]


@dataclass
class Detection:
    """One detected object. ``box`` is (x0, y0, x1, y1) in pixels, ``mask`` an
    (H, W) bool array, ``position_W`` the 3D centre of its largest point cluster in
    the world once localised (None before, or when localisation rejected it)."""

    category: str
    confidence: float
    box: tuple[float, float, float, float]
    mask: np.ndarray | None = None
    position_W: np.ndarray | None = None
    extras: dict = field(default_factory=dict)


class ImageTextScorer(Protocol):
    """RGB frame + text prompts -> one image-text similarity per prompt (the paper's
    BLIP-2 ITC cosine similarity)."""

    def score(self, frame: Frame, prompts: Sequence[str]) -> np.ndarray: ...


class ObjectDetector(Protocol):
    """RGB(-D) frame + class names -> detections of those classes."""

    def detect(self, frame: Frame, classes: Sequence[str]) -> list[Detection]: ...
