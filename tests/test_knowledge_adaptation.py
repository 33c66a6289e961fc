"""Online adaptation of P(room | target) and the contextual objects: the update rule by
hand, the prior kept exactly without evidence, the system through its ports, the preset,
and the counterfactual houses it is tested in (core/knowledge_adaptation.py,
systems/knowledge_adaptation.py, world/counterfactual.py)."""

import math
from pathlib import Path

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource

from clue_drake.core.entropy import normalized_entropy
from clue_drake.core.fusion import FusionParams
from clue_drake.core.grid import GridLayer, GridSpec
from clue_drake.core.knowledge_adaptation import (
    KnowledgeAdaptationParams,
    RoomSighting,
    adapt_knowledge,
    evidence_weights,
    room_at,
    room_scores,
)
from clue_drake.core.object_cues import ObjectNode
from clue_drake.knowledge.loader import KnowledgeBase
from clue_drake.knowledge.rooms import ROOM_TYPES
from clue_drake.knowledge.schema import TargetKnowledge
from clue_drake.perception.types import Detection
from clue_drake.sim.scenario import preset_scenario
from clue_drake.systems.knowledge_adaptation import KnowledgeAdaptation
from clue_drake.systems.mapping import ObjectCueLayer, SemanticFusion
from clue_drake.world import counterfactual
from clue_drake.world.generator import generate_house, house_config


def knowledge(p_room: dict, room: str, objects: dict) -> TargetKnowledge:
    return TargetKnowledge("toilet", {r: p_room.get(r, 0.0) for r in ROOM_TYPES}, room, objects)


PRIOR = knowledge({"bathroom": 0.8, "kitchen": 0.2}, "bathroom", {"sink": 0.5, "towel": 0.25, "mirror": 1.0})
WEIGHTS = {"toilet": 1.0, "sink": 0.5, "towel": 0.25, "mirror": 1.0}  # picture: 0
SIGHTINGS = [RoomSighting("toilet", "kitchen"), RoomSighting("sink", "kitchen"),
             RoomSighting("sink", "bathroom"), RoomSighting("towel", "garage"),
             RoomSighting("picture", "kitchen")]  # a picture says nothing about toilets


def test_update_rule_by_hand():
    k = adapt_knowledge(PRIOR, SIGHTINGS, strength=2.0, weights=WEIGHTS)
    # Weights: toilet 1, sinks 0.5 each, towel 0.25, picture 0; W = 2.25, s + W = 4.25.
    assert k.p_room["bathroom"] == pytest.approx((2 * 0.8 + 0.5) / 4.25)  # 0.494
    assert k.p_room["kitchen"] == pytest.approx((2 * 0.2 + 1.5) / 4.25)  # 0.447
    assert k.p_room["garage"] == pytest.approx(0.25 / 4.25)
    assert k.p_room["bedroom"] == 0.0
    assert math.fsum(k.p_room.values()) == pytest.approx(1.0)
    assert k.contextual_room == "bathroom"
    # cor: each sighting scores P'(its room) / max P'; the max is P'(bathroom) = 2.1 / 4.25.
    assert k.contextual_objects["sink"] == pytest.approx((2 * 0.5 + 1.9 / 2.1 + 1.0) / (2 + 2))  # 0.726
    assert k.contextual_objects["towel"] == pytest.approx((2 * 0.25 + 0.25 / 2.1) / (2 + 1))  # 0.206
    assert k.contextual_objects["mirror"] == 1.0  # never seen
    k.validate()
    # H (eq. 7) of the adapted distribution, hence the weights, follow.
    p = np.array([2.1, 1.9, 0.25]) / 4.25
    assert normalized_entropy(k.p_room_vector()) == pytest.approx(-(p * np.log(p)).sum() / np.log(10))
    # Two more toilets in the kitchen: s + W = 6.25, P'(kitchen) = 3.9 / 6.25 > P'(bathroom) = 2.1 / 6.25.
    more = adapt_knowledge(PRIOR, SIGHTINGS + [RoomSighting("toilet", "kitchen")] * 2, 2.0, WEIGHTS)
    assert more.p_room["kitchen"] == pytest.approx(0.624) and more.p_room["bathroom"] == pytest.approx(0.336)
    assert more.contextual_room == "kitchen"
    # A stronger prior moves less: s = 20 keeps P'(bathroom) = 16.5 / 22.25.
    assert adapt_knowledge(PRIOR, SIGHTINGS, 20.0, WEIGHTS).p_room["bathroom"] == pytest.approx(16.5 / 22.25)


