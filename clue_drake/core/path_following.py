"""Path following and stuck recovery for a differential-drive base (paper §IV: the
agent "moves toward" its goal; on the Jackal this is a (v, omega) command per tick).

The follower is turn-then-drive pure pursuit: it aims at the point ``lookahead`` metres
further along the path than the robot's closest point, held at the next sharp vertex
(one turning more than ``turn_in_place_angle``) until the robot gets there; when the
aim point is more than ``turn_in_place_angle`` off the heading it turns on the spot,
otherwise it drives the pure-pursuit arc (omega = 2 v sin(alpha) / L) and slows
linearly over the last ``slowdown_distance`` before the path's end or a sharp vertex.
Speeds stay within the Jackal's navigation limits. Given the geometric map, it checks
the arc it is about to drive (one tick and the braking after it) against the map's
OCCUPIED cells: an arc that closes in on one below ``guard_clearance`` is not driven;
the robot turns on the spot towards the aim point instead and then drives straight at
it (docs/verification.md, "Contacts": the grazes of mapped objects were such arcs).

The stuck monitor compares, over a sliding window of ticks, how far the base was told
to drive with how far it actually moved; when it moved much less it is stuck: it backs
off, turns a little (alternating sides), and reports what it ran into so the planner
can treat it as an obstacle: a short segment of points across its front (or rear),
since a bump or a stall tells a real base only that it is blocked that way, not where
along its width. It backs off only when its own map and its earlier bumps leave the
way back free; otherwise it turns on the spot instead (a disc turning sweeps nothing
new). Too many recoveries without getting anywhere and it gives up (the navigator then
stops with reason "stuck").
"""

import math
from dataclasses import dataclass, field

import numpy as np

