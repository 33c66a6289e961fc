"""The KnowledgeAdaptation LeafSystem: the target's knowledge adapted online to the house
(:mod:`clue_drake.core.knowledge_adaptation`; docs/knowledge.md, "Online adaptation"),
for the object-cue layer and the fusion to read instead of the offline prior.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from clue_drake.core.grid import GridLayer, GridSpec
from clue_drake.core.knowledge_adaptation import (
    KnowledgeAdaptationParams,
    RoomSighting,
    adapt_knowledge,
    is_sighting,
    room_at,
)
from clue_drake.knowledge.rooms import ROOM_TYPES
from clue_drake.knowledge.schema import TargetKnowledge
from clue_drake.util.timing import StageTimer, timed_stage


class KnowledgeAdaptation(LeafSystem):
    """Object nodes + room value maps -> adapted TargetKnowledge and the adapted
    contextual room's value map. ``models``: each category's own P(room | c), which
    its sightings are read against (:func:`~clue_drake.core.knowledge_adaptation.room_models`;
    the nodes of other categories are not sightings). Stateless: both
    are functions of the two inputs, which are state read-outs upstream, so caching
    computes them once per tick.

    .. pydrake_system::

        name: KnowledgeAdaptation
        input_ports:
        - object_nodes
        - value_maps
        output_ports:
        - knowledge
        - sightings
        - v_room

    - object_nodes: list[ObjectNode] of the object-cue layer (one per physical object).
    - value_maps: GridLayer (rows, cols, n) of every value-map channel; ``room_channels``
      names the channel of each room type of ROOM_TYPES.
    - knowledge: TargetKnowledge, the prior adapted to the sightings (the prior itself,
      equal field for field, before any sighting).
    - sightings: list[RoomSighting], each node of a category in ``models`` seen often
      and confidently enough, placed in a room type (nodes on no observed cell are left out until they are).
    - v_room: GridLayer float32, the channel of the adapted contextual room (the
      prior's contextual-room channel until the evidence moves it).
    """

    def __init__(self, *, spec: GridSpec, prior: TargetKnowledge, room_channels: dict[str, int],
                 models: dict[str, np.ndarray], params: KnowledgeAdaptationParams | None = None,
                 timer: StageTimer | None = None):
        super().__init__()
        missing = [r for r in ROOM_TYPES if r not in room_channels]
        if missing:
            raise ValueError(f"KnowledgeAdaptation: room_channels has no channel for {missing}")
        self._timer = timer
        self._spec = spec
        self._prior = prior
        self._models = dict(models)
        self._params = params or KnowledgeAdaptationParams()
        self._params.validate()
        self._room_channels = {r: room_channels[r] for r in ROOM_TYPES}
        self._nodes = self.DeclareAbstractInputPort("object_nodes", AbstractValue.Make([]))
        self._maps = self.DeclareAbstractInputPort(
            "value_maps", AbstractValue.Make(GridLayer(spec, np.zeros((*spec.shape, 1), np.float32))))
        inputs = {self.input_port_ticket(p.get_index()) for p in (self._nodes, self._maps)}
        self._adapted = self.DeclareCacheEntry(
            "adapted", ValueProducer(allocate=lambda: AbstractValue.Make((prior, [])), calc=self._calc_adapted),
            prerequisites_of_calc=inputs)
        adapted_ticket = {self._adapted.ticket()}
        self.DeclareAbstractOutputPort(
            "knowledge", lambda: AbstractValue.Make(prior),
            lambda c, out: out.set_value(self._adapted.Eval(c)[0]), prerequisites_of_calc=adapted_ticket)
        self.DeclareAbstractOutputPort(
            "sightings", lambda: AbstractValue.Make([]),
            lambda c, out: out.set_value(list(self._adapted.Eval(c)[1])), prerequisites_of_calc=adapted_ticket)
        self.DeclareAbstractOutputPort(
            "v_room", lambda: AbstractValue.Make(GridLayer(spec, spec.zeros(np.float32))), self._calc_v_room,
            prerequisites_of_calc=adapted_ticket | inputs)

    @property
    def prior(self) -> TargetKnowledge:
        return self._prior

    @property
    def categories(self) -> set[str]:
        """The categories whose nodes are sightings."""
        return set(self._models)

    def sightings(self, nodes: Sequence, layer: GridLayer) -> list[RoomSighting]:
        """Each node of a category in ``models`` that is a sighting
        (:func:`~clue_drake.core.knowledge_adaptation.is_sighting`), placed in its room type."""
        if layer.spec != self._spec:
            raise ValueError(f"KnowledgeAdaptation: input value_maps is on grid {layer.spec}, expected {self._spec}")
        out = []
        for node in nodes:
            if node.category not in self._models or not is_sighting(node, self._params):
                continue
            room = room_at(node.position_W[:2], layer.data, self._spec, self._room_channels,
                           self._params.room_radius)
            if room is not None:
                out.append(RoomSighting(node.category, room))
        return out

    @timed_stage("knowledge_adaptation")
    def _calc_adapted(self, context, output) -> None:
        sightings = self.sightings(self._nodes.Eval(context), self._maps.Eval(context))
        output.set_value((adapt_knowledge(self._prior, sightings, self._params.strength, self._models,
                                         self._params.reading_accuracy), sightings))

    def _calc_v_room(self, context, output) -> None:
        room = self._adapted.Eval(context)[0].contextual_room
        data = self._maps.Eval(context).data[..., self._room_channels[room]]
        output.set_value(GridLayer(self._spec, data))
