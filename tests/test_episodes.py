"""Episode sets from house seeds at a size preset and from house files."""

import dataclasses
import hashlib
import json
import math
from pathlib import Path

import pytest

import clue_drake
from clue_drake.cli import main
from clue_drake.eval.episodes import generate_episodes, load_episodes, save_episodes
from clue_drake.sim.episode import episode_scenario
from clue_drake.world.categories import HM3D_TARGETS
from clue_drake.world.generator import generate_house, house_config
from clue_drake.world.house import House, house_file_sha256, load_house, save_house

TWO_ROOMS = Path(clue_drake.__file__).parent / "data" / "houses" / "two_rooms.json"


def _house_without(tmp_path, categories, name):
    d = json.loads(TWO_ROOMS.read_text())
    d["objects"] = [o for o in d["objects"] if o["category"] not in categories]
    path = tmp_path / name
    save_house(House.from_dict(d), path)
    return path


def test_episodes_in_house_files_only_ask_for_targets_the_house_holds(tmp_path):
    no_tv = _house_without(tmp_path, {"tv"}, "no_tv.json")
    episodes = generate_episodes(house_files=[no_tv], episodes_per_house=6, seed=3)
    assert [e.target for e in episodes] == ["chair", "bed", "potted plant", "toilet", "couch", "chair"]
    assert {e.house_file for e in episodes} == {str(no_tv)} and {e.house_seed for e in episodes} == {None}
    path = tmp_path / "e.json"
    save_episodes(episodes, path)
    assert load_episodes(path) == episodes
    scenario = episode_scenario(episodes[0], "clue")
    assert scenario.house.file == str(no_tv) and scenario.house.seed == 0
    # The result row's hash is the file's bytes' SHA-256.
    assert house_file_sha256(no_tv) == hashlib.sha256(no_tv.read_bytes()).hexdigest()
    bare = _house_without(tmp_path, {"chair", "bed", "potted plant", "toilet", "tv", "couch"}, "bare.json")
    with pytest.raises(ValueError, match=r"bare.json: holds none of the targets"):
        generate_episodes(house_files=[bare], episodes_per_house=1)


def test_hm3d_episode_sets_and_files_of_before_the_size_field(tmp_path, capsys):
    out = tmp_path / "e.json"
    assert main(["episodes", "generate", "--houses", "0", "--size", "hm3d", "--per-house", "6",
                 "--out", str(out)]) == 0
    episodes = load_episodes(out)
    house = generate_house(0, house_config("hm3d"))
    assert [e.target for e in episodes] == [t for t in HM3D_TARGETS if house.objects_of(t)]
    assert all(math.isfinite(e.start_distance) and e.start_distance >= 1.5 for e in episodes)
    assert {e.house_size for e in episodes} == {"hm3d"}
    assert episode_scenario(episodes[0], "vlfm").house.size == "hm3d"
    # A small seeded set is written as before (no house_size/house_file keys) and an
    # old file reads as small seeded houses.
    small = tmp_path / "s.json"
    save_episodes(generate_episodes(house_seeds=[1], episodes_per_house=1), small)
    row = json.loads(small.read_text())["episodes"][0]
    assert "house_size" not in row and "house_file" not in row
    assert load_episodes(small)[0].house_size == "small"
    row["house_size"] = "huge"
    small.write_text(json.dumps({"version": 1, "episodes": [row]}))
    with pytest.raises(ValueError, match=r"episodes\[0\].house_size: expected one of small, hm3d"):
        load_episodes(small)


