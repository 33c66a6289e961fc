"""The navigation state machine: initial spin (paper §IV-A), exploration (§IV-B),
multi-view verification (§IV-C), approach and stop (§III-A).

States (:class:`NavMode`): INIT_SPIN -> EXPLORE <-> VERIFY -> APPROACH -> STOPPED.

- INIT_SPIN: an in-place rotation of ``spin_steps`` x ``spin_step`` (VLFM: 12 x 30 deg)
  before the first decision, and once more before giving up for want of frontiers
  (a last look around: the target may stand beside the agent, out of the views that
  the frontiers led it to; deferred candidates are forgotten then, so that one seen
  again is verified again).
- EXPLORE: the frontier planner drives; a detection of the target class with
  confidence >= tau_c and a localised position (and not near a rejected or, for a
  while, a deferred candidate) makes a candidate.
- VERIFY: the agent takes up to k views of the candidate from viewpoints about r_v
  (1.5 m) out from its seen surface, at bearings at least ``min_bearing_separation``
  apart.

  *Viewpoints* are chosen one at a time, on the map of that moment: where the agent
  stands if that qualifies, else the cheapest (below) reachable point whose
  bearing is far enough from those already tried and that sees the candidate
  (:func:`sees`: seen floor up to the candidate, or to a solid support it stands on;
  an unknown cell may hide a wall). A viewpoint the agent cannot get to (the planner
  finds no path, the grown map shows it unreachable, or it is not reached within its
  timeout), or from which the map built on arrival shows the candidate hidden, is no
  evidence about the candidate: another is chosen, up to ``max_viewpoint_failures``
  times. While none is reachable (a candidate seen from afar, across unseen floor),
  the agent drives towards the candidate ("seek", ``seek_timeout_ticks`` in all) and
  looks again every tick; only then are the views taken all there is (why:
  docs/verification.md). After one view with no viewpoint left, the seek lasts
  ``fallback_seek_ticks`` before a second one is also looked for at
  ``fallback_bearing_separation`` (a small room has no viewpoint 60 deg round), then,
  failing that, at any bearing but a range from the candidate's centre at least
  ``another_range_change`` from the first view's (out to ``another_range_radii``: the
  same side at another scale), each with at least one more try. The nearest viewpoint
  (by path length) goes first, or, with ``frontier_weight`` > 0, the one cheapest on
  the way to the frontier the agent was heading to. On the way to a viewpoint, a point
  the agent passes that is a viewpoint itself (``views_on_the_way``) is where the view
  is taken.

  *A view*: the agent faces the candidate and, over the next ``observe_ticks`` ticks
  (after ``settle_ticks`` more), sweeping its heading by +-``observe_sweep`` so that
  each tick is a new image (ending at the first agreeing tick, ``end_view_on_agree``),
  classifies it: AGREE when a target-class detection lies
  near the candidate (a point of its localised cluster within r_assoc of one of the
  candidate's, so partial views of one large object associate), else DISAGREE when
  another class does (the votes per class are kept), else MISS. Agreeing detections
  refine the candidate's position (running mean).

  *The decision*: accept as soon as agree >= m' and agree >= rho k' (k' = k while
  views remain to be taken, m' = min(m, k')), reject as soon as that can no longer
  happen; when no further viewpoint can be found, k' is the number of views taken, but
  a candidate is never accepted on one view (k >= 2): a lone agreeing view defers it
  (event "single_view", counted in the result rows), so it is verified again when seen
  later or at the last look around.
  Rejection needs at least ``min_reject_views`` views that saw the candidate and did
  not agree (one miss is the detector's 10-40 % miss rate, not evidence); with fewer,
  or none at all, the candidate is deferred: ignored for ``defer_ticks`` only, so the
  real target is not lost to a map that was too small when it was first seen. A
  rejected position is remembered with the bearings of the views that rejected it;
  later detections within ``rejection_radius`` of it are ignored unless seen from a
  side those views did not cover (``min_bearing_separation`` from all of them): the
  map has no heights, so a view from behind a wall flush with the object can pass for
  a view of it, and the side that can see it deserves its own verdict (its views
  avoid the bearings already judged).

  With ``enabled = False`` a single detection is accepted at once, so presets can
  switch verification off. With ``stopping.rule`` "vlfm" or "apexnav" the peer's own
  rule (:mod:`clue_drake.core.peer_stopping`) names the target instead, every tick,
  also while approaching it (it may move it or drop it: back to EXPLORE).
- APPROACH: drive to the reachable cell nearest the accepted position (for an object
  that is an obstacle on the map, that is its edge plus the agent radius), re-chosen
  every tick as the map grows, and stop there or once within ``stop_distance`` of the
  position. Habitat scores success by distance to view points within 1.0 m of the
  object, so stopping this close to the object (0.7 m from its centre, or right at its
  reachable edge) lands inside them. While no reachable cell lies within
  ``approach_snap_radius`` of the target, the agent drives to the reachable cell
  nearest it instead (the map grows on the way), and once there faces the target
  before it stops.
- STOPPED, with a :class:`StopReason`: "success" (the agent called stop by an accepted
  target), "no_frontier" (nothing left to explore for ``no_frontier_patience`` ticks,
  before and after the last look around), "budget" (T ticks used), "stuck" (the
  follower gave up recovering).
"""

