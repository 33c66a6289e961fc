"""Depth-camera noise (issue 12): what a structured-light or stereo RGB-D camera does to
a perfect rendered depth image. Pure numpy/OpenCV; the
:class:`~clue_drake.systems.depth_noise.DepthNoise` system applies it between the
camera and everything that reads depth (perception's localisation and the map).

- Axial noise N(0, σ_z(z)²), the Kinect v1 fit of Nguyen, Izadi & Lovell (2012):
  σ_z = a + b (z - z0)², a = 1.2 mm, b = 1.9 mm/m², z0 = 0.4 m (1.9 / 14 / 41 mm at
  1 / 3 / 5 m; the fit covers 0.5-2.75 m, beyond it is an extrapolation, between the
  Redwood model's quantisation and a RealSense D435's RMS).
- Missing returns (0, the renderer's "too near" value, which consumers already skip):
  at depth edges (a jump of more than ``edge_jump`` x z to a neighbour pixel), on dark
  or shiny surfaces (the categories in ``shiny_categories``, read from the label image
  where it is rendered) and at random elsewhere.

Everything scales with ``noise_scale``; at 0 the image is returned unchanged.
"""

import zlib
from dataclasses import dataclass, field
from functools import lru_cache

import cv2
import numpy as np

from clue_drake.util.scratch import Scratch

SHINY_CATEGORIES: tuple[str, ...] = ("tv", "laptop", "microwave", "refrigerator", "sink",
                                     "washing machine")


@dataclass
class DepthNoiseParams:
    """Depth noise at ``noise_scale`` 1 (module docstring; docs/perception.md)."""

    axial_a: float = 0.0012
    """σ_z's constant term, m (Kinect v1)."""
    axial_b: float = 0.0019
    """σ_z's quadratic coefficient, m / m² (Kinect v1)."""
    axial_z0: float = 0.4
    edge_jump: float = 0.05
    """A pixel is on a depth edge where a neighbour is farther or nearer by this share of z."""
    edge_dropout: float = 0.5
    """Chance that an edge pixel has no return (assumed)."""
    shiny_dropout: float = 0.3
    """Chance that a pixel of a dark or shiny object has no return (assumed)."""
    shiny_categories: list[str] = field(default_factory=lambda: list(SHINY_CATEGORIES))
    random_dropout: float = 0.002
    """Chance that any other pixel has no return (assumed)."""

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        for name in ("axial_a", "axial_b", "axial_z0", "edge_jump"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"DepthNoiseParams.{name}: must be >= 0, got {getattr(self, name)!r}")
        for name in ("edge_dropout", "shiny_dropout", "random_dropout"):
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"DepthNoiseParams.{name}: must be in [0, 1], got {getattr(self, name)!r}")

    def axial_sigma(self, z, noise_scale: float = 1.0):
        """σ_z at range ``z`` (m; array or float), times ``noise_scale``."""
        return np.float32(noise_scale) * (np.float32(self.axial_a)
                                          + np.float32(self.axial_b) * np.square(z - np.float32(self.axial_z0)))


def depth_edges(depth: np.ndarray, jump: float, valid: np.ndarray | None = None,
                scratch: Scratch | None = None) -> np.ndarray:
    """Pixels with a valid return whose 3x3 neighbourhood spans more than ``jump`` x z
    (a missing or out-of-range neighbour counts as an edge). ``valid``: the pixels with
    a finite, positive depth, where the caller has them. ``scratch``: work arrays to
    reuse; the result is then one of them, overwritten by the next call."""
    depth = np.asarray(depth, np.float32)
    work = scratch or Scratch()
    shape = depth.shape
    if valid is None:
        valid = np.isfinite(depth) & (depth > 0)
    # np.where(valid, depth, 1e6)'s values: a copy, then the few invalid pixels.
    far = work.get("edges_far", shape, np.float32)
    np.copyto(far, depth)
    np.copyto(far, np.float32(1e6), where=np.logical_not(valid, out=work.get("edges_invalid", shape, bool)))
    # max - min over 3x3: MORPH_GRADIENT's dilate - erode, in place (the same bits, about
    # 30 % less CPU: fewer temporaries).
    kernel = np.ones((3, 3), np.uint8)
    spread = cv2.dilate(far, kernel, dst=work.get("edges_spread", shape, np.float32))
    low = cv2.erode(far, kernel, dst=work.get("edges_low", shape, np.float32))
    spread -= low
    # Off the valid pixels the comparison's value does not matter: they are masked out.
    # float32(jump) x z: what jump * depth computes for a Python float jump.
    edges = np.greater(spread, np.multiply(depth, np.float32(jump), out=low),
                       out=work.get("edges", shape, bool))
    edges &= valid
    return edges


