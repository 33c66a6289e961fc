"""Knowledge file loader: schema errors name entry and field; H (eq. 7) and the weights
(eq. 9) on hand-computed distributions; the shipped file; `knowledge show`."""

import json
import math

import pytest

from clue_drake.cli import main
from clue_drake.knowledge import prompts
from clue_drake.knowledge.loader import KnowledgeBase, KnowledgeFileError
from clue_drake.knowledge.rooms import ROOM_TYPES
from clue_drake.knowledge.schema import KnowledgeSchemaError, TargetKnowledge
from clue_drake.world.categories import CATEGORIES, HM3D_TARGETS

OBJECTS = {"sink": 0.9, "mirror": 0.6, "towel": 0.5}


def p_room(**nonzero):
    p = {r: 0.0 for r in ROOM_TYPES}
    p.update({k.replace("_", " "): v for k, v in nonzero.items()})
    return p


def entry(**overrides):
    e = {"p_room": p_room(bathroom=0.9, bedroom=0.1), "contextual_room": "bathroom",
         "contextual_objects": dict(OBJECTS), "prompt": "where is the toilet?", "model": "test-llm"}
    e.update(overrides)
    return e


def file_data(entries):
    return {"format": "clue-drake-knowledge", "version": 1, "rooms": list(ROOM_TYPES),
            "prompt_templates": {}, "entries": entries}


def write(tmp_path, data):
    path = tmp_path / "k.json"
    path.write_text(data if isinstance(data, str) else json.dumps(data))
    return path


def kb_of(p):
    k = TargetKnowledge("thing", p, max(p, key=p.get), dict(OBJECTS))
    return KnowledgeBase({"thing": k})


# -- eq. (7) and (9) by hand -----------------------------------------------------

def test_entropy_uniform_is_one_and_one_hot_is_zero():
    assert kb_of({r: 0.1 for r in ROOM_TYPES}).entropy("thing") == pytest.approx(1.0, abs=1e-12)
    assert kb_of(p_room(kitchen=1.0)).entropy("thing") == 0.0


def test_entropy_two_rooms_half_half_and_weights():
    kb = kb_of(p_room(bedroom=0.5, office=0.5))
    # -2 * 0.5 log 0.5 / log 10 = log 2 / log 10
    assert kb.entropy("thing") == pytest.approx(0.30103, abs=1e-5)
    w_room, w_object = kb.weights("thing")
    assert (w_room, w_object) == pytest.approx((0.69897, 0.30103), abs=1e-5)


# -- the shipped file ----------------------------------------------------------

@pytest.fixture(scope="module")
def shipped():
    return KnowledgeBase.load()


def test_shipped_file_covers_targets_generator_categories_and_more(shipped):
    assert len(shipped) >= 40
    assert set(HM3D_TARGETS) <= set(shipped.categories)
    assert set(CATEGORIES) <= set(shipped.categories)
    for name in shipped.categories:
        k = shipped.entry(name)
        assert math.fsum(k.p_room.values()) == pytest.approx(1.0, abs=1e-6), name
        assert 3 <= len(k.contextual_objects) <= 10, name
        # The recorded prompt is exactly what prompts.py sends for that object.
        assert k.prompt == prompts.render(name), name
        assert k.model.startswith("claude"), name


def test_shipped_entropy_ranks_hm3d_targets_as_table_iii(shipped):
    paper_order = ["toilet", "bed", "couch", "tv", "chair", "potted plant"]  # 0.043 ... 0.915
    h = [shipped.entropy(t) for t in paper_order]
    assert h == sorted(h), dict(zip(paper_order, h))
    # toilet: P = 0.96 bathroom, 0.01 x 3, 0.005 x 2:
    # -(0.96 ln 0.96 + 3 * 0.01 ln 0.01 + 2 * 0.005 ln 0.005) / ln 10 = 0.23033 / 2.30259
    assert shipped.entropy("toilet") == pytest.approx(0.10003, abs=1e-5)


def test_save_and_load_round_trip(shipped, tmp_path):
    path = tmp_path / "copy.json"
    shipped.save(path)
    again = KnowledgeBase.load(path)
    assert again.categories == shipped.categories
    for name in shipped.categories:
        assert again.entry(name) == shipped.entry(name)
    # Prompts that fill the stored template are written by reference, not repeated.
    assert json.loads(path.read_text())["entries"]["toilet"]["prompt"] == {"template": "clue-v1", "object": "toilet"}


# -- rejections name the entry and the field --------------------------------------

def test_malformed_json_names_file_and_position(tmp_path):
    path = write(tmp_path, '{"format": "clue-drake-knowledge", "entries": {')
    with pytest.raises(KnowledgeFileError, match=r"k\.json: not valid JSON \(line 1"):
        KnowledgeBase.load(path)


