"""CLUE's navigation state in Meshcat, live and recorded (the paper's Fig. 2 view): the
value maps v_target, v_room, v_object (§III-C to §III-E), the fused v_sem (§III-F,
eqs. 7-9) and the geometric map (§III-B) as floor overlays the user switches between,
plus frontiers, the chosen goal, the planned path (§IV-B), detections and verification
viewpoints (§IV-C) as markers.

Each drawn item lives under its own Meshcat path (``/clue/maps/v_sem``,
``/clue/frontiers``, ...), so the Meshcat control tree toggles it; a slider picks which
map layer is shown. Layers are drawn a few millimetres apart (``layer_z_step``), so two
switched on together do not z-fight.

Recording: Meshcat animations hold transforms and properties, not objects. So while
:meth:`NavigationVisualizer.StartRecording` is active every new version of an item is
kept as its own object ``<path>/<n>``, hidden in the animation until its time and hidden
again when the next version appears; the replay shows the maps changing. Outside a
recording the new version replaces the old one.
"""

# No `from __future__ import annotations`: yaml_load_typed needs real field types.
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Meshcat
from pydrake.systems.framework import DiagramBuilder, EventStatus, LeafSystem, OutputPort, PortDataType

from clue_drake.core.grid import UNKNOWN, GridLayer
from clue_drake.systems.schedule import TickSchedule
from clue_drake.viz.map_colors import (
    VALUE_RANGE,
    ColorMesh,
    MapColoring,
    category_rgb,
    geometric_map_colors,
    markers_mesh,
    ribbon_mesh,
    srgb_to_linear,
    value_map_colors,
)

MAP_LAYERS = ("v_target", "v_room", "v_object", "v_sem", "geometric_map")
"""The map input ports, in slider order (slider value i shows MAP_LAYERS[i])."""
MARKER_PORTS = ("frontiers", "goal", "path", "detections", "viewpoints")
"""The marker input ports."""


@dataclass
class NavigationVisualizerParams:
    """What is drawn, where and how often."""

    map_period_ticks: int = 1
    """live: maps are re-drawn at most every k ticks (markers every tick)."""
    keyframe_period_ticks: int = 25
    """recording: a map snapshot at most every k ticks (each is kept in the file; 25, i.e.
    10 s simulated: an 83-step episode's file is 4.0 MB, against 5.5 MB at 10)."""
    prefix: str = "/clue"
    """Meshcat path under which everything is drawn."""
    initial_layer: str = "v_sem"
    """map layer shown first (one of MAP_LAYERS)."""
    slider: str = "CLUE map: 0 target 1 room 2 object 3 sem 4 geometric"
    """name of the Meshcat slider that picks the map layer ("" = no slider)."""
    delete_on_initialization_event: bool = True
    """clear the drawing when a simulation initialises (a new episode)."""
    coloring: MapColoring = field(default_factory=lambda: MapColoring(
        vmin=VALUE_RANGE[0], vmax=VALUE_RANGE[1]))
    """map colours, overlay cell size and height; one fixed scale, so a frame's colours
    mean what they mean in every other."""
    layer_z_step: float = 0.002
    """(m) each map layer this much above the previous one."""
    marker_z: float = 0.1
    """(m) height of 2D markers (frontiers, viewpoints) and of the path."""
    frontier_radius: float = 0.12
    frontier_rgb: list[float] = field(default_factory=lambda: [1.0, 0.55, 0.0])
    goal_radius: float = 0.15
    goal_z: float = 0.3
    """(m) height of the goal marker."""
    goal_rgb: list[float] = field(default_factory=lambda: [0.9, 0.1, 0.1])
    viewpoint_radius: float = 0.15
    viewpoint_rgb: list[float] = field(default_factory=lambda: [0.1, 0.4, 1.0])
    detection_radius: float = 0.12
    """detections are coloured by category."""
    path_rgb: list[float] = field(default_factory=lambda: [0.9, 0.1, 0.9])
    path_width: float = 0.06
    """(m) the path is drawn as a flat ribbon this wide."""

    def validate(self) -> None:
        """Raises ValueError naming a bad field."""
        for name in ("frontier_radius", "goal_radius", "viewpoint_radius",
                     "detection_radius", "path_width"):
            if not getattr(self, name) > 0:
                raise ValueError(f"NavigationVisualizerParams.{name} must be > 0, got {getattr(self, name)}")
        for name in ("map_period_ticks", "keyframe_period_ticks"):
            value = getattr(self, name)
            if int(value) != value or value < 1:
                raise ValueError(f"NavigationVisualizerParams.{name} must be an integer >= 1, got {value}")
        if not self.prefix.startswith("/") or self.prefix.endswith("/"):
            raise ValueError(f"NavigationVisualizerParams.prefix must start and not end with '/', "
                             f"got {self.prefix!r}")
        if self.initial_layer not in MAP_LAYERS:
            raise ValueError(f"NavigationVisualizerParams.initial_layer must be one of {MAP_LAYERS}, "
                             f"got {self.initial_layer!r}")
        for name in ("frontier_rgb", "goal_rgb", "viewpoint_rgb", "path_rgb"):
            c = np.asarray(getattr(self, name), dtype=float)
            if c.shape != (3,) or np.any(c < 0) or np.any(c > 1):
                raise ValueError(f"NavigationVisualizerParams.{name} must be 3 values in [0, 1], "
                                 f"got {getattr(self, name)}")
        self.coloring.validate()