def test_no_evidence_gives_the_prior_exactly():
    kb = KnowledgeBase.load()
    for name in kb.categories:
        prior = kb.target(name)
        for sightings in ([], [RoomSighting("xyzzy", "garage")]):  # none, or none that bears on it
            weights = evidence_weights(prior, {c: kb.entropy(c) for c in prior.contextual_objects if c in kb})
            adapted = adapt_knowledge(prior, sightings, strength=4.0, weights=weights)
            assert adapted == prior and adapted is not prior
            assert adapted.p_room is not prior.p_room


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="strength"):
        adapt_knowledge(PRIOR, [], strength=0.0, weights=WEIGHTS)
    with pytest.raises(ValueError, match="attic"):
        adapt_knowledge(PRIOR, [RoomSighting("sink", "attic")], strength=1.0, weights=WEIGHTS)
    with pytest.raises(ValueError, match="KnowledgeAdaptationParams.strength"):
        KnowledgeAdaptationParams(strength=-1.0)


SPEC = GridSpec(origin=(0.0, 0.0), resolution=0.1, shape=(20, 40))  # 4 m x 2 m


def room_maps():
    """Channels (target, bathroom, kitchen, other rooms...): the left 2 m scored bathroom,
    the right 1 m kitchen, x in [2, 3) never observed."""
    values = np.zeros((*SPEC.shape, 1 + len(ROOM_TYPES)), np.float32)
    channels = {r: 1 + i for i, r in enumerate(ROOM_TYPES)}
    values[:, :20, 1:] = 0.12
    values[:, :20, channels["bathroom"]] = 0.4
    values[:, 30:, 1:] = 0.12
    values[:, 30:, channels["kitchen"]] = 0.35
    return values, channels


def test_room_at_reads_the_room_channels_around_the_object():
    values, channels = room_maps()
    assert room_at((1.0, 1.0), values, SPEC, channels, 0.5) == "bathroom"
    assert room_at((3.5, 1.0), values, SPEC, channels, 0.5) == "kitchen"
    assert room_at((2.5, 1.0), values, SPEC, channels, 0.4) is None  # nothing observed within 0.4 m
    assert room_at((2.5, 1.0), values, SPEC, channels, 0.6) == "bathroom"  # 0.4 vs 0.35 on average
    assert room_at((9.0, 9.0), values, SPEC, channels, 0.5) is None  # off the map


def test_room_scores_average_each_room_channel_over_the_observed_disc():
    values, channels = room_maps()
    # Within 0.6 m of (2.5, 1.0) only the columns at x = 1.95 m and 3.05 m are observed,
    # four cells each (|dy| <= 0.24 m): bathroom (0.4 + 0.12) / 2, kitchen (0.12 + 0.35) / 2.
    scores = room_scores((2.5, 1.0), values, SPEC, channels, 0.6)
    expected = np.full(len(ROOM_TYPES), 0.12)
    expected[ROOM_TYPES.index("bathroom")], expected[ROOM_TYPES.index("kitchen")] = 0.26, 0.235
    np.testing.assert_allclose(scores, expected, rtol=1e-6)
    assert room_scores((2.5, 1.0), values, SPEC, channels, 0.4) is None
    with pytest.raises(ValueError, match=r"room_scores: values of shape \(20, 40\)"):
        room_scores((1.0, 1.0), values[..., 0], SPEC, channels, 0.5)


def test_room_at_abstains_when_the_best_room_leads_by_less_than_the_margin():
    values, channels = room_maps()
    # At (2.5, 1.0) within 0.6 m bathroom 0.26 leads kitchen 0.235 by 0.025.
    assert room_at((2.5, 1.0), values, SPEC, channels, 0.6, margin=0.02) == "bathroom"
    assert room_at((2.5, 1.0), values, SPEC, channels, 0.6, margin=0.03) is None
    assert room_at((1.0, 1.0), values, SPEC, channels, 0.5, margin=0.25) == "bathroom"  # 0.4 against 0.12


