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
    is_sighting,
    reading_model,
    room_at,
    room_models,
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


def vector(p_room: dict) -> np.ndarray:
    return np.array([p_room.get(r, 0.0) for r in ROOM_TYPES])


PRIOR = knowledge({"bathroom": 0.8, "kitchen": 0.2}, "bathroom", {"sink": 0.5, "towel": 0.25, "mirror": 1.0})
# Each category's own P(room | c); a picture, found anywhere (H = 1), weighs 0.
MODELS = {"toilet": PRIOR.p_room_vector(), "sink": vector({"bathroom": 0.5, "kitchen": 0.5}),
          "towel": vector({"bathroom": 1.0}), "picture": np.full(len(ROOM_TYPES), 0.1)}
ACCURACY = 0.55  # L: 0.55 on the diagonal, 0.45 / 9 = 0.05 elsewhere
W_SINK = 1 - math.log(2) / math.log(10)  # 1 - H(sink) = 0.699
ADAPTATION = KnowledgeAdaptationParams(True, 2.0, reading_accuracy=ACCURACY)
SIGHTINGS = [RoomSighting("towel", "kitchen"), RoomSighting("towel", "kitchen"),
             RoomSighting("sink", "bathroom"), RoomSighting("picture", "garage")]


def by_hand(strength=2.0):
    """P'(kitchen), P'(bathroom) for SIGHTINGS. A towel (only ever in bathrooms) read in
    the kitchen was furnished like a bathroom: N[kitchen, bathroom] = 2. The sink read
    in the bathroom: L P = 0.55 * 0.5 for bathroom, 0.05 * 0.5 for kitchen, so 11/12 of
    its weight goes to N[bathroom, bathroom] and 1/12 to N[bathroom, kitchen]."""
    s = strength
    col_bath, col_kitchen = 2 + W_SINK * 11 / 12, W_SINK / 12
    r = {("kitchen", "bathroom"): 2 / (s + col_bath), ("bathroom", "bathroom"): (s + W_SINK * 11 / 12) / (s + col_bath),
         ("kitchen", "kitchen"): s / (s + col_kitchen), ("bathroom", "kitchen"): (W_SINK / 12) / (s + col_kitchen)}
    kitchen = r["kitchen", "bathroom"] * 0.8 + r["kitchen", "kitchen"] * 0.2
    bathroom = r["bathroom", "bathroom"] * 0.8 + r["bathroom", "kitchen"] * 0.2
    return kitchen, bathroom


def test_update_rule_by_hand():
    k = adapt_knowledge(PRIOR, SIGHTINGS, strength=2.0, models=MODELS, reading_accuracy=ACCURACY)
    kitchen, bathroom = by_hand()
    assert (kitchen, bathroom) == pytest.approx((0.5391, 0.4609), abs=1e-4)
    assert k.p_room["kitchen"] == pytest.approx(kitchen) and k.p_room["bathroom"] == pytest.approx(bathroom)
    assert k.p_room["garage"] == 0.0 and k.p_room["bedroom"] == 0.0  # the picture weighs nothing (H = 1)
    assert math.fsum(k.p_room.values()) == pytest.approx(1.0)
    assert k.contextual_room == "kitchen"
    # cor: each sighting scores P'(its room) / max P'; the max is P'(kitchen).
    assert k.contextual_objects["towel"] == pytest.approx((2 * 0.25 + 2 * 1.0) / (2 + 2))  # 0.625
    assert k.contextual_objects["sink"] == pytest.approx((2 * 0.5 + bathroom / kitchen) / (2 + 1))
    assert k.contextual_objects["mirror"] == 1.0  # never seen
    k.validate()
    # H (eq. 7) of the adapted distribution, hence the weights, follow.
    p = np.array([kitchen, bathroom])
    assert normalized_entropy(k.p_room_vector()) == pytest.approx(-(p * np.log(p)).sum() / np.log(10))
    # A stronger prior moves less: s = 20 keeps the bathroom.
    strong = adapt_knowledge(PRIOR, SIGHTINGS, 20.0, MODELS, ACCURACY)
    assert strong.p_room["bathroom"] == pytest.approx(by_hand(20.0)[1]) and strong.contextual_room == "bathroom"


