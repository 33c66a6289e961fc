"""From streams of images and odometry to one frame per tick.

A robot publishes colour, depth (and the stand-in a label image) and odometry on their
own topics and clocks. A *frame* is one colour image and one depth image (and label)
whose header stamps agree within ``stamp_tolerance``, with odometry after them: the
camera's pose is the odometry interpolated at the images' stamp (the pose the robot had
when it took them), the robot's pose is the newest odometry (what the planner and the
follower start from). This is what the simulator hands the same systems at a tick: the
view perception scores and the map projects, and the base's pose
(docs/hardware.md, "Time").

:class:`FrameAssembler` keeps the recent messages and answers "the newest frame", for a
live stream (:class:`LiveFrames`, fed from rosbridge's threads) and for a bag
(:class:`BagFrames`, all at once). No pydrake: tested on hand-made streams.
"""

from __future__ import annotations

import bisect
import math
import threading
import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from clue_drake.perception.types import CameraIntrinsics

IMAGE_KINDS = ("color", "depth", "label")


class SensorTimeout(RuntimeError):
    """No complete new frame came within the watchdog's limit."""


@dataclass(frozen=True)
class FrameSnapshot:
    """One tick's inputs. Poses are [x, y, yaw] of the base in the odometry frame."""

    stamp: float
    """(s) the images' stamp (the depth image's)."""
    depth: np.ndarray
    """(H, W) float32 metres, Drake's convention (0 no return or too near, +inf too far)."""
    color: np.ndarray | None
    """(H, W, 3) uint8 RGB, or None when no colour topic is read."""
    label: np.ndarray | None
    """(H, W) label image (test-only: the simulator stand-in's), or None."""
    camera_base_pose: np.ndarray
    """The base's pose at ``stamp``: where the camera was."""
    robot_pose: np.ndarray
    """The newest odometry: where the base is."""
    odom_stamp: float


def interpolate_pose(t0: float, p0, t1: float, p1, t: float) -> np.ndarray:
    """The pose at ``t`` on the straight line from (t0, p0) to (t1, p1), the yaw along
    the shorter turn; exactly p0 at t0 and p1 at t1."""
    p0, p1 = np.asarray(p0, dtype=float), np.asarray(p1, dtype=float)
    if t1 <= t0 or t <= t0:
        return p0.copy()
    if t >= t1:
        return p1.copy()
    a = (t - t0) / (t1 - t0)
    dyaw = math.remainder(p1[2] - p0[2], 2 * math.pi)
    return np.array([p0[0] + a * (p1[0] - p0[0]), p0[1] + a * (p1[1] - p0[1]),
                     math.remainder(p0[2] + a * dyaw, 2 * math.pi)])


class FrameAssembler:
    """Recent images (by kind) and odometry, and the frames they make.

    ``required``: the image kinds a frame needs ("depth" always; "color" for the real
    perception backend; "label" for the simulated one)."""

    def __init__(self, required=("depth",), *, stamp_tolerance: float = 0.02, history: int | None = 8,
                 odometry_history: int | None = 4000):
        unknown = set(required) - set(IMAGE_KINDS)
        if "depth" not in required or unknown:
            raise ValueError(f"FrameAssembler: required image kinds must include 'depth' and be "
                             f"among {IMAGE_KINDS}, got {list(required)}")
        self.required = tuple(required)
        self.stamp_tolerance = float(stamp_tolerance)
        self._images = {kind: deque(maxlen=history) for kind in self.required}
        self._odom_t: deque = deque(maxlen=odometry_history)
        self._odom_pose: deque = deque(maxlen=odometry_history)

    def add_image(self, kind: str, stamp: float, array: np.ndarray) -> None:
        if kind in self._images:
            self._images[kind].append((float(stamp), array))

    def add_odometry(self, stamp: float, pose) -> None:
        if self._odom_t and stamp < self._odom_t[-1]:
            return  # out of order: odometry only moves forward
        self._odom_t.append(float(stamp))
        self._odom_pose.append(np.asarray(pose, dtype=float))

    def pose_at(self, t: float) -> np.ndarray | None:
        """The odometry interpolated at ``t``; None before the first sample or after the
        last (a frame waits for odometry after it)."""
        times = self._odom_t
        if not times or t < times[0] or t > times[-1]:
            return None
        i = bisect.bisect_right(times, t)
        if i == len(times):
            return self._odom_pose[-1].copy()
        return interpolate_pose(times[i - 1], self._odom_pose[i - 1], times[i], self._odom_pose[i], t)

    def newest_frame(self, *, after: float = -math.inf, until: float = math.inf,
                     robot_time: float | None = None) -> FrameSnapshot | None:
        """The newest complete frame with its stamp in (after, until]; None if there is
        none yet. Live (``robot_time`` None): the robot's pose is the newest odometry,
        which must be newer than the images. A recording: the odometry at ``robot_time``
        (the tick's time; the last sample past the end)."""
        for stamp, depth in reversed(self._images["depth"]):
            if not after < stamp <= until:
                continue
            parts = {"depth": depth}
            for kind in self.required:
                if kind != "depth":
                    match = [a for t, a in self._images[kind] if abs(t - stamp) <= self.stamp_tolerance]
                    if not match:
                        break
                    parts[kind] = match[-1]
            else:
                camera_pose = self.pose_at(stamp)
                if camera_pose is None:
                    continue
                if robot_time is None:
                    if not self._odom_t[-1] > stamp:
                        continue  # no odometry after the images yet
                    robot_pose, odom_stamp = self._odom_pose[-1].copy(), self._odom_t[-1]
                else:
                    odom_stamp = min(robot_time, self._odom_t[-1])
                    robot_pose = self.pose_at(odom_stamp)
                return FrameSnapshot(stamp, depth, parts.get("color"), parts.get("label"),
                                     camera_pose, robot_pose, odom_stamp)
        return None

    def image_stamps(self, kind: str = "depth") -> list[float]:
        return sorted(t for t, _ in self._images[kind])


