"""How the peers decide where the target is and when to stop, as their released code
does it (docs/peers.md has the table of each rule -> the peer's file -> our field).

The :class:`~clue_drake.core.verification.Navigator` hands the target decision to one
of these rules when ``NavigationParams.stopping.rule`` names one; each tick it calls
:meth:`observe` with the tick's detections and the pose, and the rule answers with the
target position to approach, or None (no target yet, or no longer one).

- ``"vlfm"`` (VLFM's ``ObjectPointCloudMap`` and ``BaseObjectNavPolicy``): every
  detection of the target class at or above ``detection_confidence`` adds its points
  to one cloud for the class, unless its nearest point is within
  ``min_object_distance`` of the camera ("too close to trust"). A detection whose box
  lies wholly in the left or right third of the image touching the border, or whose
  points lie beyond ``out_of_range_fraction`` x ``max_depth``, is provisional: its
  points carry an id of their own, and all of them are dropped once the agent looks at
  any of them from within ``recheck_range_fraction`` x ``max_depth`` (VLFM's
  ``update_explored``). While the cloud holds a point that is not provisional only
  those count. The goal is the cloud's point nearest the agent, kept unless it moves
  by ``goal_keep_distance`` or more (or by less than ``goal_nudge_distance`` while the
  agent is farther than ``goal_nudge_far``). So re-detections update the goal, a
  confident false detection is never forgotten, and when the cloud empties (only
  provisional points, seen away) the agent explores again.
- ``"apexnav"`` (ApexNav's ``ObjectMap2D``): detections of the target and of its
  look-alikes (``similar_objects``, the LLM's list) at or above
  ``detection_confidence`` merge into object clusters (a point within ``merge_radius``
  of a cluster's point joins it). Per cluster and label the confidence is the
  running mean weighted by each detection's point count, ``c <- (S - n)/S c + n/S
  c_now`` with S the label's accumulated count; the label that explains the cluster
  is the one with the largest S c (suppressing look-alikes). A cluster is the target
  once that label is the target's, its confidence reaches the per-class threshold
  (``class_thresholds``, else ``default_class_threshold``) and it was detected at
  least ``min_observations`` times; the goal is the centre of the most confident
  such cluster.
"""

# No `from __future__ import annotations`: yaml_load_typed needs real field types.
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from clue_drake.perception.types import Detection

STOPPING_RULES = ("clue", "vlfm", "apexnav")