def test_a_sighting_its_own_room_explains_confirms_the_prior():
    # A sink in the bathroom: 11/12 of 0.699 on the diagonal, 1/12 says kitchens read as bathrooms.
    k = adapt_knowledge(PRIOR, [RoomSighting("sink", "bathroom")], 2.0, MODELS, ACCURACY)
    assert k.p_room["bathroom"] == pytest.approx(0.8 + 0.2 * (W_SINK / 12) / (2 + W_SINK / 12))
    # The target itself in the kitchen, where the prior puts 0.2 of it: L P = 0.05 * 0.8
    # for bathroom, 0.55 * 0.2 for kitchen, so 4/15 of its weight 1 - H(0.8, 0.2) says so.
    w = 1 - normalized_entropy(PRIOR.p_room_vector())
    k = adapt_knowledge(PRIOR, [RoomSighting("toilet", "kitchen")], 2.0, MODELS, ACCURACY)
    col_bath = w * 4 / 15  # the other 11/15 sit on the kitchen column's diagonal: R[kitchen, kitchen] = 1
    assert k.p_room["kitchen"] == pytest.approx(0.8 * col_bath / (2 + col_bath) + 0.2)
    assert k.p_room["bathroom"] == pytest.approx(0.8 * 2 / (2 + col_bath))


def test_commonsense_sightings_keep_the_bed_in_the_bedroom_and_swapped_ones_move_it():
    """With the knowledge base: pillows on a living-room sofa are what P(room | pillow)
    expects, nightstands read as a bathroom are not."""
    kb = KnowledgeBase.load()
    bed = kb.target("bed")
    models = room_models(bed, [kb.entry(c) for c in bed.contextual_objects if c in kb])
    pillows = adapt_knowledge(bed, [RoomSighting("pillow", "living room")] * 5, 4.0, models, 0.8)
    assert pillows.contextual_room == "bedroom"
    assert pillows.p_room["bedroom"] > 0.8 * bed.p_room["bedroom"]
    nightstands = adapt_knowledge(bed, [RoomSighting("nightstand", "bathroom")] * 5, 4.0, models, 0.8)
    assert nightstands.contextual_room == "bathroom"


def test_no_evidence_gives_the_prior_exactly():
    kb = KnowledgeBase.load()
    for name in kb.categories:
        prior = kb.target(name)
        models = room_models(prior, [kb.entry(c) for c in prior.contextual_objects if c in kb])
        # None, one of a category without a model, one of a category found everywhere alike.
        # (A contextual object's sighting moves its cor whatever its H, so "anything" is none.)
        for sightings in ([], [RoomSighting("xyzzy", "garage")], [RoomSighting("anything", "garage")]):
            uniform = {"anything": np.full(len(ROOM_TYPES), 0.1)}
            adapted = adapt_knowledge(prior, sightings, strength=4.0, models={**models, **uniform},
                                      reading_accuracy=0.8)
            assert adapted == prior and adapted is not prior
            assert adapted.p_room is not prior.p_room


def test_room_and_reading_models():
    kb = KnowledgeBase.load()
    models = room_models(PRIOR, [kb.entry("sink"), kb.entry("toilet")])
    np.testing.assert_array_equal(models["toilet"], PRIOR.p_room_vector())  # the target's own prior wins
    np.testing.assert_array_equal(models["sink"], kb.entry("sink").p_room_vector())
    reading = reading_model(ACCURACY)
    assert reading[0, 0] == ACCURACY and reading[0, 1] == pytest.approx(0.05)
    np.testing.assert_allclose(reading.sum(axis=0), 1.0)


def test_a_node_is_a_sighting_once_seen_often_and_confidently_enough():
    params = KnowledgeAdaptationParams(min_detections=3, min_confidence=0.6)
    for views, confidence, expected in ((3, 0.6, True), (5, 0.9, True), (2, 0.9, False), (3, 0.59, False)):
        assert is_sighting(ObjectNode("sink", np.zeros(3), confidence, [None] * views), params) is expected


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="strength"):
        adapt_knowledge(PRIOR, [], strength=0.0, models=MODELS, reading_accuracy=ACCURACY)
    with pytest.raises(ValueError, match="attic"):
        adapt_knowledge(PRIOR, [RoomSighting("sink", "attic")], 1.0, MODELS, ACCURACY)
    with pytest.raises(ValueError, match="KnowledgeAdaptationParams.strength"):
        KnowledgeAdaptationParams(strength=-1.0)
    with pytest.raises(ValueError, match="KnowledgeAdaptationParams.min_detections.*0"):
        KnowledgeAdaptationParams(min_detections=0)
    with pytest.raises(ValueError, match="KnowledgeAdaptationParams.min_confidence.*1.5"):
        KnowledgeAdaptationParams(min_confidence=1.5)
    with pytest.raises(ValueError, match="KnowledgeAdaptationParams.reading_accuracy.*1.0"):
        KnowledgeAdaptationParams(reading_accuracy=1.0)
    with pytest.raises(ValueError, match=r"reading_accuracy must lie in \(0.1, 1\), got 0.1"):
        KnowledgeAdaptationParams(reading_accuracy=0.1)  # chance over ten room types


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
    adapter = builder.AddSystem(KnowledgeAdaptation(spec=SPEC, prior=PRIOR, room_channels=channels, models=MODELS,
                                                    params=ADAPTATION))
    for name, value in (("object_nodes", nodes), ("value_maps", GridLayer(SPEC, values))):
        src = builder.AddSystem(ConstantValueSource(AbstractValue.Make(value)))
        builder.Connect(src.get_output_port(), adapter.GetInputPort(name))
    diagram = builder.Build()
    return diagram, adapter, values, channels