import enum
import math
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import skimage.draw
from scipy.spatial import cKDTree

from clue_drake.core.grid import FREE, OCCUPIED, GridLayer
from clue_drake.core.kinematics import wrap_angle
from clue_drake.core.peer_stopping import ApexnavTargetRule, PeerStoppingParams, VlfmTargetRule, make_target_rule
from clue_drake.core.planning import DistanceField, compute_distance_field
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
    SEEK = "seek"  # no viewpoint reachable yet: drive towards the candidate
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
    """tau_c: a target-class detection at least this confident makes a candidate. The
    simulated detector's confidences are N(0.55, 0.12) for a correct detection, 0.42
    for a look-alike, 0.38 for a hallucination: 0.5 lets through 66 % of the correct
    ones per frame (the target is seen over many frames) but only 25 % and 16 % of the
    wrong ones, each of which costs a verification trip."""
    view_confidence: float = 0.3
    """tau_v: detections at least this confident count at a viewpoint: 98 % of the
    correct ones. A view judges a candidate already made, so it should not miss the
    target; look-alikes pass too, but agree rarely (5-10 % of images)."""
    association_radius: float = 0.5
    """r_assoc (m): a detection is about the candidate when a point of its localised
    cluster (``extras["points_xy"]``, else its centre) lies within this of a point of
    the candidate's (in xy). Between point sets, not centres, so 0.5 m: partial
    views of a 2 m couch have centres a metre apart but overlapping points."""
    num_viewpoints: int = 3
    """k: views taken of a candidate."""
    viewpoint_radii: list[float] = field(default_factory=lambda: [1.5, 1.8, 1.2, 0.9])
    """r_v (m): distances tried for a viewpoint, in order, out from the candidate's
    seen surface along each bearing (its points' extent that way, so a 2 m couch gets
    the same clearance as a plant). A camera 0.88 m up with a 63 deg vertical FoV
    (640x480, 79 deg HFOV) sees from the floor at 1.46 m to 1.8 m up at 1.5 m, so an
    object is whole in view there; a mask cut by the border is found less often, yet
    0.9 m still shows the top of a toilet in a bathroom too small for 1.2 m."""
    bearing_samples: int = 36
    """Bearings tried around the candidate (every 10 deg)."""
    min_bearing_separation: float = math.radians(60)
    """(rad) viewpoints' bearings from the candidate differ at least this much."""
    fallback_bearing_separation: float = math.radians(30)
    """(rad) when one view is taken and no viewpoint ``min_bearing_separation`` from
    those tried is left (a small room), a second one this far in bearing from them is
    sought (0.8 m apart at 1.5 m): a candidate is never accepted on one view."""
    another_range_change: float = 1.0
    """(m) when neither separation leaves a second viewpoint, one at any bearing counts
    if its range to the candidate's centre differs from the first view's by at least
    this (the same side seen at another scale, docs/verification.md); 1.0 m is the
    perception error model's range bin, within which a detector's errors repeat."""
    another_range_radii: list[float] = field(default_factory=lambda: [0.6, 0.9, 1.2, 1.5, 1.8, 2.1, 2.4, 2.7, 3.0])
    """(m) distances out from the seen surface tried, in order, for that view after
    ``viewpoint_radii`` (the first far enough in range is taken on each bearing): near
    first, as a nearer view
    shows the object larger; 0.6 m is past the camera's 0.5 m minimum depth (the top of
    an object under 0.5 m is then below the lowest ray; a toilet's tank, a bed's head,
    a couch's back are not), 3.0 m where the error model's recall has fallen by 0.1."""
    frontier_weight: float = 0.5
    """w: a viewpoint's cost is its path length from the agent plus w times its path
    length to the frontier the agent was heading to (0: the nearest viewpoint), so the
    trip for a rejected candidate also brings the agent nearer its next goal. 0.5 on
    the tuning set (houses 900-919, clue): SPL 0.295 -> 0.309, steps 159.9 -> 147.5,
    SR 16/20 both, against 0.306, 158.8, 15/20 at 1.0 (docs/verification.md)."""
    fallback_seek_ticks: int = 10
    """After one view, with no viewpoint ``min_bearing_separation`` round reachable,
    the agent seeks one (drives towards the candidate, the map growing) for this many
    ticks, then looks for the fallback second views (30 deg round, then another range)
    on the map of each tick, seeking on only while none is found
    (``seek_timeout_ticks`` or more: only once the seek has timed out)."""
    views_on_the_way: bool = True
    """Take a view where the agent passes a point that is a viewpoint (within
    ``viewpoint_radii`` of the candidate's surface, a new bearing, in sight) on its way
    to the one it was sent to, instead of driving on."""
    surface_tolerance: float = 0.1
    """(m) a sight line reaches the candidate at a cell this close to one of its
    points (its seen surface); see :func:`sees`."""
    accept_fraction: float = 0.6
    """rho: accept when agreeing views >= rho k' ..."""
    min_agree: int = 2
    """m: ... and >= m (capped at the number of views k')."""
    viewpoint_tolerance: float = 0.3
    """(m) a viewpoint (or the approach point) counts as reached within this."""
    face_tolerance: float = 0.2
    """(rad) facing the candidate within this."""
    settle_ticks: int = 0
    """Extra ticks waited after the tick that found the agent facing the candidate;
    detections are read from the next tick on, which come from an image taken while
    facing whether perception is direct-feedthrough or latched one tick."""
    observe_ticks: int = 2
    """Ticks a view is observed; any agreeing tick makes it AGREE, so the view ends at
    its first agreeing tick (``end_view_on_agree``). A detector gives the same answer
    on the same image, so each tick turns the camera a little (``observe_sweep``): two
    ticks halve a 20-50 % per-image miss rate at one tick's cost, while a look-alike
    confused 5-10 % of the time rarely agrees twice in 3 views."""
    end_view_on_agree: bool = True
    """End a view at its first agreeing tick: later ticks cannot change its outcome."""
    observe_sweep: float = 0.15
    """(rad) the heading alternates facing +- this while observing (within the 0.2
    rad face tolerance, the candidate stays near the image centre)."""
    min_reject_views: int = 2
    """Views that saw the candidate and did not agree needed to reject it."""
    viewpoint_timeout_ticks: int = 40
    """A viewpoint not reached in this many ticks is given up (another is chosen)."""
    max_viewpoint_failures: int = 3
    """Viewpoints given up (no path, timeout, hidden on arrival) before the candidate
    is decided on the views taken (or deferred, with none)."""
    max_candidate_points: int = 2000
    """The candidate keeps at most this many cluster points (an even stride)."""
    seek_timeout_ticks: int = 40
    """Ticks spent driving towards a candidate that has no reachable viewpoint yet
    before it is deferred."""
    rejection_radius: float = 1.0
    """(m) detections this close to a rejected candidate are ignored."""
    defer_ticks: int = 60
    """Detections within ``rejection_radius`` of a deferred candidate are ignored for
    this many ticks."""

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raises ValueError on a bad field (also for values loaded from YAML, which
        bypass ``__post_init__``)."""
        if self.num_viewpoints < 2:
            # A candidate is never accepted on one view (the paper's multi-view check).
            raise ValueError(f"VerificationParams.num_viewpoints must be >= 2, got {self.num_viewpoints}")
        if not 0 < self.fallback_bearing_separation <= self.min_bearing_separation:
            raise ValueError("VerificationParams.fallback_bearing_separation must be in (0, min_bearing_separation], "
                             f"got {self.fallback_bearing_separation}")
        if not 0 < self.accept_fraction <= 1:
            raise ValueError(f"VerificationParams.accept_fraction must be in (0, 1], got {self.accept_fraction}")
        if self.min_agree < 1:
            raise ValueError(f"VerificationParams.min_agree must be >= 1, got {self.min_agree}")
        for name in ("viewpoint_radii", "another_range_radii"):
            radii = getattr(self, name)
            if len(radii) == 0 or min(radii) <= 0:
                raise ValueError(f"VerificationParams.{name} must be positive, got {radii}")
        for name in ("another_range_change", "frontier_weight"):
            if getattr(self, name) < 0:
                raise ValueError(f"VerificationParams.{name} must be >= 0, got {getattr(self, name)}")
        for name in ("max_viewpoint_failures", "seek_timeout_ticks", "fallback_seek_ticks", "defer_ticks",
                     "min_reject_views"):
            if getattr(self, name) < 0:
                raise ValueError(f"VerificationParams.{name} must be >= 0, got {getattr(self, name)}")


@dataclass
class NavigationParams:
    """The whole navigation episode."""

    spin_steps: int = 12
    """Initial in-place rotation: this many steps ..."""
    spin_step: float = math.radians(30)
    """... of this angle (rad), the paper's 30 deg turn action."""
    heading_tolerance: float = 0.1
    """(rad) a spin step is done within this."""
    stop_distance: float = 0.7
    """(m) APPROACH stops within this of the accepted position (see module doc): the
    position is the centre of the object's seen surface, so 0.7 m leaves 0.3 m to
    Habitat's 1.0 m view-point distance for localisation error and for the object's
    extent towards the agent."""
    approach_snap_radius: float = 2.0
    """(m) a reachable cell this close to the target is a place to stop at; farther,
    the agent drives to it to see more, faces the target, and stops only then."""
    approach_timeout_ticks: int = 60
    """An approach not finished in this many ticks stops where it is."""
    no_frontier_patience: int = 3
    """Stop with "no_frontier" after this many exploring ticks without a frontier."""
    verification: VerificationParams = field(default_factory=VerificationParams)
    stopping: PeerStoppingParams = field(default_factory=PeerStoppingParams)
    """``rule`` "vlfm" or "apexnav" hands the target decision to that peer's rule
    (:mod:`clue_drake.core.peer_stopping`) in place of verification."""

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raises ValueError on a bad field, here or in ``verification``."""
        if self.spin_steps < 0 or self.no_frontier_patience < 1:
            raise ValueError(
                f"NavigationParams: need spin_steps >= 0, no_frontier_patience >= 1; "
                f"got {self.spin_steps}, {self.no_frontier_patience}")
        self.verification.validate()
        self.stopping.validate()


def _xy(detection: Detection) -> np.ndarray | None:
    if detection.position_W is None:
        return None
    return np.asarray(detection.position_W, dtype=float).reshape(-1)[:2]


def _points(detection: Detection) -> np.ndarray:
    """(M, 2) xy of the detection's localised cluster; its centre when none is given."""
    pts = detection.extras.get("points_xy")
    if pts is None or len(pts) == 0:
        return _xy(detection)[None]
    return np.asarray(pts, dtype=float).reshape(-1, 2)


