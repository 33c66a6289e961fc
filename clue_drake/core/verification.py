"""The navigation state machine: initial spin (paper §IV-A), exploration (§IV-B),
multi-view verification (§IV-C), approach and stop (§III-A).

States (:class:`NavMode`): INIT_SPIN -> EXPLORE <-> VERIFY -> APPROACH -> STOPPED.

- INIT_SPIN: an in-place rotation of ``spin_steps`` x ``spin_step`` (VLFM: 12 x 30 deg)
  before the first decision.
- EXPLORE: the frontier planner drives; a detection of the target class with
  confidence >= tau_c and a localised position (and not near a rejected candidate)
  makes a candidate.
- VERIFY: the agent visits k reachable viewpoints at distance about r_v (1.8 m) around the
  candidate, at bearings at least ``min_bearing_separation`` apart, each in turn; at
  each it turns to face the candidate and then, over the next ``observe_ticks``
  ticks (after ``settle_ticks`` more), classifies the view: AGREE when a target-class
  detection lies within r_assoc of the candidate, else DISAGREE when another class does
  (the votes per class are kept), else MISS. A viewpoint not reached within its timeout,
  or that the planner finds no path to, counts as a MISS. With k' viewpoints found (k' <= k) and m' = min(m, k'), the
  candidate is accepted as soon as agree >= m' and agree >= rho k', and rejected as
  soon as that can no longer happen; a rejected position is remembered and later
  detections within ``rejection_radius`` of it are ignored. Agreeing detections refine
  the candidate's position (running mean). With ``enabled = False`` a single detection
  is accepted at once (VLFM/ApexNav-style), so presets can switch verification off.
- APPROACH: drive to the reachable cell nearest the accepted position (for an object
  that is an obstacle on the map, that is its edge plus the agent radius) and stop
  there or once within ``stop_distance`` of the position. Habitat scores success by
  distance to view points within 1.0 m of the object, so stopping this close to the
  object (0.7 m from its centre, or right at its reachable edge) lands inside them.
- STOPPED, with a :class:`StopReason`: "success" (the agent called stop by an accepted
  target), "no_frontier" (nothing left to explore for ``no_frontier_patience`` ticks),
  "budget" (T ticks used), "stuck" (the follower gave up recovering).
"""

import enum
import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
import skimage.draw

from clue_drake.core.grid import OCCUPIED, GridLayer
from clue_drake.core.path_following import wrap_angle
from clue_drake.core.planning import DistanceField
from clue_drake.perception.types import Detection


class NavMode(enum.IntEnum):
    INIT_SPIN = 0
    EXPLORE = 1
    VERIFY = 2
    APPROACH = 3
    STOPPED = 4


class StopReason(str, enum.Enum):
    NONE = ""
    SUCCESS = "success"
    NO_FRONTIER = "no_frontier"
    BUDGET = "budget"
    STUCK = "stuck"


class GoalKind(str, enum.Enum):
    """What the navigator asks for this tick: turn to ``heading``, let the frontier
    planner pick, drive to ``point``, or stand still."""

    ROTATE = "rotate"
    FRONTIER = "frontier"
    POINT = "point"
    STOP = "stop"


class ViewOutcome(str, enum.Enum):
    AGREE = "agree"
    DISAGREE = "disagree"
    MISS = "miss"


class VerifyPhase(str, enum.Enum):
    TRAVEL = "travel"
    FACE = "face"
    OBSERVE = "observe"


@dataclass
class NavGoal:
    """The navigator's request for one tick (the verifier's "nav_goal" output)."""

    mode: NavMode
    kind: GoalKind
    point: np.ndarray | None = None
    heading: float | None = None
    label: str = ""