from clue_drake.core.grid import OCCUPIED, GridLayer
from clue_drake.core.kinematics import integrate_unicycle, wrap_angle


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
    guard_clearance: float = 0.25
    """(m) an arc whose disc centre would come nearer than this to an OCCUPIED cell's
    centre, and nearer than it is now, is not driven. Between the contacts' distance to
    the map (0.15-0.25 m on tuning houses 913-914: the map's edges lie up to a cell
    short of the real ones) and the 0.28 m the planner keeps from OCCUPIED cells."""
    guard_horizon: float = 0.65
    """(s) how far ahead the arc is checked: one 0.4 s tick plus the braking after it
    (0.5 m/s at the base's 1 m/s^2 takes 0.125 m, a quarter second at full speed)."""
    guard_aligned: float = 0.1
    """(rad) facing the aim point within this, the guarded robot drives straight at it
    (the aim point lies on the path the planner kept clear)."""

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raises ValueError on a bad field (also for values loaded from YAML, which
        bypass ``__post_init__``)."""
        for name in ("max_linear_speed", "max_angular_speed", "lookahead", "heading_gain",
                     "goal_tolerance", "slowdown_distance", "guard_clearance", "guard_horizon",
                     "guard_aligned"):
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


def follow_path(path, pose, params: FollowerParams, geo: GridLayer | None = None) -> Command:
    """(v, omega) that follows ``path`` (K, 2) world xy from ``pose`` (x, y, theta);
    with ``geo`` (the geometric map) the arc is guarded against its OCCUPIED cells."""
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
    if geo is not None and _arc_closes_in(pose, v, omega, geo, params):
        if abs(alpha) > params.guard_aligned:
            return turn_towards(pose, pose[2] + alpha, params)
        omega = 0.0
    return Command(float(v), float(omega))


def _arc_closes_in(pose, v: float, omega: float, geo: GridLayer, params: FollowerParams) -> bool:
    """Whether driving (v, omega) for ``guard_horizon`` brings the centre nearer than
    ``guard_clearance`` to an OCCUPIED cell of ``geo``, and nearer than it is now (a
    robot already that close may still drive away or along)."""
    xy = np.asarray(pose[:2], float)
    occupied = occupied_near(geo, xy, v * params.guard_horizon + params.guard_clearance)
    if len(occupied) == 0:
        return False
    steps = 8
    arc = np.array([integrate_unicycle(pose, v, omega, params.guard_horizon * k / steps)[:2]
                    for k in range(1, steps + 1)])
    now = float(np.min(np.linalg.norm(occupied - xy, axis=1)))
    ahead = float(np.min(np.linalg.norm(occupied[None] - arc[:, None], axis=2)))
    # A cell's worth of slack: driving along a wall, the nearest cell centre ripples.
    return ahead < params.guard_clearance and ahead < now - 0.01


def occupied_near(geo: GridLayer, xy, reach: float) -> np.ndarray:
    """World centres (N, 2) of the OCCUPIED cells of ``geo`` in the square of half-side
    ``reach`` round ``xy``."""
    spec = geo.spec
    r0, c0 = spec.world_to_cell(np.asarray(xy, float) - reach)
    r1, c1 = spec.world_to_cell(np.asarray(xy, float) + reach)
    r0, c0 = max(int(r0), 0), max(int(c0), 0)
    r1, c1 = min(int(r1), spec.rows - 1), min(int(c1), spec.cols - 1)
    if r1 < r0 or c1 < c0:
        return np.zeros((0, 2))
    rows, cols = np.nonzero(geo.data[r0:r1 + 1, c0:c1 + 1] == OCCUPIED)
    return spec.cell_to_world(rows + r0, cols + c0).reshape(-1, 2)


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
    """(m) what was run into is reported this far ahead of (or behind) the robot's
    centre (agent radius + a virtual obstacle's radius)."""
    contact_half_width: float = 0.3
    """(m) ... as a segment across the heading, this far to either side of the centre
    line: the robot's width (2 x 0.18 m) and a little, so that the planner goes round
    a long edge the map draws short instead of trying the next point along it."""
    contact_spacing: float = 0.1
    """(m) points along that segment (the planner blocks a disc of
    ``PlanningParams.virtual_obstacle_radius`` = 0.1 m round each: they join)."""
    backoff_clearance: float = 0.23
    """(m) the back-off is blocked when an OCCUPIED cell of the map, or a point run into
    before, lies within this of the line the centre would reverse along, behind the
    robot (the 0.18 m disc and one 0.05 m cell for the map's short edges)."""
    max_blocked_points: int = 200
    """Keep at most this many reported points (oldest dropped; 28 segments)."""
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
        for name in ("contact_spacing", "backoff_clearance"):
            if not getattr(self, name) > 0:
                raise ValueError(f"StuckParams.{name} must be > 0, got {getattr(self, name)}")
        if self.contact_half_width < 0:
            raise ValueError(f"StuckParams.contact_half_width must be >= 0, got {self.contact_half_width}")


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
    turned_instead: int = 0
    """Recoveries that turned on the spot because the way back was blocked."""

    @property
    def recovering(self) -> bool:
        return bool(self.recovery)

    def update(self, pose, wanted: Command, contacts: int | None = None,
               geo: GridLayer | None = None) -> Command:
        """``contacts``: the base's contact count (None: no bumper connected); ``geo``
        the geometric map the back-off looks at (None: only earlier bumps are looked at)."""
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
            return self._start_recovery(pose, self.commanded[-1] >= 0, geo)
        self.positions.append(xy)
        window = self.commanded[-p.window_ticks:]
        if len(window) == p.window_ticks:
            told = sum(abs(v) for v in window) * self.tick_period
            moved = float(np.linalg.norm(xy - self.positions[-1 - p.window_ticks]))
            if told >= p.min_commanded_distance and moved < p.min_progress_ratio * told:
                return self._start_recovery(pose, np.mean(window) > 0, geo)
        self.commanded.append(wanted.v)
        self.positions = self.positions[-(p.window_ticks + 1):]
        self.commanded = self.commanded[-p.window_ticks:]
        return wanted

    def _start_recovery(self, pose, forward: bool, geo: GridLayer | None) -> Command:
        p = self.params
        xy = np.asarray(pose[:2], dtype=float)
        ahead = (1.0 if forward else -1.0) * np.array([math.cos(pose[2]), math.sin(pose[2])])
        self.blocked_points.extend(bump_segment(xy, ahead, p))
        self.blocked_points = self.blocked_points[-p.max_blocked_points:]
        self.recoveries += 1
        self.stuck_events += 1
        self.last_stuck_xy = xy
        if self.recoveries > p.max_recoveries:
            self.gave_up = True
        side = 1.0 if self.recoveries % 2 else -1.0
        turn = [Command(0.0, side * p.rotate_speed)] * p.rotate_ticks
        back_distance = p.backoff_ticks * p.backoff_speed * self.tick_period
        if self._way_back_blocked(xy, -ahead, back_distance, geo):
            self.turned_instead += 1
            self.recovery = turn
        else:
            back = -p.backoff_speed if forward else p.backoff_speed
            self.recovery = [Command(back, 0.0)] * p.backoff_ticks + turn
        self.positions, self.commanded = [], []
        return self.recovery.pop(0)

    def _way_back_blocked(self, xy, back, distance: float, geo: GridLayer | None) -> bool:
        """Whether an OCCUPIED cell of ``geo`` or a point run into before (the latest
        bump's own segment left out: it lies ahead) lies in the strip the disc would
        sweep reversing ``distance`` along the unit vector ``back``: behind the centre,
        up to ``distance`` + the clearance along it, within the clearance across it."""
        p = self.params
        latest = len(bump_segment(xy, back, p))
        points = [np.asarray(self.blocked_points[:-latest], float).reshape(-1, 2)]
        if geo is not None:
            points.append(occupied_near(geo, xy, distance + p.backoff_clearance))
        d = np.vstack(points) - xy
        along, across = d @ back, np.abs(d @ np.array([-back[1], back[0]]))
        return bool(np.any((along > 0) & (along <= distance + p.backoff_clearance)
                           & (across < p.backoff_clearance)))


def bump_segment(xy, ahead, params: StuckParams) -> list[np.ndarray]:
    """The points a bump reports: a segment ``contact_offset`` along the unit vector
    ``ahead`` from ``xy``, across it, ``contact_half_width`` to each side; its centre
    first, then outwards alternating sides."""
    n = int(math.floor(params.contact_half_width / params.contact_spacing + 1e-9))
    centre = np.asarray(xy, float) + params.contact_offset * np.asarray(ahead, float)
    across = np.array([-ahead[1], ahead[0]], dtype=float)
    offsets = [0.0] + [sign * k * params.contact_spacing for k in range(1, n + 1) for sign in (1, -1)]
    return [centre + o * across for o in offsets]