def adapter_diagram(nodes):
    values, channels = room_maps()
    builder = DiagramBuilder()
    adapter = builder.AddSystem(KnowledgeAdaptation(spec=SPEC, prior=PRIOR, room_channels=channels, weights=WEIGHTS,
                                                    params=KnowledgeAdaptationParams(True, strength=2.0)))
    for name, value in (("object_nodes", nodes), ("value_maps", GridLayer(SPEC, values))):
        src = builder.AddSystem(ConstantValueSource(AbstractValue.Make(value)))
        builder.Connect(src.get_output_port(), adapter.GetInputPort(name))
    diagram = builder.Build()
    return diagram, adapter, values, channels


def test_system_ports_from_nodes_and_room_maps():
    def node(category, x):
        return ObjectNode(category, np.array([x, 1.0, 0.5]), 0.9)

    diagram, adapter, values, channels = adapter_diagram([])
    ctx = adapter.GetMyContextFromRoot(diagram.CreateDefaultContext())
    assert adapter.GetOutputPort("knowledge").Eval(ctx) == PRIOR
    np.testing.assert_array_equal(adapter.GetOutputPort("v_room").Eval(ctx).data, values[..., channels["bathroom"]])

    # Toilets and sinks in the kitchen (x = 3.5 m), a sink in the bathroom, one node on
    # unobserved cells and a chair that bears on nothing: the rule's second case by hand.
    nodes = ([node("toilet", 3.5)] * 3 + [node("sink", 3.5), node("sink", 1.0), node("sink", 2.5),
                                          node("chair", 1.0)])
    diagram, adapter, values, channels = adapter_diagram(nodes)
    ctx = adapter.GetMyContextFromRoot(diagram.CreateDefaultContext())
    assert adapter.GetOutputPort("sightings").Eval(ctx) == [RoomSighting("toilet", "kitchen")] * 3 + [
        RoomSighting("sink", "kitchen"), RoomSighting("sink", "bathroom")]
    k = adapter.GetOutputPort("knowledge").Eval(ctx)
    assert k.p_room["kitchen"] == pytest.approx((0.4 + 3.5) / 6.0)  # s + W = 2 + 4
    assert k.contextual_room == "kitchen"
    np.testing.assert_array_equal(adapter.GetOutputPort("v_room").Eval(ctx).data, values[..., channels["kitchen"]])