@dataclass
class VerificationParams:
    """Candidates and multi-view verification (paper §IV-C)."""

    enabled: bool = True
    """False: accept a candidate on its first detection (VLFM/ApexNav-style)."""
    candidate_confidence: float = 0.5
    """tau_c: a target-class detection at least this confident makes a candidate."""
    view_confidence: float = 0.3
    """tau_v: detections at least this confident count at a viewpoint."""
    association_radius: float = 0.8
    """r_assoc (m): a detection this close (in xy) to the candidate is about it."""
    num_viewpoints: int = 3
    """k: viewpoints visited around a candidate."""
    viewpoint_radii: list[float] = field(default_factory=lambda: [1.8, 1.5, 2.2])
    """r_v (m): distances from the candidate tried for a viewpoint, in order. A camera
    0.88 m up with a 63 deg vertical FoV (640x480, 79 deg HFOV) sees the floor only
    from 1.46 m on, so an object is whole in view, and its mask clear of the image
    edge that localisation rejects, from about 1.5 m."""
    bearing_samples: int = 36
    """Bearings tried around the candidate (every 10 deg)."""
    min_bearing_separation: float = math.radians(60)
    """(rad) viewpoints' bearings from the candidate differ at least this much."""
    line_of_sight_margin: float = 0.5
    """(m) the last stretch of the sight line, inside the object, is not checked for
    occupied cells."""
    accept_fraction: float = 0.6
    """rho: accept when agreeing views >= rho k' ..."""
    min_agree: int = 2
    """m: ... and >= m (capped at the number of viewpoints found)."""
    viewpoint_tolerance: float = 0.3
    """(m) a viewpoint (or the approach point) counts as reached within this."""
    face_tolerance: float = 0.2
    """(rad) facing the candidate within this."""
    settle_ticks: int = 0
    """Extra ticks waited after the tick that found the agent facing the candidate;
    detections are read from the next tick on, which come from an image taken while
    facing whether perception is direct-feedthrough or latched one tick."""
    observe_ticks: int = 1
    """Ticks a view is observed; any agreeing tick makes it AGREE."""
    viewpoint_timeout_ticks: int = 40
    """A viewpoint not reached in this many ticks counts as a MISS."""
    rejection_radius: float = 1.0
    """(m) detections this close to a rejected candidate are ignored."""

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raises ValueError on a bad field (also for values loaded from YAML, which
        bypass ``__post_init__``)."""
        if self.num_viewpoints < 1:
            raise ValueError(f"VerificationParams.num_viewpoints must be >= 1, got {self.num_viewpoints}")
        if not 0 < self.accept_fraction <= 1:
            raise ValueError(f"VerificationParams.accept_fraction must be in (0, 1], got {self.accept_fraction}")
        if self.min_agree < 1:
            raise ValueError(f"VerificationParams.min_agree must be >= 1, got {self.min_agree}")
        if len(self.viewpoint_radii) == 0 or min(self.viewpoint_radii) <= 0:
            raise ValueError(f"VerificationParams.viewpoint_radii must be positive, got {self.viewpoint_radii}")


@dataclass
class NavigationParams:
    """The whole navigation episode."""

    spin_steps: int = 12
    """Initial in-place rotation: this many steps ..."""
    spin_step: float = math.radians(30)
    """... of this angle (rad), the paper's 30 deg turn action."""
    heading_tolerance: float = 0.1
    """(rad) a spin step is done within this."""
    max_ticks: int = 500
    """T: step budget (one tick = one step)."""
    stop_distance: float = 0.7
    """(m) APPROACH stops within this of the accepted position (see module doc)."""
    approach_snap_radius: float = 2.0
    """(m) the approach point is the reachable cell nearest the target within this."""
    approach_timeout_ticks: int = 60
    """An approach not finished in this many ticks stops where it is."""
    no_frontier_patience: int = 3
    """Stop with "no_frontier" after this many exploring ticks without a frontier."""
    verification: VerificationParams = field(default_factory=VerificationParams)

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raises ValueError on a bad field, here or in ``verification``."""
        if self.spin_steps < 0 or self.max_ticks < 1 or self.no_frontier_patience < 1:
            raise ValueError(
                f"NavigationParams: need spin_steps >= 0, max_ticks >= 1, no_frontier_patience >= 1; "
                f"got {self.spin_steps}, {self.max_ticks}, {self.no_frontier_patience}")
        self.verification.validate()


def _xy(detection: Detection) -> np.ndarray | None:
    if detection.position_W is None:
        return None
    return np.asarray(detection.position_W, dtype=float).reshape(-1)[:2]


def classify_view(detections: Sequence[Detection], candidate_xy, target: str,
                  params: VerificationParams) -> tuple[ViewOutcome, Counter, list[np.ndarray]]:
    """One view of a candidate: its outcome, the votes per class of the detections near
    it, and the positions of the agreeing detections."""
    votes: Counter = Counter()
    agreeing = []
    for det in detections:
        p = _xy(det)
        if p is None or det.confidence < params.view_confidence:
            continue
        if np.linalg.norm(p - candidate_xy) > params.association_radius:
            continue
        votes[det.category] += 1
        if det.category == target:
            agreeing.append(p)
    if agreeing:
        return ViewOutcome.AGREE, votes, agreeing
    return (ViewOutcome.DISAGREE if votes else ViewOutcome.MISS), votes, agreeing


def verification_decision(outcomes: Sequence[ViewOutcome], num_views: int,
                          params: VerificationParams) -> str | None:
    """"accept", "reject", or None (undecided) after ``outcomes`` of ``num_views``."""
    agree = sum(o == ViewOutcome.AGREE for o in outcomes)
    left = num_views - len(outcomes)
    need = max(min(params.min_agree, num_views), math.ceil(params.accept_fraction * num_views - 1e-9))
    if agree >= need:
        return "accept"
    if agree + left < need:
        return "reject"
    return None


def _line_of_sight(geo: GridLayer, a, b, margin: float) -> bool:
    """No occupied cell on the segment from ``a`` to ``b`` short of ``margin`` before b."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    length = np.linalg.norm(b - a)
    if length <= margin:
        return True
    b = a + (b - a) * (length - margin) / length
    (r0, c0), (r1, c1) = [tuple(int(v) for v in geo.spec.world_to_cell(p)) for p in (a, b)]
    rr, cc = skimage.draw.line(r0, c0, r1, c1)
    inside = geo.spec.contains(rr, cc)
    return not np.any(geo.data[rr[inside], cc[inside]] == OCCUPIED)


