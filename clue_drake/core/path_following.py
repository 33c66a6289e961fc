"""Path following and stuck recovery for a differential-drive base (paper §IV: the
agent "moves toward" its goal; on the Jackal this is a (v, omega) command per tick).

The follower is turn-then-drive pure pursuit: it aims at the point ``lookahead`` metres
further along the path than the robot's closest point, held at the next sharp vertex
(one turning more than ``turn_in_place_angle``) until the robot gets there; when the
aim point is more than ``turn_in_place_angle`` off the heading it turns on the spot,
otherwise it drives the pure-pursuit arc (omega = 2 v sin(alpha) / L) and slows
linearly over the last ``slowdown_distance`` before the path's end or a sharp vertex.
Speeds stay within the Jackal's navigation limits.

The stuck monitor compares, over a sliding window of ticks, how far the base was told
to drive with how far it actually moved; when it moved much less it is stuck: it backs
off, turns a little (alternating sides), and reports the point it ran into so the
planner can treat it as an obstacle. Too many recoveries without getting anywhere and
it gives up (the navigator then stops with reason "stuck").
"""

import math
from dataclasses import dataclass, field

import numpy as np

from clue_drake.core.kinematics import wrap_angle


@dataclass
class FollowerParams:
    """Turn-then-drive pure pursuit."""

    max_linear_speed: float = 0.5
    """v_max (m/s): Jackal navigation default (hardware limit 2.0)."""
    max_angular_speed: float = 1.57
    """omega_max (rad/s): Jackal navigation default (hardware limit 4.0)."""
    lookahead: float = 0.5
    """L_d (m): pure-pursuit lookahead along the path."""
    turn_in_place_angle: float = 0.6
    """alpha_turn (rad): heading errors above this are first turned away on the spot."""
    heading_gain: float = 2.5
    """k_omega (1/s): omega = k_omega * error when turning on the spot; 1/tick (0.4 s)
    closes a turn of up to omega_max * tick in one tick."""
    goal_tolerance: float = 0.1
    """(m) the path's end counts as reached within this."""
    slowdown_distance: float = 0.5
    """(m) speed ramps down linearly over this last stretch before the path's end or a
    sharp vertex."""
    min_linear_speed: float = 0.05
    """(m/s) floor of that ramp, so the robot does not creep forever."""

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raises ValueError on a bad field (also for values loaded from YAML, which
        bypass ``__post_init__``)."""
        for name in ("max_linear_speed", "max_angular_speed", "lookahead", "heading_gain",
                     "goal_tolerance", "slowdown_distance"):
            if not getattr(self, name) > 0:
                raise ValueError(f"FollowerParams.{name} must be > 0, got {getattr(self, name)}")


@dataclass
class Command:
    """One base command: forward speed ``v`` (m/s), yaw rate ``omega`` (rad/s); and
    whether the path's end was reached (then both are 0)."""

    v: float
    omega: float
    reached: bool = False


def turn_towards(pose, heading: float, params: FollowerParams) -> Command:
    """Turn on the spot towards the world yaw ``heading``."""
    error = wrap_angle(heading - pose[2])
    omega = float(np.clip(params.heading_gain * error, -params.max_angular_speed,
                          params.max_angular_speed))
    return Command(0.0, omega)


def _carrot(path: np.ndarray, xy: np.ndarray, params: "FollowerParams") -> tuple[np.ndarray, float]:
    """The point to aim at and the path length left to where the robot must stop.

    The aim point is ``lookahead`` further along ``path`` than the robot's closest
    point, but never past the next sharp vertex (one turning more than
    ``turn_in_place_angle``): the robot drives into a sharp corner, slows, turns on the
    spot there and drives on, instead of cutting the corner through the inflated
    margin that the planner kept."""
    seg_a, seg_b = path[:-1], path[1:]
    d = seg_b - seg_a
    seg_len = np.linalg.norm(d, axis=1)
    t = np.clip(np.einsum("ij,ij->i", xy - seg_a, d) / np.maximum(seg_len ** 2, 1e-12), 0, 1)
    closest = seg_a + t[:, None] * d
    k = int(np.argmin(np.linalg.norm(closest - xy, axis=1)))
    along = np.concatenate([[0.0], np.cumsum(seg_len)])  # arc length at each vertex
    s0 = along[k] + t[k] * seg_len[k]
    heading = np.arctan2(d[:, 1], d[:, 0])
    turn = np.abs([wrap_angle(b - a) for a, b in zip(heading[:-1], heading[1:])])
    sharp = [along[i + 1] for i in np.flatnonzero(turn > params.turn_in_place_angle)
             if along[i + 1] > s0 + params.goal_tolerance]
    s_stop = sharp[0] if sharp else along[-1]
    s = min(s0 + params.lookahead, s_stop)
    j = min(int(np.searchsorted(along, s, side="right")) - 1, len(seg_len) - 1)
    u = (s - along[j]) / max(seg_len[j], 1e-12)
    return seg_a[j] + u * d[j], float(s_stop - s0)


