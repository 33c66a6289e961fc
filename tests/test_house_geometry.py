"""Physically impossible houses fail at load time naming the file and the field; every
generated house passes the same check."""

import copy
import json
from pathlib import Path

import pytest

import clue_drake
from clue_drake.cli import main
from clue_drake.world.generator import generate_house
from clue_drake.world.house import House, HouseFileError, load_house

FIXTURE = Path(clue_drake.__file__).parent / "data" / "houses" / "two_rooms.json"


def _set(d, path, value):
    *head, last = path
    for key in head:
        d = d[key]
    d[last] = value


# (name, [(path, value)], field, message) on the hand-made two_rooms fixture: living room
# [0, 4] x [0, 3], bedroom [4, 7] x [0, 3], bathroom [0, 2.5] x [3, 5.5]; couch_0 in the
# living room; door_0 in wall_9 (x = 4) between living room and bedroom.
BAD_HOUSES = [
    ("overlapping rooms", [(("rooms", 1, "polygon"), [[3, 0], [6, 0], [6, 3], [3, 3]])],
     "rooms[1].polygon", "room 'bedroom_0' overlaps room 'living_room_0' by 3.000 m2"),
    ("self-intersecting room", [(("rooms", 2, "polygon"), [[0, 3], [2.5, 5.5], [2.5, 3], [0, 5.5]])],
     "rooms[2].polygon", "room 'bathroom_0' is not a simple polygon (Self-intersection[1.25 4.25])"),
    ("tiny room", [(("rooms", 2, "polygon"), [[0, 3], [0.5, 3], [0.5, 3.5], [0, 3.5]])],
     "rooms[2].polygon", "room 'bathroom_0' has area 0.250 m2, below 0.5 m2"),
    ("house kilometres wide", [(("rooms", 1, "polygon"), [[4, 0], [400, 0], [400, 3], [4, 3]])],
     "rooms", "the house spans 400.0 x 5.5 m, more than 100 m"),
    ("object outside every room", [(("objects", 0, "position"), [50.0, 50.0, 0.0])],
     "objects[0].position", "'couch_0' stands outside its room 'living_room_0' (outside every room)"),
    ("object in another room", [(("objects", 0, "position"), [5.5, 1.5, 0.0])],
     "objects[0].position", "'couch_0' stands outside its room 'living_room_0' (in 'bedroom_0')"),
    ("object below the floor", [(("objects", 0, "position"), [2.65, 1.2, -0.5])],
     "objects[0].position", "'couch_0' starts 0.500 m below the floor"),
    ("unknown category", [(("objects", 0, "category"), "spaceship")],
     "objects[0].category", "unknown category 'spaceship'"),
    ("absurd object", [(("objects", 0, "size"), [40.0, 0.9, 0.8])],
     "objects[0].size", "'couch_0' is 40.00 m long, more than 6 m"),
    ("door in a wall that does not join its rooms",
     [(("doors", 0, "wall"), "wall_2"), (("doors", 0, "offset"), 1.25)],
     "doors[0].rooms[1]", "door 'door_0' in wall 'wall_2' does not lie on the boundary of room 'bedroom_0'"),
]


@pytest.mark.parametrize("name, changes, field, message", BAD_HOUSES, ids=[b[0] for b in BAD_HOUSES])
def test_impossible_house_fails_naming_file_and_field(tmp_path, name, changes, field, message):
    d = copy.deepcopy(json.loads(FIXTURE.read_text()))
    for path, value in changes:
        _set(d, path, value)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(d))
    with pytest.raises(HouseFileError) as e:
        load_house(path)
    assert str(e.value).startswith(f"{path}: {field}: {message}")


def test_house_check_refuses_an_impossible_house(tmp_path, capsys):
    d = json.loads(FIXTURE.read_text())
    d["objects"][0]["position"][2] = -1.0
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(d))
    assert main(["house", "check", str(path)]) == 2
    err = capsys.readouterr().err
    assert "bad.json: objects[0].position" in err and err.count("\n") == 1


@pytest.mark.parametrize("seed", range(0, 100, 20))
def test_generated_houses_pass(seed):
    # A sample for CI; all of seeds 0-99 were checked when the limits were set.
    house = generate_house(seed)
    assert House.from_dict(house.to_dict(), f"seed {seed}") == house