def select_viewpoints(candidate_xy, distance_field: DistanceField, geo: GridLayer,
                      params: VerificationParams) -> np.ndarray:
    """Up to k viewpoints (K, 2) around the candidate, in visiting order.

    For each sampled bearing the first radius of ``viewpoint_radii`` whose point is
    reachable from the agent (``distance_field``) with a line of sight to the candidate gives
    that bearing's point. The nearest (by path length) goes first; the next ones are
    chosen greedily to be as far in bearing from those already chosen as possible,
    at least ``min_bearing_separation`` away; then they are ordered nearest-neighbour
    from the first."""
    c = np.asarray(candidate_xy, dtype=float)[:2]
    bearings, points = [], []
    for b in np.arange(params.bearing_samples) * 2 * math.pi / params.bearing_samples:
        for r in params.viewpoint_radii:
            p = c + r * np.array([math.cos(b), math.sin(b)])
            if distance_field.is_reachable(p)[0] and _line_of_sight(geo, p, c, params.line_of_sight_margin):
                bearings.append(b)
                points.append(p)
                break
    if not points:
        return np.zeros((0, 2))
    bearings, points = np.asarray(bearings), np.asarray(points)
    cost = distance_field.cost_to(points, max_snap=distance_field.spec.resolution)
    chosen = [int(np.argmin(cost))]
    while len(chosen) < params.num_viewpoints:
        gap = np.min(np.abs([[wrap_angle(b - bearings[j]) for j in chosen] for b in bearings]), axis=1)
        gap[chosen] = -1
        best = int(np.lexsort((cost, -gap))[0])
        if gap[best] < params.min_bearing_separation - 1e-9:
            break
        chosen.append(best)
    order = [chosen.pop(0)]
    while chosen:
        last = points[order[-1]]
        nxt = min(chosen, key=lambda j: np.linalg.norm(points[j] - last))
        chosen.remove(nxt)
        order.append(nxt)
    return points[order]


@dataclass
class Candidate:
    """A target candidate under verification."""

    position: np.ndarray
    confidence: float
    viewpoints: np.ndarray
    view_index: int = 0
    phase: VerifyPhase = VerifyPhase.TRAVEL
    phase_ticks: int = 0
    current: ViewOutcome = ViewOutcome.MISS
    outcomes: list = field(default_factory=list)
    votes: Counter = field(default_factory=Counter)
    samples: int = 1