def test_system_ports_from_nodes_and_room_maps():
    def node(category, x, views=3, confidence=0.9):
        return ObjectNode(category, np.array([x, 1.0, 0.5]), confidence, [None] * views)

    diagram, adapter, values, channels = adapter_diagram([])
    ctx = adapter.GetMyContextFromRoot(diagram.CreateDefaultContext())
    assert adapter.GetOutputPort("knowledge").Eval(ctx) == PRIOR
    np.testing.assert_array_equal(adapter.GetOutputPort("v_room").Eval(ctx).data, values[..., channels["bathroom"]])

    # Towels and a sink in the kitchen (x = 3.5 m), a sink in the bathroom, one node on
    # unobserved cells, a chair that bears on nothing, and two towels too rarely or too
    # weakly detected to count.
    nodes = ([node("towel", 3.5)] * 3 + [node("sink", 3.5), node("sink", 1.0), node("sink", 2.5),
                                         node("chair", 1.0), node("towel", 1.0, views=2),
                                         node("towel", 1.0, confidence=0.59)])
    diagram, adapter, values, channels = adapter_diagram(nodes)
    ctx = adapter.GetMyContextFromRoot(diagram.CreateDefaultContext())
    assert adapter.GetOutputPort("sightings").Eval(ctx) == [RoomSighting("towel", "kitchen")] * 3 + [
        RoomSighting("sink", "kitchen"), RoomSighting("sink", "bathroom")]
    k = adapter.GetOutputPort("knowledge").Eval(ctx)
    # N[kitchen, bathroom] = 3 + w/12, N[kitchen, kitchen] = 11 w/12; N[bathroom, bathroom] = 11 w/12,
    # N[bathroom, kitchen] = w/12: the bathroom column sums to 3 + w, the kitchen one to w.
    w = W_SINK
    assert k.p_room["kitchen"] == pytest.approx(0.8 * (3 + w / 12) / (5 + w) + 0.2 * (2 + 11 * w / 12) / (2 + w))
    assert k.contextual_room == "kitchen"
    np.testing.assert_array_equal(adapter.GetOutputPort("v_room").Eval(ctx).data, values[..., channels["kitchen"]])


def test_fusion_and_object_cues_read_the_adapted_knowledge_after_scripted_detections():
    """Scripted detections -> object-cue layer -> adaptation -> fusion weights and v_object."""
    values, channels = room_maps()
    builder = DiagramBuilder()
    oc = builder.AddSystem(ObjectCueLayer(spec=SPEC, knowledge=PRIOR))
    adapter = builder.AddSystem(KnowledgeAdaptation(spec=SPEC, prior=PRIOR, room_channels=channels, models=MODELS,
                                                    params=ADAPTATION))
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
    sim.AdvanceTo(0.4 + 1e-3)  # two mapping ticks: each node seen in two images, not yet a sighting
    np.testing.assert_allclose(fu.GetOutputPort("weights").Eval(fu_ctx), [1 - h0, h0])
    sim.AdvanceTo(0.8 + 1e-3)  # the third image of each
    # The toilet in the kitchen: 4/15 of w_t = 1 - H(0.8, 0.2) to N[kitchen, bathroom], 11/15 to
    # N[kitchen, kitchen]; the sinks: 1/12 of w_s off the diagonal (kitchen sink: N[kitchen,
    # bathroom]; bathroom sink: N[bathroom, kitchen]), 11/12 on it.
    wt, ws = 1 - h0, W_SINK
    n_kb, n_kk, n_bb, n_bk = wt * 4 / 15 + ws / 12, wt * 11 / 15 + ws * 11 / 12, ws * 11 / 12, ws / 12
    kitchen = 0.8 * n_kb / (2 + n_kb + n_bb) + 0.2 * (2 + n_kk) / (2 + n_kk + n_bk)
    bathroom = 0.8 * (2 + n_bb) / (2 + n_kb + n_bb) + 0.2 * n_bk / (2 + n_kk + n_bk)
    p = np.array([kitchen, bathroom])
    h = -(p * np.log(p)).sum() / np.log(10)
    np.testing.assert_allclose(fu.GetOutputPort("weights").Eval(fu_ctx), [1 - h, h], rtol=1e-9)
    # The kitchen sink's bump now has the adapted cor (sightings score P'(k) / P'(bathroom)).
    cor = (2 * 0.5 + kitchen / bathroom + 1.0) / 4.0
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