def test_house_files_record_their_size(tmp_path, capsys):
    out = tmp_path / "h.json"
    assert main(["house", "generate", "--seed", "2", "--size", "hm3d", "--out", str(out)]) == 0
    assert json.loads(out.read_text())["size"] == "hm3d"
    assert main(["house", "check", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out.split("\n", 1)[1])
    assert summary["size"] == "hm3d" and 10 <= summary["rooms"] <= 18
    assert summary["rooms"] == sum(summary["rooms_by_type"].values())
    assert summary["objects"] == sum(summary["objects_by_category"].values()) >= 70
    assert summary["navigable_area_m2"] > 80
    assert 0 <= summary["ensuite_bathrooms"] <= summary["rooms_by_type"]["bathroom"]
    d = json.loads(out.read_text())
    d["size"] = "huge"
    out.write_text(json.dumps(d))
    with pytest.raises(ValueError, match=r"h.json: size: expected one of small, hm3d, custom, got 'huge'"):
        load_house(out)


def test_box_episode_sets_draw_starts_the_jackal_box_can_run(tmp_path):
    """House 1: a disc start for its tv lies where the box's ground truth (the chassis'
    circumscribed 0.261 m disc, as the episode build uses) cannot reach the tv; house 3
    has no tv the box can reach at all, so a box set leaves it out."""
    from clue_drake.world.ground_truth import GroundTruth, GroundTruthConfig

    def startable(gt, e):
        return gt.is_navigable(e.start[:2]) and math.isfinite(gt.distance_to_goal(e.start[:2], e.target))

    out = tmp_path / "box.json"
    assert main(["episodes", "generate", "--houses", "1,3", "--per-house", "6", "--seed", "2026",
                 "--collision", "box", "--out", str(out)]) == 0
    box = load_episodes(out)
    disc = generate_episodes(house_seeds=[1, 3], episodes_per_house=6, seed=2026)
    gts = {s: GroundTruth(generate_house(s), GroundTruthConfig(agent_radius=math.hypot(0.42, 0.31) / 2))
           for s in (1, 3)}
    assert [e.target for e in disc if not startable(gts[e.house_seed], e)] == ["tv", "tv"]
    assert all(startable(gts[e.house_seed], e) for e in box)
    assert {e.collision for e in box} == {"box"} and {e.collision for e in disc} == {"disc"}
    assert {e.target for e in box if e.house_seed == 3} == {"chair", "bed", "potted plant", "toilet", "couch"}
    assert "tv" in {e.target for e in disc if e.house_seed == 3}
    # The field is written only when not the default: disc files read and write as before.
    assert '"collision": "box"' in out.read_text()
    save_episodes(disc, tmp_path / "disc.json")
    assert '"collision"' not in (tmp_path / "disc.json").read_text()


def test_shuffled_sets_hold_the_same_episodes_in_a_seeded_order():
    plain = generate_episodes(house_files=[TWO_ROOMS], episodes_per_house=6, seed=3)
    shuffled = generate_episodes(house_files=[TWO_ROOMS], episodes_per_house=6, seed=3, shuffle=True)
    assert shuffled != plain and sorted(shuffled, key=lambda e: e.episode_id) == plain
    assert generate_episodes(house_files=[TWO_ROOMS], episodes_per_house=6, seed=3, shuffle=True) == shuffled


def test_a_set_drawn_for_one_collision_model_is_refused_by_the_other(tmp_path, capsys):
    from clue_drake.eval.provenance import scenario_provenance
    from clue_drake.sim.episode import check_episode_collision
    from clue_drake.sim.scenario import preset_scenario

    disc = generate_episodes(house_files=[TWO_ROOMS], episodes_per_house=2, seed=3)
    box_scenario = preset_scenario("clue")
    box_scenario.base.collision = "box"
    with pytest.raises(ValueError, match=r"e\.json: 2 episode\(s\) .*'box'.*--collision box"):
        check_episode_collision(disc, box_scenario, "e.json")
    check_episode_collision(disc, preset_scenario("clue"), "e.json")  # the disc set under the disc
    with pytest.raises(ValueError, match="base.collision 'disc'"):
        episode_scenario(dataclasses.replace(disc[0], collision="box"), "clue")
    box_file = tmp_path / "box.yaml"
    box_file.write_text("method: clue\nbase: {collision: box}\n")
    assert scenario_provenance("clue", str(box_file))["settings"]["base.collision"] == "box"
