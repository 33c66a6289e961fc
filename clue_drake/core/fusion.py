"""Unified semantic value map (paper §III-F, eqs. 7-9) and the ablations of Tables II-III.

``v_sem = v_target + w_room v_room + w_object v_object`` (eq. 8) with, in the paper's
adaptive mode, ``w_room = 1 - H`` and ``w_object = H`` (eq. 9), H the normalised entropy
of P(room | target) over the predefined room set (eq. 7,
:func:`clue_drake.core.entropy.normalized_entropy`).

Ablation modes: ``target_only`` (0, 0) is Table II's first row; ``rooms_only`` (1, 0) and
``objects_only`` (0, 1) its rows with one contextual cue; ``fixed`` takes
(w_room, w_object) from the parameters: Table III's (1, 0), (0.5, 0.5), (0, 1).
"""

# No `from __future__ import annotations`: yaml_load_typed needs real field types.
from dataclasses import dataclass
from enum import Enum

import numpy as np

from clue_drake.core.entropy import normalized_entropy
from clue_drake.knowledge.rooms import ROOM_TYPES


class FusionMode(str, Enum):
    ADAPTIVE = "adaptive"
    TARGET_ONLY = "target_only"
    ROOMS_ONLY = "rooms_only"
    OBJECTS_ONLY = "objects_only"
    FIXED = "fixed"


@dataclass
class FusionParams:
    """``mode`` is one of :class:`FusionMode`'s values; ``w_room`` (omega_room) and
    ``w_object`` (omega_object) are used by mode "fixed" only."""

    mode: str = "adaptive"
    w_room: float = 0.5
    w_object: float = 0.5

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raises ValueError naming a bad field. Run on construction and again by each
        consumer, since ``yaml_load_typed`` sets fields after construction."""
        modes = [m.value for m in FusionMode]
        if self.mode not in modes:
            raise ValueError(f"FusionParams.mode must be one of {modes}, got {self.mode!r}")
        for name in ("w_room", "w_object"):
            if not np.isfinite(getattr(self, name)):
                raise ValueError(f"FusionParams.{name} must be finite, got {getattr(self, name)}")


def room_distribution(p_room: dict[str, float]) -> np.ndarray:
    """P(room | target) as a vector over ROOM_TYPES (rooms not listed are 0)."""
    unknown = sorted(set(p_room) - set(ROOM_TYPES))
    if unknown:
        raise ValueError(f"p_room names rooms outside ROOM_TYPES: {unknown}")
    return np.array([float(p_room.get(r, 0.0)) for r in ROOM_TYPES])


def fusion_weights(params: FusionParams, p_room: dict[str, float]) -> tuple[float, float]:
    """(w_room, w_object) for ``params.mode``; eq. (9) in mode "adaptive"."""
    mode = FusionMode(params.mode)
    if mode is FusionMode.ADAPTIVE:
        H = normalized_entropy(room_distribution(p_room))
        return 1.0 - H, H
    return {
        FusionMode.TARGET_ONLY: (0.0, 0.0),
        FusionMode.ROOMS_ONLY: (1.0, 0.0),
        FusionMode.OBJECTS_ONLY: (0.0, 1.0),
        FusionMode.FIXED: (float(params.w_room), float(params.w_object)),
    }[mode]


def fuse(v_target: np.ndarray, v_room: np.ndarray, v_object: np.ndarray,
         w_room: float, w_object: float, window: tuple[slice, slice] | None = None) -> np.ndarray:
    """Eq. (8), cell by cell, float32. ``window`` (rows slice, cols slice): one outside
    which all three maps are 0; eq. (8) is then computed there only (it gives 0 outside,
    the weights being finite)."""
    if not (v_target.shape == v_room.shape == v_object.shape):
        raise ValueError(f"fuse: map shapes differ: v_target {v_target.shape}, "
                         f"v_room {v_room.shape}, v_object {v_object.shape}")
    if window is not None:
        out = np.zeros(v_target.shape, np.float32)
        out[window] = fuse(v_target[window], v_room[window], v_object[window], w_room, w_object)
        return out
    out = v_room * np.float32(w_room)
    out += v_target
    out += v_object * np.float32(w_object)
    return out.astype(np.float32, copy=False)