@dataclass
class Navigator:
    """The episode's state machine; call :meth:`step` once a tick.

    Plain data (deep-copied into and out of a Drake abstract state). ``events`` logs
    the decisions (candidate made / accepted / rejected, stop) for reports."""

    target: str
    params: NavigationParams = field(default_factory=NavigationParams)
    mode: NavMode = NavMode.INIT_SPIN
    stop_reason: StopReason = StopReason.NONE
    tick: int = 0
    spin_done: int = 0
    spin_heading: float | None = None
    candidate: Candidate | None = None
    rejected: list = field(default_factory=list)
    accepted: np.ndarray | None = None
    approach_point: np.ndarray | None = None
    approach_ticks: int = 0
    no_frontier_ticks: int = 0
    events: list = field(default_factory=list)

    def step(self, *, pose, detections: Sequence[Detection],
             reachability: Callable[[], DistanceField], geo: GridLayer,
             frontier_available: bool, path_available: bool = True,
             stuck: bool = False) -> NavGoal:
        """Advance one tick. ``pose`` is (x, y, theta); ``reachability()`` builds the
        distance field from the agent (called only when a candidate needs viewpoints
        or an approach point); ``frontier_available`` says whether the planner found a
        reachable frontier and ``path_available`` whether it found a path to last
        tick's goal (a viewpoint with no path counts as a MISS at once instead of
        waiting out its timeout); ``stuck`` that the follower gave up."""
        pose = np.asarray(pose, dtype=float)
        if self.mode != NavMode.STOPPED:
            if stuck:
                self._stop(StopReason.STUCK)
            elif self.tick >= self.params.max_ticks:
                self._stop(StopReason.BUDGET)
        if self.mode == NavMode.STOPPED:
            return NavGoal(NavMode.STOPPED, GoalKind.STOP, label=self.stop_reason.value)
        self.tick += 1
        if self.mode == NavMode.INIT_SPIN:
            goal = self._spin(pose)
            if goal is not None:
                return self._candidate_or(goal, pose, detections, reachability, geo)
        if self.mode == NavMode.EXPLORE:
            goal = self._candidate_or(None, pose, detections, reachability, geo)
            if goal is not None:
                return goal
            self.no_frontier_ticks = 0 if frontier_available else self.no_frontier_ticks + 1
            if self.no_frontier_ticks >= self.params.no_frontier_patience:
                self._stop(StopReason.NO_FRONTIER)
                return NavGoal(NavMode.STOPPED, GoalKind.STOP, label=self.stop_reason.value)
            return NavGoal(NavMode.EXPLORE, GoalKind.FRONTIER, label="frontier")
        if self.mode == NavMode.VERIFY:
            return self._verify(pose, detections, reachability, path_available)
        return self._approach(pose)

    # -- states ------------------------------------------------------------------------

    def _stop(self, reason: StopReason) -> None:
        self.mode = NavMode.STOPPED
        self.stop_reason = reason
        self.events.append((self.tick, "stop", reason.value))

    def _spin(self, pose) -> NavGoal | None:
        p = self.params
        if self.spin_heading is None:
            self.spin_heading = wrap_angle(pose[2] + p.spin_step)
        if abs(wrap_angle(pose[2] - self.spin_heading)) <= p.heading_tolerance:
            self.spin_done += 1
            self.spin_heading = wrap_angle(self.spin_heading + p.spin_step)
        if self.spin_done >= p.spin_steps:
            self.mode = NavMode.EXPLORE
            return None
        return NavGoal(NavMode.INIT_SPIN, GoalKind.ROTATE, heading=self.spin_heading,
                       label=f"spin {self.spin_done + 1}/{p.spin_steps}")

    def _candidate_or(self, goal, pose, detections, reachability, geo) -> NavGoal | None:
        """Start on a new candidate if this tick's detections give one, else ``goal``."""
        det = self._pick_candidate(detections, pose)
        if det is None:
            return goal
        position, vp = _xy(det), self.params.verification
        self.events.append((self.tick, "candidate", position.tolist()))
        if not vp.enabled:
            return self._accept(position, pose, reachability)
        reach = reachability()
        viewpoints = select_viewpoints(position, reach, geo, vp)
        if len(viewpoints) == 0:
            viewpoints = pose[None, :2].copy()  # cramped: judge from where it stands
        self.candidate = Candidate(position, float(det.confidence), viewpoints)
        self.mode = NavMode.VERIFY
        return self._verify(pose, [], reachability)

    def _pick_candidate(self, detections, pose) -> Detection | None:
        vp = self.params.verification
        best, best_key = None, None
        for det in detections:
            p = _xy(det)
            if det.category != self.target or p is None or det.confidence < vp.candidate_confidence:
                continue
            if any(np.linalg.norm(p - r) <= vp.rejection_radius for r in self.rejected):
                continue
            key = (-det.confidence, float(np.linalg.norm(p - pose[:2])))
            if best_key is None or key < best_key:
                best, best_key = det, key
        return best

    def _verify(self, pose, detections, reachability, path_available=True) -> NavGoal:
        c, vp = self.candidate, self.params.verification
        k = len(c.viewpoints)
        label = f"viewpoint {c.view_index + 1}/{k}"
        c.phase_ticks += 1
        if c.phase == VerifyPhase.TRAVEL:
            target = c.viewpoints[c.view_index]
            if np.linalg.norm(pose[:2] - target) > vp.viewpoint_tolerance:
                # The planner's path status is about last tick's goal: this viewpoint's
                # from the second tick of travel on.
                no_path = c.phase_ticks >= 2 and not path_available
                if no_path or c.phase_ticks > vp.viewpoint_timeout_ticks:
                    return self._record(ViewOutcome.MISS, pose, reachability)
                return NavGoal(NavMode.VERIFY, GoalKind.POINT, point=target.copy(), label=label)
            c.phase, c.phase_ticks = VerifyPhase.FACE, 1
        facing = math.atan2(*(c.position - pose[:2])[::-1])
        if c.phase == VerifyPhase.FACE:
            if abs(wrap_angle(facing - pose[2])) > vp.face_tolerance:
                return NavGoal(NavMode.VERIFY, GoalKind.ROTATE, heading=facing, label=label)
            c.phase, c.phase_ticks, c.current = VerifyPhase.OBSERVE, 0, ViewOutcome.MISS
            return NavGoal(NavMode.VERIFY, GoalKind.ROTATE, heading=facing, label=label)
        if c.phase_ticks > vp.settle_ticks:
            outcome, votes, agreeing = classify_view(detections, c.position, self.target, vp)
            c.votes.update(votes)
            for p in agreeing:
                c.samples += 1
                c.position = c.position + (p - c.position) / c.samples
            rank = [ViewOutcome.MISS, ViewOutcome.DISAGREE, ViewOutcome.AGREE]
            c.current = max(c.current, outcome, key=rank.index)
            if c.phase_ticks >= vp.settle_ticks + vp.observe_ticks:
                return self._record(c.current, pose, reachability)
        return NavGoal(NavMode.VERIFY, GoalKind.ROTATE, heading=facing, label=label)

    def _record(self, outcome: ViewOutcome, pose, reachability) -> NavGoal:
        c = self.candidate
        c.outcomes.append(outcome)
        decision = verification_decision(c.outcomes, len(c.viewpoints), self.params.verification)
        if decision == "accept":
            self.events.append((self.tick, "accept", c.position.tolist()))
            return self._accept(c.position, pose, reachability)
        if decision == "reject":
            self.events.append((self.tick, "reject", c.position.tolist()))
            self.rejected.append(c.position.copy())
            self.candidate = None
            self.mode = NavMode.EXPLORE
            return NavGoal(NavMode.EXPLORE, GoalKind.FRONTIER, label="frontier")
        c.view_index += 1
        c.phase, c.phase_ticks = VerifyPhase.TRAVEL, 0
        return self._verify(pose, [], reachability)

    def _accept(self, position, pose, reachability) -> NavGoal:
        self.accepted = np.asarray(position, dtype=float).copy()
        reach = reachability()
        rows, cols, ok = reach.snap(self.accepted, self.params.approach_snap_radius)
        if ok[0]:
            self.approach_point = reach.spec.cell_to_world(rows[0], cols[0])
        self.mode = NavMode.APPROACH
        self.approach_ticks = 0
        return self._approach(pose)

    def _approach(self, pose) -> NavGoal:
        p = self.params
        self.approach_ticks += 1
        near = np.linalg.norm(pose[:2] - self.accepted) <= p.stop_distance
        there = self.approach_point is None or \
            np.linalg.norm(pose[:2] - self.approach_point) <= p.verification.viewpoint_tolerance
        if near or there or self.approach_ticks > p.approach_timeout_ticks:
            self._stop(StopReason.SUCCESS)
            return NavGoal(NavMode.STOPPED, GoalKind.STOP, label=self.stop_reason.value)
        return NavGoal(NavMode.APPROACH, GoalKind.POINT, point=self.approach_point.copy(),
                       label="approach")