@lru_cache(maxsize=1)
def _normal_bank() -> np.ndarray:
    """2^21 standard normals drawn once: an image takes a window at a seeded offset,
    because drawing 300 k fresh normals per frame costs more than the rest of the model."""
    bank = np.random.default_rng(12).standard_normal(1 << 21, dtype=np.float32)
    bank.setflags(write=False)
    return bank


def add_depth_noise(depth: np.ndarray, params: DepthNoiseParams, noise_scale: float, seed: int,
                    shiny: np.ndarray | None = None, out: np.ndarray | None = None,
                    scratch: Scratch | None = None) -> np.ndarray:
    """``depth`` (H, W) float32 with the noise of the module docstring, seeded by
    ``seed`` and the image itself (one image always gives one result). ``shiny``: bool
    (H, W) pixels of dark or shiny surfaces, or None where no label image is rendered.
    ``out``: a float32 (H, W) array apart from ``depth`` to write the noisy image into
    and return (e.g. the output image's buffer; unused at ``noise_scale`` 0).
    ``scratch``: work arrays to reuse from frame to frame (the result is never one)."""
    if noise_scale == 0:
        return depth
    depth = np.asarray(depth, np.float32)
    shape = depth.shape
    if out is None:
        out = np.empty_like(depth)
    elif out.shape != shape or out.dtype != np.float32 or np.may_share_memory(out, depth):
        raise ValueError(f"add_depth_noise: out must be a float32 array of the depth's shape "
                         f"{shape} apart from it, got {out.dtype} {out.shape}")
    work = scratch or Scratch()
    # crc32 reads the array's buffer: tobytes()'s bytes without the copy.
    rng = np.random.default_rng([seed, zlib.crc32(np.ascontiguousarray(depth))])
    valid = np.isfinite(depth, out=work.get("valid", shape, bool))
    valid &= np.greater(depth, 0, out=work.get("chance", shape, bool))
    invalid = np.logical_not(valid, out=work.get("invalid", shape, bool))
    bank = _normal_bank()
    if depth.size > bank.size:
        raise ValueError(f"add_depth_noise: images up to {bank.size} pixels, got {depth.size}")
    start = int(rng.integers(0, bank.size - depth.size + 1))
    # In place, in the order (and float32 rounding) of params.axial_sigma and
    # depth + noise, so the image is the same bits with fewer passes over it; the
    # invalid pixels start at z0 (no inf or NaN arithmetic) and get their depth back.
    noisy = out
    np.copyto(noisy, depth)
    np.copyto(noisy, np.float32(params.axial_z0), where=invalid)
    noisy -= np.float32(params.axial_z0)
    np.square(noisy, out=noisy)
    noisy *= np.float32(params.axial_b)
    noisy += np.float32(params.axial_a)
    noisy *= np.float32(noise_scale)
    noisy *= bank[start:start + depth.size].reshape(shape)
    noisy += depth
    np.copyto(noisy, depth, where=invalid)
    # The same draws as rng.random(shape, dtype=np.float32), into a kept array.
    u = rng.random(dtype=np.float32, out=work.get("u", shape, np.float32))
    dropped = np.less(u, min(1.0, noise_scale * params.random_dropout), out=work.get("dropped", shape, bool))
    chance = work.get("chance", shape, bool)
    edges = depth_edges(depth, params.edge_jump, valid, scratch=work)
    edges &= np.less(u, min(1.0, noise_scale * params.edge_dropout), out=chance)
    dropped |= edges
    if shiny is not None:
        dropped |= np.logical_and(shiny, np.less(u, min(1.0, noise_scale * params.shiny_dropout), out=chance),
                                  out=chance)
    dropped &= valid
    np.putmask(noisy, dropped, np.float32(0.0))
    return noisy