@dataclass
class PeerStoppingParams:
    """Which rule decides on the target (``"clue"``: the Navigator's own, verification
    or first detection) and the peers' settings. The preset values are VLFM's and
    ApexNav's (docs/peers.md)."""

    rule: str = "clue"
    detection_confidence: float = 0.4
    """Detections below this are ignored. Both peers run GroundingDINO, as our real
    backend does, and keep its boxes from 0.4 (VLFM's ``non_coco_threshold``, ApexNav's
    box threshold); VLFM's YOLOv7 threshold for COCO classes is 0.8 on YOLO's scale."""
    max_depth: float = 5.0
    """(m) the depth camera's range (VLFM's provisional and recheck ranges scale it); the
    diagram sets it from the scenario's ``mapping.max_depth``."""
    camera_hfov: float = math.radians(79.0)
    """(rad) the camera's horizontal FoV (VLFM's recheck cone); the diagram sets it from
    the scenario's ``camera.hfov_deg``."""
    min_object_distance: float = 1.0
    """(m) VLFM ignores a detection whose nearest point is this close to the camera."""
    out_of_range_fraction: float = 0.95
    """VLFM: points beyond this fraction of ``max_depth`` make a detection provisional."""
    recheck_range_fraction: float = 0.5
    """VLFM: provisional points inside the FoV within this fraction of ``max_depth`` are dropped."""
    edge_fraction: float = 0.05
    """VLFM's ``too_offset``: a box in an outer third within this fraction of the border."""
    goal_keep_distance: float = 0.1
    """(m) VLFM keeps its goal while the nearest cloud point moved less than this ..."""
    goal_nudge_distance: float = 0.5
    """(m) ... or less than this while the agent is farther than ``goal_nudge_far``."""
    goal_nudge_far: float = 2.0
    similar_objects: dict[str, list[str]] = field(default_factory=dict)
    """ApexNav: target -> the look-alike classes whose detections compete with it."""
    class_thresholds: dict[str, float] = field(default_factory=dict)
    """ApexNav: target -> fused confidence needed to accept it."""
    default_class_threshold: float = 0.5
    """ApexNav: the threshold for a target without its own."""
    min_observations: int = 2
    """ApexNav's ``min_observation_num``: detections of the target label needed."""
    merge_radius: float = 0.08
    """(m) ApexNav merges a detection into a cluster with a cell this close."""
    cell_size: float = 0.05
    """(m) ApexNav counts a detection's points as distinct cells of this size."""
    min_label_score: float = 0.1
    """ApexNav: a label explains a cluster only with S c above this."""

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raises ValueError naming a bad field (also for values loaded from YAML)."""
        if self.rule not in STOPPING_RULES:
            raise ValueError(f"PeerStoppingParams.rule must be one of {STOPPING_RULES}, got {self.rule!r}")
        for name in ("max_depth", "camera_hfov", "cell_size", "merge_radius"):
            if not getattr(self, name) > 0:
                raise ValueError(f"PeerStoppingParams.{name} must be > 0, got {getattr(self, name)}")
        if self.min_observations < 1:
            raise ValueError(f"PeerStoppingParams.min_observations must be >= 1, got {self.min_observations}")
        for name, value in self.class_thresholds.items():
            if not 0 <= value <= 1:
                raise ValueError(f"PeerStoppingParams.class_thresholds[{name!r}] must be in [0, 1], got {value}")


def _points_xy(det: Detection) -> np.ndarray:
    pts = det.extras.get("points_xy")
    if pts is None or len(pts) == 0:
        return np.asarray(det.position_W, float).reshape(-1)[None, :2]
    return np.asarray(pts, dtype=float).reshape(-1, 2)


def _usable(det: Detection, classes, params: PeerStoppingParams) -> bool:
    return det.category in classes and det.position_W is not None and det.confidence >= params.detection_confidence


def _too_offset(det: Detection, fraction: float) -> bool:
    """VLFM's ``too_offset``: the box lies wholly in the left or right third of the image
    and reaches within ``fraction`` of that side's border (needs the mask's width)."""
    if det.mask is None:
        return False
    width = det.mask.shape[1]
    x0, _, x1, _ = det.box
    third = width // 3
    if x1 <= third:
        return x0 <= int(fraction * width)
    if x0 >= 2 * third:
        return x1 >= int((1 - fraction) * width)
    return False


@dataclass
class VlfmTargetRule:
    """VLFM's target cloud and goal (module docstring). ``points`` (M, 2) xy with
    ``ids`` (M,): 0 for points within range, a provisional detection's own id (>= 1)
    otherwise (VLFM draws a random number; a counter is as unique and deterministic)."""

    target: str
    params: PeerStoppingParams
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    ids: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    next_id: int = 1
    goal: np.ndarray | None = None

    def observe(self, detections: Sequence[Detection], pose) -> np.ndarray | None:
        p = self.params
        pose = np.asarray(pose, dtype=float)
        for det in detections:
            if not _usable(det, (self.target,), p):
                continue
            pts = _points_xy(det)
            dist = np.linalg.norm(pts - pose[:2], axis=1)
            if dist.min() < p.min_object_distance:
                continue  # too close to trust (VLFM)
            if _too_offset(det, p.edge_fraction) or dist.max() > p.out_of_range_fraction * p.max_depth:
                ids = np.full(len(pts), self.next_id)
                self.next_id += 1
            else:
                ids = np.zeros(len(pts), dtype=np.int64)
            self.points = np.vstack([self.points, pts])
            self.ids = np.concatenate([self.ids, ids])
        self._drop_rechecked(pose)
        return self._best(pose)

    def _drop_rechecked(self, pose) -> None:
        """Drops every provisional detection with a point in the FoV cone within the
        recheck range (VLFM's ``update_explored``)."""
        p = self.params
        d = self.points - pose[:2]
        in_cone = ((np.hypot(d[:, 0], d[:, 1]) <= p.recheck_range_fraction * p.max_depth)
                   & (np.abs((np.arctan2(d[:, 1], d[:, 0]) - pose[2] + np.pi) % (2 * np.pi) - np.pi)
                      <= p.camera_hfov / 2))
        seen = np.unique(self.ids[in_cone & (self.ids > 0)])
        keep = ~np.isin(self.ids, seen)
        self.points, self.ids = self.points[keep], self.ids[keep]

    def _best(self, pose) -> np.ndarray | None:
        p = self.params
        if len(self.points) == 0:
            self.goal = None
            return None
        cloud = self.points[self.ids == 0] if np.any(self.ids == 0) else self.points
        closest = cloud[np.argmin(np.linalg.norm(cloud - pose[:2], axis=1))]
        if self.goal is not None:
            moved = np.linalg.norm(closest - self.goal)
            far = np.linalg.norm(pose[:2] - closest) > p.goal_nudge_far
            if moved < p.goal_keep_distance or (moved < p.goal_nudge_distance and far):
                return self.goal.copy()
        self.goal = closest.copy()
        return self.goal.copy()


@dataclass
class ObjectCluster:
    """One of ApexNav's objects: its cells (distinct ``cell_size`` cells, as integer
    pairs) and per label (0: the target, then the look-alikes) the fused confidence,
    the detections and the accumulated point count."""

    cells: set
    confidence: np.ndarray
    observations: np.ndarray
    point_sums: np.ndarray

    def center(self, cell_size: float) -> np.ndarray:
        return (np.mean(np.asarray(sorted(self.cells), float), axis=0) + 0.5) * cell_size

    def best_label(self, min_score: float) -> int:
        """The label with the largest S c above ``min_score``, -1 for none."""
        score = self.point_sums * self.confidence
        k = int(np.argmax(score))
        return k if score[k] > min_score else -1


@dataclass
class ApexnavTargetRule:
    """ApexNav's target-centric fusion (module docstring)."""

    target: str
    params: PeerStoppingParams
    clusters: list = field(default_factory=list)

    def __post_init__(self):
        self.labels = [self.target] + [c for c in self.params.similar_objects.get(self.target, [])
                                       if c != self.target]

    def observe(self, detections: Sequence[Detection], pose) -> np.ndarray | None:
        p = self.params
        for det in detections:
            if not _usable(det, self.labels, p):
                continue
            cells = {tuple(c) for c in np.floor(_points_xy(det) / p.cell_size).astype(int).tolist()}
            self._merge(cells, self.labels.index(det.category), float(det.confidence))
        return self.target_position()

    def _merge(self, cells: set, label: int, score: float) -> None:
        p = self.params
        pts = (np.asarray(sorted(cells), float) + 0.5) * p.cell_size
        cluster = None
        for c in self.clusters:
            tree = cKDTree((np.asarray(sorted(c.cells), float) + 0.5) * p.cell_size)
            if np.isfinite(tree.query(pts, k=1, distance_upper_bound=p.merge_radius + 1e-9)[0]).any():
                cluster = c
                break
        n = len(cells)
        if cluster is None:
            k = len(self.labels)
            cluster = ObjectCluster(set(), np.zeros(k), np.zeros(k, dtype=int), np.zeros(k, dtype=int))
            self.clusters.append(cluster)
        cluster.cells |= cells
        if cluster.observations[label] == 0:
            cluster.confidence[label] = score
        else:
            total = cluster.point_sums[label] + n
            cluster.confidence[label] = ((total - n) * cluster.confidence[label] + n * score) / total
        cluster.observations[label] += 1
        cluster.point_sums[label] += n

    def is_target(self, cluster: ObjectCluster) -> bool:
        p = self.params
        threshold = p.class_thresholds.get(self.target, p.default_class_threshold)
        return (cluster.best_label(p.min_label_score) == 0 and cluster.confidence[0] >= threshold
                and cluster.observations[0] >= p.min_observations)

    def target_position(self) -> np.ndarray | None:
        """Centre of the most confident cluster accepted as the target, None if none."""
        accepted = [c for c in self.clusters if self.is_target(c)]
        if not accepted:
            return None
        best = max(accepted, key=lambda c: c.confidence[0])
        return best.center(self.params.cell_size)


def make_target_rule(target: str, params: PeerStoppingParams):
    """The peer rule ``params.rule`` names for ``target``; None for ``"clue"``."""
    params.validate()
    if params.rule == "vlfm":
        return VlfmTargetRule(target, params)
    if params.rule == "apexnav":
        return ApexnavTargetRule(target, params)
    return None