def test_fusion_and_object_cues_read_the_adapted_knowledge_after_scripted_detections():
    """Scripted detections -> object-cue layer -> adaptation -> fusion weights and v_object."""
    values, channels = room_maps()
    builder = DiagramBuilder()
    oc = builder.AddSystem(ObjectCueLayer(spec=SPEC, knowledge=PRIOR))
    adapter = builder.AddSystem(KnowledgeAdaptation(spec=SPEC, prior=PRIOR, room_channels=channels, weights=WEIGHTS,
                                                    params=KnowledgeAdaptationParams(True, strength=2.0)))
    fu = builder.AddSystem(SemanticFusion(spec=SPEC, knowledge=PRIOR, params=FusionParams("adaptive")))
    dets = [Detection("toilet", 0.9, (0, 0, 1, 1), position_W=np.array([3.5, 1.0, 0.4])),
            Detection("sink", 0.8, (0, 0, 1, 1), position_W=np.array([3.5, 0.4, 0.8])),
            Detection("sink", 0.7, (0, 0, 1, 1), position_W=np.array([1.0, 1.0, 0.8]))]
    sources = {"detections": dets, "value_maps": GridLayer(SPEC, values)}
    for name, value in sources.items():
        src = builder.AddSystem(ConstantValueSource(AbstractValue.Make(value)))
        builder.Connect(src.get_output_port(), (oc if name == "detections" else adapter).GetInputPort(name))
    builder.Connect(oc.GetOutputPort("object_nodes"), adapter.GetInputPort("object_nodes"))
    for sink in (oc, fu):
        builder.Connect(adapter.GetOutputPort("knowledge"), sink.GetInputPort("knowledge"))
    zeros = builder.AddSystem(ConstantValueSource(AbstractValue.Make(GridLayer(SPEC, SPEC.zeros(np.float32)))))
    for name in ("v_target", "v_room", "v_object"):
        builder.Connect(zeros.get_output_port(), fu.GetInputPort(name))
    diagram = builder.Build()
    sim = Simulator(diagram)
    fu_ctx = fu.GetMyContextFromRoot(sim.get_context())
    # Before the first tick: no node, the prior's weights (1 - H, H) of (0.8, 0.2).
    h0 = normalized_entropy(PRIOR.p_room_vector())
    np.testing.assert_allclose(fu.GetOutputPort("weights").Eval(fu_ctx), [1 - h0, h0])
    sim.AdvanceTo(1e-3)  # the mapping tick at t = 0
    # Toilet 1 + sink 0.5 in the kitchen, sink 0.5 in the bathroom: W = 2, s + W = 4.
    p = np.array([2 * 0.8 + 0.5, 2 * 0.2 + 1.5]) / 4.0
    h = -(p * np.log(p)).sum() / np.log(10)
    np.testing.assert_allclose(fu.GetOutputPort("weights").Eval(fu_ctx), [1 - h, h], rtol=1e-9)
    # The kitchen sink's bump now has the adapted cor (sightings score 1.9/2.1 and 1).
    cor = (2 * 0.5 + 1.9 / 2.1 + 1.0) / 4.0
    oc_ctx = oc.GetMyContextFromRoot(sim.get_context())
    v = oc.GetOutputPort("v_object").Eval(oc_ctx)
    assert v.value_at([3.55, 0.45]) == pytest.approx(0.3 * cor, rel=2e-2)  # A = A0 cor, at its cell


def test_preset_turns_adaptation_on_and_others_off():
    adaptive = preset_scenario("clue_adaptive")
    assert adaptive.adaptation.enabled and adaptive.fusion.mode == "adaptive"
    assert not preset_scenario("clue").adaptation.enabled
    assert not preset_scenario("clue", adaptive).adaptation.enabled  # switching presets resets it


def test_clue_adaptive_starts_from_clues_knowledge_and_weights():
    from clue_drake.sim.diagram import build_clue_diagram

    def two_rooms(method):
        s = preset_scenario(method)
        s.house.file = str(Path(__file__).resolve().parents[1] / "clue_drake" / "data" / "houses" / "two_rooms.json")
        return s

    built = {m: build_clue_diagram(two_rooms(m)) for m in ("clue", "clue_adaptive")}
    weights = {}
    for m, clue in built.items():
        ctx = clue.diagram.CreateDefaultContext()
        fu = clue.mapping.semantic_fusion
        weights[m] = fu.GetOutputPort("weights").Eval(fu.GetMyContextFromRoot(ctx))
    np.testing.assert_array_equal(weights["clue"], weights["clue_adaptive"])
    assert built["clue"].mapping.knowledge_adaptation is None
    # clue_adaptive scores every room type's prompt, the contextual room first.
    prompts = built["clue_adaptive"].perception.prompts
    assert prompts[:2] == built["clue"].perception.prompts and len(prompts) == 1 + len(ROOM_TYPES)


def test_counterfactual_room_swap_is_seeded_and_swaps_the_rooms():
    cfg = house_config("small", "room-swap")
    for seed in (3, 4, 5):
        house = generate_house(seed, cfg)
        assert house.furnishing_source == "counterfactual-room-swap"
        assert generate_house(seed, cfg).to_dict() == house.to_dict()
        swap = counterfactual.furnished_as("room-swap", seed)
        assert swap == counterfactual.furnished_as("room-swap", seed)
        assert sorted(swap) == ["bathroom", "bedroom", "kitchen", "living room"]
        assert all(swap[swap[r]] == r != swap[r] for r in swap)
        room_type = {r.id: r.type for r in house.rooms}
        # Toilets stand in the room type furnished as a bathroom, beds in the one furnished
        # as a bedroom: types whose own ProcTHOR weight for them is 0.
        for category, home in (("toilet", "bathroom"), ("bed", "bedroom")):
            rooms = {room_type[o.room] for o in house.objects_of(category)}
            assert rooms == {swap[home]}, (seed, category, rooms)
    pairings = {tuple(sorted(counterfactual.furnished_as("room-swap", s).items())) for s in range(12)}
    assert len(pairings) == 2  # the seed picks between the two pairings
    assert counterfactual.furnished_as("", 3) == {}
    with pytest.raises(ValueError, match="counterfactual rule.*room-swap"):
        house_config("small", "upside-down")