def _near(points: np.ndarray, tree: cKDTree, radius: float) -> bool:
    """Whether some of ``points`` lies within ``radius`` of the tree's points."""
    d, _ = tree.query(points, k=1, distance_upper_bound=radius + 1e-9)
    return bool(np.isfinite(d).any())


def classify_view(detections: Sequence[Detection], candidate_points, target: str,
                  params: VerificationParams) -> tuple[ViewOutcome, Counter, list[Detection]]:
    """One view of a candidate: its outcome, the votes per class of the detections near
    it (a cluster point within r_assoc of one of ``candidate_points`` (K, 2)), and the
    agreeing detections."""
    tree = cKDTree(np.asarray(candidate_points, dtype=float).reshape(-1, 2))
    votes: Counter = Counter()
    agreeing = []
    for det in detections:
        if det.position_W is None or det.confidence < params.view_confidence:
            continue
        if not _near(_points(det), tree, params.association_radius):
            continue
        votes[det.category] += 1
        if det.category == target:
            agreeing.append(det)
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


def sees(geo: GridLayer, xy, candidate_xy, surface: cKDTree, tolerance: float) -> bool:
    """Whether the map shows the candidate from ``xy``: along the segment to the
    candidate's centre, seen floor (FREE cells), then, from the first other cell on,
    an unbroken run of OCCUPIED cells up to its seen surface (a cell within
    ``tolerance`` of one of the points in ``surface``). The map has no heights, so an
    object's support (a TV stand, a table under a plant) is told from a wall in front
    of it by the gap of floor behind the wall: a support is solid up to the object."""
    (r0, c0), (r1, c1) = [tuple(int(v) for v in geo.spec.world_to_cell(np.asarray(p, float)[:2]))
                          for p in (xy, candidate_xy)]
    rr, cc = skimage.draw.line(r0, c0, r1, c1)
    if not geo.spec.contains(rr, cc).all():
        return False
    codes = geo.data[rr, cc]
    blocked = np.flatnonzero(codes != FREE)
    if blocked.size == 0:
        return True
    i = blocked[0]
    at_surface = surface.query(geo.spec.cell_to_world(rr[i:], cc[i:]), k=1)[0] <= tolerance + 1e-9
    if not at_surface.any():
        return False
    return bool(np.all(codes[i:i + int(np.argmax(at_surface))] == OCCUPIED))