def follow_path(path, pose, params: FollowerParams) -> Command:
    """(v, omega) that follows ``path`` (K, 2) world xy from ``pose`` (x, y, theta)."""
    path = np.asarray(path, dtype=float).reshape(-1, 2)
    if len(path) == 0:
        raise ValueError("follow_path: empty path")
    xy = np.asarray(pose[:2], dtype=float)
    if np.linalg.norm(path[-1] - xy) <= params.goal_tolerance:
        return Command(0.0, 0.0, reached=True)
    if len(path) == 1:
        target, remaining = path[0], float(np.linalg.norm(path[0] - xy))
    else:
        target, remaining = _carrot(path, xy, params)
    offset = target - xy
    distance = float(np.linalg.norm(offset))
    alpha = wrap_angle(math.atan2(offset[1], offset[0]) - pose[2])
    if abs(alpha) > params.turn_in_place_angle:
        return turn_towards(pose, pose[2] + alpha, params)
    v = params.max_linear_speed * min(1.0, remaining / params.slowdown_distance)
    v = max(v, params.min_linear_speed)
    omega = 2.0 * v * math.sin(alpha) / max(distance, 1e-6)
    if abs(omega) > params.max_angular_speed:
        # Keep the arc's curvature and slow down instead of cutting the corner.
        v *= params.max_angular_speed / abs(omega)
        omega = math.copysign(params.max_angular_speed, omega)
    return Command(float(v), float(omega))


@dataclass
class StuckParams:
    """Stuck detection and recovery."""

    window_ticks: int = 6
    """W: ticks over which commanded and actual motion are compared."""
    min_commanded_distance: float = 0.3
    """(m) judge only once the base was told to drive at least this far in the window."""
    min_progress_ratio: float = 0.25
    """Stuck when actual displacement < this fraction of the commanded distance."""
    backoff_ticks: int = 3
    """Recovery: ticks driving backwards ..."""
    backoff_speed: float = 0.2
    """... at this speed (m/s) ..."""
    rotate_ticks: int = 2
    """... then ticks turning on the spot (alternating left and right) ..."""
    rotate_speed: float = 0.8
    """... at this yaw rate (rad/s)."""
    max_recoveries: int = 4
    """Give up after this many recoveries in a row without real progress."""
    progress_reset_distance: float = 1.0
    """(m) getting this far from the last stuck point resets the count."""
    contact_offset: float = 0.28
    """(m) the point run into is reported this far ahead of the robot's centre
    (agent radius + a virtual obstacle's radius)."""
    max_blocked_points: int = 50
    """Keep at most this many reported points (oldest dropped)."""
    bumper: bool = True
    """A contact (the base's contact count rising: what a Jackal's bumper, or its stalled
    wheels, tell) starts the recovery at once and reports the point run into, rather
    than pushing on for the ``window_ticks`` stuck detection needs. It is the last
    line against an obstacle met in the camera's near blind zone (docs/verification.md,
    "Contacts")."""

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raises ValueError on a bad field (also for values loaded from YAML, which
        bypass ``__post_init__``)."""
        if self.window_ticks < 1:
            raise ValueError(f"StuckParams.window_ticks must be >= 1, got {self.window_ticks}")


@dataclass
class StuckMonitor:
    """Stuck detection and the recovery manoeuvre, as plain state updated once a tick.

    Each tick call :meth:`update` with the measured pose and the command the follower
    wants; it returns the command to send (the recovery's while recovering)."""

    params: StuckParams
    tick_period: float
    """(s) the tick :meth:`update` is called on."""
    positions: list = field(default_factory=list)
    commanded: list = field(default_factory=list)
    recovery: list = field(default_factory=list)
    recoveries: int = 0
    stuck_events: int = 0
    last_stuck_xy: np.ndarray | None = None
    blocked_points: list = field(default_factory=list)
    gave_up: bool = False
    contacts: int = 0
    """The base's contact count last seen (the bumper)."""
    bumps: int = 0
    """Recoveries the bumper started."""

    @property
    def recovering(self) -> bool:
        return bool(self.recovery)

    def update(self, pose, wanted: Command, contacts: int | None = None) -> Command:
        """``contacts``: the base's contact count (None: no bumper connected)."""
        p = self.params
        xy = np.asarray(pose[:2], dtype=float)
        if self.last_stuck_xy is not None and \
                np.linalg.norm(xy - self.last_stuck_xy) >= p.progress_reset_distance:
            self.recoveries = 0
            self.last_stuck_xy = None
        bumped = contacts is not None and contacts > self.contacts
        if contacts is not None:
            self.contacts = contacts
        if self.recovery:
            return self.recovery.pop(0)
        if bumped and p.bumper and self.commanded:
            self.bumps += 1
            return self._start_recovery(pose, forward=self.commanded[-1] >= 0)
        self.positions.append(xy)
        window = self.commanded[-p.window_ticks:]
        if len(window) == p.window_ticks:
            told = sum(abs(v) for v in window) * self.tick_period
            moved = float(np.linalg.norm(xy - self.positions[-1 - p.window_ticks]))
            if told >= p.min_commanded_distance and moved < p.min_progress_ratio * told:
                return self._start_recovery(pose, forward=np.mean(window) > 0)
        self.commanded.append(wanted.v)
        self.positions = self.positions[-(p.window_ticks + 1):]
        self.commanded = self.commanded[-p.window_ticks:]
        return wanted

    def _start_recovery(self, pose, forward: bool) -> Command:
        p = self.params
        xy = np.asarray(pose[:2], dtype=float)
        heading = np.array([math.cos(pose[2]), math.sin(pose[2])])
        self.blocked_points.append(xy + (1 if forward else -1) * p.contact_offset * heading)
        self.blocked_points = self.blocked_points[-p.max_blocked_points:]
        self.recoveries += 1
        self.stuck_events += 1
        self.last_stuck_xy = xy
        if self.recoveries > p.max_recoveries:
            self.gave_up = True
        side = 1.0 if self.recoveries % 2 else -1.0
        back = -p.backoff_speed if forward else p.backoff_speed
        self.recovery = ([Command(back, 0.0)] * p.backoff_ticks
                         + [Command(0.0, side * p.rotate_speed)] * p.rotate_ticks)
        self.positions, self.commanded = [], []
        return self.recovery.pop(0)
