"""Scenarios, whole closed-loop episodes on a small house, and the benchmark runner."""

import json
from pathlib import Path

import numpy as np
import pytest

from clue_drake.core.verification import NavMode
from clue_drake.eval.benchmark import RESULTS_FILE, read_results, run_benchmark
from clue_drake.eval.episodes import EpisodeSpec, load_episodes, save_episodes
from clue_drake.sim.diagram import build_clue_diagram, scenario_house
from clue_drake.sim.episode import run_episode, score_episode, simulate
from clue_drake.sim.scenario import PRESETS, Scenario, load_scenario, preset_scenario
from clue_drake.systems.schedule import TickSchedule
from clue_drake.world.categories import SMALL_OBJECT_CATEGORIES

REPO = Path(__file__).resolve().parents[1]
TWO_ROOMS = REPO / "clue_drake" / "data" / "houses" / "two_rooms.json"


def small_scenario(method="clue", target="toilet", seed=0, max_steps=40) -> Scenario:
    s = preset_scenario(method)
    s.house.file = str(TWO_ROOMS)
    s.target, s.seed, s.max_steps = target, seed, max_steps
    return s


def test_every_shipped_scenario_loads_and_builds_with_named_systems():
    files = sorted((REPO / "diagrams").glob("*.yaml"))
    assert files, "no scenarios in diagrams/"
    for f in files:
        scenario = load_scenario(f)
        if scenario.world.kind != "simulation":
            continue  # a robot's (docs/hardware.md): built on its data, tests/test_hardware_*.py
        clue = build_clue_diagram(scenario)
        names = {s.get_name() for s in clue.diagram.GetSystems()}
        for required in ("scene_graph", "jackal_camera", "diff_drive_base", "perception",
                         "depth_projection", "value_map_integrator", "object_cue_layer",
                         "semantic_fusion"):
            assert required in names, (f.name, required)