@pytest.mark.parametrize("overrides, field, problem", [
    ({"p_room": p_room(bathroom=0.8, bedroom=0.1)}, "p_room", "sum to 0.900000"),
    ({"p_room": {**p_room(bathroom=0.9), "attic": 0.1}}, "p_room.attic", "unknown room 'attic'"),
    ({"p_room": p_room(bathroom=1.2, bedroom=-0.2)}, "p_room.bathroom", "not in [0, 1]"),
    ({"contextual_objects": {**OBJECTS, "sink": -0.2}}, "contextual_objects.sink", "not in (0, 1]"),
    ({"contextual_objects": {**OBJECTS, "sink": 0.0}}, "contextual_objects.sink", "not in (0, 1]"),
    ({"contextual_objects": {**OBJECTS, "sink": 1.5}}, "contextual_objects.sink", "not in (0, 1]"),
    ({"contextual_objects": {**OBJECTS, "sink": "high"}}, "contextual_objects.sink", "expected a number"),
    ({"contextual_objects": {"sink": 0.9, "mirror": 0.6}}, "contextual_objects", "2 objects, need 3 to 10"),
    ({"contextual_objects": {**OBJECTS, "toilet": 1.0}}, "contextual_objects.toilet", "the target itself"),
    ({"contextual_room": "attic"}, "contextual_room", "unknown room 'attic'"),
    ({"contextual_room": "bedroom"}, "contextual_room", "below the most likely room's 0.9"),
    ({"prompt": {"template": "v9", "object": "toilet"}}, "prompt.template", "unknown template 'v9'"),
    ({"model": ""}, "model", "must name the model"),
    ({"notes": "x"}, "notes", "unexpected field"),
])
def test_bad_entry_is_rejected_naming_entry_and_field(tmp_path, overrides, field, problem):
    path = write(tmp_path, file_data({"toilet": entry(**overrides)}))
    with pytest.raises(KnowledgeSchemaError) as info:
        KnowledgeBase.load(path)
    assert (info.value.entry, info.value.field) == ("toilet", field)
    assert problem in str(info.value)
    assert str(info.value).startswith(f"{path}: entry 'toilet', field '{field}'")


@pytest.mark.parametrize("missing", ["p_room", "contextual_room", "contextual_objects", "prompt", "model"])
def test_missing_field_is_named(tmp_path, missing):
    e = entry()
    del e[missing]
    with pytest.raises(KnowledgeSchemaError, match=f"entry 'toilet', field '{missing}': missing"):
        KnowledgeBase.load(write(tmp_path, file_data({"toilet": e})))


def test_missing_room_and_wrong_room_set_are_rejected(tmp_path):
    p = p_room(bathroom=1.0)
    del p["garage"]
    with pytest.raises(KnowledgeSchemaError, match="field 'p_room.garage': missing"):
        KnowledgeBase.load(write(tmp_path, file_data({"toilet": entry(p_room=p)})))
    data = file_data({"toilet": entry()})
    data["rooms"] = list(reversed(ROOM_TYPES))
    with pytest.raises(KnowledgeFileError, match="field 'rooms'"):
        KnowledgeBase.load(write(tmp_path, data))


def test_unknown_target_in_entry_lookup_names_it(shipped):
    with pytest.raises(KeyError, match="no entry 'sofa'"):
        shipped.entry("sofa")


# -- the command ---------------------------------------------------------------

def test_show_toilet_json_prints_the_numbers(capsys):
    assert main(["knowledge", "show", "toilet", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert (s["target"], s["estimated"], s["resolved_by"]) == ("toilet", False, "exact")
    assert list(s["p_room"]) == list(ROOM_TYPES)
    assert s["p_room"]["bathroom"] == 0.96 and s["p_room"]["kitchen"] == 0.0
    assert s["H"] == pytest.approx(0.10003, abs=1e-5)
    assert s["w_room"] == pytest.approx(0.89997, abs=1e-5)
    assert s["w_object"] == pytest.approx(s["H"], abs=1e-12)
    assert s["contextual_room"] == "bathroom"
    assert next(iter(s["contextual_objects"].items())) == ("sink", 0.85)


def test_show_a_synonym_is_marked_estimated(capsys):
    assert main(["knowledge", "show", "Sofa", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert (s["target"], s["category"], s["estimated"], s["contextual_room"]) == ("sofa", "couch", True, "living room")
    assert (s["resolved_by"], s["similarity"]) == ("synonym", 1.0)


def test_show_with_a_bad_file_fails_with_one_clear_line(tmp_path, capsys):
    path = write(tmp_path, file_data({"toilet": entry(p_room=p_room(bathroom=0.5))}))
    assert main(["knowledge", "show", "toilet", "--file", str(path)]) == 2
    err = capsys.readouterr().err
    assert "entry 'toilet', field 'p_room': probabilities sum to 0.500000, not 1" in err
