"""Normalised entropy of P(room | target), paper eq. (7)."""

from __future__ import annotations

import numpy as np


def normalized_entropy(p) -> float:
    """H = -sum_k p_k log p_k / log n, in [0, 1], with 0 log 0 = 0 and n = len(p).

    ``p`` must be a probability vector (non-negative, summing to 1 within 1e-6) over
    the whole predefined room set: n counts every room, including those with p = 0.
    """
    p = np.asarray(p, dtype=float)
    if p.ndim != 1 or p.size < 2:
        raise ValueError(f"normalized_entropy: need a 1-D distribution over >= 2 rooms, got shape {p.shape}")
    if not np.all(np.isfinite(p)) or np.any(p < 0):
        raise ValueError(f"normalized_entropy: probabilities must be finite and >= 0, got {p.tolist()}")
    if abs(p.sum() - 1.0) > 1e-6:
        raise ValueError(f"normalized_entropy: probabilities sum to {p.sum():.6f}, not 1")
    nz = p[p > 0]
    return float(-(nz * np.log(nz)).sum() / np.log(p.size))