def test_target_move_destinations_by_hand():
    # Toy weights: the bed's 2 in the bedroom, 1 in the office, 0 elsewhere; every type
    # gets the plant's 1, so the plant has no rarer room and stays.
    weights = {("bed", "bedroom"): 2, ("bed", "office"): 1}

    def weight(target, room_type):
        return 1 if target == "potted plant" else weights.get((target, room_type), 0)

    types = ["kitchen", "bedroom", "office", "bathroom", "bedroom"]
    out = counterfactual.target_destinations("target-move", 7, types, weight)
    assert out == counterfactual.target_destinations("target-move", 7, list(reversed(types)), weight)
    assert sorted(out) == sorted(["chair", "bed", "potted plant", "toilet", "tv", "couch"])
    # The weight-0 types first, in a drawn order, then the office (1); never the bedroom.
    assert sorted(out["bed"][:2]) == ["bathroom", "kitchen"] and out["bed"][2:] == ["office"]
    assert out["potted plant"] == []
    # The other targets have 0 everywhere: no type is rarer, nothing moves.
    assert out["toilet"] == []
    orders = {tuple(counterfactual.target_destinations("target-move", s, types, weight)["bed"]) for s in range(8)}
    assert len(orders) == 2  # the seed picks the order of the two weight-0 types
    assert counterfactual.target_destinations("room-swap", 7, types, weight) == {}
    assert counterfactual.target_destinations("", 7, types, weight) == {}
    assert counterfactual.furnished_as("target-move", 7) == {}


def test_counterfactual_target_move_stands_each_target_in_a_rare_room():
    from clue_drake.world.categories import HM3D_TARGETS
    from clue_drake.world.furnishing import category_weight

    cfg = house_config("small", "target-move")
    moved = 0
    for seed in (1, 5, 6):
        house = generate_house(seed, cfg)
        assert house.furnishing_source == "counterfactual-target-move"
        assert generate_house(seed, cfg).to_dict() == house.to_dict()
        room_type = {r.id: r.type for r in house.rooms}
        destinations = counterfactual.target_destinations(
            "target-move", seed, [r.type for r in house.rooms], category_weight)
        for category in HM3D_TARGETS:
            rooms = [o.room for o in house.objects_of(category)]
            if destinations[category]:
                # Only where ProcTHOR's weight for the target is below its most, one per room.
                assert {room_type[r] for r in rooms} <= set(destinations[category]), (seed, category)
                assert len(rooms) == len(set(rooms)), (seed, category)
                top = max(category_weight(category, t) for t in room_type.values())
                assert all(category_weight(category, room_type[r]) < top for r in rooms)
                moved += len(rooms)
        # Nothing else moves: every sink and fridge stands where ProcTHOR's weight allows it.
        for category in ("sink", "refrigerator"):
            assert house.objects_of(category), (seed, category)
            assert all(category_weight(category, room_type[o.room]) > 0 for o in house.objects_of(category))
    assert moved >= 15  # 18 target slots in the three houses: most find a room
    # The commonsense house of a seed is not changed by the rule's existence.
    assert generate_house(5, house_config("small")).furnishing_source == "procthor"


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


def test_meshcat_view_draws_prior_and_adapted_bars():
    from pydrake.geometry import Meshcat, MeshcatParams
    from test_viz_recording import _commands

    from clue_drake.viz.meshcat_views import AddKnowledgeView

    meshcat = Meshcat(MeshcatParams(host="localhost", port=None))
    adapted = adapt_knowledge(PRIOR, SIGHTINGS, 2.0, MODELS, ACCURACY)
    kitchen_p, bathroom_p = by_hand()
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
    # Bars 2 m tall at P = 1: the kitchen (now the contextual room) in yellow, at 2 * 0.539.
    assert last[(f"/clue/knowledge/contextual/{kitchen}", "scale")] == pytest.approx([1, 1, 2 * kitchen_p])
    assert last[(f"/clue/knowledge/contextual/{kitchen}", "visible")] is True
    assert last[(f"/clue/knowledge/adapted/{kitchen}", "visible")] is False
    assert last[(f"/clue/knowledge/adapted/{bathroom}", "scale")] == pytest.approx([1, 1, 2 * bathroom_p])
