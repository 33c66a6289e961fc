"""Planar kinematics of the differential-drive base: the exact unicycle step and
point/segment queries on a navigable mask (used by ``systems.diff_drive``)."""

import math

import numpy as np

from clue_drake.core.grid import GridLayer


def wrap_angle(a: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (float(a) + math.pi) % (2 * math.pi) - math.pi


def integrate_unicycle(pose, v: float, omega: float, dt: float) -> np.ndarray:
    """Exact pose after ``dt`` at constant (v, ω) from ``pose`` (x, y, θ): an arc of
    radius v/ω, or a straight line when ω is ~0. θ is wrapped to [-π, π)."""
    x, y, th = pose
    if abs(omega) < 1e-9:
        x += v * dt * math.cos(th)
        y += v * dt * math.sin(th)
    else:
        th1 = th + omega * dt
        x += v / omega * (math.sin(th1) - math.sin(th))
        y -= v / omega * (math.cos(th1) - math.cos(th))
    th = wrap_angle(th + omega * dt)
    return np.array([x, y, th])


class FreeSpace:
    """Point and segment queries on a navigable mask: True cells are allowed, cells
    outside the grid are not."""

    def __init__(self, collision_free: GridLayer):
        data = np.asarray(collision_free.data)
        if data.ndim != 2:
            raise ValueError(f"collision_free must be a 2D mask, got shape {data.shape}")
        self.spec = collision_free.spec
        self.mask = data.astype(bool)

    def point(self, xy) -> bool:
        row, col = self.spec.world_to_cell(np.asarray(xy, dtype=float))
        return bool(self.spec.contains(row, col) and self.mask[row, col])

    def segment(self, a, b) -> bool:
        """Every point of segment a-b is free (sampled at half a cell, so no mask cell
        the segment crosses is skipped)."""
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        n = max(1, math.ceil(np.linalg.norm(b - a) / (0.5 * self.spec.resolution)))
        pts = a + np.linspace(0.0, 1.0, n + 1)[1:, None] * (b - a)
        row, col = self.spec.world_to_cell(pts)
        inside = self.spec.contains(row, col)
        return bool(inside.all() and self.mask[row, col].all())
