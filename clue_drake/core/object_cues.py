"""Contextual-object cues v_object (paper §III-E, eqs. 4-6).

Each detection with a 3D position becomes an object node: image pose, cluster centre,
class, detector confidence. A detection joins the nearest existing node of the same
class within ``association_radius`` (horizontal distance), so one physical object seen
from many frames is one node; its centre is the mean of the centres it was seen at and
its confidence the highest seen.

Each node j of a class with correlation cor = cor(target, O_j) adds a Gaussian bump
``A exp(-d^2 / (2 sigma^2))`` with ``A = A0 cor`` (eq. 5) and ``sigma = sigma0 + cor``
(eq. 6, metres). Several nodes combine by the **maximum** over nodes: the cue says "the
target is likely near some related object", which two chairs side by side do not make
twice as likely, and the max keeps v_object within [0, A0] like the other value maps.
Classes with no correlation to the target add nothing (their nodes are still kept).

``spread`` chooses d. "euclidean" (the paper's rule): the straight-line distance, so a
cue reaches through walls and unseen space up to ``cutoff_sigmas`` sigma (~6 m).
"geodesic" (an option beyond the paper, reported as an ablation): the shortest path
over the agent's own map through cells that are not OCCUPIED (free and unknown), from
the node's seen surface: a sink seen in one room raises the frontiers of that room and
of the rooms its doors open onto, not those behind a wall. Fast marching
(``scikit-fmm``) on the bump's window, from the non-occupied cells nearest the node
(within one cell of the nearest; the node is the centre of a seen surface, itself on
OCCUPIED cells); a cell no path reaches gets no cue (start cells walled in by occupied
ones keep theirs only).
"""

# No `from __future__ import annotations`: yaml_load_typed needs real field types.
import copy
from dataclasses import dataclass, field

import numpy as np
import skfmm

from clue_drake.core.grid import OCCUPIED, GridSpec, union_window
from clue_drake.perception.types import Detection