@dataclass
class _Track:
    """One drawn item: its Meshcat path, the object now shown (``<path>/<n>``), whether
    that object is in the recording, and the key of what it shows (to skip redraws)."""

    path: str
    version: int = 0
    current: str | None = None
    current_recorded: bool = False
    key: object = None


def _same(a, b) -> bool:
    if isinstance(a, tuple) and isinstance(b, tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.shape == b.shape \
            and a.dtype == b.dtype and np.array_equal(a, b)
    return a == b


def _point_array(value, port: str) -> np.ndarray:
    """(N, 2) or (N, 3) finite float array from ``value``; raises naming the port."""
    a = np.asarray(value, dtype=float)
    if a.size == 0:
        return np.zeros((0, 2))
    if a.ndim != 2 or a.shape[1] not in (2, 3) or not np.all(np.isfinite(a)):
        raise ValueError(f"NavigationVisualizer: input '{port}' must be a finite (N, 2) or (N, 3) "
                         f"array, got shape {a.shape}")
    return a


def _path_points(value) -> np.ndarray:
    """The ``path`` input: an (M, 2) array or a PlannedPath (its ``waypoints``)."""
    return _point_array(getattr(value, "waypoints", value), "path")


def _goal_point(value) -> np.ndarray:
    """The ``goal`` input as (0, 2) or (1, 2): a (2,) or (3,) vector (x, y, then heading or
    height, ignored), a NavGoal (``point``), or a FrontierChoice / PlannedPath (``goal``);
    None (no goal) draws nothing."""
    for attribute in ("point", "goal"):
        if hasattr(value, attribute):
            value = getattr(value, attribute)
            break
    if value is None:
        return np.zeros((0, 2))
    a = np.asarray(value, dtype=float).ravel()
    if a.shape not in ((2,), (3,)) or not np.all(np.isfinite(a)):
        raise ValueError(f"NavigationVisualizer: input 'goal' must be a finite (2,) or (3,) vector, "
                         f"got shape {a.shape}")
    return a[None, :2]


def _viewpoint_points(value) -> np.ndarray:
    """The ``viewpoints`` input: a (K, 2) array, a Candidate (``viewpoints``) or a
    Navigator (its candidate's viewpoints; none without a candidate)."""
    if hasattr(value, "candidate"):
        value = value.candidate
        if value is None:
            return np.zeros((0, 2))
    return _point_array(getattr(value, "viewpoints", value), "viewpoints")


def _detection_points(value) -> tuple[np.ndarray, list[str]]:
    """The ``detections`` input: objects with ``category`` and ``position_W`` (Detection,
    ObjectNode); those without a position are skipped."""
    located = [d for d in value if getattr(d, "position_W", None) is not None]
    points = _point_array([np.asarray(d.position_W, dtype=float).ravel()[:3] for d in located],
                          "detections")
    return points, [str(d.category) for d in located]


def _at_height(points: np.ndarray, z: float) -> np.ndarray:
    """(N, 3): 2D points lifted to ``z``; 3D points kept."""
    if points.shape[1] == 3:
        return points
    return np.column_stack([points, np.full(len(points), z)])


class NavigationVisualizer(LeafSystem):
    """Draws CLUE's maps and navigation markers in a Meshcat it is given.

    .. pydrake_system::

        name: NavigationVisualizer
        input_ports:
        - v_target
        - v_room
        - v_object
        - v_sem
        - geometric_map
        - frontiers
        - goal
        - path
        - detections
        - viewpoints

    Every input is optional: an unconnected one is not drawn.

    - v_target, v_room, v_object, v_sem: GridLayer float32 value maps (cells never seen
      hold 0 and are not drawn), under ``<prefix>/maps/<name>``.
    - geometric_map: GridLayer uint8 UNKNOWN/FREE/OCCUPIED, under ``<prefix>/maps/geometric_map``.
    - frontiers: np.ndarray (N, 2) world xy, under ``<prefix>/frontiers``.
    - goal: a (2,) or (3,) vector (x, y, ...; abstract, or a vector port when built with
      ``goal_size``), a NavGoal, a FrontierChoice or a PlannedPath (its goal), under
      ``<prefix>/goal``.
    - path: np.ndarray (M, 2) or a PlannedPath, under ``<prefix>/path``.
    - detections: list of Detection (or ObjectNode) with ``position_W``, coloured by
      category, under ``<prefix>/detections``.
    - viewpoints: np.ndarray (K, 2), a Candidate or a Navigator, under ``<prefix>/viewpoints``.

    Publishes every tick (at the schedule's "visualizer" phase, once the tick's
    stages have acted) and on forced
    publish; maps are re-drawn every ``map_period_ticks`` ticks (``keyframe_period_ticks``
    while recording) and only when their coarse colours changed. Like Drake's
    MeshcatVisualizer it keeps what it last sent as members, so use one context per
    visualizer at a time.
    """

    def __init__(self, *, meshcat: Meshcat, params: NavigationVisualizerParams | None = None,
                 goal_size: int | None = None, schedule: TickSchedule | None = None,
                 area: GridLayer | None = None):
        """``area``: the cells (non-zero) where maps are drawn, e.g. the house's
        footprint, so no map spreads beyond the walls; None: everywhere."""
        super().__init__()
        self._area = area
        self._area_masks: dict[tuple, np.ndarray] = {}  # per map grid: its cells in ``area``
        self.set_name("navigation_visualizer")
        self._params = params or NavigationVisualizerParams()
        self._params.validate()
        self._meshcat = meshcat
        self._map_ports = {name: self.DeclareAbstractInputPort(name, AbstractValue.Make(None))
                           for name in MAP_LAYERS}
        self._frontiers = self.DeclareAbstractInputPort("frontiers", AbstractValue.Make(None))
        self._goal = (self.DeclareVectorInputPort("goal", goal_size) if goal_size
                      else self.DeclareAbstractInputPort("goal", AbstractValue.Make(None)))
        self._path = self.DeclareAbstractInputPort("path", AbstractValue.Make(None))
        self._detections = self.DeclareAbstractInputPort("detections", AbstractValue.Make(None))
        self._viewpoints = self.DeclareAbstractInputPort("viewpoints", AbstractValue.Make(None))
        self._schedule = schedule or TickSchedule()
        self.DeclarePeriodicPublishEvent(self._schedule.period, self._schedule.offset("visualizer"),
                                         self._on_tick)
        self.DeclareForcedPublishEvent(self._on_forced)
        if self._params.delete_on_initialization_event:
            self.DeclareInitializationPublishEvent(self._on_initialize)
        self._recording = False
        self._tracks: dict[str, _Track] = {}
        self._shown_layer: int | None = None
        self._reset_tracks()
        slider = self._params.slider
        if slider and slider not in meshcat.GetSliderNames():
            meshcat.AddSlider(slider, 0, len(MAP_LAYERS) - 1, 1,
                              MAP_LAYERS.index(self._params.initial_layer))

    # --- recording (Meshcat's own recording, which Drake's MeshcatVisualizer on the
    # same Meshcat records into too: start it once, here) ---

    def StartRecording(self, *, frames_per_second: float = 64.0,
                       set_visualizations_while_recording: bool = True) -> None:
        """Starts Meshcat's recording (discarding any earlier one) and keeps every map
        snapshot and marker version from now on; MeshcatVisualizer's robot poses on the
        same Meshcat are recorded too, so do not also call its StartRecording (a second
        start would discard what was recorded so far)."""
        self._meshcat.StartRecording(frames_per_second, set_visualizations_while_recording)
        self._recording = True

    def StopRecording(self) -> None:
        self._meshcat.StopRecording()
        self._recording = False

    @property
    def is_recording(self) -> bool:
        return self._recording

    def caption(self, title: str, lines: list[str]) -> str:
        """The recording's caption (viz/recording.py) with this visualizer's legend and
        colour scale."""
        from clue_drake.viz.recording import caption_html

        p, c = self._params, self._params.coloring
        legend = {"frontiers": p.frontier_rgb, "goal": p.goal_rgb, "path": p.path_rgb,
                  "verification viewpoints": p.viewpoint_rgb,
                  "obstacles (geometric map)": c.occupied_rgb, "free (geometric map)": c.free_rgb}
        value_range = (c.vmin if c.vmin is not None else "lowest seen",
                       c.vmax if c.vmax is not None else "highest seen")
        return caption_html(title, lines + ["detections: spheres coloured by category; map "
                                            "layer: the slider in the controls"],
                            legend, c.colormap, value_range, "value maps")

    def Delete(self) -> None:
        """Removes everything this visualizer drew."""
        self._meshcat.Delete(self._params.prefix)
        self._reset_tracks()

    def layer_path(self, name: str) -> str:
        """The Meshcat path of a map layer (its current object is a child of it)."""
        return f"{self._params.prefix}/maps/{name}"

    # --- events ---

    def _reset_tracks(self) -> None:
        self._tracks = {name: _Track(self.layer_path(name)) for name in MAP_LAYERS}
        self._tracks.update({name: _Track(f"{self._params.prefix}/{name}") for name in MARKER_PORTS})
        self._shown_layer = None

    def _on_initialize(self, context) -> EventStatus:
        self.Delete()
        return EventStatus.Succeeded()

    def _on_forced(self, context) -> EventStatus:
        self._draw(context, maps_due=True)
        return EventStatus.Succeeded()

    def _on_tick(self, context) -> EventStatus:
        p = self._params
        tick = self._schedule.tick_at(context.get_time())
        period = p.keyframe_period_ticks if self._recording else p.map_period_ticks
        self._draw(context, maps_due=tick % period == 0)
        return EventStatus.Succeeded()

    def _draw(self, context, *, maps_due: bool) -> None:
        t = context.get_time()
        self._choose_layer()
        if maps_due:
            for i, (name, port) in enumerate(self._map_ports.items()):
                if port.HasValue(context):
                    self._draw_map(name, i, port.Eval(context), t)
        p = self._params
        if self._frontiers.HasValue(context):
            points = _point_array(self._frontiers.Eval(context), "frontiers")
            self._draw_markers("frontiers", _at_height(points, p.marker_z), p.frontier_radius,
                               p.frontier_rgb, t)
        if self._goal.HasValue(context):
            goal = self._goal.Eval(context)
            points = _goal_point(goal)
            self._draw_markers("goal", _at_height(points, p.goal_z), p.goal_radius, p.goal_rgb, t)
        if self._viewpoints.HasValue(context):
            points = _viewpoint_points(self._viewpoints.Eval(context))
            self._draw_markers("viewpoints", _at_height(points, p.marker_z), p.viewpoint_radius,
                               p.viewpoint_rgb, t)
        if self._detections.HasValue(context):
            points, categories = _detection_points(self._detections.Eval(context))
            rgb = np.array([category_rgb(c) for c in categories]).reshape(-1, 3)
            self._draw_markers("detections", points, p.detection_radius, rgb, t,
                               extra_key=tuple(categories))
        if self._path.HasValue(context):
            self._draw_path(_path_points(self._path.Eval(context)), t)

    def _choose_layer(self) -> None:
        """Shows the map layer the slider picks (the initial one without a slider)."""
        p = self._params
        index = MAP_LAYERS.index(p.initial_layer)
        if p.slider:
            index = int(round(self._meshcat.GetSliderValue(p.slider)))
        if index != self._shown_layer:
            for i, name in enumerate(MAP_LAYERS):
                self._meshcat.SetProperty(self.layer_path(name), "visible", i == index)
            self._shown_layer = index

    def _draw_map(self, name: str, index: int, layer, t: float) -> None:
        if not isinstance(layer, GridLayer):
            raise ValueError(f"NavigationVisualizer: input '{name}' must be a GridLayer, "
                             f"got {type(layer).__name__}")
        coloring = self._params.coloring
        if self._area is not None:
            layer = self._clipped(layer, UNKNOWN if name == "geometric_map" else np.nan)
        cells = (geometric_map_colors(layer, coloring) if name == "geometric_map"
                 else value_map_colors(layer, coloring))
        z = coloring.z + index * self._params.layer_z_step
        self._show(self._tracks[name], (cells.spec, cells.keys),
                   lambda: self._mesh_sender(cells.mesh(z)), t)

    def _clipped(self, layer: GridLayer, outside) -> GridLayer:
        """``layer`` with its cells outside ``area`` set to ``outside`` (unobserved)."""
        spec = layer.spec
        key = (tuple(spec.origin), spec.resolution, tuple(spec.shape))
        if key not in self._area_masks:
            xy = np.stack(spec.cell_centers(), axis=-1)
            self._area_masks[key] = np.nan_to_num(self._area.value_at(xy)) != 0
        data = layer.data.astype(np.float32 if np.isnan(outside) else layer.data.dtype)
        data[~self._area_masks[key]] = outside
        return GridLayer(spec, data)

    def _draw_markers(self, name: str, points: np.ndarray, radius: float, rgb, t: float,
                      extra_key=()) -> None:
        self._show(self._tracks[name], (np.round(points, 3), extra_key),
                   lambda: self._mesh_sender(markers_mesh(points, radius, rgb)), t)

    def _draw_path(self, points: np.ndarray, t: float) -> None:
        p = self._params
        self._show(self._tracks["path"], np.round(points, 3), lambda: self._mesh_sender(
            ribbon_mesh(points[:, :2], p.path_width, p.marker_z, p.path_rgb)), t)

    def _mesh_sender(self, mesh: ColorMesh):
        if mesh.is_empty:
            return None
        colors = srgb_to_linear(mesh.colors)
        return lambda path: self._meshcat.SetTriangleColorMesh(path, mesh.vertices, mesh.faces, colors)

    def _show(self, track: _Track, key, make_sender, t: float) -> None:
        """If ``key`` differs from what the track shows, replaces the track's object by
        a new version drawn by ``make_sender()(path)`` (a None sender: nothing to draw).
        While recording, the old version stays in the file and the animation switches
        from it to the new one at ``t``."""
        if track.key is not None and _same(track.key, key):
            return
        m = self._meshcat
        send = make_sender()
        new = None
        if send is not None:
            new = f"{track.path}/{track.version}"
            track.version += 1
            send(new)
        if self._recording:
            if new is not None:
                m.SetProperty(new, "visible", False, 0.0)
                m.SetProperty(new, "visible", True, t)
            if track.current is not None:
                if not track.current_recorded:  # drawn before the recording: shown from its start
                    m.SetProperty(track.current, "visible", True, 0.0)
                m.SetProperty(track.current, "visible", False, t)
        elif track.current is not None:
            m.Delete(track.current)
        track.current, track.current_recorded, track.key = new, self._recording, key


def AddNavigationVisualizer(*, builder: DiagramBuilder, meshcat: Meshcat,
                            ports: dict[str, OutputPort],
                            params: NavigationVisualizerParams | None = None,
                            schedule: TickSchedule | None = None,
                            name: str = "navigation_visualizer",
                            area: GridLayer | None = None) -> NavigationVisualizer:
    """Adds a :class:`NavigationVisualizer` named ``name`` and connects ``ports``, a dict
    from its input names (MAP_LAYERS and MARKER_PORTS) to output ports; the others stay
    unconnected and are not drawn. A vector-valued ``goal`` port gets a vector input;
    ``area`` as :class:`NavigationVisualizer`'s."""
    unknown = sorted(set(ports) - set(MAP_LAYERS) - set(MARKER_PORTS))
    if unknown:
        raise ValueError(f"AddNavigationVisualizer: unknown port name(s) {unknown}; "
                         f"known: {list(MAP_LAYERS + MARKER_PORTS)}")
    goal = ports.get("goal")
    goal_size = (goal.size() if goal is not None and goal.get_data_type() == PortDataType.kVectorValued
                 else None)
    visualizer = NavigationVisualizer(meshcat=meshcat, params=params, goal_size=goal_size,
                                      schedule=schedule, area=area)
    visualizer.set_name(name)
    builder.AddSystem(visualizer)
    for port_name, output in ports.items():
        builder.Connect(output, visualizer.GetInputPort(port_name))
    return visualizer


@dataclass
class KnowledgeViewParams:
    """Where and how the bar chart of P(room | target) stands."""

    prefix: str = "/clue/knowledge"
    bar_width: float = 0.25  # (m) along x; bars are ROOM_TYPES' order, left to right
    bar_gap: float = 0.05  # (m)
    height_per_probability: float = 2.0  # (m) a bar of P = 1 is this tall
    adapted_rgb: list[float] = field(default_factory=lambda: [0.85, 0.35, 0.1])
    prior_rgb: list[float] = field(default_factory=lambda: [0.6, 0.6, 0.6])
    contextual_rgb: list[float] = field(default_factory=lambda: [0.95, 0.8, 0.1])
    """the adapted contextual room's bar."""


class KnowledgeView(LeafSystem):
    """Draws the target's P(room | target) as bars beside the house: one thin grey bar
    per room type for the offline prior, and in front of it a coloured bar for the
    adapted knowledge (yellow for the adapted contextual room), in ROOM_TYPES order
    from ``origin`` along +x (docs/knowledge.md, "Online adaptation").

    .. pydrake_system::

        name: KnowledgeView
        input_ports:
        - knowledge

    - knowledge: TargetKnowledge, the adapted knowledge (KnowledgeAdaptation's output).

    Publishes every tick at the schedule's "visualizer" phase; the adapted bars are
    scaled to each new P(room | target), recorded at its time while the Meshcat records.
    """

    def __init__(self, *, meshcat: Meshcat, prior, origin=(0.0, 0.0),
                 params: KnowledgeViewParams | None = None, schedule: TickSchedule | None = None):
        from pydrake.geometry import Box, Rgba
        from pydrake.math import RigidTransform

        from clue_drake.knowledge.rooms import ROOM_TYPES

        super().__init__()
        self.set_name("knowledge_view")
        self._meshcat, self._params = meshcat, params or KnowledgeViewParams()
        self._rooms, self._RigidTransform = ROOM_TYPES, RigidTransform
        self._origin = np.asarray(origin, dtype=float)
        p = self._params
        self._knowledge = self.DeclareAbstractInputPort("knowledge", AbstractValue.Make(prior))
        self._shown: dict | None = None
        meshcat.Delete(p.prefix)
        for i, room in enumerate(ROOM_TYPES):
            height = max(prior.p_room[room] * p.height_per_probability, 1e-3)
            meshcat.SetObject(f"{p.prefix}/prior/{i}", Box(p.bar_width / 3, p.bar_width / 3, height),
                              Rgba(*p.prior_rgb, 0.8))
            meshcat.SetTransform(f"{p.prefix}/prior/{i}", RigidTransform(
                [*self._bar_xy(i, -p.bar_width / 3), height / 2]))
            # A unit-tall bar, scaled to P by the "scale" property (which recordings keep).
            for kind, rgb in (("adapted", p.adapted_rgb), ("contextual", p.contextual_rgb)):
                meshcat.SetObject(f"{p.prefix}/{kind}/{i}", Box(p.bar_width, p.bar_width, 1.0), Rgba(*rgb, 1.0))
        schedule = schedule or TickSchedule()
        self.DeclarePeriodicPublishEvent(schedule.period, schedule.offset("visualizer"), self._on_tick)
        self.DeclareForcedPublishEvent(self._on_tick)

    def _bar_xy(self, i: int, dy: float = 0.0) -> list[float]:
        p = self._params
        return [self._origin[0] + i * (p.bar_width + p.bar_gap), self._origin[1] + dy]

    def _on_tick(self, context) -> EventStatus:
        k = self._knowledge.Eval(context)
        shown = {"p_room": dict(k.p_room), "contextual_room": k.contextual_room}
        if shown == self._shown:
            return EventStatus.Succeeded()
        self._shown = shown
        p, m, t = self._params, self._meshcat, context.get_time()
        for i, room in enumerate(self._rooms):
            height = max(k.p_room[room] * p.height_per_probability, 1e-3)
            for kind in ("adapted", "contextual"):
                path = f"{p.prefix}/{kind}/{i}"
                m.SetProperty(path, "visible", (kind == "contextual") == (room == k.contextual_room), t)
                m.SetTransform(path, self._RigidTransform([*self._bar_xy(i), height / 2]), t)
                m.SetProperty(path, "scale", [1.0, 1.0, height], t)
        return EventStatus.Succeeded()


def AddKnowledgeView(*, builder: DiagramBuilder, meshcat: Meshcat, knowledge: OutputPort, prior,
                     origin=(0.0, 0.0), params: KnowledgeViewParams | None = None,
                     schedule: TickSchedule | None = None) -> KnowledgeView:
    """Adds a :class:`KnowledgeView` (named ``knowledge_view``) of ``knowledge``, with
    ``prior`` (the offline TargetKnowledge) drawn beside it, its first bar at ``origin``."""
    view = builder.AddSystem(KnowledgeView(meshcat=meshcat, prior=prior, origin=origin, params=params,
                                           schedule=schedule))
    builder.Connect(knowledge, view.GetInputPort("knowledge"))
    return view