def _bearing(candidate_xy, xy) -> float:
    d = np.asarray(xy, float)[:2] - np.asarray(candidate_xy, float)[:2]
    return math.atan2(d[1], d[0])


def select_viewpoints(candidate_xy, distance_field: DistanceField, geo: GridLayer,
                      params: VerificationParams, avoid_bearings: Sequence[float] = (),
                      candidate_points=None, separation: float | None = None,
                      radii: Sequence[float] | None = None, avoid_ranges: Sequence[float] = (),
                      next_frontier=None) -> np.ndarray:
    """Up to k viewpoints (K, 2) around the candidate, in visiting order.

    For each sampled bearing at least ``separation`` (default
    ``min_bearing_separation``) from every one of ``avoid_bearings`` (viewpoints
    already tried), the first radius of
    ``radii`` (default ``viewpoint_radii``; out from the candidate's seen surface,
    ``candidate_points`` (K, 2), default its centre: from the centre by the points'
    extent along the bearing plus r_v) whose point is reachable from the agent
    (``distance_field``), :func:`sees` the candidate, and whose range to the centre
    differs by ``another_range_change`` or more from each of ``avoid_ranges``, gives
    that bearing's point. The cheapest goes first: its path length from the agent,
    plus ``frontier_weight`` times its path length to ``next_frontier`` (xy, the
    frontier the agent was heading to) when one is given; the next ones are chosen
    greedily to be as far in bearing from those already chosen as possible, at least
    ``separation`` away (cost breaking ties); then they are ordered nearest-neighbour
    from the first."""
    c = np.asarray(candidate_xy, dtype=float)[:2]
    surface_xy = c[None] if candidate_points is None else np.asarray(candidate_points, float).reshape(-1, 2)
    surface = cKDTree(surface_xy)
    sep = (params.min_bearing_separation if separation is None else separation) - 1e-9
    bearings, points = [], []
    for b in np.arange(params.bearing_samples) * 2 * math.pi / params.bearing_samples:
        if any(abs(wrap_angle(b - a)) < sep for a in avoid_bearings):
            continue
        u = np.array([math.cos(b), math.sin(b)])
        extent = max(float(np.max((surface_xy - c) @ u)), 0.0)
        for r in params.viewpoint_radii if radii is None else radii:
            p = c + (extent + r) * u
            if any(abs(extent + r - a) < params.another_range_change - 1e-9 for a in avoid_ranges):
                continue
            if distance_field.is_reachable(p)[0] and sees(geo, p, c, surface, params.surface_tolerance):
                bearings.append(b)
                points.append(p)
                break
    if not points:
        return np.zeros((0, 2))
    bearings, points = np.asarray(bearings), np.asarray(points)
    cost = distance_field.cost_to(points, max_snap=distance_field.spec.resolution)
    if next_frontier is not None and params.frontier_weight > 0:
        # From the reachable cell nearest the frontier: a frontier may lie off the
        # field's window (it ends at the last traversable cell).
        onward = compute_distance_field(distance_field.traversable, distance_field.spec,
                                        nearest_reachable(distance_field, next_frontier))
        onward = onward.cost_to(points, max_snap=distance_field.spec.resolution)
        # Both fields are on the same traversable cells, so onward is infinite only where
        # the viewpoint's own cost is (never chosen then); 0 keeps the sum finite there.
        cost = cost + params.frontier_weight * np.where(np.isfinite(onward), onward, 0.0)
    chosen = [int(np.argmin(cost))]
    while len(chosen) < params.num_viewpoints:
        gap = np.min(np.abs([[wrap_angle(b - bearings[j]) for j in chosen] for b in bearings]), axis=1)
        gap[chosen] = -1
        best = int(np.lexsort((cost, -gap))[0])
        if gap[best] < sep:
            break
        chosen.append(best)
    order = [chosen.pop(0)]
    while chosen:
        last = points[order[-1]]
        nxt = min(chosen, key=lambda j: np.linalg.norm(points[j] - last))
        chosen.remove(nxt)
        order.append(nxt)
    return points[order]