@dataclass
class ObjectCueParams:
    """``A0`` is of the order of the BLIP-2 ITC similarities that v_target and v_room
    hold (~0.1-0.4), so no cue dominates v_sem by scale alone; the paper gives no value."""

    A0: float = 0.3  # base amplitude A_0 (eq. 5)
    sigma0: float = 0.5  # base spread sigma_0 [m] (eq. 6)
    association_radius: float = 0.5  # same-class detections closer than this [m] are one node
    cutoff_sigmas: float = 4.0  # bump evaluated within this many sigma (exp(-8) beyond)
    spread: str = "euclidean"
    """d of eq. (4): "euclidean" (the paper's) or "geodesic" over the agent's map
    (module docstring)."""

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raises ValueError naming a bad field. Run on construction and again by each
        consumer, since ``yaml_load_typed`` sets fields after construction."""
        for name in ("A0", "sigma0", "association_radius", "cutoff_sigmas"):
            if not getattr(self, name) > 0:
                raise ValueError(f"ObjectCueParams.{name} must be > 0, got {getattr(self, name)}")
        if self.spread not in SPREADS:
            raise ValueError(f"ObjectCueParams.spread must be one of {SPREADS}, got {self.spread!r}")


SPREADS = ("euclidean", "geodesic")


@dataclass
class ObjectNode:
    """One physical object: its class, centre in the world (mean of the cluster centres
    it was seen at), highest detector confidence, and the camera pose X_WC of each image
    that saw it (None where the pose was not given)."""

    category: str
    position_W: np.ndarray
    confidence: float
    image_poses: list = field(default_factory=list)

    @property
    def n_observations(self) -> int:
        return len(self.image_poses)


def amplitude_and_sigma(cor: float, params: ObjectCueParams) -> tuple[float, float]:
    """Eqs. (5)-(6): A = A0 cor, sigma = sigma0 + cor."""
    return params.A0 * cor, params.sigma0 + cor


def check_correlations(correlations: dict[str, float]) -> None:
    for name, cor in correlations.items():
        if not (np.isfinite(cor) and 0 < cor <= 1):
            raise ValueError(f"contextual object {name!r}: cor must be in (0, 1], got {cor}")


class ObjectCueMap:
    """Object nodes on ``spec``: ``reset()``, ``update(detections, X_WC)``,
    ``value_map(correlations)`` -> v_object (rows, cols) float32."""

    def __init__(self, spec: GridSpec, params: ObjectCueParams | None = None):
        self.spec = spec
        self.params = params or ObjectCueParams()
        self.params.validate()
        self.nodes: list[ObjectNode] = []
        # Memo of value_map's pure function of (nodes, correlations, params): each node's
        # bump by node index, and the last map (read-only). Shared by deep copies, since
        # Drake copies this state twice a tick while most ticks change no node.
        self._bumps: dict[int, tuple] = {}
        self._last: list = [None, None]

    def __deepcopy__(self, memo):
        # Nodes are copied (update() changes them); their arrays are replaced, never
        # written in place, so the copies share them, and the memo.
        out = copy.copy(self)
        out.nodes = [ObjectNode(n.category, n.position_W, n.confidence, list(n.image_poses))
                     for n in self.nodes]
        return out

    def reset(self) -> None:
        self.nodes = []

    def update(self, detections: list[Detection], X_WC: np.ndarray | None = None) -> bool:
        """Associate this frame's localised detections (``position_W`` set and finite;
        the others are ignored), most confident first. Returns whether any node changed."""
        usable = [d for d in detections
                  if d.position_W is not None and np.all(np.isfinite(d.position_W))]
        for det in sorted(usable, key=lambda d: -d.confidence):
            p = np.asarray(det.position_W, dtype=float).reshape(3)
            node = self._nearest(det.category, p)
            if node is None:
                self.nodes.append(ObjectNode(det.category, p, float(det.confidence), [X_WC]))
                continue
            n = node.n_observations
            node.position_W = (n * node.position_W + p) / (n + 1)
            node.confidence = max(node.confidence, float(det.confidence))
            node.image_poses.append(X_WC)
        return bool(usable)

    def _nearest(self, category: str, p: np.ndarray) -> ObjectNode | None:
        best, best_d = None, self.params.association_radius
        for node in self.nodes:
            if node.category != category:
                continue
            d = float(np.hypot(*(node.position_W[:2] - p[:2])))
            if d <= best_d:
                best, best_d = node, d
        return best

    def value_map(self, correlations: dict[str, float], codes: np.ndarray | None = None) -> np.ndarray:
        """v_object on the grid: max over nodes of eq. (4), each node's class looked up
        in ``correlations`` (contextual object -> cor); unlisted classes add nothing.
        ``codes``: the geometric map (rows, cols) uint8, needed by the geodesic spread.
        The map is read-only: it is handed out again while no node, cor, parameter (or,
        geodesic, obstacle within a node's reach) changes, and each node's bump is kept
        until that node (or an obstacle within its reach) changes."""
        check_correlations(correlations)
        geodesic = self.params.spread == "geodesic"
        if geodesic and (codes is None or codes.shape != self.spec.shape):
            raise ValueError(f"ObjectCueMap.value_map: spread 'geodesic' needs the geometric map "
                             f"of shape {self.spec.shape}, got {None if codes is None else codes.shape}")
        shape = (self.params.A0, self.params.sigma0, self.params.cutoff_sigmas)
        keys = [(node.category, correlations.get(node.category), node.position_W[0],
                 node.position_W[1], shape) for node in self.nodes]
        if not geodesic and self._last[0] == keys:
            return self._last[1]
        bumps, changed = [], self._last[0] != keys
        for i, (node, key) in enumerate(zip(self.nodes, keys)):
            if key[1] is None:
                continue
            window = self._window(node, key[1])
            # A geodesic bump depends on the map too, but only on its window's obstacles:
            # most ticks change none of them for most nodes.
            blocked = codes[window] == OCCUPIED if geodesic else None
            cached = self._bumps.get(i)
            # The spread is fixed per map: a cached mask is None exactly when ``blocked`` is.
            if cached is None or cached[0] != key or (geodesic and not np.array_equal(cached[3], blocked)):
                cached = (key, window, self._bump(node, key[1], window, blocked), blocked)
                self._bumps[i] = cached
                changed = True
            bumps.append(cached)
        if not changed:
            return self._last[1]
        out = self.spec.zeros(np.float32)
        for _, window, bump, _ in bumps:
            if bump is not None:
                np.maximum(out[window], bump, out=out[window])
        out.flags.writeable = False
        self._last[:] = [keys, out]
        return out

    def support(self, correlations: dict[str, float]) -> tuple[slice, slice]:
        """A window (rows slice, cols slice) outside which :meth:`value_map` is 0."""
        return union_window(self._window(node, cor) for node in self.nodes
                            if (cor := correlations.get(node.category)) is not None)

    def _window(self, node: ObjectNode, cor: float) -> tuple[slice, slice]:
        """The cells within ``cutoff_sigmas`` sigma of the node, clipped to the grid."""
        reach = self.params.cutoff_sigmas * amplitude_and_sigma(cor, self.params)[1]
        res, (x0, y0) = self.spec.resolution, self.spec.origin
        x, y = node.position_W[:2]
        c0 = max(int(np.floor((x - reach - x0) / res)), 0)
        c1 = min(int(np.ceil((x + reach - x0) / res)) + 1, self.spec.cols)
        r0 = max(int(np.floor((y - reach - y0) / res)), 0)
        r1 = min(int(np.ceil((y + reach - y0) / res)) + 1, self.spec.rows)
        return slice(r0, r1), slice(c0, c1)

    def _bump(self, node: ObjectNode, cor: float, window: tuple[slice, slice], blocked: np.ndarray | None):
        """One node's eq. (4) on its ``window`` of the grid; None where the window
        misses the grid. ``blocked`` given (the window's OCCUPIED cells): the geodesic
        spread around them."""
        A, sigma = amplitude_and_sigma(cor, self.params)
        res, (x0, y0) = self.spec.resolution, self.spec.origin
        x, y = node.position_W[:2]
        (r0, r1), (c0, c1) = (window[0].start, window[0].stop), (window[1].start, window[1].stop)
        if c0 >= c1 or r0 >= r1:
            return None
        dx2 = (x0 + (np.arange(c0, c1) + 0.5) * res - x) ** 2
        dy2 = (y0 + (np.arange(r0, r1) + 0.5) * res - y) ** 2
        d = np.sqrt(dy2[:, None] + dx2[None, :])
        if blocked is not None:
            d = geodesic_distance(d, blocked, res)
        return (A * np.exp(-d ** 2 / (2 * sigma ** 2))).astype(np.float32)


def geodesic_distance(euclidean: np.ndarray, blocked: np.ndarray, resolution: float) -> np.ndarray:
    """Path length (m) from a node through cells not ``blocked``, on a window where
    ``euclidean`` is each cell's straight-line distance to the node: the non-blocked
    cells within one cell of the nearest one are the start, at their straight-line
    distance; blocked cells and cells no path reaches are inf."""
    free = ~blocked
    if not free.any():
        return np.full(euclidean.shape, np.inf)
    start = float(euclidean[free].min()) + resolution
    seeds = np.where(free & (euclidean <= start), euclidean, np.inf)
    try:
        # A plain array back where nothing in the window is blocked: as masked, nothing masked.
        marched = np.ma.asarray(skfmm.distance(np.ma.MaskedArray(euclidean - start, blocked), dx=resolution))
    except ValueError:  # no front to march: the start cells are walled in, or all there is
        return seeds
    d = np.where(euclidean <= start, euclidean, start + marched.filled(np.inf))
    return np.where(free & ~np.ma.getmaskarray(marched), d, np.inf)