def test_counterfactual_episodes_carry_the_rule_into_the_scenario(tmp_path):
    from clue_drake.eval.episodes import generate_episodes, load_episodes, save_episodes
    from clue_drake.sim.episode import episode_scenario

    episodes = generate_episodes(house_seeds=[3], episodes_per_house=2, counterfactual="room-swap")
    assert [e.episode_id[:5] for e in episodes] == ["c0003", "c0003"]
    save_episodes(episodes, tmp_path / "e.json")
    loaded = load_episodes(tmp_path / "e.json")
    assert loaded == episodes and loaded[0].house_counterfactual == "room-swap"
    scenario = episode_scenario(loaded[0], "clue")
    assert scenario.house.counterfactual == "room-swap"
    # A pair that fails still records the furnishing source.
    from dataclasses import replace

    from clue_drake.sim.episode import run_benchmark_pair
    from clue_drake.world.categories import CATEGORIES

    house = generate_house(3, house_config("small", "room-swap"))
    absent = next(c for c in CATEGORIES if not house.objects_of(c))
    row = run_benchmark_pair(replace(loaded[0], target=absent), "clue")
    assert row["end_reason"] == "error" and row["furnishing_source"] == "counterfactual-room-swap"
    (tmp_path / "bad.json").write_text((tmp_path / "e.json").read_text().replace('"room-swap"', '"flip"', 1))
    with pytest.raises(ValueError, match=r"episodes\[0\]\.house_counterfactual"):
        load_episodes(tmp_path / "bad.json")


def test_evidence_weights_by_hand():
    w = evidence_weights(PRIOR, {"sink": 0.4, "towel": 0.8})  # mirror's own H unknown
    assert w == {"toilet": 1.0, "sink": pytest.approx(0.5 * 0.6), "towel": pytest.approx(0.25 * 0.2), "mirror": 0.0}


def test_meshcat_view_draws_prior_and_adapted_bars():
    from pydrake.geometry import Meshcat, MeshcatParams
    from test_viz_recording import _commands

    from clue_drake.viz.meshcat_views import AddKnowledgeView

    meshcat = Meshcat(MeshcatParams(host="localhost", port=None))
    adapted = adapt_knowledge(PRIOR, SIGHTINGS + [RoomSighting("toilet", "kitchen")] * 2, 2.0, WEIGHTS)
    builder = DiagramBuilder()
    src = builder.AddSystem(ConstantValueSource(AbstractValue.Make(adapted)))
    AddKnowledgeView(builder=builder, meshcat=meshcat, knowledge=src.get_output_port(), prior=PRIOR)
    diagram = builder.Build()
    diagram.ForcedPublish(diagram.CreateDefaultContext())
    kitchen, bathroom = ROOM_TYPES.index("kitchen"), ROOM_TYPES.index("bathroom")
    for i in range(len(ROOM_TYPES)):
        assert meshcat.HasPath(f"/clue/knowledge/prior/{i}") and meshcat.HasPath(f"/clue/knowledge/adapted/{i}")
    last = {}
    for c in _commands(meshcat.StaticHtml()):
        if c.get("type") == "set_property":
            last[(c["path"], c["property"])] = c["value"]
    # Bars 2 m tall at P = 1: the kitchen (now the contextual room) in yellow, at 2 * 0.624.
    assert last[(f"/clue/knowledge/contextual/{kitchen}", "scale")] == pytest.approx([1, 1, 2 * 0.624])
    assert last[(f"/clue/knowledge/contextual/{kitchen}", "visible")] is True
    assert last[(f"/clue/knowledge/adapted/{kitchen}", "visible")] is False
    assert last[(f"/clue/knowledge/adapted/{bathroom}", "scale")] == pytest.approx([1, 1, 2 * 0.336])
