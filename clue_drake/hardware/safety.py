"""What may reach the robot's base: speed and acceleration limits on each tick's
command, and the watchdog's rule for stopping it (docs/hardware.md, "Safety").
Pure: no ROS, no threads; the transport runs the watchdog (hardware/bridge.py)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from clue_drake.hardware.config import RosSafety


class CommandLimiter:
    """Clamps (v, ω) to the speed limits, then limits the change from the previous
    command to the acceleration limits over one tick ``period``."""

    def __init__(self, safety: RosSafety, period: float):
        self._max = np.array([safety.max_speed, safety.max_yaw_rate])
        self._step = np.array([safety.max_accel, safety.max_yaw_accel]) * float(period)
        self.previous = np.zeros(2)

    def __call__(self, command) -> np.ndarray:
        wanted = np.clip(np.nan_to_num(np.asarray(command, dtype=float), nan=0.0), -self._max, self._max)
        self.previous = self.previous + np.clip(wanted - self.previous, -self._step, self._step)
        return self.previous.copy()

    def reset(self) -> None:
        """After a stop: the base is at rest, so the next command ramps up from zero."""
        self.previous = np.zeros(2)


@dataclass
class WatchdogVerdict:
    stop: bool
    reason: str = ""


def watchdog_verdict(now: float, last_frame: float | None, last_command: float | None,
                     safety: RosSafety) -> WatchdogVerdict:
    """Whether the base must stop at wall time ``now`` (s, monotonic), given when the
    newest complete frame came (``last_frame``) and when the loop last sent a command
    (``last_command``); None: not yet (the loop has not started: nothing is moving)."""
    if last_frame is not None and now - last_frame > safety.sensor_timeout:
        return WatchdogVerdict(True, f"no new camera frame for {now - last_frame:.2f} s "
                                     f"(limit {safety.sensor_timeout:g} s)")
    if last_command is not None and now - last_command > safety.loop_timeout:
        return WatchdogVerdict(True, f"no command from the loop for {now - last_command:.2f} s "
                                     f"(limit {safety.loop_timeout:g} s)")
    return WatchdogVerdict(False)
