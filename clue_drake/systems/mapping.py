"""Mapping stages of CLUE as Drake LeafSystems (paper §III-B to §III-F): depth
projection + geometric map, value maps (eqs. 1-3), contextual-object cues (eqs. 4-6) and
the fused semantic value map (eqs. 7-9). Each is a thin adapter over ``clue_drake.core``.

Every map lives in abstract state, updated by one periodic unrestricted-update event
at the tick schedule's "mapping" phase (:mod:`clue_drake.systems.schedule`: at each
tick k·T, first tick at t = 0); map read-outs are
output ports whose only prerequisite is that state, so they are computed once per tick
and there is no algebraic loop.

Camera pose: Drake's ``RgbdSensor.body_pose_in_world`` gives X_WB of the sensor body B.
By default ``RgbdSensor``'s color and depth frames C and D coincide with B (its docs:
"By default, frames B, C, and D are coincident and aligned"), so X_WD = X_WB; a sensor
built with other ``camera_poses`` passes its X_BD to :class:`DepthProjection`.

The target is a build argument, here as in perception (its prompts and classes) and
the verifier (its category): the episode runner builds a new diagram per episode anyway
(the house changes), so ObjectCueLayer and SemanticFusion take the TargetKnowledge at
construction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import DiagramBuilder, LeafSystem, OutputPort, ValueProducer
from pydrake.systems.sensors import ImageDepth32F

from clue_drake.core.depth_projection import FrameProjection, MappingParams, project_depth
from clue_drake.core.fusion import FusionParams, fuse, fusion_weights
from clue_drake.core.geometric_map import Frontiers, GeometricMap
from clue_drake.core.grid import UNKNOWN, GridLayer, GridSpec, union_window
from clue_drake.core.knowledge_adaptation import KnowledgeAdaptationParams
from clue_drake.core.object_cues import ObjectCueMap, ObjectCueParams
from clue_drake.core.value_map import ValueMap, ValueMapParams
from clue_drake.knowledge.schema import TargetKnowledge
from clue_drake.perception.types import CameraIntrinsics
from clue_drake.systems.knowledge_adaptation import KnowledgeAdaptation
from clue_drake.systems.schedule import TickSchedule
from clue_drake.util.scratch import Scratch
from clue_drake.util.timing import StageTimer, timed_stage


def _readonly(a: np.ndarray) -> np.ndarray:
    """A view consumers cannot write through (state must change only in events)."""
    v = a.view()
    v.flags.writeable = False
    return v


def _empty_layer(spec: GridSpec, dtype) -> AbstractValue:
    return AbstractValue.Make(GridLayer(spec, np.zeros(spec.shape, dtype=dtype)))


class DepthProjection(LeafSystem):
    """Depth image + camera pose -> this frame's projection, and the accumulated
    geometric map M_geo with its frontiers.

    .. pydrake_system::

        name: DepthProjection
        input_ports:
        - depth_image
        - camera_pose
        output_ports:
        - projection
        - geometric_map
        - explored
        - frontiers
        - frontier_sizes

    - depth_image: ImageDepth32F, metres (0 / NaN / inf = no return).
    - camera_pose: RigidTransform X_WB of the sensor body; X_WD = X_WB X_BD.
    - projection: :class:`FrameProjection` of the *current* inputs (direct feedthrough;
      the value-map integrator reads it at the same tick, so scores and visible cells
      come from the same frame; evaluated once per tick thanks to caching).
    - geometric_map: GridLayer of uint8 codes UNKNOWN/FREE/OCCUPIED.
    - explored: GridLayer of bool, cells any frame saw.
    - frontiers: np.ndarray (N, 2) world xy of frontier centres, longest segment first.
    - frontier_sizes: np.ndarray (N,) arc length [m] of each frontier segment.
    """

    def __init__(self, *, intrinsics: CameraIntrinsics, params: MappingParams | None = None,
                 center_xy=(0.0, 0.0), schedule: TickSchedule | None = None,
                 X_BD: RigidTransform | None = None, timer: StageTimer | None = None):
        super().__init__()
        schedule = schedule or TickSchedule()
        self._timer = timer
        self._intrinsics = intrinsics
        self._params = params or MappingParams()
        self._spec = self._params.grid_spec(center_xy)
        self._X_BD = (X_BD or RigidTransform()).GetAsMatrix4()
        self._scratch = Scratch()  # the projection's image-size work arrays, kept frame to frame

        self._depth = self.DeclareAbstractInputPort(
            "depth_image", AbstractValue.Make(ImageDepth32F()))
        self._pose = self.DeclareAbstractInputPort(
            "camera_pose", AbstractValue.Make(RigidTransform()))
        self._state = self.DeclareAbstractState(
            AbstractValue.Make(GeometricMap(self._spec, self._params)))
        state_ticket = {self.abstract_state_ticket(self._state)}

        self._projection = self.DeclareAbstractOutputPort(
            "projection", self._allocate_projection, self._calc_projection,
            prerequisites_of_calc={self.input_port_ticket(self._depth.get_index()),
                                   self.input_port_ticket(self._pose.get_index())})
        self.DeclareAbstractOutputPort(
            "geometric_map", lambda: _empty_layer(self._spec, np.uint8),
            lambda c, out: out.set_value(GridLayer(self._spec, _readonly(self._map(c).codes))),
            prerequisites_of_calc=state_ticket)
        self.DeclareAbstractOutputPort(
            "explored", lambda: _empty_layer(self._spec, bool),
            lambda c, out: out.set_value(GridLayer(self._spec, self._map(c).codes != UNKNOWN)),
            prerequisites_of_calc=state_ticket)
        self._frontier_cache = self.DeclareCacheEntry(
            "frontiers", ValueProducer(
                allocate=lambda: AbstractValue.Make(Frontiers(np.zeros((0, 2)), np.zeros(0))),
                calc=self._calc_frontiers),
            prerequisites_of_calc=state_ticket)
        frontier_ticket = {self._frontier_cache.ticket()}
        self.DeclareAbstractOutputPort(
            "frontiers", lambda: AbstractValue.Make(np.zeros((0, 2))),
            lambda c, out: out.set_value(self._frontier_cache.Eval(c).points),
            prerequisites_of_calc=frontier_ticket)
        self.DeclareAbstractOutputPort(
            "frontier_sizes", lambda: AbstractValue.Make(np.zeros(0)),
            lambda c, out: out.set_value(self._frontier_cache.Eval(c).sizes),
            prerequisites_of_calc=frontier_ticket)

        self.DeclarePeriodicUnrestrictedUpdateEvent(schedule.period, schedule.offset("mapping"), self._tick)

    @property
    def spec(self) -> GridSpec:
        return self._spec

    def _map(self, context) -> GeometricMap:
        return context.get_abstract_state(self._state).get_value()

    def _allocate_projection(self) -> AbstractValue:
        empty = np.zeros((0, 0), dtype=bool)
        return AbstractValue.Make(FrameProjection(
            spec=self._spec, row0=0, col0=0, visible=empty, theta=empty.astype(np.float32),
            obstacles=empty, camera_xy=np.zeros(2), yaw=0.0, hfov=self._intrinsics.hfov))

    @timed_stage("depth_projection")
    def _calc_projection(self, context, output) -> None:
        image = self._depth.Eval(context)
        X_WD = self._pose.Eval(context).GetAsMatrix4() @ self._X_BD
        output.set_value(project_depth(image.data[..., 0], X_WD, self._intrinsics,
                                       self._spec, self._params, self._scratch))

    @timed_stage("frontiers")
    def _calc_frontiers(self, context, output) -> None:
        output.set_value(self._map(context).frontiers())

    @timed_stage("geometric_map")
    def _tick(self, context, state) -> None:
        projection: FrameProjection = self._projection.Eval(context)
        state.get_mutable_abstract_state(self._state).get_mutable_value().update(projection)


class ValueMapIntegrator(LeafSystem):
    """Per-channel image-text scores -> value maps (eqs. 1-3), one channel per prompt.

    .. pydrake_system::

        name: ValueMapIntegrator
        input_ports:
        - projection
        - scores
        output_ports:
        - value_maps
        - v_target
        - v_room
        - confidence

    - projection: :class:`FrameProjection` (from :class:`DepthProjection`).
    - scores: BasicVector, one image-text score per channel for the current frame
      (channel 0 = target prompt, 1 = contextual room prompt, more allowed).
    - value_maps: GridLayer, data (rows, cols, n) float32, every channel.
    - v_target / v_room: GridLayer of channel 0 / 1.
    - confidence: GridLayer of the shared confidence map (float32).
    """

    def __init__(self, *, spec: GridSpec, n_channels: int = 2,
                 params: ValueMapParams | None = None, schedule: TickSchedule | None = None,
                 timer: StageTimer | None = None):
        super().__init__()
        schedule = schedule or TickSchedule()
        self._timer = timer
        if n_channels < 2:
            raise ValueError(f"ValueMapIntegrator: n_channels must be >= 2 (target, "
                             f"contextual room), got {n_channels}")
        self._spec = spec
        self._projection = self.DeclareAbstractInputPort(
            "projection", AbstractValue.Make(None))
        self._scores = self.DeclareVectorInputPort("scores", n_channels)
        self._state = self.DeclareAbstractState(
            AbstractValue.Make(ValueMap(spec, n_channels, params)))
        ticket = {self.abstract_state_ticket(self._state)}
        self.DeclareAbstractOutputPort(
            "value_maps", lambda: _empty_layer(spec, np.float32),
            lambda c, out: out.set_value(GridLayer(spec, _readonly(self._map(c).values))),
            prerequisites_of_calc=ticket)
        for name, channel in (("v_target", 0), ("v_room", 1)):
            self.DeclareAbstractOutputPort(
                name, lambda: _empty_layer(spec, np.float32),
                lambda c, out, k=channel: out.set_value(
                    GridLayer(spec, _readonly(self._map(c).values[..., k]), self._map(c).window)),
                prerequisites_of_calc=ticket)
        self.DeclareAbstractOutputPort(
            "confidence", lambda: _empty_layer(spec, np.float32),
            lambda c, out: out.set_value(GridLayer(spec, _readonly(self._map(c).confidence))),
            prerequisites_of_calc=ticket)
        self.DeclarePeriodicUnrestrictedUpdateEvent(schedule.period, schedule.offset("mapping"), self._tick)

    def _map(self, context) -> ValueMap:
        return context.get_abstract_state(self._state).get_value()

    @timed_stage("value_map_integrator")
    def _tick(self, context, state) -> None:
        projection = self._projection.Eval(context)
        scores = self._scores.Eval(context)
        state.get_mutable_abstract_state(self._state).get_mutable_value().update(
            projection, scores)


class ObjectCueLayer(LeafSystem):
    """Localised detections -> object nodes -> v_object (eqs. 4-6, max over nodes).

    .. pydrake_system::

        name: ObjectCueLayer
        input_ports:
        - detections
        - camera_pose
        - knowledge
        - geometric_map
        output_ports:
        - v_object
        - object_nodes

    - detections: list[Detection] of the current frame; those without ``position_W``
      are ignored.
    - camera_pose: RigidTransform, the sensor pose X_WB as for :class:`DepthProjection`
      (= X_WC with RgbdSensor's default frames), recorded on each node as the image
      pose (optional: unconnected, nodes record None).
    - knowledge: TargetKnowledge whose ``contextual_objects`` give cor per class
      (optional: unconnected, the one given at construction; the adapted knowledge of
      :class:`~clue_drake.systems.knowledge_adaptation.KnowledgeAdaptation` when connected).
    - geometric_map: GridLayer uint8, M_geo, over which the "geodesic" spread runs
      (needed only by it).
    - v_object: GridLayer float32.
    - object_nodes: list[ObjectNode] (for the verifier and for drawing).

    ``knowledge``: the target's TargetKnowledge; ``contextual_objects`` gives cor per class.
    """

    def __init__(self, *, spec: GridSpec, knowledge: TargetKnowledge,
                 params: ObjectCueParams | None = None,
                 schedule: TickSchedule | None = None, timer: StageTimer | None = None):
        super().__init__()
        schedule = schedule or TickSchedule()
        self._timer = timer
        self._spec = spec
        self._cor = dict(knowledge.contextual_objects)
        self._detections = self.DeclareAbstractInputPort("detections", AbstractValue.Make([]))
        self._pose = self.DeclareAbstractInputPort(
            "camera_pose", AbstractValue.Make(RigidTransform()))
        self._knowledge = self.DeclareAbstractInputPort("knowledge", AbstractValue.Make(knowledge))
        self._geo = self.DeclareAbstractInputPort("geometric_map", _empty_layer(spec, np.uint8))
        self._state = self.DeclareAbstractState(
            AbstractValue.Make(ObjectCueMap(spec, params)))
        self._geodesic = self._cues_params(params).spread == "geodesic"
        state_ticket = self.abstract_state_ticket(self._state)
        self.DeclareAbstractOutputPort(
            "v_object", lambda: _empty_layer(spec, np.float32), self._calc_v_object,
            prerequisites_of_calc={state_ticket, self.input_port_ticket(self._knowledge.get_index())} | (
                {self.input_port_ticket(self._geo.get_index())} if self._geodesic else set()))
        self.DeclareAbstractOutputPort(
            "object_nodes", lambda: AbstractValue.Make([]),
            lambda c, out: out.set_value(list(self._cues(c).nodes)),
            prerequisites_of_calc={state_ticket})
        self.DeclarePeriodicUnrestrictedUpdateEvent(schedule.period, schedule.offset("mapping"), self._tick)

    def _cues(self, context) -> ObjectCueMap:
        return context.get_abstract_state(self._state).get_value()

    @staticmethod
    def _cues_params(params: ObjectCueParams | None) -> ObjectCueParams:
        return params or ObjectCueParams()

    def _calc_v_object(self, context, output) -> None:
        cor = (self._knowledge.Eval(context).contextual_objects if self._knowledge.HasValue(context)
               else self._cor)
        codes = None
        if self._geodesic:
            if not self._geo.HasValue(context):
                raise RuntimeError("ObjectCueLayer: spread 'geodesic' needs the geometric_map input connected")
            codes = self._geo.Eval(context).data
        cues = self._cues(context)
        output.set_value(GridLayer(self._spec, cues.value_map(cor, codes), cues.support(cor)))

    @timed_stage("object_cue_layer")
    def _tick(self, context, state) -> None:
        detections = self._detections.Eval(context)
        X_WC = (self._pose.Eval(context).GetAsMatrix4() if self._pose.HasValue(context)
                else None)
        state.get_mutable_abstract_state(self._state).get_mutable_value().update(
            detections, X_WC)


class SemanticFusion(LeafSystem):
    """v_target, v_room, v_object -> v_sem (eq. 8) with weights from eq. (9)
    or an ablation mode. Stateless: v_sem is a function of its inputs, which are
    state read-outs upstream, so caching recomputes it once per tick.

    .. pydrake_system::

        name: SemanticFusion
        input_ports:
        - v_target
        - v_room
        - v_object
        - knowledge
        output_ports:
        - v_sem
        - weights

    - v_target, v_room, v_object: GridLayer float32 on the same grid.
    - knowledge: TargetKnowledge whose ``p_room`` gives H (optional: unconnected, the one
      given at construction; connected, the adapted knowledge, so the weights follow it).
    - v_sem: GridLayer float32.
    - weights: BasicVector (w_room, w_object).

    ``knowledge``: the target's TargetKnowledge; ``p_room`` gives H (eq. 7).
    """

    def __init__(self, *, spec: GridSpec, knowledge: TargetKnowledge,
                 params: FusionParams | None = None, timer: StageTimer | None = None):
        super().__init__()
        self._timer = timer
        self._spec = spec
        self._params = params or FusionParams()
        self._params.validate()
        self._prior_weights = fusion_weights(self._params, knowledge.p_room)
        self._maps = [self.DeclareAbstractInputPort(name, _empty_layer(spec, np.float32))
                      for name in ("v_target", "v_room", "v_object")]
        self._knowledge = self.DeclareAbstractInputPort("knowledge", AbstractValue.Make(knowledge))
        knowledge_ticket = self.input_port_ticket(self._knowledge.get_index())
        self.DeclareAbstractOutputPort(
            "v_sem", lambda: _empty_layer(spec, np.float32), self._calc_v_sem,
            prerequisites_of_calc={self.input_port_ticket(p.get_index()) for p in self._maps} | {knowledge_ticket})
        self.DeclareVectorOutputPort(
            "weights", 2, lambda c, out: out.SetFromVector(self._weights(c)),
            prerequisites_of_calc={knowledge_ticket})

    def _weights(self, context) -> tuple[float, float]:
        if not self._knowledge.HasValue(context):
            return self._prior_weights
        return fusion_weights(self._params, self._knowledge.Eval(context).p_room)

    @timed_stage("semantic_fusion")
    def _calc_v_sem(self, context, output) -> None:
        layers = [p.Eval(context) for p in self._maps]
        for name, layer in zip(("v_target", "v_room", "v_object"), layers):
            if layer.spec != self._spec:
                raise ValueError(f"SemanticFusion: input {name} is on grid {layer.spec}, "
                                 f"expected {self._spec}")
        w_room, w_object = self._weights(context)
        # Where every input says where it is non-zero, eq. (8) runs on their union only.
        window = (None if any(layer.support is None for layer in layers)
                  else union_window(layer.support for layer in layers))
        output.set_value(GridLayer(self._spec, fuse(*(layer.data for layer in layers), w_room, w_object, window),
                                   window))


@dataclass
class MappingSystems:
    """Handles of the systems :func:`AddMappingSystems` added."""

    depth_projection: DepthProjection
    value_map_integrator: ValueMapIntegrator
    object_cue_layer: ObjectCueLayer
    semantic_fusion: SemanticFusion
    spec: GridSpec
    knowledge_adaptation: KnowledgeAdaptation | None = None


def AddMappingSystems(*, builder: DiagramBuilder, intrinsics: CameraIntrinsics,
                      knowledge: TargetKnowledge,
                      mapping_params: MappingParams | None = None, center_xy=(0.0, 0.0),
                      value_map_params: ValueMapParams | None = None,
                      object_cue_params: ObjectCueParams | None = None,
                      fusion_params: FusionParams | None = None,
                      adaptation_params: KnowledgeAdaptationParams | None = None,
                      room_channels: dict[str, int] | None = None,
                      room_models: dict[str, np.ndarray] | None = None,
                      n_channels: int = 2, schedule: TickSchedule | None = None,
                      timer: StageTimer | None = None,
                      X_BD: RigidTransform | None = None,
                      depth_image: OutputPort | None = None,
                      camera_pose: OutputPort | None = None,
                      scores: OutputPort | None = None,
                      detections: OutputPort | None = None,
                      prefix: str = "") -> MappingSystems:
    """Adds the four mapping systems, named ``{prefix}depth_projection``,
    ``{prefix}value_map_integrator``, ``{prefix}object_cue_layer`` and
    ``{prefix}semantic_fusion``, wires them to each other, and connects whichever source
    ports are given (the rest are left for the caller to connect or export).
    ``knowledge`` is the target's TargetKnowledge; the map is centred on ``center_xy``.

    With ``adaptation_params.enabled`` it also adds ``{prefix}knowledge_adaptation``
    (``room_channels``: each room type's value-map channel; ``room_models``: each
    sighted category's own P(room | c)), which reads the object nodes
    and value maps and feeds the object-cue layer and the fusion its adapted knowledge,
    and the fusion its adapted contextual room's channel as v_room."""
    mapping_params = mapping_params or MappingParams()
    spec = mapping_params.grid_spec(center_xy)
    dp = builder.AddNamedSystem(f"{prefix}depth_projection", DepthProjection(
        intrinsics=intrinsics, params=mapping_params, center_xy=center_xy, schedule=schedule,
        X_BD=X_BD, timer=timer))
    vm = builder.AddNamedSystem(f"{prefix}value_map_integrator", ValueMapIntegrator(
        spec=spec, n_channels=n_channels, params=value_map_params, schedule=schedule,
        timer=timer))
    oc = builder.AddNamedSystem(f"{prefix}object_cue_layer", ObjectCueLayer(
        spec=spec, knowledge=knowledge, params=object_cue_params, schedule=schedule, timer=timer))
    fu = builder.AddNamedSystem(f"{prefix}semantic_fusion", SemanticFusion(
        spec=spec, knowledge=knowledge, params=fusion_params, timer=timer))

    adapter = None
    if adaptation_params is not None and adaptation_params.enabled:
        adapter = builder.AddNamedSystem(f"{prefix}knowledge_adaptation", KnowledgeAdaptation(
            spec=spec, prior=knowledge, room_channels=room_channels or {}, models=room_models or {},
            params=adaptation_params, timer=timer))
        builder.Connect(oc.GetOutputPort("object_nodes"), adapter.GetInputPort("object_nodes"))
        builder.Connect(vm.GetOutputPort("value_maps"), adapter.GetInputPort("value_maps"))
        for sink in (oc, fu):
            builder.Connect(adapter.GetOutputPort("knowledge"), sink.GetInputPort("knowledge"))

    builder.Connect(dp.GetOutputPort("projection"), vm.GetInputPort("projection"))
    builder.Connect(dp.GetOutputPort("geometric_map"), oc.GetInputPort("geometric_map"))
    for name, src in (("v_target", vm), ("v_room", adapter or vm), ("v_object", oc)):
        builder.Connect(src.GetOutputPort(name), fu.GetInputPort(name))
    for port, sinks in ((depth_image, [dp.GetInputPort("depth_image")]),
                        (camera_pose, [dp.GetInputPort("camera_pose"),
                                       oc.GetInputPort("camera_pose")]),
                        (scores, [vm.GetInputPort("scores")]),
                        (detections, [oc.GetInputPort("detections")])):
        if port is not None:
            for sink in sinks:
                builder.Connect(port, sink)
    return MappingSystems(dp, vm, oc, fu, spec, adapter)