def nearest_reachable(distance_field: DistanceField, xy) -> np.ndarray:
    """World centre of the reachable cell nearest to ``xy`` (in a straight line)."""
    rows, cols, _ = distance_field.snap(xy, math.inf)
    return distance_field.spec.cell_to_world(rows[0], cols[0])


@dataclass
class Candidate:
    """A target candidate under verification. ``points`` (M, 2) are the xy of its
    localised clusters (the first detection's and every agreeing one's);
    ``viewpoints`` (K, 2) the viewpoints tried so far, the current one last (empty
    while seeking); ``bearings`` their bearings from the candidate (with those judged
    before, for a reopened rejection); ``observed_bearings`` those of the views taken."""

    position: np.ndarray
    confidence: float
    points: np.ndarray
    viewpoints: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    bearings: list = field(default_factory=list)
    observed_bearings: list = field(default_factory=list)
    failures: int = 0
    phase: VerifyPhase = VerifyPhase.SEEK
    phase_ticks: int = 0
    seek_ticks: int = 0
    seek_ticks_at_view: int = 0
    """``seek_ticks`` when the last view was taken."""
    stage: int = 0
    """Which second views are sought (module doc): 0 ``min_bearing_separation`` round,
    1 ``fallback_bearing_separation`` round (the first view left none at 0), 2 at
    another range (none at 1 either)."""
    observed_ranges: list = field(default_factory=list)
    """(m) the distance from the candidate's centre of each view taken."""
    current: ViewOutcome = ViewOutcome.MISS
    outcomes: list = field(default_factory=list)
    votes: Counter = field(default_factory=Counter)
    samples: int = 1


