"""House files: lossless round trips, errors that name the field, and `clue-drake house`."""

import copy
import json
import sys
import types
from pathlib import Path

import pytest

import clue_drake
from clue_drake.cli import main
from clue_drake.world.generator import generate_house
from clue_drake.world.ground_truth import GroundTruth
from clue_drake.world.house import House, HouseFileError, load_house, save_house

FIXTURE = Path(clue_drake.__file__).parent / "data" / "houses" / "two_rooms.json"


@pytest.fixture(scope="module")
def generated():
    return generate_house(5)


@pytest.mark.parametrize("suffix", [".json", ".yaml", ".yml"])
def test_round_trip_is_lossless(tmp_path, generated, suffix):
    for house in (generated, load_house(FIXTURE)):
        path = tmp_path / f"house{suffix}"
        save_house(house, path)
        again = load_house(path)
        assert again == house
        assert again.to_dict() == house.to_dict()


def _fixture_dict():
    return json.loads(FIXTURE.read_text())


def _break(d, what):
    d = copy.deepcopy(d)
    if what == "missing field":
        del d["rooms"][0]["type"]
    elif what == "wrong type":
        d["objects"][0]["yaw"] = "north"
    elif what == "unknown room type":
        d["rooms"][1]["type"] = "ballroom"
    elif what == "door outside its wall":
        d["doors"][0]["offset"] = 2.9  # its wall is 3 m long and the door 0.9 m wide
    elif what == "duplicate id":
        d["objects"][1]["id"] = d["objects"][0]["id"]
    elif what == "unknown room reference":
        d["objects"][2]["room"] = "attic"
    return d


@pytest.mark.parametrize("what, field", [
    ("missing field", "rooms[0]: missing field(s) ['type']"),
    ("wrong type", "objects[0].yaw: expected a number"),
    ("unknown room type", "rooms[1].type: unknown room type 'ballroom'"),
    ("door outside its wall", "doors[0].offset: opening [2.450, 3.350] m lies outside wall 'wall_9'"),
    ("duplicate id", "objects[1].id: duplicate id 'couch_0'"),
    ("unknown room reference", "objects[2].room: unknown room id 'attic'"),
])
def test_bad_files_name_the_file_and_field(tmp_path, what, field):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(_break(_fixture_dict(), what)))
    with pytest.raises(HouseFileError) as e:
        load_house(path)
    assert str(e.value).startswith(f"{path}: ")
    assert field in str(e.value)


def test_invalid_json_and_yaml(tmp_path):
    for name, text in (("bad.json", '{"version": 1, "rooms": ['), ("bad.yaml", "rooms: [unclosed")):
        path = tmp_path / name
        path.write_text(text)
        with pytest.raises(HouseFileError, match=rf"{path}: not valid (json|yaml)"):
            load_house(path)


def test_cli_check_summarises_the_fixture(capsys):
    assert main(["house", "check", str(FIXTURE), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["rooms_by_type"] == {"bathroom": 1, "bedroom": 1, "living room": 1}
    assert out["objects_by_category"] == {"bed": 1, "chair": 1, "couch": 1, "potted plant": 1,
                                          "toilet": 1, "tv": 1, "tv stand": 1}
    assert out["doors"] == 2 and out["small_objects"] == 0
    assert out["all_rooms_reachable"] is True
    assert out["room_reachability"] == {"living_room_0": True, "bedroom_0": True, "bathroom_0": True}
    assert out["furnishing_source"].startswith("hand-made")
    house = load_house(FIXTURE)
    assert out["navigable_area_m2"] == pytest.approx(GroundTruth(house).navigable_area, abs=1e-3)
    # Below the floor area inside the walls: 3.9*2.9 + 2.9*2.9 + 2.4*2.4 = 25.48 m^2.
    assert 5.0 < out["navigable_area_m2"] < 25.48


def test_cli_check_fails_on_a_bad_file_with_one_line(tmp_path, capsys):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(_break(_fixture_dict(), "unknown room type")))
    assert main(["house", "check", str(path), "--json"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0] and "rooms[1].type" in err[0]


def test_cli_check_exits_1_when_a_room_is_unreachable(tmp_path, capsys):
    d = _fixture_dict()
    d["doors"] = [x for x in d["doors"] if x["id"] != "door_1"]  # the bathroom's only door
    path = tmp_path / "closed.yaml"
    save_house(House.from_dict(d), path)
    assert main(["house", "check", str(path)]) == 1
    lines = capsys.readouterr().out.splitlines()
    assert [line.split() for line in lines if line.startswith("all_rooms_reachable")] == [
        ["all_rooms_reachable", "no"]]
    bathroom = [line.split() for line in lines if line.startswith("room_reachability.")]
    assert ["no"] == [v for _, v in bathroom if v == "no"]  # one room, the bathroom, cut off


def test_cli_generate_writes_the_seeded_house(tmp_path, capsys):
    out = tmp_path / "h.yaml"
    assert main(["house", "generate", "--seed", "7", "--out", str(out)]) == 0
    assert load_house(out) == generate_house(7)
    assert "wrote" in capsys.readouterr().out
    assert main(["house", "generate", "--seed", "7", "--out", str(tmp_path / "h.txt")]) == 2


def test_cli_check_counts_small_objects_and_generate_can_leave_them_out(tmp_path, capsys):
    from dataclasses import replace

    from clue_drake.world.categories import SMALL_OBJECT_CATEGORIES
    from clue_drake.world.generator import HouseGeneratorConfig

    house = generate_house(7)
    small = [o for o in house.objects if o.category in SMALL_OBJECT_CATEGORIES]
    path = tmp_path / "h.json"
    save_house(house, path)
    capsys.readouterr()
    assert main(["house", "check", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["small_objects"] == len(small) > 0 and out["objects"] == len(house.objects)
    assert out["objects_by_category"]["book"] == sum(o.category == "book" for o in small)
    bare = tmp_path / "bare.json"
    assert main(["house", "generate", "--seed", "7", "--no-small-objects", "--out", str(bare)]) == 0
    assert load_house(bare) == generate_house(7, replace(HouseGeneratorConfig(), small_objects=False))
    assert len(load_house(bare).objects) == len(house.objects) - len(small)


def test_cli_view_calls_show_house(monkeypatch):
    calls = []
    fake = types.ModuleType("clue_drake.viz.house_view")
    fake.show_house = lambda house, *, seconds: calls.append((house, seconds))
    monkeypatch.setitem(sys.modules, "clue_drake.viz.house_view", fake)
    assert main(["house", "view", str(FIXTURE), "--seconds", "0.5"]) == 0
    assert calls == [(load_house(FIXTURE), 0.5)]