def test_scenario_file_is_strict_and_names_the_bad_key(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("method: clue\nmapping: {resolution: 0.05, colour: red}\n")
    with pytest.raises(ValueError, match=r"bad\.yaml.*colour"):
        load_scenario(bad)
    bad.write_text("method: warp_drive\n")
    with pytest.raises(ValueError, match="warp_drive"):
        load_scenario(bad)


def test_presets_set_the_method_and_file_keys_override(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text("method: vlfm\nfusion: {mode: fixed, w_room: 0.2, w_object: 0.8}\n")
    s = load_scenario(f)
    assert s.method == "vlfm" and s.fusion.mode == "fixed" and s.fusion.w_room == 0.2
    assert s.exploration.navigation.verification.enabled is False
    assert s.value_map.confidence_floor == 0.25  # VLFM's update rule
    clue = load_scenario(f, method="clue")  # the benchmark's override wins
    assert clue.fusion.mode == "adaptive" and clue.exploration.navigation.verification.enabled
    assert preset_scenario("fixed_05_05").fusion.w_object == 0.5
    assert set(PRESETS) >= {"clue", "vlfm", "apexnav", "rooms_only", "objects_only",
                            "fixed_05_05", "target_only", "clue_apexnav_switch"}


def test_scenario_text_overrides_the_file_as_hardware_sims_does(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text("method: clue\ntarget: toilet\nmax_steps: 40\n")
    s = load_scenario(f, text="{target: bed, fusion: {mode: fixed, w_room: 0.2, w_object: 0.8}}")
    assert (s.target, s.max_steps, s.fusion.mode, s.fusion.w_room) == ("bed", 40, "fixed", 0.2)
    vlfm = load_scenario(f, text="method: vlfm")  # a method in the text applies its preset
    assert vlfm.method == "vlfm" and not vlfm.exploration.navigation.verification.enabled
    with pytest.raises(ValueError, match="scenario text.*colour"):
        load_scenario(f, text="{mapping: {colour: red}}")
    # Paths in the text are the caller's (relative to the working directory).
    assert load_scenario(f, text="{house: {file: h.json}}").house.file == "h.json"


def test_the_scenario_switches_small_objects_off_and_names_a_bad_value(tmp_path):
    def generated(small_objects):
        s = preset_scenario("clue")
        s.house.seed, s.house.small_objects = 3, small_objects
        return scenario_house(s)

    with_small, bare = generated(True), generated(False)
    small = [o for o in with_small.objects if o.category in SMALL_OBJECT_CATEGORIES]
    assert len(small) > 0 and not any(o.category in SMALL_OBJECT_CATEGORIES for o in bare.objects)
    # Only the small objects differ: the furniture is the same, object for object.
    assert [o for o in with_small.objects if o not in small] == bare.objects
    path = tmp_path / "bad.yaml"
    path.write_text("house: {seed: 3, small_objects: maybe}\n")
    with pytest.raises(ValueError, match=r"bad.yaml: .*bool.*'small_objects'.*'maybe'"):
        load_scenario(str(path))
    path.write_text(f"house: {{file: {TWO_ROOMS}, small_objects: false}}\n")
    with pytest.raises(ValueError, match=r"small_objects: false applies to a generated house, not to the house file"):
        load_scenario(str(path))


def test_unknown_target_and_missing_category_fail_clearly():
    with pytest.raises(ValueError, match="xyzzy"):
        build_clue_diagram(small_scenario(target="xyzzy"))
    with pytest.raises(ValueError, match="refrigerator"):
        build_clue_diagram(small_scenario(target="refrigerator"))


def test_budget_ends_the_episode_as_timeout_without_stop():
    r = run_episode(small_scenario(max_steps=5))
    assert r["steps"] == 5 and r["end_reason"] == "timeout"
    assert r["agent_stop_reason"] == "budget"
    assert r["success"] == 0.0 and r["spl"] == 0.0
    # The spin turns in place first: almost no distance driven.
    assert r["path_length"] < 0.05
    # Every stage that runs during the initial spin reports its time per tick (fusion
    # and frontiers are read only once the agent explores).
    assert {"render", "perception", "depth_projection", "value_map_integrator", "geometric_map",
            "frontier_planner", "navigation_verifier", "path_follower",
            "tick_total"} <= set(r["stage_ms"])
    assert all(v >= 0 for v in r["stage_ms"].values())


def test_the_verifier_ends_the_run_and_the_logger_keeps_one_pose_per_tick():
    clue = build_clue_diagram(small_scenario(max_steps=4))
    ticks = []
    out = simulate(clue, on_tick=lambda k, context: ticks.append((k, context.get_time())))
    assert out["steps"] == 4 and out["stop_reason"] == "budget"
    schedule = clue.scenario.schedule
    # Four steps: the verifier stopped at t = 4 T (its budget) and ended the run there.
    assert [k for k, _ in ticks] == [1, 2, 3, 4]
    assert ticks[-1][1] == pytest.approx(schedule.end_of_tick(4))
    assert out["trajectory"].shape == (5, 3)  # the pose each tick saw, t = 0 .. 4 T
    np.testing.assert_array_equal(out["trajectory"][0], clue.start)
    # The spin turns in place; the last move (at 4 T) is after the last sample.
    np.testing.assert_allclose(out["trajectory"][:, :2], [clue.start[:2]] * 5, atol=1e-9)
    assert out["final_pose"][2] != out["trajectory"][-1][2]


def test_the_frame_is_rendered_once_per_tick(monkeypatch):
    from clue_drake.systems.depth_noise import DepthNoise

    renders = []
    calc = DepthNoise._calc
    # The noise runs on every fresh render of the depth image (its only input).
    monkeypatch.setattr(DepthNoise, "_calc", lambda self, c, out: (renders.append(c.get_time()),
                                                                    calc(self, c, out)))
    simulate(build_clue_diagram(small_scenario(max_steps=4)))
    # Once at initialisation and once 1 ms before each of ticks 1..4 (perception's
    # phase), never again at the map's tick: the map projects perception's frame.
    period = TickSchedule().period
    np.testing.assert_allclose(renders, [0.0] + [k * period - 0.001 for k in range(1, 5)], atol=1e-9)


def test_whole_episode_finds_the_toilet_in_the_small_house_and_counts_its_verification():
    clue = build_clue_diagram(small_scenario(max_steps=500))
    verifier = clue.exploration.navigation_verifier
    modes = {}  # tick -> the verifier's mode after it
    out = simulate(clue, on_tick=lambda k, c: modes.__setitem__(
        k, verifier.GetOutputPort("mode").Eval(verifier.GetMyContextFromRoot(c))))
    r = score_episode(clue, out)
    assert r["end_reason"] == "success", r
    assert r["success"] == 1.0 and r["distance_to_goal"] <= 0.2
    # SPL exactly as Habitat defines it, from the episode's own numbers.
    assert r["spl"] == pytest.approx(r["start_distance"] / max(r["start_distance"], r["path_length"]))
    assert 0 < r["steps"] < 500
    # The verification cost adds up: one candidate, accepted on two agreeing views
    # (m = 2), in VERIFY from the tick after it was made to the tick that accepted it.
    events = {kind: tick for tick, kind, _ in out["navigator"].events}
    assert [kind for _, kind, _ in out["navigator"].events] == ["candidate", "accept", "stop"]
    verify_ticks = sum(m == NavMode.VERIFY for m in modes.values())
    assert r["verify_ticks"] == events["accept"] - events["candidate"] == verify_ticks
    assert (r["verify_views"], r["verify_accept"], r["verify_reject"], r["verify_defer"],
            r["verify_single_view"], r["verify_view_on_the_way"], r["verify_view_another_range"],
            r["verify_right"]) == (2, 1, 0, 0, 0, 0, 0, 1)
    # Metres in VERIFY: the odometry of the moves commanded in VERIFY ticks (tick k's
    # command moves the base at tick k + 1, seen by the pose sample k + 2), at least
    # the straight chords between those logged poses, at most the whole path.
    xy = out["trajectory"][:, :2]
    chords = sum(np.hypot(*(xy[k + 2] - xy[k + 1])) for k, m in modes.items()
                 if m == NavMode.VERIFY and k + 2 < len(xy))
    assert chords - 1e-9 <= r["verify_metres"] <= r["path_length"] and r["verify_metres"] > 0.5
    # The ground truth had the toilet in view before the detector made it a candidate.
    assert r["target_first_seen_step"] <= events["candidate"] and r["target_seen_steps"] > 0
    assert r["missed_target"] is False
    # The same run cut two ticks after the candidate: out of steps with the toilet seen,
    # a missed target; cut before the first sighting, a plain timeout.
    cut = run_episode(small_scenario(max_steps=events["candidate"] + 2))
    assert (cut["end_reason"], cut["missed_target"]) == ("timeout", True)
    assert cut["target_first_seen_step"] == r["target_first_seen_step"]
    early = run_episode(small_scenario(max_steps=r["target_first_seen_step"] - 1))
    assert (early["end_reason"], early["missed_target"], early["target_seen_steps"]) == ("timeout", False, 0)


def test_same_seed_same_metrics():
    a = run_episode(small_scenario(target="bed", seed=3, max_steps=30))
    b = run_episode(small_scenario(target="bed", seed=3, max_steps=30))
    keys = ("success", "spl", "soft_spl", "distance_to_goal", "path_length", "steps", "final_pose")
    assert {k: a[k] for k in keys} == {k: b[k] for k in keys}


def test_benchmark_resumes_without_losing_or_repeating_pairs(tmp_path):
    scenario = tmp_path / "tiny.yaml"
    scenario.write_text("method: clue\nmax_steps: 3\n")
    episodes = [EpisodeSpec(f"e{i}", 0, "toilet", [1.625, 7.925, 0.0], i, 5.0) for i in range(2)]
    path = tmp_path / "episodes.json"
    save_episodes(episodes, path)
    assert load_episodes(path) == episodes
    out = tmp_path / "out"
    first = run_benchmark(episodes[:1], ["clue"], out, scenario_path=str(scenario), progress=False)
    assert first["pairs_run"] == 1
    # A torn last line, as a killed writer could leave: ignored, and nothing else lost.
    with open(out / RESULTS_FILE, "a") as f:
        f.write('{"episode_id": "e1", "meth')
    second = run_benchmark(episodes, ["clue", "vlfm"], out, scenario_path=str(scenario),
                           progress=False)
    assert second["pairs_skipped"] == 1 and second["pairs_run"] == 3
    rows = read_results(out)
    assert sorted((r["episode_id"], r["method"]) for r in rows) == [
        ("e0", "clue"), ("e0", "vlfm"), ("e1", "clue"), ("e1", "vlfm")]
    assert all(r["end_reason"] == "timeout" and r["steps"] == 3 for r in rows)


def test_a_folder_holds_one_render_engines_rows(tmp_path, monkeypatch):
    import clue_drake.eval.benchmark as benchmark

    scenario = tmp_path / "tiny.yaml"
    scenario.write_text("method: clue\nmax_steps: 3\n")
    episodes = [EpisodeSpec(f"e{i}", 0, "toilet", [1.625, 7.925, 0.0], i, 5.0) for i in range(2)]
    out, kw = tmp_path / "out", {"scenario_path": str(scenario), "progress": False}
    run_benchmark(episodes[:1], ["clue"], out, **kw)
    engine = read_results(out)[0]["render_engine"]  # vtk here, gl under an X display
    other = {"gl": "vtk", "vtk": "gl"}[engine]

    # A worker whose GL fell back to VTK (its display gone): an error row, rerun on resume.
    real = benchmark._run_pair
    monkeypatch.setattr(benchmark, "_run_pair", lambda *a: {**real(*a), "render_engine": other})
    assert run_benchmark(episodes, ["clue"], out, **kw)["pairs_failed"] == 1
    row = read_results(out)[1]
    assert row["end_reason"] == "error" and row["success"] == 0.0
    assert row["error"].startswith(f"rendered with {other}, this folder's rows with {engine}")
    monkeypatch.setattr(benchmark, "_run_pair", real)
    assert run_benchmark(episodes, ["clue"], out, **kw)["pairs_run"] == 1
    assert [r["render_engine"] for r in read_results(out)] == [engine, engine]

    # Rows of the other engine on file: refused before anything runs.
    results = out / RESULTS_FILE
    lines = results.read_text().splitlines()
    rows = [json.loads(line) for line in lines]
    results.write_text("".join(json.dumps({**r, "render_engine": other}) + "\n" for r in rows))
    with pytest.raises(ValueError, match=f"its rows were rendered with {other}, this run would render with {engine}"):
        run_benchmark(episodes, ["clue", "vlfm"], out, **kw)
    results.write_text(json.dumps({**rows[0], "render_engine": other}) + "\n" + lines[-1] + "\n")
    with pytest.raises(ValueError, match="holds rows rendered with gl and vtk"):
        run_benchmark(episodes, ["clue", "vlfm"], out, **kw)
    assert len(results.read_text().splitlines()) == 2

def test_bad_episode_file_names_the_field(tmp_path):
    p = tmp_path / "e.json"
    p.write_text(json.dumps({"version": 1, "episodes": [{"episode_id": "a"}]}))
    with pytest.raises(ValueError, match=r"episodes\[0\]"):
        load_episodes(p)