@dataclass
class Navigator:
    """The episode's state machine; call :meth:`step` once a tick.

    Plain data (deep-copied into and out of a Drake abstract state). ``events`` logs
    the decisions (candidate made / accepted / rejected / deferred, stop) for reports;
    ``deferred`` holds (position, tick until which it is ignored);
    ``rejected_bearings[i]`` the bearings (rad, from the candidate) of the views that
    rejected ``rejected[i]``."""

    target: str
    params: NavigationParams = field(default_factory=NavigationParams)
    max_ticks: int = 500
    """T: the episode's step budget (one tick = one step; the scenario's max_steps)."""
    mode: NavMode = NavMode.INIT_SPIN
    stop_reason: StopReason = StopReason.NONE
    tick: int = 0
    spin_done: int = 0
    spin_heading: float | None = None
    looked_around: bool = False
    candidate: Candidate | None = None
    rejected: list = field(default_factory=list)
    rejected_bearings: list = field(default_factory=list)
    deferred: list = field(default_factory=list)
    accepted: np.ndarray | None = None
    approach_point: np.ndarray | None = None
    approach_ticks: int = 0
    no_frontier_ticks: int = 0
    events: list = field(default_factory=list)
    views_taken: int = 0
    """Views of candidates taken, all candidates together (a cost counter)."""
    target_rule: VlfmTargetRule | ApexnavTargetRule | None = None
    """The peer's target rule made from ``params.stopping`` (None: CLUE's own)."""
    next_frontier: np.ndarray | None = None
    """This tick's frontier the agent was last heading to (xy; None: none), which
    viewpoints are chosen on the way to (``frontier_weight``)."""

    def __post_init__(self):
        if self.target_rule is None:
            self.target_rule = make_target_rule(self.target, self.params.stopping)

    def step(self, *, pose, detections: Sequence[Detection],
             reachability: Callable[[], DistanceField], geo: GridLayer,
             frontier_available: bool, path_available: bool = True,
             stuck: bool = False, next_frontier=None) -> NavGoal:
        """Advance one tick. ``pose`` is (x, y, theta); ``reachability()`` builds the
        distance field from the agent (called only when a candidate needs viewpoints
        or an approach point); ``frontier_available`` says whether the planner found a
        reachable frontier and ``path_available`` whether it found a path to last
        tick's goal (a viewpoint with no path is given up at once instead of waiting
        out its timeout); ``stuck`` that the follower gave up; ``next_frontier`` (xy
        or None) the frontier the planner last chose."""
        pose = np.asarray(pose, dtype=float)
        self.next_frontier = None if next_frontier is None else np.asarray(next_frontier, dtype=float)[:2].copy()
        if self.mode != NavMode.STOPPED:
            if stuck:
                self._stop(StopReason.STUCK)
            elif self.tick >= self.max_ticks:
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
                if not self.looked_around and self.params.spin_steps > 0:
                    # Nothing left to explore: deferred candidates get another chance.
                    self.looked_around, self.deferred = True, []
                    self.mode, self.spin_done, self.spin_heading = NavMode.INIT_SPIN, 0, None
                    self.no_frontier_ticks = 0
                    return self._spin(pose)
                self._stop(StopReason.NO_FRONTIER)
                return NavGoal(NavMode.STOPPED, GoalKind.STOP, label=self.stop_reason.value)
            return NavGoal(NavMode.EXPLORE, GoalKind.FRONTIER, label="frontier")
        if self.mode == NavMode.VERIFY:
            return self._verify(pose, detections, reachability, geo, path_available)
        return self._approach(pose, reachability, detections)

    # -- states ------------------------------------------------------------------------

    def _stop(self, reason: StopReason) -> None:
        self.mode = NavMode.STOPPED
        self.stop_reason = reason
        self.events.append((self.tick, "stop", reason.value))

    def _explore(self) -> NavGoal:
        self.candidate = None
        self.mode = NavMode.EXPLORE
        return NavGoal(NavMode.EXPLORE, GoalKind.FRONTIER, label="frontier")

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
        if self.target_rule is not None:
            position = self.target_rule.observe(detections, pose)
            if position is None:
                return goal
            self.events.append((self.tick, "candidate", position.tolist()))
            return self._accept(position, pose, reachability)
        picked = self._pick_candidate(detections, pose)
        if picked is None:
            return goal
        det, judged = picked
        position, vp = _xy(det), self.params.verification
        self.events.append((self.tick, "candidate", position.tolist()))
        if not vp.enabled:
            return self._accept(position, pose, reachability)
        self.candidate = Candidate(position, float(det.confidence), _points(det), bearings=list(judged))
        self.mode = NavMode.VERIFY
        return self._next_viewpoint(pose, reachability, geo)

    def _judged_sides(self, p, pose) -> list | None:
        """None when ``p`` is to be ignored: near a still-deferred candidate, or near a
        rejected one seen from a side its views covered. Else the bearings already
        judged there (empty for a new spot)."""
        vp = self.params.verification
        r, sep = vp.rejection_radius, vp.min_bearing_separation - 1e-9
        self.deferred = [(q, until) for q, until in self.deferred if until >= self.tick]
        if any(np.linalg.norm(p - q) <= r for q, _ in self.deferred):
            return None
        judged = []
        for q, bearings in zip(self.rejected, self.rejected_bearings):
            if np.linalg.norm(p - q) > r:
                continue
            if any(abs(wrap_angle(_bearing(q, pose) - b)) < sep for b in bearings):
                return None
            judged.extend(bearings)
        return judged

    def _pick_candidate(self, detections, pose) -> tuple[Detection, list] | None:
        """The most confident candidate-worthy detection (nearest on ties) and the
        bearings already judged at its spot."""
        vp = self.params.verification
        best, best_key = None, None
        for det in detections:
            p = _xy(det)
            if det.category != self.target or p is None or det.confidence < vp.candidate_confidence:
                continue
            judged = self._judged_sides(p, pose)
            if judged is None:
                continue
            key = (-det.confidence, float(np.linalg.norm(p - pose[:2])))
            if best_key is None or key < best_key:
                best, best_key = (det, judged), key
        return best

    def _label(self) -> str:
        c = self.candidate
        return f"viewpoint {len(c.outcomes) + 1}/{self.params.verification.num_viewpoints}"

    def _next_viewpoint(self, pose, reachability, geo) -> NavGoal:
        """Choose the next viewpoint on the current map and head there; seek the
        candidate while none is reachable; decide (or defer) once none is left."""
        c, vp = self.candidate, self.params.verification
        if c.failures <= vp.max_viewpoint_failures:
            stage = c.stage
            points = self._viewpoints(pose, reachability, geo)
            sought = c.seek_ticks - c.seek_ticks_at_view
            while not len(points) and len(c.outcomes) == 1 and c.stage < 2 and sought >= vp.fallback_seek_ticks:
                # One view, no viewpoint far enough round on this map, and seeking one
                # has had its ticks: the next stage's second view (a trip to it costs
                # less than driving about for the rest of the seek).
                c.stage += 1
                points = self._viewpoints(pose, reachability, geo)
            if not len(points):
                c.stage = stage  # seek for the strictest stage; each tick looks at all again
            if len(points):
                c.viewpoints = np.vstack([c.viewpoints, points[:1]])
                c.bearings.append(_bearing(c.position, points[0]))
                c.phase, c.phase_ticks = VerifyPhase.TRAVEL, 1
                if np.linalg.norm(points[0] - pose[:2]) <= vp.viewpoint_tolerance:
                    c.phase_ticks = 0
                    return self._verify(pose, [], reachability, geo)  # there already: face it
                return NavGoal(NavMode.VERIFY, GoalKind.POINT, point=points[0].copy(), label=self._label())
            if c.seek_ticks < vp.seek_timeout_ticks:
                seek = nearest_reachable(reachability(), c.position)
                if np.linalg.norm(seek - pose[:2]) > vp.viewpoint_tolerance:
                    c.phase = VerifyPhase.SEEK
                    c.seek_ticks += 1
                    return NavGoal(NavMode.VERIFY, GoalKind.POINT, point=seek, label="seek")
        if len(c.outcomes) == 1 and c.stage < 2:
            # One view and no viewpoint far enough round (a small room): a second one
            # nearer in bearing, then one at another range, each with one more try.
            c.stage, c.failures = c.stage + 1, min(c.failures, vp.max_viewpoint_failures)
            return self._next_viewpoint(pose, reachability, geo)
        decision = verification_decision(c.outcomes, len(c.outcomes), vp) if c.outcomes else None
        if decision == "accept" and len(c.outcomes) < 2:
            # Never accepted on one view: deferred (so seen again later, or at the last
            # look around) and logged, so that reports count it (docs/verification.md).
            self.events.append((self.tick, "single_view", c.position.tolist()))
            decision = None
        return self._decide(decision, pose, reachability)

    def _viewpoints(self, pose, reachability, geo) -> np.ndarray:
        """This stage's viewpoints on the current map, the agent's own position first
        when it is one."""
        c, vp = self.candidate, self.params.verification
        points = self._here_as_viewpoint(pose, geo, c.bearings)
        if len(points):
            return points
        return select_viewpoints(c.position, reachability(), geo, vp, avoid_bearings=c.bearings,
                                 candidate_points=c.points, separation=self._separation(),
                                 radii=self._radii(), avoid_ranges=self._avoid_ranges(),
                                 next_frontier=self.next_frontier)

    def _separation(self) -> float:
        vp = self.params.verification
        return (vp.min_bearing_separation, vp.fallback_bearing_separation, 0.0)[self.candidate.stage]

    def _radii(self) -> list[float]:
        vp = self.params.verification
        return vp.viewpoint_radii + (vp.another_range_radii if self.candidate.stage == 2 else [])

    def _avoid_ranges(self) -> list[float]:
        """At stage 2 a view counts only at another range than those taken."""
        return self.candidate.observed_ranges if self.candidate.stage == 2 else []

    def _here_as_viewpoint(self, pose, geo, bearings) -> np.ndarray:
        """(1, 2) the agent's own position when it already is a viewpoint (its distance
        to the candidate's surface within this stage's radii (at stage 2 at another range
        than the views taken), a bearing far enough from
        ``bearings``, the candidate in sight), else (0, 2): a view taken where the agent
        stands saves a trip."""
        c, vp = self.candidate, self.params.verification
        surface = cKDTree(c.points)
        distance = surface.query(pose[:2], k=1)[0]
        bearing = _bearing(c.position, pose[:2])
        sep = self._separation() - 1e-9
        view_range = float(np.linalg.norm(pose[:2] - c.position))
        if (min(self._radii()) <= distance <= max(self._radii())
                and all(abs(wrap_angle(bearing - b)) >= sep for b in bearings)
                and all(abs(view_range - a) >= vp.another_range_change - 1e-9 for a in self._avoid_ranges())
                and sees(geo, pose[:2], c.position, surface, vp.surface_tolerance)):
            return pose[None, :2].copy()
        return np.zeros((0, 2))

    def _verify(self, pose, detections, reachability, geo, path_available=True) -> NavGoal:
        c, vp = self.candidate, self.params.verification
        if c.phase == VerifyPhase.SEEK:
            return self._next_viewpoint(pose, reachability, geo)
        c.phase_ticks += 1
        if c.phase == VerifyPhase.TRAVEL:
            target = c.viewpoints[-1]
            reached = np.linalg.norm(pose[:2] - target) <= vp.viewpoint_tolerance
            if not reached and vp.views_on_the_way and len(self._here_as_viewpoint(pose, geo, c.bearings[:-1])):
                # Passing a point that is a viewpoint too: the view is taken here.
                c.viewpoints[-1], c.bearings[-1] = pose[:2].copy(), _bearing(c.position, pose[:2])
                self.events.append((self.tick, "view_on_the_way", c.position.tolist()))
                reached = True
            if not reached:
                # The planner's path status is about last tick's goal: this viewpoint's
                # from the second tick of travel on. A viewpoint the grown map shows
                # unreachable (an obstacle seen late) is given up at once: the path
                # would end at its nearest reachable cell, where the agent would wait
                # out the timeout.
                if not path_available or c.phase_ticks > vp.viewpoint_timeout_ticks or \
                        not reachability().is_reachable(target)[0]:
                    c.failures += 1
                    return self._next_viewpoint(pose, reachability, geo)
                return NavGoal(NavMode.VERIFY, GoalKind.POINT, point=target.copy(), label=self._label())
            c.phase, c.phase_ticks = VerifyPhase.FACE, 1
        facing = math.atan2(*(c.position - pose[:2])[::-1])
        if c.phase == VerifyPhase.FACE:
            if abs(wrap_angle(facing - pose[2])) > vp.face_tolerance:
                return NavGoal(NavMode.VERIFY, GoalKind.ROTATE, heading=facing, label=self._label())
            if not sees(geo, pose[:2], c.position, cKDTree(c.points), vp.surface_tolerance):
                # The map seen from here shows the candidate hidden: no evidence.
                c.failures += 1
                return self._next_viewpoint(pose, reachability, geo)
            c.phase, c.phase_ticks, c.current = VerifyPhase.OBSERVE, 0, ViewOutcome.MISS
            return NavGoal(NavMode.VERIFY, GoalKind.ROTATE, heading=facing + vp.observe_sweep,
                           label=self._label())
        if c.phase_ticks > vp.settle_ticks:
            outcome, votes, agreeing = classify_view(detections, c.points, self.target, vp)
            c.votes.update(votes)
            for det in agreeing:
                c.samples += 1
                c.position = c.position + (_xy(det) - c.position) / c.samples
                c.points = np.vstack([c.points, _points(det)])
            if len(c.points) > vp.max_candidate_points:
                c.points = c.points[::-(-len(c.points) // vp.max_candidate_points)]
            rank = [ViewOutcome.MISS, ViewOutcome.DISAGREE, ViewOutcome.AGREE]
            c.current = max(c.current, outcome, key=rank.index)
            if c.phase_ticks >= vp.settle_ticks + vp.observe_ticks or \
                    (vp.end_view_on_agree and c.current == ViewOutcome.AGREE):
                c.outcomes.append(c.current)
                self.views_taken += 1
                c.observed_bearings.append(c.bearings[-1])
                c.observed_ranges.append(float(np.linalg.norm(pose[:2] - c.position)))
                c.seek_ticks_at_view = c.seek_ticks
                if c.stage == 2:
                    self.events.append((self.tick, "view_another_range", c.position.tolist()))
                decision = verification_decision(c.outcomes, vp.num_viewpoints, vp)
                if decision is None:
                    return self._next_viewpoint(pose, reachability, geo)
                return self._decide(decision, pose, reachability)
        # A new image each tick: alternate the heading about the facing direction.
        sweep = vp.observe_sweep * (1 if c.phase_ticks % 2 == 0 else -1)
        return NavGoal(NavMode.VERIFY, GoalKind.ROTATE, heading=facing + sweep, label=self._label())

    def _decide(self, decision: str | None, pose, reachability) -> NavGoal:
        """Accept, reject, or (no decision, or a rejection on too few views against)
        defer the candidate."""
        c, vp = self.candidate, self.params.verification
        against = sum(o != ViewOutcome.AGREE for o in c.outcomes)
        if decision == "reject" and against < vp.min_reject_views:
            decision = None
        self.events.append((self.tick, decision or "defer", c.position.tolist()))
        if decision == "accept":
            return self._accept(c.position, pose, reachability)
        if decision == "reject":
            self.rejected.append(c.position.copy())
            self.rejected_bearings.append(list(c.observed_bearings))
        else:
            self.deferred.append((c.position.copy(), self.tick + vp.defer_ticks))
        return self._explore()

    def _accept(self, position, pose, reachability) -> NavGoal:
        self.accepted = np.asarray(position, dtype=float).copy()
        self.candidate = None
        self.mode = NavMode.APPROACH
        self.approach_ticks = 0
        return self._approach(pose, reachability)

    def _approach(self, pose, reachability, detections=None) -> NavGoal:
        """``detections`` (None on the tick of acceptance, already observed) go to the
        peer's target rule, which moves the target or, once it has none, sends the
        agent back to exploring."""
        p = self.params
        if self.target_rule is not None and detections is not None:
            position = self.target_rule.observe(detections, pose)
            if position is None:
                self.events.append((self.tick, "lost", self.accepted.tolist()))
                self.accepted = None
                return self._explore()
            self.accepted = position
        self.approach_ticks += 1
        # Re-chosen every tick: the map grows on the way and may open a nearer cell.
        self.approach_point = nearest_reachable(reachability(), self.accepted)
        close = np.linalg.norm(self.approach_point - self.accepted) <= p.approach_snap_radius
        near = np.linalg.norm(pose[:2] - self.accepted) <= p.stop_distance
        there = np.linalg.norm(pose[:2] - self.approach_point) <= p.verification.viewpoint_tolerance
        if there and not close and self.approach_ticks <= p.approach_timeout_ticks:
            # Nothing reachable nearer the target on this map: face it (the view may
            # open a way), and stop once facing it.
            facing = math.atan2(*(self.accepted - pose[:2])[::-1])
            if abs(wrap_angle(facing - pose[2])) > p.verification.face_tolerance:
                return NavGoal(NavMode.APPROACH, GoalKind.ROTATE, heading=facing, label="approach")
        if near or there or self.approach_ticks > p.approach_timeout_ticks:
            self._stop(StopReason.SUCCESS)
            return NavGoal(NavMode.STOPPED, GoalKind.STOP, label=self.stop_reason.value)
        return NavGoal(NavMode.APPROACH, GoalKind.POINT, point=self.approach_point.copy(),
                       label="approach")