class LiveFrames:
    """Frames from a live stream: the transport's threads add messages, the loop waits
    for each tick's frame. ``last_frame_time`` (monotonic wall clock) is when the newest
    complete frame came together: the watchdog's sensor age."""

    def __init__(self, assembler: FrameAssembler):
        self._assembler = assembler
        self._changed = threading.Condition()
        self.intrinsics: CameraIntrinsics | None = None
        self.last_frame_time: float | None = None
        self._newest_stamp = -math.inf

    def add_image(self, kind: str, stamp: float, array: np.ndarray) -> None:
        with self._changed:
            self._assembler.add_image(kind, stamp, array)
            self._note_frame()

    def add_odometry(self, stamp: float, pose) -> None:
        with self._changed:
            self._assembler.add_odometry(stamp, pose)
            self._note_frame()

    def set_intrinsics(self, intrinsics: CameraIntrinsics) -> None:
        with self._changed:
            self.intrinsics = intrinsics
            self._changed.notify_all()

    def _note_frame(self) -> None:
        frame = self._assembler.newest_frame(after=self._newest_stamp)
        if frame is not None:
            self._newest_stamp = frame.stamp
            self.last_frame_time = time.monotonic()
        self._changed.notify_all()

    def wait_intrinsics(self, timeout: float) -> CameraIntrinsics | None:
        with self._changed:
            self._changed.wait_for(lambda: self.intrinsics is not None, timeout)
            return self.intrinsics

    def frame_for_tick(self, tick: int, previous: FrameSnapshot | None, timeout: float) -> FrameSnapshot:
        """The newest frame newer than ``previous`` (a tick never reuses one); waits up
        to ``timeout`` s, then raises :class:`SensorTimeout`."""
        after = previous.stamp if previous is not None else -math.inf
        found = []
        with self._changed:
            ok = self._changed.wait_for(
                lambda: found.append(self._assembler.newest_frame(after=after)) or found[-1] is not None,
                timeout)
        if not ok:
            raise SensorTimeout(f"tick {tick}: no new camera frame with odometry after it for "
                                f"{timeout:g} s (world.ros.safety.sensor_timeout)")
        return found[-1]


class BagFrames:
    """Frames from a recording, open loop: tick k takes the newest frame at or before
    bag time t0 + k T (t0 the first frame's stamp), so the diagram sees the bag at the
    tick's pace; the run ends after the last frame."""

    def __init__(self, assembler: FrameAssembler, intrinsics: CameraIntrinsics | None, period: float):
        self._assembler, self.intrinsics, self._period = assembler, intrinsics, float(period)
        stamps = assembler.image_stamps()

        def complete(t):
            return assembler.newest_frame(after=t - 1e-9, until=t, robot_time=t) is not None

        first = next((t for t in stamps if complete(t)), None)
        if first is None:
            raise ValueError("bag: no complete frame (the images of one stamp, odometry around "
                             "it); check world.ros.topics against the bag's topics")
        self._t0, self._last = first, next(t for t in reversed(stamps) if complete(t))

    def frame_for_tick(self, tick: int, previous: FrameSnapshot | None, timeout: float = 0.0) -> FrameSnapshot | None:
        """Tick ``tick``'s frame, or None once the bag has no frame left."""
        t = self._t0 + tick * self._period
        if t > self._last + self._period / 2:
            return None
        return self._assembler.newest_frame(until=t + 1e-9, robot_time=t)
