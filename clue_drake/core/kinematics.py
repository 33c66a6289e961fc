"""Planar kinematics of the differential-drive base: the exact unicycle step and
point/segment queries on a navigable mask, box-footprint queries on a free mask
(used by ``systems.diff_drive``)."""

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


class FootprintFreeSpace:
    """Pose and motion queries for a rectangular footprint (the Jackal's chassis box)
    that rotates with the base, on a mask of obstacle-free cells (not inflated): the
    box is free when every point of a grid over it, half a cell apart, lies in a free
    cell. A motion is checked at intermediate poses no corner moves more than half a
    cell between, so no obstacle cell slips through the box."""

    def __init__(self, free: GridLayer, length: float, width: float):
        data = np.asarray(free.data)
        if data.ndim != 2:
            raise ValueError(f"free must be a 2D mask, got shape {data.shape}")
        if not (length > 0 and width > 0):
            raise ValueError(f"FootprintFreeSpace: length and width must be > 0, got {length}, {width}")
        self.spec, self.mask = free.spec, data.astype(bool)
        step = 0.5 * self.spec.resolution
        gx = np.linspace(-length / 2, length / 2, math.ceil(length / step) + 1)
        gy = np.linspace(-width / 2, width / 2, math.ceil(width / step) + 1)
        self._local = np.stack(np.meshgrid(gx, gy), -1).reshape(-1, 2)
        self._step, self._turn = step, step / math.hypot(length / 2, width / 2)

    def pose(self, pose) -> bool:
        x, y, th = (float(v) for v in pose)
        c, s = math.cos(th), math.sin(th)
        pts = self._local @ np.array([[c, s], [-s, c]]) + (x, y)
        row, col = self.spec.world_to_cell(pts)
        inside = self.spec.contains(row, col)
        return bool(inside.all() and self.mask[row, col].all())

    def motion(self, a, b) -> bool:
        """Every pose on the straight interpolation a -> b (heading the short way) is free."""
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        turn = wrap_angle(b[2] - a[2])
        n = max(1, math.ceil(max(np.hypot(*(b[:2] - a[:2])) / self._step, abs(turn) / self._turn)))
        return all(self.pose((*(a[:2] + k / n * (b[:2] - a[:2])), a[2] + k / n * turn))
                   for k in range(1, n + 1))
